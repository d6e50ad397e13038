// Compiles a model/ skeleton and a character config into a MuJoCo 2.2.2 model, through MJCF text
// loaded from an in-memory VFS (2.2.2 has no model-editing API).
//
// Frames: the file's axes and units stay in model/; here a file vector v becomes
// `scale * R_WF * v` in MuJoCo's world (Z up, metres), and a file rotation R becomes
// R_WF * R * R_WF^T. Every MuJoCo body frame is aligned with the world in the rest pose, so a
// BVH joint rotation maps to its joint's qpos exactly (hinge3: the Euler angles themselves).
#pragma once

#include <mujoco/mujoco.h>

#include <Eigen/Geometry>
#include <cmath>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>
#include <yaml-cpp/yaml.h>

#include "model/clip.h"
#include "sim/character.h"

namespace charsim::sim {

struct MjModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
struct MjDataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};
using MjModelPtr = std::unique_ptr<mjModel, MjModelDeleter>;
using MjDataPtr = std::unique_ptr<mjData, MjDataDeleter>;

// Physics options written into the MJCF (`sim:` in defaults.yaml).
// sim.timestep "auto" (see ReadPhysicsOptions).
inline constexpr double kAutoTimestep = 1.0 / 1200.0, kAutoTimestepSampling = 1.0 / 600.0;
struct PhysicsOptions {
  double timestep = kAutoTimestep;  // s
  std::string integrator = "euler";
  int iterations = 30;
  std::string solver = "newton";  // newton | cg | pgs (MuJoCo's constraint solvers)
  std::string cone = "pyramidal";  // pyramidal | elliptic: MuJoCo's friction cone
  double tolerance = 1e-8;         // solver's early-termination tolerance (MuJoCo's default)
  double gravity = -9.81;  // m/s² along world Z
  bool ground = true;
  // Supports the motion stood on above the floor (a step, a platform), inferred from the frames
  // and added as boxes (sim.supports auto); off: the floor only.
  bool supports = true;
  // Handholds the motion leant on (a rail, a console): slabs where a hand stays put while the
  // body moves on it, inferred from the frames (sim.handholds auto); off: none.
  bool handholds = true;
  // A treadmill under the frames (sim.treadmill auto; see belt.h): the tracker follows the clip in
  // the belt's frame and writes its output back on the belt; off: the frames as they are.
  bool treadmill = true;
  // In the belt's frame, a belt that speeds up or slows down is felt as a force m x a on every
  // body (the frame's inertia: the belt pulls the feet, nothing pushes the body; sim.treadmill_inertia).
  bool treadmill_inertia = true;
  // Where the frames' floor is (sim.floor): true: the height the feet stand at (FloorFromStances);
  // false: the lowest point any frame reaches. sim.floor auto: stance for the sampling tracker
  // (the body stands on its own feet), lowest for the others (their root may be held at the
  // reference's, and feet the reference sinks into the floor cannot follow it).
  bool floor_at_stance = true;
  // Each foot's sole reaches the floor where the frames stand on it (sim.soles): with the floor at
  // the stance, a foot whose sole the frames hold still above it by more than kSoleTolerance (a
  // marker set one foot higher than the other, a foot boxed from a pose unlike its stance) is
  // boxed that much deeper (see Compile); sim.soles auto: with floor_at_stance; off: never.
  bool fit_soles = true;
  // Where joint damping acts (sim.damping): true: inside the controller's stable PD step (the
  // compiled model's dof_damping is zeroed after loading and kept in controller_damping());
  // false (default): MuJoCo's Euler integrator, implicitly, at the price of a second
  // factorization of the mass matrix every step.
  bool damping_in_controller = false;
  // sim.damping auto: the reader of the tracker's config decides damping_in_controller (the
  // controller for the sampling tracker on its stable PD base, the integrator otherwise).
  bool damping_auto = false;
  // Leading frames the tracker does not simulate (output.skip_leading_jump: a T-pose frame and a
  // blend out of it; set by the tracker, not read from the config): the floor's lowest point is
  // taken from the frames after them.
  int skipped_frames = 0;
};
// sim.timestep "auto": kAutoTimestepSampling, 1/600 s, for the sampling tracker (`sampling`: its cost is rollout physics,
// half the steps at the same robustness), 1/1200 s otherwise (the stable PD's own factorization
// each control step then costs a physics step in two, not in one).
// sim.damping controller is valid with a stable PD law only: ReadTrackConfig checks that.
PhysicsOptions ReadPhysicsOptions(const YAML::Node& sim_node, const std::string& source = "config", bool sampling = false);

// How one skeleton joint is simulated.
struct JointDofs {
  DofType type = DofType::kFixed;
  int count = 0;         // MuJoCo DoFs (hinge3: 3, ball: 3, hinge: 1, fixed: 0)
  int qpos_adr = -1;     // first qpos index
  int dof_adr = -1;      // first qvel index
  int actuator_adr = -1; // first actuator (one per DoF)
  model::EulerOrder order = model::EulerOrder::kZXY;  // hinge3: axis order
  // hinge: axis in the child frame (file axes); ball with motion: the axis the motion turns it
  // about most (its rotation vectors' principal direction), and their rms off it (rad)
  Eigen::Vector3d axis_file = Eigen::Vector3d::UnitX();
  double off_axis_rms = 0.0;
  std::array<double, 3> strength{0, 0, 0};  // N·m per DoF, as compiled (ctrlrange)
  std::array<double, 3> lower{0, 0, 0}, upper{0, 0, 0};  // rad per DoF (hinge3, hinge); ball: upper[0] = cone
  double damping = 0.0, armature = 0.0;
  bool still = false;      // made rigid: the motion never rotates it (character.still_joints)
  bool auto_ball = false;  // hinge3 by default, made a ball because the motion nears gimbal lock
  bool widened = false;    // role-default limits widened to cover the motion's own range
  bool point = false;      // a leaf with nothing to span (a helper bone): welded, no geometry or mass,
                           //   written with the reference's rotation
  // fixed (not a point): the rotation it is welded at, file axes; the motion's mean rotation of the
  // joint (a captured hand's curled fingers), identity for a still joint, a toe (see Compile) or
  // without frames
  Eigen::Quaterniond welded = Eigen::Quaterniond::Identity();
};

// Per-segment facts of the compiled body.
struct SegmentInfo {
  Role role = Role::kOther;
  int side = 0;          // -1 right, 0 centre, +1 left
  int body = -1;         // MuJoCo body id, -1 when the segment is not simulated (a static root)
  double mass = 0.0;     // kg
  std::string shape;     // capsule, box, sphere
  double sole_drop = 0.0;  // m a foot's sole was lowered to reach the floor (PhysicsOptions::fit_soles)
};

// A handhold (sim.handholds): where a hand stays put while the body moves on it (a rail, a
// console leant on), from t0 to t1 (s, clip time; the hold and kHoldMargin either side). Its
// cells are in the world, where the clip is off any belt.
struct Handhold {
  double t0 = 0, t1 = 0;
  // A hold bridged from an earlier one of the same hand at the same place (the hand let go and took
  // hold there again within kHoldBridge: it held on in between, its grip changing): from t0 to
  // rise_end its slab's top goes linearly from `rise` (m, relative to its cells' tops) to them.
  double rise = 0, rise_end = 0;
  // The slab's top at time t relative to its cells' tops (m).
  double TopOffset(double t) const { return rise_end > t0 && t < rise_end ? rise * (rise_end - t) / (rise_end - t0) : 0.0; }
  // How fast (m/s) the slab's top moves up at time t.
  double TopRate(double t) const { return rise_end > t0 && t >= t0 && t < rise_end ? -rise / (rise_end - t0) : 0.0; }
  std::unordered_map<int64_t, double> cells;  // SupportKey(cell) -> the slab's top (world m)
  int mocap = -1;                              // its mocap body's index in mjData::mocap_pos
  int body = -1;                               // the holding hand's body
  int grip = -1;                               // the hand's grip actuator (character.grip), or -1
};

// The compiled model and the maps between postures and MuJoCo state. Immutable after Compile.
class CompiledModel {
 public:
  const mjModel* model() const { return model_.get(); }
  // The MJCF text that was loaded (also what `charsim compile` writes).
  const std::string& mjcf() const { return mjcf_; }
  const model::Skeleton& skeleton() const { return skeleton_; }
  const std::vector<JointDofs>& joints() const { return joints_; }
  const std::vector<SegmentInfo>& segments() const { return segments_; }
  // Segment carried by the free joint (0 unless the file's root is a static reference frame).
  int sim_root() const { return sim_root_; }
  double total_mass() const;
  // Metres per file unit, times the character's height scale.
  double scale() const { return scale_; }
  // File axes to world axes.
  const Eigen::Matrix3d& R_WF() const { return R_WF_; }
  // World height added to every posture so that the lowest point the clip reaches touches the ground.
  double ground_shift() const { return ground_shift_; }
  // Per DoF (nv), the joint damping (N·m·s/rad) the controller applies (sim.damping controller;
  // the model's own dof_damping is then zero); empty when MuJoCo's integrator applies it.
  const std::vector<double>& controller_damping() const { return controller_damping_; }
  // The model's actuators (nu): first the actuated joints' motors, one per DoF
  // (num_joint_actuators(), what the controllers drive), then the hands' grips (character.grip),
  // which PlaceHandholds drives.
  int num_actuators() const { return model_->nu; }
  int num_joint_actuators() const { return num_joint_actuators_; }
  // The inferred supports (sim.supports): the top height (world m) of the support under (x, y),
  // 0 off the supports; their count in kSupportCell-wide square cells.
  double SupportHeight(double x, double y) const;
  int num_support_cells() const { return static_cast<int>(supports_.size()); }
  int num_support_boxes() const { return support_boxes_; }  // cells merged into boxes of about one height
  // The inferred handholds (sim.handholds): each a mocap body of slabs, there only while its hand
  // holds (see Handhold); their count in cells and in boxes.
  const std::vector<Handhold>& handholds() const { return handholds_; }
  int num_handhold_cells() const;
  int num_handhold_boxes() const { return handhold_boxes_; }
  // Puts each handhold where it is at clip time t (s) into d's mocap_pos: over its cells while
  // its hand holds, moved by the belt's shift when the clip is tracked in a belt's frame (the
  // rail a runner holds stands still in the world), else parked far below the floor; and each
  // hand's grip on (ctrl 1) while one of its holds is there, else off.
  void PlaceHandholds(mjData* d, double t) const;
  // Height of geom g's lowest point above the floor or the support under its centre (for a hand
  // over a handhold placed in d (PlaceHandholds), not sunk through it, above the hold).
  double GeomHeightAboveSupport(const mjData* d, int g) const;

  // A file-frame point (file units) to world metres, ground shift included.
  Eigen::Vector3d ToWorld(const Eigen::Vector3d& p_file) const { return scale_ * (R_WF_ * p_file) + Eigen::Vector3d(0, 0, ground_shift_); }

  // Writes qpos (nq) for `posture`. `hint` (nq, may be null) keeps hinge3 angles on the branch
  // nearest to it (continuity); hinge3 is exact whenever the rotation is representable in the
  // joint's order within the limits (beyond a limit the value is written as is and MuJoCo's
  // limit constraint pushes back); hinge keeps the twist about its axis; ball is exact.
  void PostureToQpos(const model::Posture& posture, const double* hint, double* qpos) const;
  // Reads a posture from qpos. Segments above the simulated root and points (welded helper
  // leaves) take their values from `reference` (a posture of the same skeleton); other fixed
  // joints their welded rotation.
  void QposToPosture(const double* qpos, const model::Posture& reference, model::Posture* out) const;

 private:
  friend CompiledModel Compile(const model::Skeleton&, const model::Units&, const CharacterConfig&,
                               const PhysicsOptions&, const model::Motion*, const std::vector<char>*,
                               const std::vector<Eigen::Vector2d>*);
  MjModelPtr model_;
  std::string mjcf_;
  model::Skeleton skeleton_;
  std::vector<JointDofs> joints_;
  std::vector<SegmentInfo> segments_;
  int sim_root_ = 0;
  // Segments from the file root's child down to sim_root_ (empty when sim_root_ is 0): the static
  // chain whose transforms place the simulated root; computed once, used on every control step.
  std::vector<int> root_chain_;
  double scale_ = 0.01;
  Eigen::Matrix3d R_WF_ = Eigen::Matrix3d::Identity();
  Eigen::Quaterniond q_WF_ = Eigen::Quaterniond::Identity();
  double ground_shift_ = 0.0;
  std::vector<double> controller_damping_;
  std::unordered_map<int64_t, double> supports_;  // SupportKey(cell) -> top height
  int support_boxes_ = 0;
  std::vector<Handhold> handholds_;
  int handhold_boxes_ = 0;
  std::vector<Eigen::Vector2d> hold_shift_;  // per motion frame: the belt's shift (empty: none)
  double hold_shift_dt_ = 0;                 // s between its entries
  std::vector<char> hand_geom_;  // per geom: of a hand (set when there are handholds)
  int num_joint_actuators_ = 0;
};

// Support cells are squares of this side (m), keyed by their integer cell coordinates.
inline constexpr double kSupportCell = 0.05;
// A handhold's thickness (m): a slab whose top is where the hand rests.
inline constexpr double kHandholdThickness = 0.03;
inline int64_t SupportKey(int64_t ix, int64_t iy) { return (ix << 32) ^ (iy & 0xffffffff); }
inline std::pair<int64_t, int64_t> SupportCellOfKey(int64_t key) { return {key >> 32, static_cast<int32_t>(key & 0xffffffff)}; }
// The cell index of a world coordinate (m).
inline int64_t SupportCellIndex(double v) { return static_cast<int64_t>(std::floor(v / kSupportCell)); }

// Detects a segment's role and side from its name (CMU, Mixamo "mixamorig:", Bandai "_L",
// 3dsMax, generic Left/Right, L/R prefixes); nullopt when no naming convention matches.
struct RoleGuess {
  Role role;
  int side;
};
std::optional<RoleGuess> RoleFromName(const std::string& name);

// Compiles. `motion` (may be null) supplies the standing reference posture (its first frame) for
// shapes and the ground shift, the axes of hinge joints, and the detection of a static root.
// Throws InputError when a character override names no joint or MuJoCo rejects the model (the
// message carries MuJoCo's error).
// `belt_frames` (may be null; one entry per frame of `motion`): frames on a moving treadmill belt
// (sim/belt.h), taken off it; their feet's ground contacts stand for the supports, as still feet
// do (a run's stances are too short to be still for +-0.1 s). `belt_shift` (may be null; one
// entry per frame of `motion`): the belt's shift those frames were taken off it by (Belt::shift),
// so that handholds are found in the world and follow the belt's frame (PlaceHandholds).
CompiledModel Compile(const model::Skeleton& skeleton, const model::Units& units, const CharacterConfig& character,
                      const PhysicsOptions& physics, const model::Motion* motion, const std::vector<char>* belt_frames = nullptr,
                      const std::vector<Eigen::Vector2d>* belt_shift = nullptr);

// Supports the frames stand on above the floor (sim.supports; see compile.cc): top height per
// kSupportCell cell, for a compiled model with its ground shift. Empty when there are none.
struct MotionSamples;
// Handholds from sampled frames (their positions in the world): one per run of frames over which
// a hand stays put while the body moves on it (a rail, a console the actor leant on), in time order
// per hand (their `mocap` unset).
std::vector<Handhold> InferHandholds(const MotionSamples& ms);
std::unordered_map<int64_t, double> InferSupports(const CompiledModel& c, const model::Motion& motion, const std::vector<char>* belt_frames = nullptr);

// The floor under frames whose feet stand at `heights` (m; the lowest point of the still feet,
// one per frame where a foot stands, see compile.cc): the median of those within kFloorBand of
// their 5th percentile (a platform stood on later, a foot sunk for a moment, do not move it).
// NaN when they cover less than kFloorMinStanding of the clip.
inline constexpr double kFloorBand = 0.03, kFloorMinStanding = 0.1;
// A still foot's sole hovering above the floor by more than this (m, the first quartile over the
// frames where it stands) is lowered to it (PhysicsOptions::fit_soles); by at most kSoleMaxDrop.
inline constexpr double kSoleTolerance = 0.01, kSoleMaxDrop = 0.10;
double FloorFromStances(std::vector<double> heights, int frames);

// Lowest world z (m) of geom `g` (sphere, capsule or box; other types: its centre) after
// kinematics in `d`.
double GeomLowestPoint(const mjModel* m, const mjData* d, int g);
// The shift at time t (s) of per-frame shifts `frame_time` s apart (a belt's, Belt::shift): linear
// between frames, clamped to them; zero when there are none. (Defined in belt.cc.)
Eigen::Vector2d ShiftAt(const std::vector<Eigen::Vector2d>& shift, double frame_time, double t);
// Whether body b is scenery: the world, or a mocap body (a handhold), which no joint moves.
inline bool IsWorldBody(const mjModel* m, int b) { return b == 0 || m->body_mocapid[b] >= 0; }
// Whether geom g is a colliding geom of the character's body (not scenery).
inline bool IsBodyGeom(const mjModel* m, int g) {
  return !IsWorldBody(m, m->geom_bodyid[g]) && (m->geom_contype[g] != 0 || m->geom_conaffinity[g] != 0);
}
// Lowest world z (m) any colliding geom of the body reaches (world-body geoms, the ground, not
// counted) after kinematics in `d`; +infinity when there is none.
double LowestContactPoint(const mjModel* m, const mjData* d);

// A table of segments, roles, masses, DoF, limits and strength (`charsim compile --summary`).
std::string Summary(const CompiledModel& compiled);

}  // namespace charsim::sim
