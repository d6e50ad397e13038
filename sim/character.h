// Character configuration: body mass, strength, and per-role and per-joint physical parameters,
// read from the `character:` subtree of the effective config (configs/defaults.yaml).
#pragma once

#include <yaml-cpp/yaml.h>

#include <array>
#include <optional>
#include <string>
#include <vector>

namespace charsim::sim {

// What a segment is, anatomically; decides its default shape, mass share, DoF type and strength.
enum class Role {
  kPelvis, kSpine, kChest, kNeck, kHead, kClavicle, kUpperArm, kForearm, kHand, kFinger,
  kThigh, kShin, kFoot, kToe, kOther
};
inline constexpr int kNumRoles = 15;
// "pelvis", "upper_arm", ... (the keys of character.roles).
const char* RoleName(Role role);
std::optional<Role> ParseRole(const std::string& name);

// How a skeleton joint becomes MuJoCo joints.
enum class DofType {
  kHinge3,  // one hinge per Euler axis, in the joint's Euler order, per-axis limits
  kBall,    // a ball joint with a cone limit
  kHinge,   // one hinge about the joint's axis (or the axis its motion rotates about)
  kFixed,   // welded
};
const char* DofTypeName(DofType type);
std::optional<DofType> ParseDofType(const std::string& name);

// Defaults of one role (see the comments in configs/defaults.yaml for units).
struct RoleParams {
  double mass_fraction = 0.0;  // of total mass, per side; 0: volume x density
  DofType dof = DofType::kHinge3;
  double limit_deg = 180.0;    // symmetric limit on every axis, degrees
  double strength = 50.0;      // N·m per axis at 45 kg
  double radius = 0.03;        // m at 1.75 m standing height
  double damping = 1.0;        // N·m·s/rad
  double armature = 0.01;      // kg·m²
};

// A per-joint override; unset fields keep the role's values.
struct JointOverride {
  std::string pattern;  // exact name or glob (* and ?)
  int line = 0;         // where it was written, for errors
  std::optional<Role> role;
  std::optional<DofType> dof;
  std::vector<std::array<double, 2>> limits_deg;  // one [lower, upper] per DoF, or one for all
  std::vector<double> strength;                   // N·m per DoF, or one for all
  std::optional<double> damping, armature, radius;
};

struct CharacterConfig {
  double mass = 70.0;           // kg
  double height_scale = 1.0;
  double strength_scale = 1.0;
  double density = 1000.0;      // kg/m³
  double friction = 1.0;
  // m: the contacts' twisting friction, MuJoCo's torsional coefficient (condim 4: a contact resists
  // a spin about its normal up to this x its normal force, as a sole's patch does); 0: condim 3.
  double torsional_friction = 0.0;
  // N: each hand that holds a handhold (sim.handholds) grips it, pulled onto it with up to this
  // force while its hold is there (a MuJoCo adhesion actuator: it acts only through the hand's
  // contacts with the hold, so the friction it adds is a contact force, bounded by the cone); 0:
  // a handhold only pushes back.
  double grip = 0.0;
  std::string unit;             // "" = detect
  std::string up;               // "" = detect
  // Factor for the root's translation (model::BvhReadOptions::translation_scale); nullopt: auto.
  std::optional<double> translation_scale;
  std::array<RoleParams, kNumRoles> roles{};
  std::vector<JointOverride> joints;
  // Joints the motion never rotates (every frame within kStillAngle of the rest rotation):
  // "rigid" compiles them without DoFs (as captured data's helper and mesh bones, which the
  // capture never drives), "actuated" like any other; "auto" (resolved by ForClip): rigid for
  // frame data, actuated for keyframed clips (where a joint without keys is still a joint).
  std::string still_joints = "auto";
  // When > 0 (deg): each DoF's limits (role defaults, not a skeleton's or a joint override's)
  // narrowed to the motion's own range plus this margin.
  double motion_limits_deg = 0;
  std::string source = "character";  // for error messages

  const RoleParams& role(Role r) const { return roles[static_cast<int>(r)]; }
};

// Largest rotation (rad) of a joint the motion counts as never rotating (file precision).
inline constexpr double kStillAngle = 1e-4;

// `character` with still_joints "auto" resolved for a clip read from keyframes or from frames.
CharacterConfig ForClip(CharacterConfig character, bool keyframed);

// Reads and checks `node` (the merged `character` subtree). Throws InputError on a value out of
// range: mass <= 0, strength <= 0, lower > upper, unknown role or DoF type.
CharacterConfig ReadCharacterConfig(const YAML::Node& node, const std::string& source = "character");

// True when `name` matches glob `pattern` (* any run, ? any one character).
bool GlobMatch(const std::string& pattern, const std::string& name);

}  // namespace charsim::sim
