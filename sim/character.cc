#include "sim/character.h"

#include <fmt/format.h>

#include "model/error.h"
#include "model/yaml_util.h"

namespace charsim::sim {
namespace {

constexpr const char* kRoleNames[kNumRoles] = {"pelvis", "spine", "chest", "neck", "head", "clavicle", "upper_arm",
                                               "forearm", "hand", "finger", "thigh", "shin", "foot", "toe", "other"};
constexpr const char* kDofNames[4] = {"hinge3", "ball", "hinge", "fixed"};

std::vector<std::string> RoleNames() { return {std::begin(kRoleNames), std::end(kRoleNames)}; }

Role ReadRole(const YAML::Node& n, const std::string& file) {
  const std::string s = ReadString(n, file, "role");
  const auto r = ParseRole(s);
  if (!r) {
    const std::string near = NearestName(s, RoleNames());
    throw InputError(file, LineOf(n), "unknown role '" + s + "'" + (near.empty() ? "" : " (did you mean '" + near + "'?)"));
  }
  return *r;
}

DofType ReadDof(const YAML::Node& n, const std::string& file) {
  const std::string s = ReadString(n, file, "dof");
  const auto d = ParseDofType(s);
  if (!d) throw InputError(file, LineOf(n), "expected dof hinge3, ball, hinge or fixed, got '" + s + "'");
  return *d;
}

double Positive(const YAML::Node& n, const std::string& file, const std::string& what) {
  const double v = ReadDouble(n, file, what);
  if (!(v > 0)) throw InputError(file, LineOf(n), fmt::format("expected a positive {}, got {}", what, v));
  return v;
}

double NonNegative(const YAML::Node& n, const std::string& file, const std::string& what) {
  const double v = ReadDouble(n, file, what);
  if (!(v >= 0)) throw InputError(file, LineOf(n), fmt::format("expected a non-negative {}, got {}", what, v));
  return v;
}

}  // namespace

const char* RoleName(Role role) { return kRoleNames[static_cast<int>(role)]; }

std::optional<Role> ParseRole(const std::string& name) {
  for (int i = 0; i < kNumRoles; ++i) {
    if (name == kRoleNames[i]) return static_cast<Role>(i);
  }
  return std::nullopt;
}

const char* DofTypeName(DofType type) { return kDofNames[static_cast<int>(type)]; }

std::optional<DofType> ParseDofType(const std::string& name) {
  for (int i = 0; i < 4; ++i) {
    if (name == kDofNames[i]) return static_cast<DofType>(i);
  }
  return std::nullopt;
}

bool GlobMatch(const std::string& pattern, const std::string& name) {
  size_t p = 0, n = 0, star = std::string::npos, mark = 0;
  while (n < name.size()) {
    if (p < pattern.size() && (pattern[p] == '?' || pattern[p] == name[n])) {
      ++p;
      ++n;
    } else if (p < pattern.size() && pattern[p] == '*') {
      star = p++;
      mark = n;
    } else if (star != std::string::npos) {
      p = star + 1;
      n = ++mark;
    } else {
      return false;
    }
  }
  while (p < pattern.size() && pattern[p] == '*') ++p;
  return p == pattern.size();
}

CharacterConfig ReadCharacterConfig(const YAML::Node& node, const std::string& source) {
  CharacterConfig c;
  c.source = source;
  const std::string& f = source;
  c.mass = Positive(node["mass"], f, "character.mass");
  c.height_scale = Positive(node["height_scale"], f, "character.height_scale");
  c.strength_scale = Positive(node["strength_scale"], f, "character.strength_scale");
  c.density = Positive(node["density"], f, "character.density");
  c.friction = NonNegative(node["friction"], f, "character.friction");
  c.torsional_friction = NonNegative(node["torsional_friction"], f, "character.torsional_friction");
  c.grip = NonNegative(node["grip"], f, "character.grip");
  c.unit = ReadString(node["unit"], f, "character.unit");
  c.up = ReadString(node["up"], f, "character.up");
  if (const YAML::Node ts = node["translation_scale"]; ts && !(ts.IsScalar() && ts.Scalar() == "auto")) {
    c.translation_scale = Positive(ts, f, "character.translation_scale");
  }
  c.still_joints = ReadString(node["still_joints"], f, "character.still_joints");
  if (c.still_joints != "auto" && c.still_joints != "rigid" && c.still_joints != "actuated") {
    throw InputError(f, LineOf(node["still_joints"]), "expected character.still_joints auto, rigid or actuated, got '" + c.still_joints + "'");
  }
  c.motion_limits_deg = NonNegative(node["motion_limits"], f, "character.motion_limits");
  for (const auto& kv : node["roles"]) {
    const Role r = ReadRole(kv.first, f);
    const YAML::Node& v = kv.second;
    RoleParams& p = c.roles[static_cast<int>(r)];
    const std::string where = std::string("character.roles.") + RoleName(r);
    p.mass_fraction = NonNegative(v["mass_fraction"], f, where + ".mass_fraction");
    p.dof = ReadDof(v["dof"], f);
    const auto lim = ReadNumbers(v["limits"], 2, f, where + ".limits");
    if (lim[0] > lim[1]) throw InputError(f, LineOf(v["limits"]), fmt::format("expected lower <= upper limit, got [{}, {}]", lim[0], lim[1]));
    p.limit_deg = std::max(std::abs(lim[0]), std::abs(lim[1]));
    p.strength = Positive(v["strength"], f, where + ".strength");
    p.radius = Positive(v["radius"], f, where + ".radius");
    p.damping = NonNegative(v["damping"], f, where + ".damping");
    p.armature = NonNegative(v["armature"], f, where + ".armature");
  }
  for (const auto& kv : node["joints"]) {
    const std::string pattern = kv.first.Scalar();
    if (pattern == "<any>") continue;  // the template of defaults.yaml, not an override
    JointOverride o;
    o.pattern = pattern;
    o.line = LineOf(kv.second);  // merged keys carry no mark; their values keep the file's
    const YAML::Node& v = kv.second;
    const std::string where = "character.joints." + pattern;
    if (v["role"]) o.role = ReadRole(v["role"], f);
    if (v["dof"]) o.dof = ReadDof(v["dof"], f);
    if (v["limits"]) {
      for (const auto& l : v["limits"]) {
        const auto lim = ReadNumbers(l, 2, f, where + ".limits");
        if (lim[0] > lim[1]) throw InputError(f, LineOf(l), fmt::format("expected lower <= upper limit, got [{}, {}]", lim[0], lim[1]));
        o.limits_deg.push_back({lim[0], lim[1]});
      }
    }
    if (v["strength"]) {
      for (const auto& s : v["strength"]) o.strength.push_back(Positive(s, f, where + ".strength"));
    }
    if (v["damping"]) o.damping = NonNegative(v["damping"], f, where + ".damping");
    if (v["armature"]) o.armature = NonNegative(v["armature"], f, where + ".armature");
    if (v["radius"]) o.radius = Positive(v["radius"], f, where + ".radius");
    c.joints.push_back(std::move(o));
  }
  return c;
}

CharacterConfig ForClip(CharacterConfig character, bool keyframed) {
  if (character.still_joints == "auto") character.still_joints = keyframed ? "actuated" : "rigid";
  return character;
}

}  // namespace charsim::sim
