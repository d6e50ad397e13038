#include "model/gltf.h"

#include <fmt/format.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "model/error.h"
#include "model/file_util.h"

namespace charsim::model {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using nlohmann::json;

namespace {

// File axes to glTF's (Y up): identity for Y-up files; Z-up files turn -90° about X.
Quaterniond FileToGltf(int up_axis) {
  if (up_axis == 2) return Quaterniond(Eigen::AngleAxisd(-M_PI / 2, Vector3d::UnitX()));
  if (up_axis == 0) return Quaterniond(Eigen::AngleAxisd(M_PI / 2, Vector3d::UnitZ()));
  return Quaterniond::Identity();
}

class BufferBuilder {
 public:
  // Appends raw bytes as a buffer view (4-byte aligned); returns its index.
  int View(const void* data, size_t bytes, int target = 0) {
    while (bin_.size() % 4) bin_.push_back(0);
    json v = {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", bytes}};
    if (target) v["target"] = target;
    const auto* p = static_cast<const uint8_t*>(data);
    bin_.insert(bin_.end(), p, p + bytes);
    views_.push_back(v);
    return static_cast<int>(views_.size()) - 1;
  }
  int Accessor(int view, int component, size_t count, const char* type, json extra = json::object()) {
    json a = {{"bufferView", view}, {"componentType", component}, {"count", count}, {"type", type}};
    for (auto& [k, v] : extra.items()) a[k] = v;
    accessors_.push_back(a);
    return static_cast<int>(accessors_.size()) - 1;
  }
  std::vector<uint8_t>& bin() { return bin_; }
  json& views() { return views_; }
  json& accessors() { return accessors_; }

 private:
  std::vector<uint8_t> bin_;
  json views_ = json::array(), accessors_ = json::array();
};

constexpr int kFloat = 5126, kUShort = 5123, kUInt = 5125;

}  // namespace

void WriteGlb(const std::string& path, const SkinModel& skin, const Motion& motion, const Units& units) {
  const Skeleton& sk = skin.skeleton();
  const int ns = sk.num_segments();
  if (motion.frames.empty()) throw InputError(path, 0, "expected a motion with frames, got none");
  const Quaterniond q_gf = FileToGltf(units.up_axis);
  const Eigen::Matrix3d R = q_gf.toRotationMatrix();
  const double s = units.metres_per_unit;
  auto conv_p = [&](const Vector3d& p) { return Vector3d(s * (R * p)); };
  auto conv_q = [&](const Quaterniond& q) { return Quaterniond(q_gf * q * q_gf.conjugate()).normalized(); };

  BufferBuilder buf;
  json nodes = json::array();
  // Nodes 0..ns-1: the segments; node ns: the mesh.
  SkeletonPose bind_pose;
  ForwardKinematics(sk, skin.bind_posture(), &bind_pose);
  for (int i = 0; i < ns; ++i) {
    const Segment& seg = sk.segment(SegmentIndex(i));
    json n = {{"name", seg.name}};
    Vector3d t = Vector3d::Zero();
    if (i == 0) {
      t = conv_p(skin.bind_posture().root_position);
    } else {
      const Joint& j = sk.joint(seg.parent_joint);
      t = conv_p(j.parent_attachment - j.child_attachment);
    }
    n["translation"] = {t.x(), t.y(), t.z()};
    json children = json::array();
    for (JointIndex j : seg.child_joints) children.push_back(sk.joint(j).child.value());
    if (!children.empty()) n["children"] = children;
    nodes.push_back(n);
  }

  // The mesh in glTF frame, metres, posed in the bind posture (the bind mesh itself unless the
  // skin was bound elsewhere, e.g. an FBX's own bind pose).
  SkinMesh mesh;
  skin.Skin(bind_pose, &mesh);
  const size_t nv = mesh.positions.size();
  std::vector<float> pos(3 * nv), nrm(3 * nv), wts(4 * nv);
  std::vector<uint16_t> jts(4 * nv);
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(INFINITY), hi = -lo;
  for (size_t v = 0; v < nv; ++v) {
    const Eigen::Vector3f p = conv_p(mesh.positions[v].cast<double>()).cast<float>();
    const Eigen::Vector3f q = (R * mesh.normals[v].cast<double>()).cast<float>();
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
    for (int k = 0; k < 3; ++k) {
      pos[3 * v + k] = p[k];
      nrm[3 * v + k] = q[k];
    }
    for (int k = 0; k < 4; ++k) {
      // An unused slot names joint 0 (the validator's ACCESSOR_JOINTS_USED_ZERO_WEIGHT).
      jts[4 * v + k] = skin.weights()[v].weight[k] > 0 ? skin.weights()[v].segment[k] : 0;
      wts[4 * v + k] = skin.weights()[v].weight[k];
    }
  }
  std::vector<uint32_t> idx;
  idx.reserve(3 * mesh.triangles.size());
  for (const auto& t : mesh.triangles) idx.insert(idx.end(), t.begin(), t.end());
  const int a_pos = buf.Accessor(buf.View(pos.data(), pos.size() * 4, 34962), kFloat, nv, "VEC3",
                                 {{"min", {lo.x(), lo.y(), lo.z()}}, {"max", {hi.x(), hi.y(), hi.z()}}});
  const int a_nrm = buf.Accessor(buf.View(nrm.data(), nrm.size() * 4, 34962), kFloat, nv, "VEC3");
  const int a_jts = buf.Accessor(buf.View(jts.data(), jts.size() * 2, 34962), kUShort, nv, "VEC4");
  const int a_wts = buf.Accessor(buf.View(wts.data(), wts.size() * 4, 34962), kFloat, nv, "VEC4");
  const int a_idx = buf.Accessor(buf.View(idx.data(), idx.size() * 4, 34963), kUInt, idx.size(), "SCALAR");

  // Inverse bind matrices (column-major): the inverse of each segment's bind transform, in glTF frame.
  std::vector<float> ibm(16 * ns);
  for (int i = 0; i < ns; ++i) {
    Eigen::Isometry3d g = Eigen::Isometry3d::Identity();
    g.linear() = conv_q(bind_pose.segment_orientations[i]).toRotationMatrix();
    g.translation() = conv_p(bind_pose.segment_positions[i]);
    const Eigen::Matrix4d inv = g.inverse().matrix();
    for (int c = 0; c < 4; ++c) {
      for (int r = 0; r < 4; ++r) ibm[16 * i + 4 * c + r] = static_cast<float>(inv(r, c));
    }
  }
  const int a_ibm = buf.Accessor(buf.View(ibm.data(), ibm.size() * 4), kFloat, ns, "MAT4");

  // Animation: per segment a rotation channel (the root also translation; joints with position
  // channels translation too), linear, on the motion's frame times.
  const size_t nf = motion.frames.size();
  std::vector<float> times(nf);
  for (size_t f = 0; f < nf; ++f) times[f] = static_cast<float>(f * motion.frame_time);
  const int a_time = buf.Accessor(buf.View(times.data(), times.size() * 4), kFloat, nf, "SCALAR",
                                  {{"min", {times.front()}}, {"max", {times.back()}}});
  json samplers = json::array(), channels = json::array();
  auto add_channel = [&](int node, const char* path, const std::vector<float>& values, const char* type) {
    const int acc = buf.Accessor(buf.View(values.data(), values.size() * 4), kFloat, nf, type);
    samplers.push_back({{"input", a_time}, {"output", acc}, {"interpolation", "LINEAR"}});
    channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", node}, {"path", path}}}});
  };
  for (int i = 0; i < ns; ++i) {
    std::vector<float> rot(4 * nf), tr;
    const bool moves = i == 0 || !motion.frames[0].joint_translations.empty() ||
                       (i > 0 && sk.joint(sk.segment(SegmentIndex(i)).parent_joint).child_attachment.squaredNorm() > 0);
    if (moves) tr.resize(3 * nf);
    Quaterniond prev = Quaterniond::Identity();
    for (size_t f = 0; f < nf; ++f) {
      const Posture& p = motion.frames[f];
      Quaterniond q = i == 0 ? p.root_orientation : p.joint_rotations[i - 1];
      q = conv_q(q);
      if (f > 0 && q.dot(prev) < 0) q.coeffs() = -q.coeffs();  // shortest arc for LINEAR
      prev = q;
      rot[4 * f + 0] = static_cast<float>(q.x());
      rot[4 * f + 1] = static_cast<float>(q.y());
      rot[4 * f + 2] = static_cast<float>(q.z());
      rot[4 * f + 3] = static_cast<float>(q.w());
      if (moves) {
        Vector3d t;
        if (i == 0) {
          t = conv_p(p.root_position);
        } else {
          const Joint& j = sk.joint(sk.segment(SegmentIndex(i)).parent_joint);
          const Vector3d attach = p.joint_translations.empty() ? j.parent_attachment : p.joint_translations[i - 1];
          t = conv_p(attach - p.joint_rotations[i - 1] * j.child_attachment);
        }
        for (int k = 0; k < 3; ++k) tr[3 * f + k] = static_cast<float>(t[k]);
      }
    }
    add_channel(i, "rotation", rot, "VEC4");
    if (moves) add_channel(i, "translation", tr, "VEC3");
  }

  json joints = json::array();
  for (int i = 0; i < ns; ++i) joints.push_back(i);
  nodes.push_back({{"name", "charsim_skin"}, {"mesh", 0}, {"skin", 0}});
  json doc = {
      {"asset", {{"version", "2.0"}, {"generator", "charsim"}}},
      {"scene", 0},
      {"scenes", {{{"nodes", {0, ns}}}}},
      {"nodes", nodes},
      {"meshes",
       {{{"name", "body"},
         {"primitives", {{{"attributes", {{"POSITION", a_pos}, {"NORMAL", a_nrm}, {"JOINTS_0", a_jts}, {"WEIGHTS_0", a_wts}}},
                          {"indices", a_idx},
                          {"material", 0}}}}}}},
      {"materials", {{{"name", "skin"}, {"pbrMetallicRoughness", {{"baseColorFactor", {0.85, 0.55, 0.30, 1.0}}, {"metallicFactor", 0.0}, {"roughnessFactor", 0.8}}}}}},
      {"skins", {{{"joints", joints}, {"inverseBindMatrices", a_ibm}, {"skeleton", 0}}}},
      {"animations", {{{"name", "motion"}, {"samplers", samplers}, {"channels", channels}}}},
      {"accessors", buf.accessors()},
      {"bufferViews", buf.views()},
  };
  std::vector<uint8_t>& bin = buf.bin();
  while (bin.size() % 4) bin.push_back(0);
  doc["buffers"] = {{{"byteLength", bin.size()}}};
  std::string text = doc.dump();
  while (text.size() % 4) text.push_back(' ');
  WriteFileAtomically(path, [&](std::ostream& out) {
    auto u32 = [&](uint32_t v) { out.write(reinterpret_cast<const char*>(&v), 4); };
    u32(0x46546C67);  // "glTF"
    u32(2);
    u32(static_cast<uint32_t>(12 + 8 + text.size() + 8 + bin.size()));
    u32(static_cast<uint32_t>(text.size()));
    u32(0x4E4F534A);  // "JSON"
    out.write(text.data(), text.size());
    u32(static_cast<uint32_t>(bin.size()));
    u32(0x004E4942);  // "BIN\0"
    out.write(reinterpret_cast<const char*>(bin.data()), bin.size());
  });
}

namespace {

// A loaded .glb: its JSON and binary chunk, with typed accessor reads.
struct Glb {
  std::string path;
  std::vector<uint8_t> data;
  json doc;
  const uint8_t* bin = nullptr;
  size_t bin_len = 0;

  explicit Glb(const std::string& p) : path(p) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(path, 0, "cannot open file");
    data.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    if (U32(0) != 0x46546C67 || U32(4) != 2) throw InputError(path, 0, "not a glTF 2.0 binary (.glb)");
    const uint32_t json_len = U32(12);
    if (U32(16) != 0x4E4F534A || 20 + static_cast<size_t>(json_len) > data.size()) throw InputError(path, 0, "bad glb JSON chunk");
    doc = json::parse(data.begin() + 20, data.begin() + 20 + json_len, nullptr, false);
    if (doc.is_discarded()) throw InputError(path, 0, "bad glb JSON");
    const size_t bin_at = 20 + json_len;
    bin_len = bin_at + 8 <= data.size() ? U32(bin_at) : 0;
    bin = data.data() + bin_at + 8;
    if (bin_at + 8 + bin_len > data.size()) throw InputError(path, 0, "truncated glb BIN chunk");
  }
  uint32_t U32(size_t at) const {
    if (at + 4 > data.size()) throw InputError(path, 0, "truncated glb");
    uint32_t v;
    std::memcpy(&v, data.data() + at, 4);
    return v;
  }
  // Accessor values as doubles (float, unsigned byte/short/int components; no sparse).
  std::vector<double> Read(int accessor, int width) const {
    const json& a = doc.at("accessors").at(accessor);
    const int type = a.at("componentType");
    const int size = type == kFloat || type == kUInt ? 4 : type == kUShort ? 2 : type == 5121 ? 1 : 0;
    if (size == 0) throw InputError(path, 0, fmt::format("accessor {}: unsupported component type {}", accessor, type));
    const json& v = doc.at("bufferViews").at(a.at("bufferView").get<int>());
    const size_t count = a.at("count");
    const size_t offset = v.value("byteOffset", 0) + a.value("byteOffset", 0);
    const size_t stride = v.value("byteStride", size * width);
    if (offset + (count ? (count - 1) * stride + size * width : 0) > bin_len) throw InputError(path, 0, fmt::format("accessor {} out of the buffer", accessor));
    std::vector<double> out(count * width);
    for (size_t i = 0; i < count; ++i) {
      for (int k = 0; k < width; ++k) {
        const uint8_t* p = bin + offset + i * stride + size * k;
        double x = 0;
        if (type == kFloat) {
          float f;
          std::memcpy(&f, p, 4);
          x = f;
        } else if (type == kUInt) {
          uint32_t u;
          std::memcpy(&u, p, 4);
          x = u;
        } else if (type == kUShort) {
          uint16_t u;
          std::memcpy(&u, p, 2);
          x = u;
        } else {
          x = *p;
        }
        out[i * width + k] = x;
      }
    }
    return out;
  }
};

}  // namespace

Clip ReadGlb(const std::string& path) {
  const Glb glb(path);
  const json& doc = glb.doc;
  auto floats = [&](int accessor, int width) { return glb.Read(accessor, width); };
  try {
    const json& nodes = doc.at("nodes");
    const json& skin = doc.at("skins").at(0);
    std::vector<int> joints = skin.at("joints").get<std::vector<int>>();
    std::map<int, int> node_to_joint;
    for (size_t i = 0; i < joints.size(); ++i) node_to_joint[joints[i]] = static_cast<int>(i);
    std::map<int, int> parent;
    for (size_t n = 0; n < nodes.size(); ++n) {
      for (int c : nodes[n].value("children", std::vector<int>{})) parent[c] = static_cast<int>(n);
    }
    // Depth-first order from the skin's root joint (the one whose parent is not a joint).
    int root = -1;
    for (int j : joints) {
      if (!parent.count(j) || !node_to_joint.count(parent[j])) {
        if (root >= 0) throw InputError(path, 0, "the skin has more than one root joint");
        root = j;
      }
    }
    if (root < 0) throw InputError(path, 0, "the skin has no root joint");
    RawSkeleton raw;
    raw.source = path;
    std::vector<int> order;
    std::map<int, int> raw_index;
    std::vector<int> stack = {root};
    while (!stack.empty()) {
      const int n = stack.back();
      stack.pop_back();
      RawSkeleton::Node node;
      node.name = nodes[n].value("name", fmt::format("node{}", n));
      node.parent = n == root ? -1 : raw_index.at(parent.at(n));
      const auto t = nodes[n].value("translation", std::vector<double>{0, 0, 0});
      node.offset = Vector3d(t[0], t[1], t[2]);
      raw_index[n] = static_cast<int>(raw.nodes.size());
      raw.nodes.push_back(node);
      order.push_back(n);
      const auto children = nodes[n].value("children", std::vector<int>{});
      for (auto it = children.rbegin(); it != children.rend(); ++it) {
        if (node_to_joint.count(*it)) stack.push_back(*it);
      }
    }
    Clip clip;
    clip.source = path;
    clip.skeleton = Skeleton::Build(raw);
    clip.units = Units{1.0, 1, "m", false, 0.0};
    // The animation: rotation and translation channels of the joint nodes.
    const json& anim = doc.at("animations").at(0);
    std::vector<double> times;
    std::map<int, std::vector<double>> rotations, translations;
    for (const json& ch : anim.at("channels")) {
      const int node = ch.at("target").at("node");
      const std::string what = ch.at("target").at("path");
      if (!raw_index.count(node) || (what != "rotation" && what != "translation")) continue;
      const json& sampler = anim.at("samplers").at(ch.at("sampler").get<int>());
      const std::vector<double> in_times = floats(sampler.at("input"), 1);
      if (times.empty()) times = in_times;
      else if (in_times != times) throw InputError(path, 0, "animation channels with different sample times are not supported");
      (what == "rotation" ? rotations : translations)[node] = floats(sampler.at("output"), what == "rotation" ? 4 : 3);
    }
    if (times.size() < 1) throw InputError(path, 0, "expected an animation with samples");
    const double dt = times.size() > 1 ? (times.back() - times.front()) / (times.size() - 1) : 1.0 / 30;
    for (size_t k = 1; k < times.size(); ++k) {
      if (std::abs(times[k] - times[k - 1] - dt) > 1e-3 * dt + 1e-6) throw InputError(path, 0, "expected evenly spaced animation samples");
    }
    clip.motion.frame_time = dt;
    const int nj = clip.skeleton.num_joints();
    bool joint_translations = false;
    for (const auto& [node, v] : translations) joint_translations = joint_translations || node != root;
    for (size_t f = 0; f < times.size(); ++f) {
      Posture p = Posture::Rest(nj);
      if (joint_translations) {
        p.joint_translations.resize(nj);
        for (int j = 0; j < nj; ++j) p.joint_translations[j] = clip.skeleton.joint(JointIndex(j)).parent_attachment;
      }
      for (size_t i = 0; i < order.size(); ++i) {
        const int n = order[i];
        Quaterniond q = Quaterniond::Identity();
        if (rotations.count(n)) {
          const auto& r = rotations[n];
          q = Quaterniond(r[4 * f + 3], r[4 * f + 0], r[4 * f + 1], r[4 * f + 2]).normalized();
        }
        Vector3d t = i == 0 ? raw.nodes[0].offset : clip.skeleton.joint(JointIndex(static_cast<int>(i) - 1)).parent_attachment;
        if (translations.count(n)) {
          const auto& tr = translations[n];
          t = Vector3d(tr[3 * f], tr[3 * f + 1], tr[3 * f + 2]);
        }
        if (i == 0) {
          p.root_orientation = q;
          p.root_position = translations.count(n) ? t : raw.nodes[0].offset;
        } else {
          p.joint_rotations[i - 1] = q;
          if (joint_translations) p.joint_translations[i - 1] = t;
        }
      }
      clip.motion.frames.push_back(p);
    }
    clip.layout = DefaultLayout(clip.skeleton);
    return clip;
  } catch (const json::exception& e) {
    throw InputError(path, 0, std::string("malformed glTF: ") + e.what());
  }
}

std::optional<SkinModel> ReadGlbSkin(const std::string& path, const Skeleton& skeleton) {
  const Glb glb(path);
  const json& doc = glb.doc;
  try {
    if (!doc.contains("skins") || !doc.contains("meshes")) return std::nullopt;
    const json& nodes = doc.at("nodes");
    int mesh = -1;
    for (const json& n : nodes) {
      if (n.contains("mesh") && n.value("skin", -1) == 0) mesh = n.at("mesh");
    }
    if (mesh < 0) return std::nullopt;
    const json& prim = doc.at("meshes").at(mesh).at("primitives").at(0);
    const json& attr = prim.at("attributes");
    for (const char* key : {"POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0"}) {
      if (!attr.contains(key)) throw InputError(path, 0, std::string("the skinned mesh has no ") + key);
    }
    const std::vector<double> pos = glb.Read(attr.at("POSITION"), 3), nrm = glb.Read(attr.at("NORMAL"), 3);
    const std::vector<double> jts = glb.Read(attr.at("JOINTS_0"), 4), wts = glb.Read(attr.at("WEIGHTS_0"), 4);
    const size_t nv = pos.size() / 3;
    if (nrm.size() != 3 * nv || jts.size() != 4 * nv || wts.size() != 4 * nv) throw InputError(path, 0, "the mesh's attributes differ in count");
    // Skin joint index -> our segment, by node name.
    const json& skin = doc.at("skins").at(0);
    const std::vector<int> joints = skin.at("joints").get<std::vector<int>>();
    std::vector<int> segment(joints.size(), -1);
    for (size_t j = 0; j < joints.size(); ++j) {
      const SegmentIndex s = skeleton.FindSegment(nodes.at(joints[j]).value("name", ""));
      if (!s.is_valid()) throw InputError(path, 0, fmt::format("skin joint {} names no segment of the skeleton", j));
      segment[j] = s.value();
    }
    // The bind posture: world-aligned frames at the inverse bind matrices' translations.
    Posture bind = Posture::Rest(skeleton.num_joints());
    if (skin.contains("inverseBindMatrices")) {
      const std::vector<double> ibm = glb.Read(skin.at("inverseBindMatrices"), 16);
      for (size_t j = 0; j < joints.size(); ++j) {
        Eigen::Matrix4d m;
        for (int c = 0; c < 4; ++c) {
          for (int r = 0; r < 4; ++r) m(r, c) = ibm[16 * j + 4 * c + r];
        }
        if ((m.topLeftCorner<3, 3>() - Eigen::Matrix3d::Identity()).norm() > 1e-4) {
          throw InputError(path, 0, "inverse bind matrices with rotation are not supported (expected world-aligned rest frames)");
        }
        if (segment[j] == 0) bind.root_position = -m.topRightCorner<3, 1>();
      }
    }
    SkinMesh m;
    std::vector<VertexWeights> weights(nv);
    for (size_t v = 0; v < nv; ++v) {
      m.positions.emplace_back(pos[3 * v], pos[3 * v + 1], pos[3 * v + 2]);
      m.normals.push_back(Eigen::Vector3f(nrm[3 * v], nrm[3 * v + 1], nrm[3 * v + 2]).normalized());
      float sum = 0;
      for (int k = 0; k < 4; ++k) {
        const size_t j = static_cast<size_t>(jts[4 * v + k]);
        if (j >= joints.size()) throw InputError(path, 0, fmt::format("vertex {}: joint {} out of range", v, j));
        weights[v].segment[k] = static_cast<uint16_t>(segment[j]);
        weights[v].weight[k] = static_cast<float>(wts[4 * v + k]);
        sum += weights[v].weight[k];
      }
      if (!(sum > 0)) throw InputError(path, 0, fmt::format("vertex {} has no weight", v));
      for (float& w : weights[v].weight) w /= sum;
      float rest = 0;
      for (int k = 1; k < 4; ++k) rest += weights[v].weight[k];
      weights[v].weight[0] = 1.0f - rest;
    }
    if (prim.contains("indices")) {
      const std::vector<double> idx = glb.Read(prim.at("indices"), 1);
      for (size_t i = 0; i + 2 < idx.size(); i += 3) m.triangles.push_back({static_cast<uint32_t>(idx[i]), static_cast<uint32_t>(idx[i + 1]), static_cast<uint32_t>(idx[i + 2])});
    }
    return SkinModel(skeleton, std::move(m), std::move(weights), bind);
  } catch (const json::exception& e) {
    throw InputError(path, 0, std::string("malformed glTF: ") + e.what());
  }
}

}  // namespace charsim::model
