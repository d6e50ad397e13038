// Pieces shared by the PD/stable-PD tracker and the sampling tracker (not installed API): the
// reference as a stream of per-control-step targets, and the controller law. Both trackers run
// the same code on the same inputs, so a rollout of the sampling search and the final run that
// replays its choices are bit-identical.
#pragma once

#include <mujoco/mujoco.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <span>
#include <vector>

#include "control/contact_id.h"
#include "control/tracker.h"
#include "model/clip.h"
#include "sim/belt.h"
#include "sim/compile.h"

namespace charsim::control::internal {

// A contact is kept by the reference when the reference's geom is this close to the ground (m).
inline constexpr double kHoldHeight = 0.03;
// control.balance.stance slow: a reference foot within kHoldHeight of the ground stands only while
// its horizontal speed is under this (m/s); a walking foot's toe clears the floor by 1-2 cm.
inline constexpr double kStanceSpeed = 0.5;
// The reference's geometry (contacts it keeps, the fall test, the sampling cost) is refreshed
// every this many control steps (75 Hz at 600 Hz control).
inline constexpr int kGeometryEvery = 8;
inline constexpr double kComAccelStep = 0.05;  // s

inline constexpr double kHeldWindow = 0.25;    // s
// control.balance.flight: touchdowns are looked for this far ahead (s); feet landing within
// kLandTogether (s) of the first land together; the reference is in a ballistic flight when its
// centre of mass accelerates down at more than kFlightAccel of gravity.
inline constexpr double kLandingHorizon = 1.0;
inline constexpr double kLandTogether = 0.05;
inline constexpr double kFlightAccel = 0.6;
// A held foot whose reference sole is tilted less than this (rad) is asked to lie flat.
inline constexpr double kFlatTilt = 0.35;
// The id law's reference acceleration: a central second difference over +-this (s).
inline constexpr double kAccelWindow = 1.0 / 30;
inline constexpr double kHeldTolerance = 0.02;  // m
inline constexpr double kHeldMax = 0.15;        // m

// The reference at one control step.
struct RefStep {
  std::vector<double> q, v, a;  // qpos target (nq), velocity (nv), acceleration (nv)
  // The acceleration as a central second difference over +-kAccelWindow (nv; only in a stream
  // made for the id law): mocap noise, amplified by 1/h², drowns a 1/120 s difference.
  std::vector<double> a_smooth;
  // Refreshed every kGeometryEvery control steps (the last refresh otherwise):
  std::vector<double> geom_low;   // lowest world z of each geom (ngeom)
  // Whether the reference keeps each geom on the ground (ngeom): within kHeldTolerance of its own
  // lowest height over the surrounding +-kHeldWindow s, and at most kHeldMax high. Mocap feet
  // often hover a few centimetres in stance; a fixed height threshold misses those. Only in a
  // stream made for the id law (the others use kHoldHeight).
  std::vector<char> geom_held;
  // Horizontal speed of each geom's centre (ngeom, m/s), over the last kGeometryEvery control steps
  // (0 at the first refresh).
  std::vector<double> geom_speed;
  // Per geometry refresh over the whole clip (row: refresh, then ngeom flags): whether the reference
  // has each geom within kHoldHeight of the ground, shared by every step of a stream, and this
  // step's row (foot placement in a jump's flight looks ahead to the touchdowns:
  // control.balance.flight).
  std::shared_ptr<const std::vector<std::vector<char>>> down_grid;
  long refresh = 0;
  std::vector<double> body_pos;   // world position of each body (3 nbody)
  std::vector<double> body_quat;  // world orientation of each body (4 nbody, w x y z)
  Eigen::Vector3d com = Eigen::Vector3d::Zero();      // whole-body centre of mass
  Eigen::Vector3d com_vel = Eigen::Vector3d::Zero();  // its velocity
  // Its acceleration: the second difference over +-kComAccelStep s (inside the clip near its ends).
  Eigen::Vector3d com_accel = Eigen::Vector3d::Zero();
  // The acceleration of the frame the clip is tracked in against the world (a treadmill's belt
  // speeding up: see sim/belt.h; zero otherwise). Every body feels its mass times it.
  Eigen::Vector3d frame_accel = Eigen::Vector3d::Zero();
  double time = 0;  // s, clip time of this step
};

// Produces RefStep for control steps 0, 1, 2, ... in order (hinge3 branches continue from the
// previous step, as the qpos targets must).
class ReferenceStream {
 public:
  // `for_id_law`: also the smoothed accelerations and held flags the id law uses. `belt` (may be
  // null): the clip is tracked in its frame, whose acceleration each step carries (frame_accel).
  // `start_fit` (s; control.start_velocity_fit): the root's linear velocity at t0 is the slope
  // there of a least-squares quadratic through the root positions up to start_fit after it (0:
  // the grid's own, as every other velocity).
  ReferenceStream(const model::Clip& clip, const sim::CompiledModel& compiled, double t0, double control_dt, bool for_id_law = false,
                  const sim::Belt* belt = nullptr, double start_fit = 0);
  // The reference at control step k; k must be the previous call's k or k + 1 (0 first).
  const RefStep& Next(long k);

 private:
  void Sample(double t, bool first);
  void ReferenceVelocity(double t);
  void FitStartVelocity();
  const model::Clip& clip_;
  const sim::CompiledModel& compiled_;
  const mjModel* m_;
  double t0_, control_dt_, fd_h_;
  bool for_id_law_;
  const sim::Belt* belt_;
  double start_fit_;  // s, control.start_velocity_fit
  std::vector<double> qa_[2], va_[2], qc_;
  long last_k_ = -1;
  RefStep step_;
  model::Posture posture_, grid_posture_;
  std::vector<double> grid_q_[3], grid_v_[2];
  long grid_k_ = -1;
  sim::MjDataPtr ref_data_;
  std::vector<std::vector<double>> low_grid_;  // per geometry refresh over the clip: geom_low (the id law's streams)
  std::vector<double> geom_xy_;                 // geom centres at the last refresh (2 ngeom)
  long geom_k_ = -1;                            // the last refresh's control step
  void HeldFlags(long refresh);
  Eigen::Vector3d ComAt(double t);  // the reference's centre of mass at t (s from t0), by ref_data_
  std::vector<double> com_q_;
};

// Whether the controller law is inverse dynamics (control.tracker id, or sampling with base id).
inline bool LawIsId(const TrackConfig& tc) {
  return tc.tracker == TrackerKind::kInverseDynamics || (tc.tracker == TrackerKind::kSampling && tc.sampling.base_id);
}

// The mixed sampling base's second law: the same config with the id law.
inline TrackConfig IdVariant(const TrackConfig& tc) {
  TrackConfig v = tc;
  v.tracker = TrackerKind::kInverseDynamics;
  v.sampling.base_mixed = false;
  return v;
}

// Whether the reference stream must carry what the id law needs (the id law may run, or a held
// rule reads RefStep::geom_held).
inline bool NeedsIdReference(const TrackConfig& tc) {
  const bool sampling = tc.tracker == TrackerKind::kSampling;
  return LawIsId(tc) || (sampling && tc.sampling.base_mixed) || (tc.balance.enabled && tc.balance.stance == BalanceConfig::Stance::kHeld) ||
         (sampling && tc.sampling.contact_stance == BalanceConfig::Stance::kHeld);
}

// Whether the reference stands on geom g by the rule `stance` (control.balance.stance and
// control.sampling.contact_stance). kHeld needs a stream made with NeedsIdReference.
inline bool ReferenceStands(const RefStep& ref, int g, BalanceConfig::Stance stance) {
  switch (stance) {
    case BalanceConfig::Stance::kHeld: return ref.geom_held[g] != 0;
    case BalanceConfig::Stance::kSlow: return ref.geom_low[g] <= kHoldHeight && ref.geom_speed[g] <= kStanceSpeed;
    case BalanceConfig::Stance::kHeight: break;
  }
  return ref.geom_low[g] <= kHoldHeight;
}

// Whether the reference's centre of mass falls as in a ballistic flight: down at kFlightAccel of
// gravity or more, in the tracked frame (control.balance.flight, control.sampling.escalate_flight).
inline bool ReferenceFallsFreely(const RefStep& ref, double gravity_z) {
  return ref.com_accel.z() - ref.frame_accel.z() <= -kFlightAccel * -gravity_z;
}

// Physics steps per control step: the control rate's period (control.rate) in timesteps, at
// least 1. The one rule for Track, the search and the tests that drive a Controller themselves.
inline int ControlEvery(const mjModel* m, const TrackConfig& tc) {
  return std::max(1, static_cast<int>(std::lround(1.0 / (tc.rate * m->opt.timestep))));
}

// A first frame at most this far (m) above the ground starts on it (see InitialState).
inline constexpr double kStartDropMax = 0.05;

// The body geom of a contact between the body and the ground or a support (world geoms), or -1.
int BodyGeomOnGround(const mjModel* m, const mjContact& con);
// The fall test of DESIGN.md (fall.contact_height, fall.root_drift), one definition for Track
// and the sampling search's rollouts: a segment in contact with the ground or a support (the
// contacts of the last mj_step1) while its reference is higher than `contact_height` above the
// floor or the support under it,
bool TouchesGroundWhileReferenceHigh(const mjModel* m, const mjData* d, const RefStep& ref, double contact_height);
// or the root farther than `drift` from the reference root.
bool RootDrifted(const mjData* d, const RefStep& ref, double drift);

// The initial state: the reference's first control step, velocities from it, lowered onto the
// ground when it hovers less than kStartDropMax above it or sinks into it, mj_forward.
void InitialState(const mjModel* m, const RefStep& ref, mjData* d);
// Adds `offset` (world, m/s) to the initial state's root linear velocity and runs mj_forward again
// (control.sampling.sigma_start_velocity, flight_sigma_start_velocity); a zero offset changes nothing.
void OffsetStartVelocity(const mjModel* m, const double offset[3], mjData* d);

// The inputs of the next mj_step (time, qpos, qvel, act, warm start, controls, applied forces,
// mocap, warnings): copying these instead of the whole mjData (whose 12 MB stack mj_copyData
// copies too) continues a simulation bit for bit, since mj_step1 recomputes everything else.
struct SimState {
  double time = 0;
  std::vector<mjtNum> v;
  std::array<mjWarningStat, mjNWARNING> warnings{};
  void Save(const mjModel* m, const mjData* d);
  void Load(const mjModel* m, mjData* d) const;
};

// Per-actuator bookkeeping of one controller call.
struct ControlStats {
  long saturated = 0, samples = 0;
  double max_ratio = 0;
  std::vector<long> saturated_per_actuator;
};

// The control law: PD or stable PD (contact-aware) towards the reference, plus optional
// feedforward and root assistance. Holds scratch buffers: one instance per thread.
class Controller {
 public:
  Controller(const sim::CompiledModel& compiled, const TrackConfig& config);
  // Sets d->ctrl (and d->qfrc_applied when assisted) for the state in `d` (after mj_step1).
  // `correction` (may be null) moves the targets of the DoFs in `corrected_dofs()` by these
  // amounts (rad, in each DoF's tangent space). `stats` (may be null) accumulates saturation.
  void Apply(mjData* d, const RefStep& ref, const double* correction, ControlStats* stats);
  // Position error of the last Apply (nv; tangent space; root rows zero unless assisted or id).
  const Eigen::VectorXd& position_error() const { return perr_; }
  // The stable PD's predicted qacc of the last Apply (nv; the stable PD laws only).
  const Eigen::VectorXd& predicted_acceleration() const { return qdd_; }
  // The root force of the last Apply (world, N), zero when unassisted.
  const Eigen::Vector3d& root_force() const { return force_w_; }
  // The stance support's virtual force of the last Apply (world, N: the capped weight and PD plus
  // the fed-forward mass x acceleration), zero with no foot down.
  const Eigen::Vector3d& support_force() const { return support_force_; }
  // Each stance support's share of the last Apply's virtual wrench, as the ground's wrench on it.
  struct SupportShare {
    int body = -1;
    int geom = -1;                                     // the first contact's box (-1: another shape)
    Eigen::Vector3d point = Eigen::Vector3d::Zero();   // its contacts' mean position (world)
    Eigen::Vector3d across = Eigen::Vector3d::Zero();  // along the floor across its sole (a box's y axis; zero otherwise)
    std::vector<Eigen::Vector3d> contacts;             // its contacts' positions
    Eigen::Vector3d force = Eigen::Vector3d::Zero();   // at the point
    Eigen::Vector3d moment = Eigen::Vector3d::Zero();  // the free moment (control.support.cop bounds it)
  };
  std::span<const SupportShare> support_shares() const { return {supports_.data(), num_supports_}; }
  const Eigen::VectorXd& strength() const { return strength_; }
  const std::vector<int>& actuator_dof() const { return act_dof_; }

 private:
  const mjModel* m_;
  const sim::CompiledModel* compiled_;  // places the handholds each step
  TrackConfig config_;
  Eigen::VectorXd kp_, kd_, strength_;
  Eigen::VectorXd damping_;  // joint damping inside the stable PD step (sim.damping controller), else zero
  std::vector<int> act_dof_, dof_qpos_;
  std::vector<bool> dof_ball_;
  Eigen::VectorXd perr_, b_, qdd_, tau_, tau_ff_;
  Eigen::VectorXd qfrc_frame_;  // the generalized force of the frame's inertia (xfrc_applied), nv
  sim::MjDataPtr ff_data_;
  std::vector<mjtNum> spd_M_, spd_LD_, spd_LDiagInv_, spd_LDiagSqrtInv_;
  double contact_penalty_;
  bool sparse_jacobian_;
  std::vector<double> jrow_;
  std::vector<int> row_nz_;
  int ground_geom_;
  double body_mass_ = 0;  // kg, the simulated bodies
  // The inverse-dynamics law (control.tracker id, or the sampling tracker's base id).
  bool law_id_ = false;
  std::unique_ptr<ContactId> id_;
  sim::MjDataPtr id_ref_;  // the reference pose's kinematics for the world-space tasks
  // Per foot task: its sole (the foot's box geom) and the box axis across the sole; a held foot
  // whose reference sole is within kFlatTilt of level is asked to lie flat (yaw kept).
  struct Sole {
    int body = -1, geom = -1, axis = 2;
  };
  std::vector<Sole> soles_;
  void FlattenHeldFeet(const RefStep& ref);
  void PlaceSwingFeet(mjData* d, const RefStep& ref);
  Eigen::VectorXd a_des_;
  Eigen::Vector3d force_w_ = Eigen::Vector3d::Zero();
  // Stance support (see SupportConfig).
  void AddSupport(const mjData* d, const RefStep& ref);
  Eigen::Vector3d support_force_ = Eigen::Vector3d::Zero();
  std::vector<char> support_body_;        // foot and toe bodies
  std::vector<std::vector<int>> chain_;   // per body: its DoFs up to the root, free joint excluded
  // Per DoF: at the first DoF of a knee made a ball joint (control.support.knee_axis), the axis its
  // motion turns it about, in its body's frame (the support's torque there is projected on it); else zero.
  std::vector<Eigen::Vector3d> one_axis_;
  std::vector<mjtNum> jacp_, jacr_;
  int trunk_body_ = -1;  // the body whose world orientation the support torque holds
  // Foot placement (see BalanceConfig).
  void AddBalance(mjData* d, const RefStep& ref);
  struct Leg {
    int thigh_body = -1, foot_body = -1;
    std::vector<int> hip_dofs, foot_geoms;
  };
  // Geometry refreshes from ref's to the leg's next touchdown in the reference (LONG_MAX: none
  // within kLandingHorizon).
  long TouchdownIn(const Leg& leg, const RefStep& ref) const;
  // Geometry refreshes from ref's to the first at which the leg, down now, has no geom down in the
  // reference (LONG_MAX: none within kLandingHorizon).
  long LiftoffIn(const Leg& leg, const RefStep& ref) const;
  // Turns the leg's hip targets so that its foot moves by `shift` (world, m).
  void ShiftFoot(mjData* d, const Leg& leg, const Eigen::Vector3d& shift);
  std::vector<Leg> legs_;
  std::vector<long> touchdown_;  // scratch: per leg, TouchdownIn
  std::vector<SupportShare> supports_;  // the first num_supports_ are the last Apply's
  size_t num_supports_ = 0;
 public:
  // DoFs whose targets a correction may move, in order (set by the sampling tracker).
  std::vector<int> corrected_dofs;
};

// The correction a fraction `frac` (0, 1] into a window ramping from `prev` to `next`. The one
// formula for the search's rollouts and the final run.
inline double RampCorrection(double prev, double next, double frac) { return prev + (next - prev) * frac; }

// A correction plan: per window, the value at the window's end of each corrected DoF; within a
// window the correction ramps linearly from the previous window's end value (zero before the
// first window); beyond the last planned window it holds the last value.
struct CorrectionPlan {
  long window_steps = 60;              // control steps per window
  int dims = 0;                        // corrected DoFs
  std::vector<std::vector<double>> knots;  // per window: dims values
  std::vector<char> id;                    // per window: 1 if it runs the id law (mixed base)
  // Whether control step k runs the id law (beyond the last window: the last window's law).
  bool IdAt(long k) const {
    if (id.empty()) return false;
    return id[std::min<size_t>(static_cast<size_t>(k / window_steps), id.size() - 1)] != 0;
  }
  // The correction at control step k (dims values) into `out`.
  void At(long k, double* out) const;
};

}  // namespace charsim::control::internal
