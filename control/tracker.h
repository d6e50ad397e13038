// Tracking a reference motion in MuJoCo with PD or stable PD control, recording what the simulated
// body did, and measuring how well and how physically it tracked.
#pragma once

#include <yaml-cpp/yaml.h>

#include <array>
#include <functional>
#include <optional>
#include <nlohmann/json.hpp>
#include <string>

#include "model/clip.h"
#include "sim/belt.h"
#include "sim/character.h"
#include "sim/compile.h"

namespace charsim::control {

// pd, spd (stable PD), id (inverse dynamics with ground contact forces, no external force),
// sampling (a sampling search over corrections of a base controller's targets).
enum class TrackerKind { kPd, kStablePd, kInverseDynamics, kSampling };

// The inverse-dynamics tracker (`control.id`): desired accelerations a = a_ref - omega^2 e -
// 2 zeta omega de per DoF (the root's from its own omega), realised as closely as non-negative
// ground forces inside friction pyramids allow (see control/contact_id.h).
struct IdConfig {
  double omega = 20, zeta = 1;            // 1/s, joints
  double root_omega = 10, root_zeta = 1;  // 1/s, the free root
  double w_root = 0.1, w_dynamics = 1e6, w_contact = 1e4, w_force = 1e-4;
  double friction = 0.8, contact_damping = 20;
  // World-space tasks: feet (position and orientation), trunk (orientation), head and hands
  // (position), with stiffness task_omega.
  double w_feet = 10, w_trunk = 10, w_head = 1, w_hands = 1, task_omega = 10;
  // Foot placement with control.balance enabled: a swing foot's target keeps the reference's offset
  // from the centre of mass, moved by step_cd * COM error + step_cv * COM velocity error.
  double step_cd = 0.3, step_cv = 0.3;
};

// PD gains of a role at 45 kg: kp in N·m/rad, kd in N·m·s/rad.
struct Gains {
  double kp = 300, kd = 30;
};

// Root assistance: an external, capped PD wrench on the simulated root (off by default).
struct AssistConfig {
  bool enabled = false;
  double max_force = 1500, max_torque = 500;        // N, N·m
  double kp_position = 100000, kd_position = 10000;  // N/m, N·s/m
  double kp_rotation = 20000, kd_rotation = 2000;    // N·m/rad, N·m·s/rad
};

// Stance support (`control.support`): a virtual wrench on the root (body weight plus a PD towards
// the reference root) realised by joint torques of the legs in ground contact, tau = -J^T w
// (virtual model control). Internal torques only, capped by strength: no external force.
struct SupportConfig {
  bool enabled = false;
  double weight_fraction = 1.0;                     // of the body weight carried
  double kp_position = 10000, kd_position = 1000;   // N/m, N·s/m at 70 kg
  double kp_rotation = 2000, kd_rotation = 200;     // N·m/rad, N·m·s/rad at 70 kg
  double max_force = 1500, max_torque = 300;        // N (the weight and the PD), N·m
  bool trunk = true;  // hold the trunk's (chest's) world orientation instead of the pelvis's
  // Fraction of the reference centre of mass's acceleration (a push-off, a landing) that the
  // force feeds forward as mass x acceleration, beside the weight and outside max_force's cap;
  // 0: the weight alone.
  double com_accel = 1;
  // m/s²: the acceleration fed forward is shortened by this much (none below it), so that a walk's
  // few m/s² stay with the PD and a run's push-off or a landing is carried.
  double com_accel_min = 4;
  // A knee made a ball joint (near gimbal lock) carries the support's torque about the axis its
  // motion turns it about (its rotation vectors' principal direction) only: a knee is a hinge.
  bool knee_axis = true;
  // The free moment each support's share needs from the ground stays within what a centre of
  // pressure inside the foot gives (no more ankle torque than the sole can stand on): kFull about
  // both floor axes within its contacts' extent, kRoll about the foot's long axis only (across the
  // sole), kSole about both floor axes within its box's footprint (its eight corners along the
  // floor: where it could press if it lay flat, which a foot rolled onto its edge needs to roll
  // back; a support that is not a box keeps the welded moment, as under kRoll); kOff: as if the
  // foot were welded to the ground. kAuto (resolved by Track, the
  // default): kSole where the reference never flies (sim::AssessReference: a walk), kOff where it
  // does (a run's, a jump's short stances on the forefoot's edge lean on the welded moment).
  enum class Cop { kOff, kRoll, kFull, kSole, kAuto };
  Cop cop = Cop::kAuto;
};

// Foot placement (`control.balance`): in single support, the swing hip's target turns so that the
// swing foot lands displaced by cd * (COM offset from the stance foot - the reference's) +
// cv * (COM velocity - the reference's), as a capture point would ask (SIMBICON-style).
struct BalanceConfig {
  bool enabled = false;
  double cd = 1.0, cv = 0.3;  // m/m, m/(m/s)
  double max_shift = 0.25;    // m
  double max_angle = 0.5;     // rad per hip DoF
  // m per m of the COM's horizontal offset from the reference's COM (a body that landed off its
  // mark): the swing foot lands that much farther the offset's way, braking the body back.
  double drift = 0;
  // Which feet the reference stands on: by a fixed height (internal::kHoldHeight), by the
  // hover-tolerant "held" rule of the reference stream (RefStep::geom_held), or by the fixed
  // height and a horizontal speed under internal::kStanceSpeed (`slow`).
  enum class Stance { kHeight, kHeld, kSlow } stance = Stance::kHeight;
  // Also in a jump's flight (the reference's centre of mass falling freely, no foot down, and two
  // feet landing together): the landing feet are placed by the velocity error (cv) alone.
  bool flight = true;
  // In single support, only a walk's step moves the swing foot: one that the reference lands
  // while its stance foot still stands (within internal::kLandingHorizon). A run's stance foot
  // lifts before the swing foot lands (a flight comes between), and a hop's held-up foot does not
  // land: those swing feet keep the base's targets.
  bool walk_steps = true;
};

// The sampling tracker (`control.sampling` in defaults.yaml).
struct SamplingConfig {
  double window = 0.1, lookahead = 0.3;  // s
  int samples = 24, iterations = 2, elites = 6;
  double screen = 1.0;  // fraction of samples continued past the window into the look-ahead
  bool prune = true;    // stop rollouts that can be neither elites nor survivors (changes no choice)
  std::array<double, sim::kNumRoles> sigma{};  // rad per role; 0: not corrected
  int max_backtracks = 40, backtrack_windows = 2;
  double backtracks_per_second = 6;  // of clip: a long clip's budget, where more than max_backtracks
  int backtrack_farther = 2;  // each further backtrack from the same window backs up this many times as far
  int backtrack_samples = 2;  // a backed-up window's samples multiply by this per attempt
  double backtrack_spread = 2;  // after falls (not lost poses), their spread and its 3-sigma clamp by this
  int survivors = 3;  // states kept per window boundary (SAMCON's saved samples), each searched on
  // A window whose best sample's pose error (the bodies' mean distance from the reference's,
  // relative to the root) passes this within the window is backed up as a fall is (m; 0: off).
  double lost_pose = 0.05;
  int max_lost_backtracks = 40;  // per clip, the lost poses' own budget
  double lost_backtracks_per_second = 10;  // of clip: a long clip's lost-pose budget, where more than max_lost_backtracks
  // A window that starts from a state whose window's pose error (as lost_pose's) passed this
  // searches with escalate_samples times the samples (m; 0: off): effort where tracking is hard.
  double escalate_pose = 0;
  // A window whose reference is in flight somewhere over the window and its look-ahead (no foot
  // within kHoldHeight of the ground, the centre of mass falling at kFlightAccel of gravity or
  // more: a jump's, a hop's, a run's) searches with escalate_samples times the samples too.
  bool escalate_flight = true;
  int escalate_samples = 2;
  // Whole searches per clip, each with its own random streams, the best one kept (a search's
  // outcome moves by 10-20 % between seeds); flight_restarts where the reference is ever in flight
  // (a jump, a hop, a run), where more.
  int restarts = 1, flight_restarts = 5;
  // The first window's samples also move the start's root linear velocity (world, m/s per axis:
  // the spread; 0: the first frame's own velocity, from finite differences of the frames).
  // flight_sigma_start_velocity where the reference is in flight within the first window or its
  // look-ahead, where more.
  double sigma_start_velocity = 0, flight_sigma_start_velocity = 0;
  // Picks the kept search by its committed motion's world error (the mpjpe's measure; `restart_pick:
  // error`, the default since the thirty-first session) or by its cost_final (`cost`).
  bool restart_pick_error = true;
  // The kept search's plan polished window by window against the rest of the clip: passes over
  // the windows (flight_polish_passes where the reference is ever in flight, where more), each
  // window's knot drawn again polish_samples times (the first: as it is) at polish_spread times the
  // sigmas, the one with the lowest world error to the clip's end kept; over polish_horizon s
  // (0: the rest of the clip) the samples are compared, and the best one to the end.
  int polish_passes = 0, flight_polish_passes = 30, polish_samples = 48;
  // The polish_searches best of the searches are each polished, the lowest polished error kept.
  int polish_searches = 1;
  double polish_spread = 0.15, polish_horizon = 1;
  // The polish's rollout steps at most this fraction of the search's (0: no limit).
  double polish_budget = 0.2;
  bool polish_extend = true;  // a kept move tried again two, three, four times as far along its line
  // The contact cost's reference stance feet, by the rules of BalanceConfig::stance.
  BalanceConfig::Stance contact_stance = BalanceConfig::Stance::kHeight;
  bool base_id = false;  // base controller: inverse dynamics (id) instead of stable PD (spd)
  bool base_mixed = false;  // mixed: half the samples of each window with each base; the best wins
  double id_spread = 0.35;  // mixed: the id samples' spread, a fraction of the stable PD ones' (id is stiffer)
  // With base id: spreads of corrections of the root's target position (m) and orientation (rad).
  double sigma_root_position = 0, sigma_root_rotation = 0;
  double w_pose = 1, w_root = 30, w_root_rotation = 2, w_com = 10, w_com_velocity = 1, w_end_effector = 5, w_contact = 0.5,
         w_effort = 0.01, w_correction = 1, w_local = 0, w_foot_rotation = 0, w_body = 100;
};

// Everything a track job reads from the effective config.
struct TrackConfig {
  sim::PhysicsOptions physics;
  sim::CharacterConfig character;
  TrackerKind tracker = TrackerKind::kStablePd;
  double rate = 600;  // Hz
  double kp_scale = 1.0, kd_scale = 1.0;
  // Stable PD treats the current ground contacts as holding (see tracker.cc).
  bool contact_aware = true;
  // Add mj_inverse torques of the reference, clamped to this fraction of strength.
  bool feedforward = false;
  double feedforward_max_ratio = 0.5;
  // control.start_velocity_fit: s of root positions after the start a quadratic is fitted to
  // for the root's linear velocity at the start (0: the first frame interval's slope).
  double start_velocity_fit = 0;
  std::array<Gains, sim::kNumRoles> gains{};
  AssistConfig assist;
  SupportConfig support;
  BalanceConfig balance;
  SamplingConfig sampling;
  IdConfig id;
  double fall_contact_height = 0.10;  // m
  double fall_root_drift = 0.5;       // m
  double output_fps = 0;              // 0: the input's frame rate
  bool stop_on_fall = false;
  // Start simulating after a pose jump in the first frames (a T-pose frame); see tracker.cc.
  bool skip_leading_jump = true;
  // output.start_time (s): simulate from this time on, starting from the reference's state there.
  double start_time = 0;
  // output.end_time (s): simulate up to this time (0: the clip's end).
  double end_time = 0;
  uint64_t seed = 0;
};

// Reads and checks the effective config (see configs/defaults.yaml).
// `source` names the config in error messages (a file, "--set key", or "config").
TrackConfig ReadTrackConfig(const YAML::Node& config, const std::string& source = "config");

// What a track job produced.
struct TrackResult {
  // The simulated postures on the input skeleton, at the output rate.
  model::Motion motion;
  // report.json (keys documented in the README); `wall_s` and `realtime_factor` vary per run.
  nlohmann::ordered_json report;
  // Per recorded frame: time_s, mpjpe_m, mpjpe_local_m, root_error_m, contacts, fallen.
  std::vector<std::array<double, 6>> frame_metrics;
};

// Progress callback: (simulated seconds, total seconds).
using Progress = std::function<void(double, double)>;

// What a benchmark needs to replay a run with bare mj_step: the initial state and every control
// step's ctrl (nu values) and root generalized force (6 values, zero when unassisted).
struct TrackLog {
  std::vector<double> qpos0, qvel0, qpos_end;
  std::vector<double> ctrl, root_force;
  int control_every = 1;
  long steps = 0;
};

// output.skip_leading_jump: the number of leading frames (at most 3) before a pose jump at the
// very start of a frame clip (a T-pose frame), which Track skips; 0 for keyframed clips.
int LeadingJumpFrames(const model::Clip& clip);

// Compiles the clip's skeleton with the config's character, units and up axis as Track does.
// `belt` (may be null): the belt the clip was taken off (its moving frames and shift: see sim::Compile).
sim::CompiledModel CompileForTrack(const model::Clip& clip, const TrackConfig& tc, const sim::Belt* belt = nullptr);

// What Track simulates: the compiled model and, for a frame clip on a treadmill (sim.treadmill,
// see sim/belt.h), the belt and the clip taken off it, which the model was compiled for.
struct TrackModel {
  sim::CompiledModel compiled;
  sim::Belt belt;
  std::optional<model::Clip> off_belt;
  // The clip the simulation follows: off the belt when there is one, else `input`.
  const model::Clip& reference(const model::Clip& input) const { return off_belt ? *off_belt : input; }
};
TrackModel PrepareTrack(const model::Clip& clip, const TrackConfig& tc);

// Called at every recorded frame (output rate) with the simulated state, e.g. to show a run live.
// On a treadmill clip (sim.treadmill, see sim/belt.h) the state is in the belt's frame. It may
// throw to stop the run; Track lets the exception through after freeing what it holds.
using FrameObserver = std::function<void(double t, const mjModel* m, const mjData* d)>;

// Compiles the clip's skeleton with the config's character, then steps physics at
// sim.timestep with the controller at control.rate, the reference sampled at the exact time. A
// frame clip on a treadmill is tracked in the belt's frame and its output put back on the belt.
// Throws InputError for bad config values; never throws inside the step loop.
// hooks.log (may be null) receives what a replay needs; hooks.character_source names the file
// that set the character's joint overrides, for errors found only once the skeleton is known.
struct TrackHooks {
  Progress progress;
  // A one-line status of a long search (sampling: window i/n, best cost, fall-backs, ETA).
  std::function<void(const std::string&)> status;
  TrackLog* log = nullptr;
  std::string character_source = "config";
  FrameObserver on_frame;
  // Worker threads of the sampling search (0: all cores). Results never depend on it.
  int threads = 0;
};
TrackResult Track(const model::Clip& clip, const YAML::Node& config, const TrackHooks& hooks = {});

// The YAML tree as JSON (numbers and booleans typed), for reports.
nlohmann::ordered_json YamlToJson(const YAML::Node& node);

}  // namespace charsim::control
