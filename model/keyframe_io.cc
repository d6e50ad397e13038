#include "model/keyframe_io.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <numbers>
#include <sstream>

#include "model/error.h"
#include "model/embedded.h"
#include "model/file_util.h"
#include "model/assimp_io.h"
#include "model/gltf.h"
#include "model/yaml_util.h"

namespace charsim::model {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

EulerOrder ReadOrder(const YAML::Node& node, const std::string& file) {
  const std::string s = ReadString(node, file, "rotation_order");
  const auto order = ParseEulerOrder(s);
  if (!order) throw InputError(file, LineOf(node), "expected a rotation order such as ZXY, got '" + s + "'");
  return *order;
}

// Resolves `ref` relative to the folder of `from` (on disk, or inside the embedded tree).
std::string Resolve(const std::string& from, const std::string& ref) {
  if (!ref.empty() && ref[0] == '/') return ref;
  return (std::filesystem::path(from).parent_path() / ref).lexically_normal().string();
}

}  // namespace

Clip ReadSkeletonYaml(const std::string& path) {
  const YAML::Node root = ParseYaml(ReadTextFile(path), path);
  CheckKeys(root, {"name", "unit", "up", "root_rotation_order", "segments"}, path, "the skeleton");
  Clip clip;
  clip.source = path;
  std::string unit = "m";
  if (root["unit"]) unit = ReadString(root["unit"], path, "unit");
  const auto mpu = MetresPerUnit(unit);
  if (!mpu) throw InputError(path, LineOf(root["unit"]), "expected unit m, cm, mm, inch or cmu, got '" + unit + "'");
  clip.units.metres_per_unit = *mpu;
  clip.units.name = unit;
  clip.units.detected = false;
  clip.units.up_axis = 1;
  if (root["up"]) {
    const std::string up = Lower(ReadString(root["up"], path, "up"));
    if (up != "x" && up != "y" && up != "z") throw InputError(path, LineOf(root["up"]), "expected up x, y or z, got '" + up + "'");
    clip.units.up_axis = up[0] - 'x';
  }
  EulerOrder root_order = EulerOrder::kZXY;
  if (root["root_rotation_order"]) root_order = ReadOrder(root["root_rotation_order"], path);
  const YAML::Node segs = root["segments"];
  if (!segs || !segs.IsSequence() || segs.size() == 0) {
    throw InputError(path, LineOf(root), "expected a non-empty list 'segments'");
  }
  RawSkeleton raw;
  raw.source = path;
  for (const YAML::Node& s : segs) {
    CheckKeys(s, {"name", "parent", "offset", "dof", "axis", "rotation_order", "limits", "strength", "mass", "end_site"},
              path, "a segment");
    RawSkeleton::Node n;
    n.line = LineOf(s);
    if (!s["name"]) throw InputError(path, n.line, "expected a 'name' for the segment");
    n.name = ReadString(s["name"], path, "name");
    if (s["parent"]) {
      const std::string parent = ReadString(s["parent"], path, "parent");
      for (size_t i = 0; i < raw.nodes.size(); ++i) {
        if (raw.nodes[i].name == parent) n.parent = static_cast<int>(i);
      }
      if (n.parent < 0) {
        std::vector<std::string> names;
        for (const auto& m : raw.nodes) names.push_back(m.name);
        const std::string near = NearestName(parent, names);
        throw InputError(path, LineOf(s["parent"]),
                         "unknown parent '" + parent + "' (parents must come first)" +
                             (near.empty() ? "" : "; did you mean '" + near + "'?"));
      }
    } else if (!raw.nodes.empty()) {
      throw InputError(path, n.line, "expected a 'parent' for '" + n.name + "' (only the first segment is the root)");
    }
    if (s["offset"]) n.offset = ReadVector3(s["offset"], path, "offset");
    if (s["dof"]) n.dof = ReadInt(s["dof"], path, "dof");
    if (n.dof != 0 && n.dof != 1 && n.dof != 3) {
      throw InputError(path, LineOf(s["dof"]), fmt::format("expected dof 0, 1 or 3, got {}", n.dof));
    }
    if (s["axis"]) {
      n.axis = ReadVector3(s["axis"], path, "axis");
      if (n.axis.norm() < 1e-9) throw InputError(path, LineOf(s["axis"]), "expected a non-zero axis");
      n.axis.normalize();
    }
    if (s["rotation_order"]) n.euler_order = ReadOrder(s["rotation_order"], path);
    if (s["limits"]) {
      const YAML::Node l = s["limits"];
      if (!l.IsSequence() || static_cast<int>(l.size()) != n.dof) {
        throw InputError(path, LineOf(l), fmt::format("expected {} [lower, upper] pairs for limits", n.dof));
      }
      for (int k = 0; k < n.dof; ++k) {
        const auto v = ReadNumbers(l[k], 2, path, "limits");
        if (v[0] > v[1]) {
          throw InputError(path, LineOf(l[k]), fmt::format("expected lower <= upper limit, got [{}, {}]", v[0], v[1]));
        }
        n.limits[k] = {v[0] * kDegToRad, v[1] * kDegToRad};
      }
    }
    if (s["strength"]) {
      const auto v = ReadNumbers(s["strength"], n.dof, path, "strength");
      for (int k = 0; k < n.dof; ++k) {
        if (!(v[k] > 0)) throw InputError(path, LineOf(s["strength"]), fmt::format("expected a positive strength, got {}", v[k]));
        n.strength[k] = v[k];
      }
    }
    if (s["mass"]) n.mass = ReadDouble(s["mass"], path, "mass");
    if (n.mass < 0) throw InputError(path, LineOf(s["mass"]), fmt::format("expected a non-negative mass, got {}", n.mass));
    if (s["end_site"]) n.end_sites.push_back({n.name + "_end", ReadVector3(s["end_site"], path, "end_site")});
    raw.nodes.push_back(std::move(n));
  }
  clip.skeleton = Skeleton::Build(raw);
  clip.layout = DefaultLayout(clip.skeleton, root_order);
  clip.units.height = DetectUnits(clip.skeleton, Posture::Rest(clip.skeleton.num_joints())).height;
  return clip;
}

Clip ReadKeyframes(const std::string& path) { return ParseKeyframes(ReadTextFile(path), path); }

Clip ParseKeyframes(const std::string& text, const std::string& path) {
  const YAML::Node root = ParseYaml(text, path);
  CheckKeys(root, {"name", "skeleton", "fps", "root_interpolation", "keys", "description"}, path, "the keyframe file");
  if (!root["skeleton"]) throw InputError(path, LineOf(root), "expected a 'skeleton' (skeleton YAML or BVH)");
  const std::string skel_path = Resolve(path, ReadString(root["skeleton"], path, "skeleton"));
  Clip clip;
  try {
    clip = EndsWith(Lower(skel_path), ".bvh") ? ReadBvhFile(skel_path) : ReadSkeletonYaml(skel_path);
  } catch (const InputError& e) {
    if (e.file() == skel_path) throw;
    throw InputError(path, LineOf(root["skeleton"]), e.what());
  }
  clip.source = path;
  clip.raw_channels.clear();
  const Skeleton& sk = clip.skeleton;
  double fps = 30.0;
  if (root["fps"]) fps = ReadDouble(root["fps"], path, "fps");
  if (!(fps > 0 && fps <= 10000)) throw InputError(path, LineOf(root["fps"]), fmt::format("expected fps in (0, 10000], got {}", fps));
  KeyframeMotion km;
  if (root["root_interpolation"]) {
    const std::string s = ReadString(root["root_interpolation"], path, "root_interpolation");
    if (s == "linear") km.root_interpolation = RootInterpolation::kLinear;
    else if (s == "catmull_rom") km.root_interpolation = RootInterpolation::kCatmullRom;
    else throw InputError(path, LineOf(root["root_interpolation"]), "expected root_interpolation linear or catmull_rom, got '" + s + "'");
  }
  const YAML::Node keys = root["keys"];
  if (!keys || !keys.IsSequence() || keys.size() == 0) throw InputError(path, LineOf(root), "expected a non-empty list 'keys'");
  // Root rotation order from the layout's root channels.
  EulerOrder root_order = EulerOrder::kZXY;
  {
    std::vector<int> axes;
    for (ChannelType c : clip.layout.channels[0]) {
      if (IsRotation(c)) axes.push_back(ChannelAxis(c));
    }
    if (axes.size() == 3) root_order = *EulerOrderFromAxes(axes[0], axes[1], axes[2]);
  }
  Posture current = clip.motion.frames.empty() ? Posture::Rest(sk.num_joints()) : clip.motion.frames.front();
  if (clip.motion.frames.empty()) current.root_position = sk.root_offset();
  current.joint_translations.clear();
  std::vector<std::string> joint_names;
  for (const Joint& j : sk.joints()) joint_names.push_back(j.name);
  for (const YAML::Node& k : keys) {
    CheckKeys(k, {"time", "root_position", "root_rotation", "joints"}, path, "a key");
    if (!k["time"]) throw InputError(path, LineOf(k), "expected a 'time' for the key");
    const double t = ReadDouble(k["time"], path, "time");
    if (!km.keys.empty() && !(t > km.keys.back().time)) {
      throw InputError(path, LineOf(k["time"]), fmt::format("expected key times to increase, got {} after {}", t, km.keys.back().time));
    }
    if (k["root_position"]) current.root_position = ReadVector3(k["root_position"], path, "root_position");
    if (k["root_rotation"]) {
      current.root_orientation = EulerToQuaternion(ReadVector3(k["root_rotation"], path, "root_rotation") * kDegToRad, root_order);
    }
    if (k["joints"]) {
      const YAML::Node js = k["joints"];
      if (!js.IsMap()) throw InputError(path, LineOf(js), "expected a map of joint name to angles");
      for (const auto& kv : js) {
        const std::string name = kv.first.Scalar();
        const JointIndex j = sk.FindJoint(name);
        if (!j.is_valid()) {
          const std::string near = NearestName(name, joint_names);
          throw InputError(path, LineOf(kv.first),
                           "unknown joint '" + name + "'" + (near.empty() ? "" : " (did you mean '" + near + "'?)"));
        }
        const Joint& joint = sk.joint(j);
        const std::string what = "joint '" + name + "'";
        if (joint.dof == 0) throw InputError(path, LineOf(kv.first), "joint '" + name + "' has no degrees of freedom");
        if (joint.dof == 1) {
          const double a = kv.second.IsSequence() ? ReadNumbers(kv.second, 1, path, what)[0] : ReadDouble(kv.second, path, what);
          current.joint_rotations[j.value()] = Eigen::Quaterniond(Eigen::AngleAxisd(a * kDegToRad, joint.axis));
        } else {
          const Eigen::Vector3d a = ReadVector3(kv.second, path, what) * kDegToRad;
          current.joint_rotations[j.value()] = EulerToQuaternion(a, joint.euler_order);
        }
      }
    }
    km.keys.push_back({t, current});
  }
  clip.motion = km.ToMotion(1.0 / fps);
  clip.keyframes = std::move(km);
  clip.units.height = DetectUnits(sk, clip.motion.frames.front()).height;
  return clip;
}

Clip ReadMotionFile(const std::string& path, const BvhReadOptions& bvh_options) {
  const std::string lower = Lower(path);
  if (EndsWith(lower, ".yaml") || EndsWith(lower, ".yml")) return ReadKeyframes(path);
  if (EndsWith(lower, ".bvh")) {
    std::error_code ec;
    if (std::filesystem::exists(path, ec)) return ReadBvhFile(path, bvh_options);
    if (auto embedded = FindEmbedded(path)) {
      std::istringstream in{std::string(*embedded)};
      return ReadBvh(in, path, bvh_options, embedded->size());
    }
    return ReadBvhFile(path, bvh_options);
  }
  if (EndsWith(lower, ".glb")) return ReadGlb(path);
  for (const char* ext : {".fbx", ".dae", ".gltf"}) {
    if (EndsWith(lower, ext)) return ReadAssimpFile(path);
  }
  throw InputError(path, 0, "expected a .bvh, .glb, .gltf, .fbx, .dae, .yaml or .yml motion file");
}

std::optional<SkinModel> ReadSkinFile(const std::string& path, const Skeleton& skeleton) {
  const std::string lower = Lower(path);
  if (EndsWith(lower, ".glb")) return ReadGlbSkin(path, skeleton);
  for (const char* ext : {".fbx", ".dae", ".gltf"}) {
    if (EndsWith(lower, ext)) return ReadAssimpSkin(path, skeleton);
  }
  return std::nullopt;
}

}  // namespace charsim::model
