#include "control/tracker.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>

#include "control/internal.h"
#include "control/sampling.h"
#include "model/version.h"
#include "model/config.h"
#include "model/error.h"
#include "model/kinematics.h"
#include "model/yaml_util.h"
#include "sim/belt.h"
#include "sim/plausibility.h"

namespace charsim::control {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// The report warns of a reference that floats (sim::ReferencePhysics::floating_s) this long (s).
constexpr double kFloatingWarnSeconds = 0.2;
// control.support.cop's modes by name: read from the config, written to the report.
constexpr std::pair<const char*, SupportConfig::Cop> kCopNames[] = {{"auto", SupportConfig::Cop::kAuto}, {"off", SupportConfig::Cop::kOff},
                                                                   {"roll", SupportConfig::Cop::kRoll}, {"full", SupportConfig::Cop::kFull},
                                                                   {"sole", SupportConfig::Cop::kSole}};

}  // namespace

// A pose jump at the very start (within the first 3 frames) counts when it is over 20 degrees and
// either more than ten times the clip's typical frame-to-frame change or more than five times the
// largest of the next three frames' changes. Only the second test holds at any frame rate: at 30 Hz
// a frame's typical change is four times the 120 Hz one, and a T-pose frame's jump is not.
int LeadingJumpFrames(const model::Clip& clip) {
  const auto& f = clip.motion.frames;
  if (clip.keyframes || f.size() < 20) return 0;
  auto change = [&](size_t a) {
    double worst = 0;
    for (size_t j = 0; j < f[a].joint_rotations.size(); ++j) worst = std::max(worst, model::AngleBetween(f[a].joint_rotations[j], f[a + 1].joint_rotations[j]));
    return std::max(worst, model::AngleBetween(f[a].root_orientation, f[a + 1].root_orientation));
  };
  std::vector<double> typical;
  for (size_t a = 3; a < std::min<size_t>(f.size() - 1, 200); ++a) typical.push_back(change(a));
  std::nth_element(typical.begin(), typical.begin() + typical.size() / 2, typical.end());
  const double median = typical[typical.size() / 2];
  for (int k = 0; k < 3; ++k) {
    const double c = change(k);
    const double next = std::max({change(k + 1), change(k + 2), change(k + 3)});
    if (c > 20.0 * M_PI / 180.0 && (c > 10.0 * median || c > 5.0 * next)) {
      // A blend out of the rest pose can follow the jump: kevinxie4c's walk swings its arms
      // down 20 degrees a frame for four more frames at 120 Hz (2 400 degrees/s), which started
      // the body with its limbs whipped. The start is where a frame's change is typical again
      // (within twice the median, or under 5 degrees), at most 0.25 s in. The start's velocity
      // is its difference to the next frame: the same walk's blend ends in a frame changing 6.1
      // degrees (2.6 times the median): started there, its 1.5 s head tracked at 0.160 m, one
      // frame later (1.4 degrees) at 0.049 m. (Four times the median until the thirty-eighth
      // session.)
      const size_t limit = std::min(f.size() - 2, static_cast<size_t>(std::lround(0.25 / clip.motion.frame_time)));
      size_t start = k + 1;
      while (start < limit && change(start) > std::max(2.0 * median, 5.0 * M_PI / 180.0)) ++start;
      return static_cast<int>(start);
    }
  }
  return 0;
}

nlohmann::ordered_json YamlToJson(const YAML::Node& node) {
  if (node.IsMap()) {
    nlohmann::ordered_json j = nlohmann::ordered_json::object();
    for (const auto& kv : node) j[kv.first.Scalar()] = YamlToJson(kv.second);
    return j;
  }
  if (node.IsSequence()) {
    nlohmann::ordered_json j = nlohmann::ordered_json::array();
    for (const auto& v : node) j.push_back(YamlToJson(v));
    return j;
  }
  if (node.IsScalar()) {
    const std::string& s = node.Scalar();
    if (s == "true") return true;
    if (s == "false") return false;
    try {
      size_t used = 0;
      const double v = std::stod(s, &used);
      if (used == s.size()) return v;
    } catch (...) {
    }
    return s;
  }
  return nullptr;
}

TrackConfig ReadTrackConfig(const YAML::Node& config, const std::string& source) {
  const std::string& f = source;
  TrackConfig c;
  const YAML::Node ctl = config["control"];
  const std::string tracker = ReadString(ctl["tracker"], f, "control.tracker");
  c.physics = sim::ReadPhysicsOptions(config["sim"], f, tracker == "sampling");
  c.character = sim::ReadCharacterConfig(config["character"], f);
  if (tracker == "pd") c.tracker = TrackerKind::kPd;
  else if (tracker == "spd") c.tracker = TrackerKind::kStablePd;
  else if (tracker == "id") c.tracker = TrackerKind::kInverseDynamics;
  else if (tracker == "sampling") c.tracker = TrackerKind::kSampling;
  else throw InputError(f, LineOf(ctl["tracker"]), "expected control.tracker pd, spd, id or sampling, got '" + tracker + "'");
  c.rate = ReadDouble(ctl["rate"], f, "control.rate");
  if (!(c.rate > 0) || c.rate > 1.0 / c.physics.timestep + 1e-6) {
    throw InputError(f, LineOf(ctl["rate"]), fmt::format("expected control.rate in (0, {:.6g}] Hz (the physics rate), got {}", 1.0 / c.physics.timestep, c.rate));
  }
  c.kp_scale = ReadDouble(ctl["kp_scale"], f, "control.kp_scale");
  c.kd_scale = ReadDouble(ctl["kd_scale"], f, "control.kd_scale");
  c.contact_aware = ReadBool(ctl["contact_aware"], f, "control.contact_aware");
  c.feedforward = ReadBool(ctl["feedforward"], f, "control.feedforward");
  c.feedforward_max_ratio = ReadDouble(ctl["feedforward_max_ratio"], f, "control.feedforward_max_ratio");
  if (c.feedforward_max_ratio < 0 || c.feedforward_max_ratio > 1) {
    throw InputError(f, LineOf(ctl["feedforward_max_ratio"]), fmt::format("expected control.feedforward_max_ratio in [0, 1], got {}", c.feedforward_max_ratio));
  }
  c.start_velocity_fit = ReadDouble(ctl["start_velocity_fit"], f, "control.start_velocity_fit");
  if (!(c.start_velocity_fit >= 0 && c.start_velocity_fit <= 1)) {
    throw InputError(f, LineOf(ctl["start_velocity_fit"]), fmt::format("expected control.start_velocity_fit in [0, 1] s, got {}", c.start_velocity_fit));
  }
  if (c.kp_scale < 0 || c.kd_scale < 0) throw InputError(f, 0, "expected non-negative control.kp_scale and control.kd_scale");
  for (const auto& kv : ctl["gains"]) {
    const auto role = sim::ParseRole(kv.first.Scalar());
    if (!role) throw InputError(f, LineOf(kv.first), "unknown role '" + kv.first.Scalar() + "' in control.gains");
    Gains& g = c.gains[static_cast<int>(*role)];
    g.kp = ReadDouble(kv.second["kp"], f, "kp");
    g.kd = ReadDouble(kv.second["kd"], f, "kd");
    if (g.kp < 0 || g.kd < 0) throw InputError(f, LineOf(kv.second), "expected non-negative gains");
  }
  const YAML::Node a = ctl["assist"];
  c.assist.enabled = ReadBool(a["enabled"], f, "control.assist.enabled");
  c.assist.max_force = ReadDouble(a["max_force"], f, "control.assist.max_force");
  c.assist.max_torque = ReadDouble(a["max_torque"], f, "control.assist.max_torque");
  c.assist.kp_position = ReadDouble(a["kp_position"], f, "control.assist.kp_position");
  c.assist.kd_position = ReadDouble(a["kd_position"], f, "control.assist.kd_position");
  c.assist.kp_rotation = ReadDouble(a["kp_rotation"], f, "control.assist.kp_rotation");
  c.assist.kd_rotation = ReadDouble(a["kd_rotation"], f, "control.assist.kd_rotation");
  const YAML::Node sn = ctl["sampling"];
  SamplingConfig& sc = c.sampling;
  const std::string base = ReadString(sn["base"], f, "control.sampling.base");
  if (base != "spd" && base != "id" && base != "mixed") {
    throw InputError(f, LineOf(sn["base"]), "expected control.sampling.base spd, id or mixed, got '" + base + "'");
  }
  sc.base_id = base == "id";
  sc.base_mixed = base == "mixed";
  sc.id_spread = ReadDouble(sn["id_spread"], f, "control.sampling.id_spread");
  if (!(sc.id_spread > 0 && sc.id_spread <= 1)) throw InputError(f, LineOf(sn["id_spread"]), fmt::format("expected control.sampling.id_spread in (0, 1], got {}", sc.id_spread));
  sc.sigma_root_position = ReadDouble(sn["sigma_root_position"], f, "control.sampling.sigma_root_position");
  sc.sigma_root_rotation = ReadDouble(sn["sigma_root_rotation"], f, "control.sampling.sigma_root_rotation");
  if (sc.sigma_root_position < 0 || sc.sigma_root_rotation < 0) throw InputError(f, LineOf(sn), "expected non-negative control.sampling.sigma_root_position and sigma_root_rotation");
  const bool law_id = internal::LawIsId(c);
  const YAML::Node sp = ctl["support"];
  // auto: support is part of the sampling tracker's stable PD base (the id law makes its own
  // ground forces); foot placement is on for the sampling tracker and for id; off for pd, spd.
  bool auto_on = c.tracker == TrackerKind::kSampling && !law_id;
  auto read_auto = [&](const YAML::Node& n, const char* key) {
    if (n.IsScalar() && n.Scalar() == "auto") return auto_on;
    if (n.IsScalar() && (n.Scalar() == "true" || n.Scalar() == "false")) return n.Scalar() == "true";
    throw InputError(f, LineOf(n), fmt::format("expected {} auto, true or false", key));
  };
  c.support.enabled = read_auto(sp["enabled"], "control.support.enabled");
  const std::pair<const char*, double*> support_values[] = {{"weight_fraction", &c.support.weight_fraction}, {"kp_position", &c.support.kp_position},
                                                            {"kd_position", &c.support.kd_position}, {"kp_rotation", &c.support.kp_rotation},
                                                            {"kd_rotation", &c.support.kd_rotation}, {"max_force", &c.support.max_force},
                                                            {"max_torque", &c.support.max_torque}, {"com_accel", &c.support.com_accel},
                                                            {"com_accel_min", &c.support.com_accel_min}};
  for (const auto& [key, dst] : support_values) {
    *dst = ReadDouble(sp[key], f, std::string("control.support.") + key);
    if (*dst < 0) throw InputError(f, LineOf(sp[key]), fmt::format("expected a non-negative control.support.{}", key));
  }
  c.support.trunk = ReadBool(sp["trunk"], f, "control.support.trunk");
  c.support.knee_axis = ReadBool(sp["knee_axis"], f, "control.support.knee_axis");
  {
    const std::string cop = ReadString(sp["cop"], f, "control.support.cop");
    const auto* it = std::find_if(std::begin(kCopNames), std::end(kCopNames), [&](const auto& e) { return cop == e.first; });
    if (it == std::end(kCopNames)) throw InputError(f, LineOf(sp["cop"]), "expected control.support.cop auto, off, roll, full or sole, got '" + cop + "'");
    c.support.cop = it->second;
  }
  const YAML::Node bn = ctl["balance"];
  auto_on = c.tracker == TrackerKind::kSampling || c.tracker == TrackerKind::kInverseDynamics;
  c.balance.enabled = read_auto(bn["enabled"], "control.balance.enabled");
  const std::pair<const char*, double*> balance_values[] = {{"cd", &c.balance.cd}, {"cv", &c.balance.cv}, {"max_shift", &c.balance.max_shift},
                                                            {"max_angle", &c.balance.max_angle}, {"drift", &c.balance.drift}};
  for (const auto& [key, dst] : balance_values) {
    *dst = ReadDouble(bn[key], f, std::string("control.balance.") + key);
    if (*dst < 0) throw InputError(f, LineOf(bn[key]), fmt::format("expected a non-negative control.balance.{}", key));
  }
  auto read_stance = [&](const YAML::Node& node, const std::string& key) {
    const std::string v = ReadString(node, f, key);
    if (v != "height" && v != "held" && v != "slow") throw InputError(f, LineOf(node), "expected " + key + " height, held or slow, got '" + v + "'");
    return v == "held" ? BalanceConfig::Stance::kHeld : v == "slow" ? BalanceConfig::Stance::kSlow : BalanceConfig::Stance::kHeight;
  };
  c.balance.stance = read_stance(bn["stance"], "control.balance.stance");
  c.balance.flight = ReadBool(bn["flight"], f, "control.balance.flight");
  c.balance.walk_steps = ReadBool(bn["walk_steps"], f, "control.balance.walk_steps");
  auto positive = [&](const char* key, double v) {
    if (!(v > 0)) throw InputError(f, LineOf(sn[key]), fmt::format("expected a positive control.sampling.{}, got {}", key, v));
  };
  auto whole = [&](const char* key, double lo, double hi) {
    const double v = ReadDouble(sn[key], f, std::string("control.sampling.") + key);
    if (v != std::floor(v) || v < lo || v > hi) throw InputError(f, LineOf(sn[key]), fmt::format("expected a whole control.sampling.{} in [{}, {}], got {}", key, lo, hi, v));
    return static_cast<int>(v);
  };
  auto in_range = [&](const char* key, double lo, double hi) {
    const double v = ReadDouble(sn[key], f, std::string("control.sampling.") + key);
    if (!(v >= lo && v <= hi)) throw InputError(f, LineOf(sn[key]), fmt::format("expected control.sampling.{} in [{}, {}], got {}", key, lo, hi, v));
    return v;
  };
  sc.window = ReadDouble(sn["window"], f, "control.sampling.window");
  positive("window", sc.window);
  sc.lookahead = ReadDouble(sn["lookahead"], f, "control.sampling.lookahead");
  if (sc.lookahead < 0) throw InputError(f, LineOf(sn["lookahead"]), "expected control.sampling.lookahead >= 0");
  sc.samples = whole("samples", 1, 100000);
  sc.iterations = whole("iterations", 1, 1000);
  sc.elites = whole("elites", 1, 100000);
  if (sc.elites > sc.samples) throw InputError(f, LineOf(sn["elites"]), "expected control.sampling.elites <= samples");
  sc.screen = ReadDouble(sn["screen"], f, "control.sampling.screen");
  if (!(sc.screen > 0 && sc.screen <= 1)) throw InputError(f, LineOf(sn["screen"]), fmt::format("expected control.sampling.screen in (0, 1], got {}", sc.screen));
  sc.prune = ReadBool(sn["prune"], f, "control.sampling.prune");
  sc.max_backtracks = whole("max_backtracks", 0, 1000000);
  sc.backtracks_per_second = in_range("backtracks_per_second", 0, 1000);
  sc.backtrack_windows = whole("backtrack_windows", 1, 1000);
  sc.backtrack_farther = whole("backtrack_farther", 1, 4);
  sc.survivors = whole("survivors", 1, 1000);
  sc.backtrack_samples = whole("backtrack_samples", 1, 4);
  sc.backtrack_spread = ReadDouble(sn["backtrack_spread"], f, "control.sampling.backtrack_spread");
  if (!(sc.backtrack_spread >= 1 && sc.backtrack_spread <= 4)) {
    throw InputError(f, LineOf(sn["backtrack_spread"]), fmt::format("expected control.sampling.backtrack_spread in [1, 4], got {}", sc.backtrack_spread));
  }
  sc.lost_pose = ReadDouble(sn["lost_pose"], f, "control.sampling.lost_pose");
  if (!(sc.lost_pose >= 0 && sc.lost_pose <= 10)) throw InputError(f, LineOf(sn["lost_pose"]), fmt::format("expected control.sampling.lost_pose in [0, 10] m, got {}", sc.lost_pose));
  sc.max_lost_backtracks = whole("max_lost_backtracks", 0, 1000000);
  sc.lost_backtracks_per_second = in_range("lost_backtracks_per_second", 0, 1000);
  sc.escalate_pose = ReadDouble(sn["escalate_pose"], f, "control.sampling.escalate_pose");
  if (!(sc.escalate_pose >= 0 && sc.escalate_pose <= 10)) {
    throw InputError(f, LineOf(sn["escalate_pose"]), fmt::format("expected control.sampling.escalate_pose in [0, 10] m, got {}", sc.escalate_pose));
  }
  sc.escalate_flight = ReadBool(sn["escalate_flight"], f, "control.sampling.escalate_flight");
  sc.escalate_samples = whole("escalate_samples", 1, 8);
  sc.restarts = whole("restarts", 1, 100);
  sc.flight_restarts = whole("flight_restarts", 1, 100);
  sc.sigma_start_velocity = in_range("sigma_start_velocity", 0, 5);
  sc.flight_sigma_start_velocity = in_range("flight_sigma_start_velocity", 0, 5);
  sc.polish_passes = whole("polish_passes", 0, 1000);
  sc.flight_polish_passes = whole("flight_polish_passes", 0, 1000);
  sc.polish_samples = whole("polish_samples", 1, 100000);
  sc.polish_searches = whole("polish_searches", 1, 100);
  sc.polish_spread = in_range("polish_spread", 0, 10);
  sc.polish_horizon = in_range("polish_horizon", 0, 1e6);
  sc.polish_extend = ReadBool(sn["polish_extend"], f, "control.sampling.polish_extend");
  sc.polish_budget = in_range("polish_budget", 0, 1000);
  {
    const std::string pick = ReadString(sn["restart_pick"], f, "control.sampling.restart_pick");
    if (pick != "cost" && pick != "error") {
      throw InputError(f, LineOf(sn["restart_pick"]), fmt::format("expected control.sampling.restart_pick cost or error, got '{}'", pick));
    }
    sc.restart_pick_error = pick == "error";
  }
  sc.contact_stance = read_stance(sn["contact_stance"], "control.sampling.contact_stance");
  if (sc.survivors > sc.samples) throw InputError(f, LineOf(sn["survivors"]), "expected control.sampling.survivors <= samples");
  for (const auto& kv : sn["sigma"]) {
    const auto role = sim::ParseRole(kv.first.Scalar());
    if (!role) throw InputError(f, LineOf(kv.first), "unknown role '" + kv.first.Scalar() + "' in control.sampling.sigma");
    const double v = ReadDouble(kv.second, f, "control.sampling.sigma." + kv.first.Scalar());
    if (v < 0 || v > 1.5) throw InputError(f, LineOf(kv.second), fmt::format("expected control.sampling.sigma.{} in [0, 1.5] rad, got {}", kv.first.Scalar(), v));
    sc.sigma[static_cast<int>(*role)] = v;
  }
  const YAML::Node wn = sn["weights"];
  const std::pair<const char*, double*> weights[] = {{"pose", &sc.w_pose}, {"root", &sc.w_root}, {"root_rotation", &sc.w_root_rotation},
                                                     {"com", &sc.w_com}, {"com_velocity", &sc.w_com_velocity}, {"end_effector", &sc.w_end_effector},
                                                     {"contact", &sc.w_contact}, {"effort", &sc.w_effort},
                                                     {"correction", &sc.w_correction}, {"local", &sc.w_local},
                                                     {"foot_rotation", &sc.w_foot_rotation}, {"body", &sc.w_body}};
  for (const auto& [key, dst] : weights) {
    *dst = ReadDouble(wn[key], f, std::string("control.sampling.weights.") + key);
    if (*dst < 0) throw InputError(f, LineOf(wn[key]), fmt::format("expected a non-negative control.sampling.weights.{}", key));
  }
  const YAML::Node idn = ctl["id"];
  const std::pair<const char*, double*> id_values[] = {{"omega", &c.id.omega}, {"zeta", &c.id.zeta}, {"root_omega", &c.id.root_omega},
                                                       {"root_zeta", &c.id.root_zeta}, {"w_root", &c.id.w_root}, {"w_dynamics", &c.id.w_dynamics},
                                                       {"w_contact", &c.id.w_contact}, {"w_force", &c.id.w_force}, {"friction", &c.id.friction},
                                                       {"contact_damping", &c.id.contact_damping}, {"w_feet", &c.id.w_feet},
                                                       {"w_trunk", &c.id.w_trunk}, {"w_head", &c.id.w_head}, {"w_hands", &c.id.w_hands},
                                                       {"task_omega", &c.id.task_omega}, {"step_cd", &c.id.step_cd}, {"step_cv", &c.id.step_cv}};
  for (const auto& [key, dst] : id_values) {
    *dst = ReadDouble(idn[key], f, std::string("control.id.") + key);
    if (*dst < 0) throw InputError(f, LineOf(idn[key]), fmt::format("expected a non-negative control.id.{}", key));
  }
  if (!(c.id.w_root > 0) || !(c.id.w_force > 0)) throw InputError(f, LineOf(idn), "expected positive control.id.w_root and control.id.w_force");
  if ((c.tracker == TrackerKind::kSampling || c.tracker == TrackerKind::kInverseDynamics) && c.assist.enabled) {
    throw InputError(f, LineOf(a["enabled"]), "control.tracker " + tracker + " uses no external force: expected control.assist.enabled false");
  }
  c.fall_contact_height = ReadDouble(config["fall"]["contact_height"], f, "fall.contact_height");
  c.fall_root_drift = ReadDouble(config["fall"]["root_drift"], f, "fall.root_drift");
  c.output_fps = ReadDouble(config["output"]["fps"], f, "output.fps");
  if (c.output_fps < 0) throw InputError(f, 0, "expected output.fps >= 0");
  c.stop_on_fall = ReadBool(config["output"]["stop_on_fall"], f, "output.stop_on_fall");
  c.skip_leading_jump = ReadBool(config["output"]["skip_leading_jump"], f, "output.skip_leading_jump");
  c.start_time = ReadDouble(config["output"]["start_time"], f, "output.start_time");
  if (!(c.start_time >= 0)) throw InputError(f, LineOf(config["output"]["start_time"]), "expected output.start_time >= 0 (seconds)");
  c.end_time = ReadDouble(config["output"]["end_time"], f, "output.end_time");
  if (!(c.end_time >= 0)) throw InputError(f, LineOf(config["output"]["end_time"]), "expected output.end_time >= 0 (seconds; 0: the clip's end)");
  if (c.end_time > 0 && c.end_time <= c.start_time) {
    throw InputError(f, LineOf(config["output"]["end_time"]), fmt::format("expected output.end_time after output.start_time ({} s), got {} s", c.start_time, c.end_time));
  }
  const double seed = ReadDouble(config["seed"], f, "seed");
  if (seed < 0 || seed != std::floor(seed)) throw InputError(f, LineOf(config["seed"]), "expected a non-negative whole seed");
  c.seed = static_cast<uint64_t>(seed);
  const bool stable_pd = c.tracker == TrackerKind::kStablePd || (c.tracker == TrackerKind::kSampling && !sc.base_id && !sc.base_mixed);
  if (c.physics.damping_auto) c.physics.damping_in_controller = c.tracker == TrackerKind::kSampling && stable_pd;
  if (c.physics.damping_in_controller && !stable_pd) {
    throw InputError(f, LineOf(config["sim"]["damping"]), "sim.damping controller needs the stable PD law (control.tracker spd, or sampling with base spd)");
  }
  return c;
}

sim::CompiledModel CompileForTrack(const model::Clip& clip, const TrackConfig& tc, const sim::Belt* belt) {
  model::Units units = clip.units;
  if (!tc.character.unit.empty()) {
    const auto mpu = model::MetresPerUnit(tc.character.unit);
    if (!mpu) throw InputError("config", 0, "unknown character.unit '" + tc.character.unit + "': expected m, cm, mm, inch or cmu");
    units.metres_per_unit = *mpu;
    units.name = tc.character.unit;
  }
  if (!tc.character.up.empty()) {
    if (tc.character.up != "x" && tc.character.up != "y" && tc.character.up != "z") throw InputError("config", 0, "expected character.up x, y or z");
    units.up_axis = tc.character.up[0] - 'x';
  }
  sim::PhysicsOptions physics = tc.physics;
  physics.skipped_frames = tc.skip_leading_jump ? LeadingJumpFrames(clip) : 0;
  return sim::Compile(clip.skeleton, units, sim::ForClip(tc.character, clip.keyframes.has_value()), physics, &clip.motion, belt ? &belt->moving : nullptr,
                      belt ? &belt->shift : nullptr);
}

TrackModel PrepareTrack(const model::Clip& clip, const TrackConfig& tc) {
  TrackModel out{CompileForTrack(clip, tc), {}, std::nullopt};
  // A clip captured on a treadmill is tracked in the belt's frame (see sim/belt.h), compiled
  // again there (its floor and supports are where the feet now stand; on the belt, a raised deck
  // is a support under the feet's contacts).
  if (tc.physics.treadmill && !clip.keyframes) out.belt = sim::InferBelt(out.compiled, clip.motion);
  if (out.belt.found()) {
    out.off_belt = clip;
    sim::ShiftRoots(out.compiled, out.belt, +1, &out.off_belt->motion);
    out.compiled = CompileForTrack(*out.off_belt, tc, &out.belt);
  }
  return out;
}

TrackResult Track(const model::Clip& input, const YAML::Node& config, const TrackHooks& hooks) {
  const Progress& progress = hooks.progress;
  TrackLog* const log = hooks.log;
  const FrameObserver& on_frame = hooks.on_frame;
  const std::string& character_source = hooks.character_source;
  const auto wall_start = std::chrono::steady_clock::now();
  TrackConfig tc = ReadTrackConfig(config);
  tc.character.source = character_source;
  if (input.motion.frames.empty()) throw InputError(input.source, 0, "expected a motion with frames, got none");

  const TrackModel prepared = PrepareTrack(input, tc);
  const sim::CompiledModel& compiled = prepared.compiled;
  const sim::Belt& belt = prepared.belt;
  const model::Clip& clip = prepared.reference(input);
  const mjModel* m = compiled.model();
  // How physically the reference itself moves (sim/plausibility.h): in the report, and where it
  // flies the support's free moments stay welded (control.support.cop auto).
  const sim::ReferencePhysics ref_physics = sim::AssessReference(compiled, clip.motion);
  if (tc.support.cop == SupportConfig::Cop::kAuto) tc.support.cop = ref_physics.flight_s > 0 ? SupportConfig::Cop::kOff : SupportConfig::Cop::kSole;
  sim::MjDataPtr data(mj_makeData(m));
  // Set-up (compiling, allocating MuJoCo's data) ends here; the rest is the stepping loop.
  const auto loop_start = std::chrono::steady_clock::now();
  const double compile_s = std::chrono::duration<double>(loop_start - wall_start).count();
  mjData* d = data.get();
  const int nq = m->nq, nv = m->nv, nu = m->nu;
  const double dt = m->opt.timestep;
  const int control_every = internal::ControlEvery(m, tc);
  const double control_dt = control_every * dt;
  // A leading pose jump (CMU's cgspeed files start with a T-pose frame) would start the body with
  // absurd velocities: simulation starts after it, and the skipped frames are written as they are.
  // output.start_time starts it later still, from the reference's state there (its frames before
  // are written as they are too); the last frame is the latest start.
  const int start_frame = std::max(tc.skip_leading_jump ? LeadingJumpFrames(clip) : 0,
                                   std::min(static_cast<int>(std::lround(tc.start_time / clip.motion.frame_time)), clip.motion.num_frames() - 1));
  const double t0 = start_frame * clip.motion.frame_time;
  // output.end_time ends it earlier (the search's look-ahead ends there too); the frames after it
  // are written as they are.
  const double t_stop = tc.end_time > 0 ? std::min(tc.end_time, clip.duration()) : clip.duration();
  if (tc.end_time > 0 && t_stop <= t0) throw InputError(clip.source, 0, fmt::format("output.end_time {} s is not after the simulation's start at {} s", tc.end_time, t0));
  const double duration = t_stop - t0;
  const long n_steps = static_cast<long>(std::ceil(duration / dt - 1e-9));

  // In a belt's frame that speeds up or slows down every body feels the frame's inertia.
  const sim::Belt* frame_belt = tc.physics.treadmill_inertia && belt.found() ? &belt : nullptr;
  internal::ReferenceStream reference(clip, compiled, t0, control_dt, internal::NeedsIdReference(tc), frame_belt, tc.start_velocity_fit);
  internal::Controller controller(compiled, tc);
  // The mixed sampling base also runs the id law, in the windows whose best sample used it.
  std::unique_ptr<internal::Controller> controller_id;
  if (tc.tracker == TrackerKind::kSampling && tc.sampling.base_mixed) controller_id = std::make_unique<internal::Controller>(compiled, internal::IdVariant(tc));
  // The sampling tracker searches corrections of the PD targets first; this run then replays them.
  std::optional<internal::SamplingOutcome> sampling;
  std::vector<double> correction;
  double search_s = 0;
  if (tc.tracker == TrackerKind::kSampling) {
    const auto tic = std::chrono::steady_clock::now();
    sampling = internal::SearchCorrections(clip, compiled, tc, t0, n_steps, control_every, {nullptr, hooks.status, hooks.threads}, frame_belt);
    search_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - tic).count();
    controller.corrected_dofs = sampling->plan_dofs;
    if (controller_id) controller_id->corrected_dofs = sampling->plan_dofs;
    correction.resize(sampling->plan.dims);
  }

  // Initial state: first frame, velocities by finite differences.
  internal::InitialState(m, reference.Next(0), d);
  if (sampling) internal::OffsetStartVelocity(m, sampling->start_velocity_offset.data(), d);
  if (log) {
    log->qpos0.assign(d->qpos, d->qpos + nq);
    log->qvel0.assign(d->qvel, d->qvel + nv);
    log->control_every = control_every;
    log->ctrl.clear();
    log->root_force.clear();
  }

  // Recording.
  const double out_dt = tc.output_fps > 0 ? 1.0 / tc.output_fps : clip.motion.frame_time;
  const long n_out = static_cast<long>(std::floor(duration / out_dt + 1e-9)) + 1;
  TrackResult result;
  result.motion.frame_time = out_dt;
  result.motion.frames.reserve(n_out + start_frame);
  for (long k = 0; k * out_dt < t0 - 1e-9; ++k) {
    model::Posture p;
    clip.Sample(k * out_dt, &p);
    result.motion.frames.push_back(p);
  }
  model::SkeletonPose sim_pose, ref_pose;
  model::Posture sim_posture, ref_at_record;
  std::vector<int> measured;  // segments compared by mpjpe: the simulated ones
  for (int s = 0; s < compiled.skeleton().num_segments(); ++s) {
    if (compiled.segments()[s].body >= 0) measured.push_back(s);
  }
  double mpjpe_sum = 0, mpjpe_local_sum = 0, root_err_sum = 0;
  std::vector<double> segment_err_sum(measured.size(), 0.0);  // per measured segment, its world error
  long frames_measured = 0;

  // Metrics.
  bool fell = false;
  double fall_time = -1;
  double assist_impulse = 0, max_penetration = 0;
  // The grips (character.grip): the impulse (N·s) they pulled with while their hand touched
  // something, and the time (s) any did.
  double grip_impulse = 0, grip_time = 0;
  // A bridged handhold's slab moving up (sim::Handhold::TopOffset) does work on the hand on it:
  // its force on the body times its velocity (J).
  double hold_work = 0;
  std::vector<int> hold_of_body(m->nbody, -1);
  for (size_t h = 0; h < compiled.handholds().size(); ++h) {
    const sim::Handhold& hold = compiled.handholds()[h];
    if (hold.rise == 0 || hold.mocap < 0) continue;
    for (int b = 0; b < m->nbody; ++b) {
      if (m->body_mocapid[b] == hold.mocap) hold_of_body[b] = static_cast<int>(h);
    }
  }
  internal::ControlStats stats;
  stats.saturated_per_actuator.assign(nu, 0);
  const internal::RefStep* ref = nullptr;
  std::vector<bool> is_foot(m->nbody, false);
  for (const auto& s : compiled.segments()) {
    if (s.body >= 0 && (s.role == sim::Role::kFoot || s.role == sim::Role::kToe)) is_foot[s.body] = true;
  }
  std::vector<Vector3d> prev_body_pos(m->nbody);
  for (int bdy = 0; bdy < m->nbody; ++bdy) prev_body_pos[bdy] = Vector3d(d->xpos + 3 * bdy);
  double skate_travel = 0, contact_time = 0;
  std::string status = "ok";
  double diverged_time = -1;
  Vector3d force_w = Vector3d::Zero();
  long steps_done = 0;
  double physics_s = 0;  // wall time inside mj_step1 and mj_step2
  long next_record = 0;

  auto record = [&](double t) {
    clip.Sample(t0 + t, &ref_at_record);
    compiled.QposToPosture(d->qpos, ref_at_record, &sim_posture);
    model::ForwardKinematics(compiled.skeleton(), sim_posture, &sim_pose);
    model::ForwardKinematics(compiled.skeleton(), ref_at_record, &ref_pose);
    const int r = compiled.sim_root();
    const Vector3d sim_root = compiled.ToWorld(sim_pose.segment_positions[r]);
    const Vector3d ref_root = compiled.ToWorld(ref_pose.segment_positions[r]);
    double e = 0, el = 0;
    for (size_t i = 0; i < measured.size(); ++i) {
      const int s = measured[i];
      const Vector3d ps = compiled.ToWorld(sim_pose.segment_positions[s]);
      const Vector3d pr = compiled.ToWorld(ref_pose.segment_positions[s]);
      const double es = (ps - pr).norm();
      e += es;
      segment_err_sum[i] += es;
      el += ((ps - sim_root) - (pr - ref_root)).norm();
    }
    e /= measured.size();
    el /= measured.size();
    const double re = (sim_root - ref_root).norm();
    mpjpe_sum += e;
    mpjpe_local_sum += el;
    root_err_sum += re;
    ++frames_measured;
    result.frame_metrics.push_back({t0 + t, e, el, re, static_cast<double>(d->ncon), fell ? 1.0 : 0.0});
    result.motion.frames.push_back(sim_posture);
    if (on_frame) on_frame(t0 + t, m, d);
  };

  double frame_accel_max = 0;  // m/s², the belt frame's inertia (see frame_belt)
  for (long i = 0; i < n_steps; ++i) {
    const double t = i * dt;
    while (next_record < n_out && next_record * out_dt <= t + 0.5 * dt) {
      record(next_record * out_dt);
      ++next_record;
    }
    auto tic = std::chrono::steady_clock::now();
    mj_step1(m, d);
    physics_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - tic).count();
    if (i % control_every == 0) {
      const long k = i / control_every;
      ref = &reference.Next(k);
      frame_accel_max = std::max(frame_accel_max, ref->frame_accel.norm());
      if (sampling) sampling->plan.At(k, correction.data());
      internal::Controller& law = controller_id && sampling->plan.IdAt(k) ? *controller_id : controller;
      law.Apply(d, *ref, sampling ? correction.data() : nullptr, &stats);
      force_w = law.root_force();
      if (log) {
        log->ctrl.insert(log->ctrl.end(), d->ctrl, d->ctrl + nu);
        log->root_force.insert(log->root_force.end(), d->qfrc_applied, d->qfrc_applied + 6);
      }
      if (!fell && internal::RootDrifted(d, *ref, tc.fall_root_drift)) {
        fell = true;
        fall_time = t;
      }
    }
    tic = std::chrono::steady_clock::now();
    mj_step2(m, d);
    physics_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - tic).count();
    ++steps_done;
    if (tc.assist.enabled) assist_impulse += force_w.norm() * dt;

    // Divergence: a MuJoCo state warning (bad qpos/qvel/qacc: MuJoCo resets the state and goes
    // on), a non-finite state or an absurd velocity.
    bool bad = d->warning[mjWARN_BADQPOS].number > 0 || d->warning[mjWARN_BADQVEL].number > 0 || d->warning[mjWARN_BADQACC].number > 0;
    for (int k = 0; k < nv && !bad; ++k) bad = !std::isfinite(d->qvel[k]) || std::abs(d->qvel[k]) > 1e4;
    for (int k = 0; k < nq && !bad; ++k) bad = !std::isfinite(d->qpos[k]);
    if (bad) {
      status = "diverged";
      diverged_time = d->time;
      break;
    }
    if (!fell && internal::TouchesGroundWhileReferenceHigh(m, d, *ref, tc.fall_contact_height)) {
      fell = true;
      fall_time = d->time;
    }
    // Contacts with the ground, the supports and the handholds: penetration, foot skate, and the
    // work a bridged hold's rising slab does on the hand on it.
    for (int ci = 0; ci < d->ncon; ++ci) {
      const mjContact& con = d->contact[ci];
      const int other = internal::BodyGeomOnGround(m, con);
      if (other < 0) continue;
      max_penetration = std::max(max_penetration, -con.dist);
      const int body = m->geom_bodyid[other];
      if (is_foot[body]) {
        const Vector3d pos(d->xpos + 3 * body);
        skate_travel += (pos - prev_body_pos[body]).head<2>().norm();
        contact_time += dt;
      }
      const int hold = hold_of_body[m->geom_bodyid[other == con.geom1 ? con.geom2 : con.geom1]];
      const double rate = hold < 0 ? 0.0 : compiled.handholds()[hold].TopRate(t0 + d->time - dt);
      if (rate != 0) {
        mjtNum f[6];
        mj_contactForce(m, d, ci, f);
        // The contact force in the world acts on geom2 (the frame's normal points from geom1 to geom2).
        double fz = 0;
        for (int k = 0; k < 3; ++k) fz += con.frame[3 * k + 2] * f[k];
        hold_work += (other == con.geom2 ? fz : -fz) * rate * dt;
      }
    }
    bool gripping = false;
    for (int a = compiled.num_joint_actuators(); a < nu; ++a) {
      if (d->ctrl[a] <= 0) continue;
      const int hand = m->actuator_trnid[2 * a];
      bool touching = false;
      for (int ci = 0; ci < d->ncon && !touching; ++ci) {
        touching = m->geom_bodyid[d->contact[ci].geom1] == hand || m->geom_bodyid[d->contact[ci].geom2] == hand;
      }
      if (!touching) continue;
      gripping = true;
      grip_impulse += std::abs(d->actuator_force[a]) * dt;
    }
    if (gripping) grip_time += dt;
    for (int bdy = 0; bdy < m->nbody; ++bdy) prev_body_pos[bdy] = Vector3d(d->xpos + 3 * bdy);
    if (fell && tc.stop_on_fall) break;
    if (progress && i % 600 == 0) progress(d->time, duration);
  }
  if (status == "ok") {
    const double t_end = steps_done * dt;
    while (next_record < n_out && next_record * out_dt <= t_end + 0.5 * dt) {
      record(next_record * out_dt);
      ++next_record;
    }
  }
  if (status == "ok" && !(fell && tc.stop_on_fall)) {
    // After output.end_time: the input's frames.
    for (long k = std::lround((t0 + n_out * out_dt) / out_dt); k * out_dt <= clip.duration() + 1e-9; ++k) {
      model::Posture p;
      clip.Sample(k * out_dt, &p);
      result.motion.frames.push_back(p);
    }
  }
  if (progress) progress(duration, duration);

  if (log) {
    log->steps = steps_done;
    log->qpos_end.assign(d->qpos, d->qpos + nq);
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  const double simulated = steps_done * dt;
  nlohmann::ordered_json& r = result.report;
  r["input"] = clip.source;
  r["translation_scale"] = clip.units.translation_scale;
  r["status"] = status;
  r["diverged_time_s"] = diverged_time >= 0 ? nlohmann::ordered_json(t0 + diverged_time) : nlohmann::ordered_json(nullptr);
  r["frames"] = result.motion.num_frames();
  r["duration_s"] = duration;
  r["start_frame"] = start_frame;
  r["simulated_s"] = simulated;
  r["success"] = !fell && status == "ok" && next_record == n_out;
  r["fell"] = fell;
  r["fall_time_s"] = fell ? nlohmann::ordered_json(t0 + fall_time) : nlohmann::ordered_json(nullptr);
  r["mpjpe_m"] = frames_measured ? mpjpe_sum / frames_measured : 0.0;
  r["mpjpe_local_m"] = frames_measured ? mpjpe_local_sum / frames_measured : 0.0;
  r["root_pos_error_m"] = frames_measured ? root_err_sum / frames_measured : 0.0;
  {
    // Each measured segment's mean world position error (mpjpe_m is their mean): where the body
    // is off, in skeleton order.
    nlohmann::ordered_json seg = nlohmann::ordered_json::object();
    for (size_t i = 0; i < measured.size(); ++i) {
      seg[compiled.skeleton().segments()[measured[i]].name] = frames_measured ? segment_err_sum[i] / frames_measured : 0.0;
    }
    r["segment_errors_m"] = seg;
  }
  {
    // How physically the reference itself moves, and what that says of it.
    const sim::ReferencePhysics& ref = ref_physics;
    r["reference_flight_s"] = ref.flight_s;
    r["reference_flight_accel_m_s2"] = ref.flight_s > 0 ? nlohmann::ordered_json(ref.flight_accel) : nlohmann::ordered_json(nullptr);
    r["reference_floating_s"] = ref.floating_s;
    r["reference_time_scale"] = ref.time_scale;
    nlohmann::ordered_json warnings = nlohmann::ordered_json::array();
    if (ref.time_scale != 1) {
      warnings.push_back(fmt::format("its centre of mass falls at {:.1f} m/s² in its {:.2f} s of flight, under gravity {:.2f}: it plays {} than it was captured "
                                     "(a frame time of {:.6g} s, not {:.6g}, would make it fall at gravity)",
                                     ref.flight_accel, ref.flight_s, ref.gravity, ref.time_scale > 1 ? "faster" : "slower",
                                     clip.motion.frame_time * ref.time_scale, clip.motion.frame_time));
    }
    if (ref.floating_s >= kFloatingWarnSeconds) {
      warnings.push_back(fmt::format("its body is off the ground and everything it stands on for {:.2f} s without falling (hovering feet)", ref.floating_s));
    }
    r["reference_warnings"] = warnings;
  }
  r["max_torque_ratio"] = stats.max_ratio;
  r["torque_saturation_fraction"] = stats.samples ? static_cast<double>(stats.saturated) / stats.samples : 0.0;
  r["assist_impulse_Ns"] = assist_impulse;
  r["grip_impulse_Ns"] = grip_impulse;
  r["hold_rise_work_J"] = hold_work;
  r["grip_s"] = grip_time;
  {
    // The actuators most often at their strength limit (name: fraction of control steps).
    const int motors = compiled.num_joint_actuators();  // the joints' (the grips are not counted)
    std::vector<int> order(motors);
    for (int a = 0; a < motors; ++a) order[a] = a;
    std::stable_sort(order.begin(), order.end(), [&](int x, int y) { return stats.saturated_per_actuator[x] > stats.saturated_per_actuator[y]; });
    nlohmann::ordered_json top = nlohmann::ordered_json::object();
    const long control_steps = motors > 0 ? stats.samples / motors : 0;
    for (int k = 0; k < std::min(motors, 5); ++k) {
      if (stats.saturated_per_actuator[order[k]] == 0 || control_steps == 0) break;
      top[mj_id2name(m, mjOBJ_ACTUATOR, order[k])] = static_cast<double>(stats.saturated_per_actuator[order[k]]) / control_steps;
    }
    r["most_saturated"] = top;
  }
  r["foot_skate_m"] = contact_time > 0 ? skate_travel / contact_time : 0.0;
  r["ground_penetration_m"] = max_penetration;
  r["ground_shift_m"] = compiled.ground_shift();
  {
    nlohmann::json soles = nlohmann::json::object();
    for (size_t s = 0; s < compiled.segments().size(); ++s) {
      if (compiled.segments()[s].sole_drop > 0) soles[compiled.skeleton().segments()[s].name] = compiled.segments()[s].sole_drop;
    }
    r["sole_drops_m"] = soles;
  }
  r["support_cells"] = compiled.num_support_cells();
  r["support_boxes"] = compiled.num_support_boxes();
  r["handhold_boxes"] = compiled.num_handhold_boxes();
  r["treadmill_s"] = belt.moving_s;
  r["treadmill_speed_m_s"] = belt.speed_m_s;
  r["treadmill_inertia_m_s2"] = frame_accel_max;
  r["tracker"] = tc.tracker == TrackerKind::kPd ? "pd" : tc.tracker == TrackerKind::kStablePd ? "spd" : tc.tracker == TrackerKind::kInverseDynamics ? "id" : "sampling";
  // The stance support's free moments (control.support.cop, auto resolved); null without the support.
  const bool supported = tc.support.enabled && !internal::LawIsId(tc);
  const auto* cop = std::find_if(std::begin(kCopNames), std::end(kCopNames), [&](const auto& e) { return tc.support.cop == e.second; });
  r["support_cop"] = supported ? nlohmann::ordered_json(cop->first) : nlohmann::ordered_json(nullptr);
  if (sampling) {
    r["samples_per_window"] = sampling->samples_per_window;
    r["survivors"] = tc.sampling.survivors;
    r["windows"] = sampling->windows;
    r["window_searches"] = sampling->window_searches;
    r["backtracks"] = sampling->backtracks;
    r["lost_backtracks"] = sampling->lost_backtracks;
    r["escalated_searches"] = sampling->escalated_searches;
    r["backtrack_budget"] = sampling->backtrack_budget;
    r["lost_backtrack_budget"] = sampling->lost_backtrack_budget;
    r["failed_windows"] = sampling->failed_windows;
    r["rollout_steps"] = sampling->rollout_steps;
    r["pruned_rollouts"] = sampling->pruned_rollouts;
    r["cost_final"] = sampling->cost_final;
    r["restart_costs"] = sampling->restart_costs;
    r["restart_errors_m"] = sampling->restart_errors;
    r["restart_chosen"] = sampling->restart_chosen;
    r["start_velocity_sigma_m_s"] = sampling->start_velocity_sigma;
    r["start_velocity_offset_m_s"] = sampling->start_velocity_offset;
    r["polish_passes"] = sampling->polish_passes;
    r["polish_changes"] = sampling->polish_changes;
    r["polish_error_before_m"] = sampling->polish_error_before;
    r["polish_errors_m"] = sampling->polish_errors;
    r["polish_extensions"] = sampling->polish_extensions;
    r["polish_steps"] = sampling->polish_steps;
    r["polish_budget_spent"] = sampling->polish_budget_spent;
    r["polished_errors_m"] = sampling->polished_errors;
    r["search_world_error_m"] = sampling->world_error;
    r["corrected_dofs"] = sampling->plan.dims;
    if (tc.sampling.base_mixed) r["id_windows"] = std::count(sampling->plan.id.begin(), sampling->plan.id.end(), 1);
    r["search_s"] = search_s;
    // The run replays the search's choices: its final state must be the search's, bit for bit.
    r["replay_exact"] = status == "ok" && steps_done == n_steps && std::equal(sampling->qpos_end.begin(), sampling->qpos_end.end(), d->qpos) &&
                        std::equal(sampling->qvel_end.begin(), sampling->qvel_end.end(), d->qvel);
  }
  r["sim_steps"] = steps_done;
  r["control_dt_s"] = control_dt;
  r["timestep_s"] = m->opt.timestep;
  r["body_mass_kg"] = compiled.total_mass();
  r["actuators"] = compiled.num_joint_actuators();
  r["grips"] = nu - compiled.num_joint_actuators();
  r["wall_s"] = wall;
  r["compile_s"] = compile_s;
  r["loop_s"] = wall - compile_s;
  r["physics_s"] = physics_s;
  r["realtime_factor"] = wall > 0 ? simulated / wall : 0.0;
  r["config"] = YamlToJson(config);
  r["config_hash"] = ConfigHash(config);
  r["seed"] = tc.seed;
  r["charsim_version"] = kVersion;
  r["mujoco_version"] = mj_versionString();
  // Back on the belt: the output runs in place where the input did.
  sim::ShiftRoots(compiled, belt, -1, &result.motion);
  return result;
}

}  // namespace charsim::control
