// charsim info | convert | positions | config show
#include <fmt/format.h>

#include <cmath>
#include <optional>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "app/common.h"
#include "model/bvh.h"
#include "model/config.h"
#include "model/error.h"
#include "model/file_util.h"
#include "model/keyframe_io.h"
#include "model/gltf.h"
#include "model/kinematics.h"
#include "model/skin.h"

namespace charsim::app {
namespace {

struct InfoOptions {
  std::string input;
  bool json = false;
  std::string unit;
};

int RunInfo(const InfoOptions& o) {
  const model::Clip clip = LoadClip(o.input, o.unit, "");
  const model::Skeleton& sk = clip.skeleton;
  const int frames = clip.motion.num_frames();
  const double fps = frames > 0 ? 1.0 / clip.motion.frame_time : 0.0;
  nlohmann::ordered_json j;
  j["file"] = o.input;
  j["segments"] = sk.num_segments();
  j["joints"] = sk.num_joints();
  j["dof"] = sk.num_dofs() + 6;
  j["end_sites"] = sk.num_end_sites();
  j["channels"] = clip.layout.num_channels();
  j["frames"] = frames;
  j["frame_time_s"] = clip.motion.frame_time;
  j["fps"] = fps;
  j["duration_s"] = clip.duration();
  j["unit"] = clip.units.name;
  j["unit_detected"] = clip.units.detected;
  j["metres_per_unit"] = clip.units.metres_per_unit;
  j["up_axis"] = std::string(1, static_cast<char>('x' + clip.units.up_axis));
  j["height"] = clip.units.height;
  j["height_m"] = clip.units.height * clip.units.metres_per_unit;
  j["translation_scale"] = clip.units.translation_scale;
  j["keyframes"] = clip.keyframes ? static_cast<int>(clip.keyframes->keys.size()) : 0;
  const model::KeySpacing keys = clip.keyframes ? model::KeySpacing{} : model::DetectKeySpacing(clip.motion);
  j["key_period_frames"] = keys.period;
  j["key_phase_frame"] = keys.phase;
  j["warnings"] = clip.warnings;
  nlohmann::ordered_json names = nlohmann::json::array();
  for (const model::Joint& jt : sk.joints()) names.push_back({{"name", jt.name}, {"dof", jt.dof}});
  if (o.json) {
    j["joint_list"] = names;
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::cout << fmt::format(
      "{}\n  segments {}  joints {}  DoF {} (6 root + {})  end sites {}  channels {}\n"
      "  frames {}  frame time {} s ({:.3f} Hz)  duration {:.3f} s{}{}\n"
      "  unit {} ({}, {} m/unit)  up {}  standing height {:.4g} units = {:.3f} m{}\n",
      o.input, sk.num_segments(), sk.num_joints(), sk.num_dofs() + 6, sk.num_dofs(), sk.num_end_sites(),
      clip.layout.num_channels(), frames, clip.motion.frame_time, fps, clip.duration(),
      clip.keyframes ? fmt::format("  ({} keyframes)", clip.keyframes->keys.size()) : "",
      keys.period > 1 ? fmt::format("\n  keyed at {:.4g} Hz: a key every {} frames from frame {}, linear in-betweens", fps / keys.period, keys.period, keys.phase)
                      : "",
      clip.units.name,
      clip.units.detected ? "detected" : "given", clip.units.metres_per_unit,
      static_cast<char>('x' + clip.units.up_axis), clip.units.height,
      clip.units.height * clip.units.metres_per_unit,
      clip.units.translation_scale != 1.0 ? fmt::format("  root translation x{:.4g}", clip.units.translation_scale) : "");
  for (const std::string& w : clip.warnings) std::cout << "  warning: " << w << "\n";
  return 0;
}

struct ConvertOptions {
  std::string input, output;
  double fps = 0;
  std::string order;
};

struct ExportOptions {
  std::string input, output;
  int cells = 64;
  double radius = 0.035;
  std::string unit, up;
};

int RunExport(const ExportOptions& o) {
  const model::Clip clip = LoadClip(o.input, o.unit, o.up);
  if (clip.motion.frames.empty()) throw InputError(clip.source, 0, "expected a motion with frames, got none");
  if (SameFile(o.input, o.output)) throw InputError(o.output, 0, "refusing to overwrite the input file");
  // A .glb with its own skinned mesh keeps it; anything else gets a generated body.
  std::optional<model::SkinModel> file_skin = model::ReadSkinFile(o.input, clip.skeleton);
  const model::Posture bind = model::Posture::Rest(clip.skeleton.num_joints());
  const model::SkinModel skin =
      file_skin ? std::move(*file_skin) : model::GenerateSkin(clip.skeleton, bind, model::BoneCapsules(clip.skeleton, bind, o.radius), o.cells);
  model::WriteGlb(o.output, skin, clip.motion, clip.units);
  std::cout << fmt::format("charsim export: {} frames, {} joints, {} skin of {} vertices and {} triangles; wrote {}\n",
                           clip.motion.num_frames(), clip.skeleton.num_joints(), file_skin ? "the file's" : "a generated", skin.bind_mesh().positions.size(),
                           skin.bind_mesh().triangles.size(), o.output);
  return 0;
}

int RunConvert(const ConvertOptions& o) {
  model::Clip clip = LoadClip(o.input, "", "");
  if (SameFile(o.input, o.output)) throw InputError(o.output, 0, "refusing to overwrite the input file");
  model::BvhLayout layout = clip.layout;
  if (!o.order.empty()) {
    const auto order = model::ParseEulerOrder(o.order);
    if (!order) throw InputError("--rotation-order", 0, "expected XYZ, XZY, YXZ, YZX, ZXY or ZYX, got '" + o.order + "'");
    const Eigen::Vector3i axes = model::AxesOf(*order);
    for (auto& ch : layout.channels) {
      int n = 0;
      for (auto c : ch) n += model::IsRotation(c);
      if (n != 3) continue;
      std::vector<model::ChannelType> out;
      int r = 0;
      for (auto c : ch) {
        if (!model::IsRotation(c)) {
          out.push_back(c);
        } else if (r == 0) {
          for (int k = 0; k < 3; ++k) out.push_back(static_cast<model::ChannelType>(3 + axes[k]));
          r = 1;
        }
      }
      ch = out;
    }
  }
  model::Motion motion = clip.motion;
  if (o.fps > 0) {
    motion.frame_time = 1.0 / o.fps;
    const int n = static_cast<int>(std::floor(clip.duration() * o.fps + 1e-9)) + 1;
    motion.frames.resize(n);
    for (int k = 0; k < n; ++k) clip.Sample(k / o.fps, &motion.frames[k]);
  }
  model::BvhWriteOptions wo;
  wo.translation_scale = clip.units.translation_scale;
  const bool same_layout = o.order.empty();
  if (same_layout) {
    wo.hint_channels = &clip.raw_channels;
    wo.hint_frame_time = clip.motion.frame_time;
  }
  model::WriteBvhFile(o.output, clip.skeleton, layout, motion, wo);
  std::cerr << fmt::format("wrote {} ({} frames at {:.4g} Hz)\n", o.output, motion.num_frames(), 1.0 / motion.frame_time);
  return 0;
}

struct PositionsOptions {
  std::string input, output;
};

int RunPositions(const PositionsOptions& o) {
  const model::Clip clip = LoadClip(o.input, "", "");
  const model::Skeleton& sk = clip.skeleton;
  auto write = [&](std::ostream& out) {
    out << "frame,time,joint,x,y,z\n";
    model::SkeletonPose pose;
    std::string buf;
    for (int f = 0; f < clip.motion.num_frames(); ++f) {
      model::ForwardKinematics(sk, clip.motion.frames[f], &pose);
      const double t = f * clip.motion.frame_time;
      buf.clear();
      auto row = [&](const std::string& name, const Eigen::Vector3d& p) {
        fmt::format_to(std::back_inserter(buf), "{},{:.6f},{},{:.6f},{:.6f},{:.6f}\n", f, t, name, p.x(), p.y(), p.z());
      };
      row(sk.segments()[0].name, pose.segment_positions[0]);
      for (int j = 0; j < sk.num_joints(); ++j) row(sk.joints()[j].name, pose.joint_positions[j]);
      int e = 0;
      for (const model::Segment& s : sk.segments()) {
        for (const model::EndSite& site : s.end_sites) row(site.name, pose.end_site_positions[e++]);
      }
      out << buf;
    }
  };
  if (o.output.empty()) {
    write(std::cout);
  } else {
    if (SameFile(o.input, o.output)) throw InputError(o.output, 0, "refusing to overwrite the input file");
    WriteFileAtomically(o.output, write);
  }
  return 0;
}

}  // namespace

void AddModelCommands(CLI::App& app, int* exit_code) {
  auto info = std::make_shared<InfoOptions>();
  CLI::App* c = app.add_subcommand("info", "Joints, DoF, frames, frame rate, duration, unit and height of a motion file");
  c->add_option("FILE", info->input, "BVH or keyframe YAML")->required();
  c->add_flag("--json", info->json, "Print JSON for machines");
  c->add_option("--unit", info->unit, "Assume this length unit (m, cm, mm, inch, cmu) instead of detecting it");
  c->callback([info, exit_code] { *exit_code = Guard([&] { return RunInfo(*info); }); });

  auto conv = std::make_shared<ConvertOptions>();
  c = app.add_subcommand("convert", "Keyframe YAML to BVH, or BVH to BVH resampled or re-ordered");
  c->add_option("IN", conv->input, "BVH or keyframe YAML")->required();
  c->add_option("OUT", conv->output, "BVH to write")->required();
  c->add_option("--fps", conv->fps, "Resample to this frame rate (Hz)")->check(CLI::PositiveNumber);
  c->add_option("--rotation-order", conv->order, "Write every 3-rotation joint in this Euler order (e.g. ZXY)");
  c->callback([conv, exit_code] { *exit_code = Guard([&] { return RunConvert(*conv); }); });

  auto ex = std::make_shared<ExportOptions>();
  c = app.add_subcommand("export", "glTF 2.0 binary (.glb): the skeleton as a skin, a generated body mesh, the motion as an animation");
  c->add_option("IN", ex->input, "BVH, keyframe YAML or .glb")->required();
  c->add_option("-o,--output", ex->output, ".glb to write")->required();
  c->add_option("--cells", ex->cells, "Mesh resolution: grid cells along the body's longest side")->capture_default_str()->check(CLI::Range(8, 256));
  c->add_option("--radius", ex->radius, "Limb radius as a fraction of the body's size")->capture_default_str()->check(CLI::Range(0.005, 0.2));
  c->add_option("--unit", ex->unit, "The file's length unit (m, cm, mm, inch, cmu); default: detect");
  c->add_option("--up", ex->up, "The file's up axis (x, y, z); default: detect");
  c->callback([ex, exit_code] { *exit_code = Guard([&] { return RunExport(*ex); }); });

  auto pos = std::make_shared<PositionsOptions>();
  c = app.add_subcommand("positions", "World position of every joint and end site per frame (CSV, file units and axes)");
  c->add_option("FILE", pos->input, "BVH or keyframe YAML")->required();
  c->add_option("-o,--output", pos->output, "CSV to write (default: stdout)");
  c->callback([pos, exit_code] { *exit_code = Guard([&] { return RunPositions(*pos); }); });

  auto cfg = std::make_shared<ConfigArgs>();
  CLI::App* config = app.add_subcommand("config", "Show the effective configuration");
  config->require_subcommand(1);
  c = config->add_subcommand("show", "Print the effective config (defaults + --config + --character + --set)");
  AddConfigOptions(c, cfg.get());
  c->callback([cfg, exit_code] {
    *exit_code = Guard([&] {
      std::cout << DumpConfig(BuildConfig(*cfg));
      return 0;
    });
  });
}

}  // namespace charsim::app
