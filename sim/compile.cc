#include "sim/compile.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <functional>
#include <map>
#include <mutex>
#include <numbers>
#include <set>

#include "model/error.h"
#include "model/kinematics.h"
#include "model/yaml_util.h"
#include "sim/belt.h"
#include "sim/samples.h"

namespace charsim::sim {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDegToRad = kPi / 180.0;

std::string XmlEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string V3(const Eigen::Vector3d& v) { return fmt::format("{:.17g} {:.17g} {:.17g}", v.x(), v.y(), v.z()); }
std::string Q4(const Eigen::Quaterniond& q) { return fmt::format("{:.17g} {:.17g} {:.17g} {:.17g}", q.w(), q.x(), q.y(), q.z()); }

Eigen::Matrix3d FileToWorld(int up_axis) {
  Eigen::Matrix3d r;
  if (up_axis == 1) {
    r << 1, 0, 0, 0, 0, -1, 0, 1, 0;  // +90° about X: file Y -> world Z, file Z -> world -Y
  } else if (up_axis == 0) {
    r << 0, 0, -1, 0, 1, 0, 1, 0, 0;  // -90° about Y: file X -> world Z
  } else {
    r.setIdentity();
  }
  return r;
}

double WrapNear(double a, double target) { return a + 2.0 * kPi * std::round((target - a) / (2.0 * kPi)); }

// One geom of a segment, in its body frame (metres).
struct Geom {
  std::string type;  // capsule, sphere, box
  Eigen::Vector3d from = Eigen::Vector3d::Zero(), to = Eigen::Vector3d::Zero();  // capsule
  Eigen::Vector3d pos = Eigen::Vector3d::Zero();                                 // sphere, box
  Eigen::Quaterniond quat = Eigen::Quaterniond::Identity();                      // box
  Eigen::Vector3d half = Eigen::Vector3d::Zero();                                // box half sizes
  double radius = 0.0;
  bool contact = true;
  double Volume() const {
    if (type == "capsule") return kPi * radius * radius * (to - from).norm() + 4.0 / 3.0 * kPi * std::pow(radius, 3);
    if (type == "sphere") return 4.0 / 3.0 * kPi * std::pow(radius, 3);
    return 8.0 * half.prod();
  }
};

// Per segment, the index of its first end site in a SkeletonPose's end_site_positions (segments
// in order, each one's end sites in order); the last entry is the number of end sites.
std::vector<int> EndSiteBase(const model::Skeleton& sk) {
  std::vector<int> base(sk.num_segments() + 1, 0);
  for (int s = 0; s < sk.num_segments(); ++s) base[s + 1] = base[s] + static_cast<int>(sk.segments()[s].end_sites.size());
  return base;
}

// Roles of segments whose names follow no known convention, from their place in the standing
// reference posture: below the root are legs (thigh, shin, foot, toe by the height of their
// proximal joint), the central chain up from the root is spine, chest (where arms branch off),
// neck and head, and the branches off it are arms (clavicle, upper arm, forearm, hand, fingers
// by their place along the branch). Sides come from the file's X axis (BVH characters face +Z
// with their left at +X). Named segments are kept.
// A side branch that reaches less than kLimbReach standing heights from where it leaves (a face
// rig's jaw, eyes and lips, a buttock or breast bone), and the unnamed segments below a segment
// named as the head, are not limbs but attachments: `attached` (role other), welded into their
// parent as points.
constexpr double kLimbReach = 0.2;  // an arm reaches about 0.35 standing heights from the chest
void GuessRolesFromGeometry(const model::Skeleton& sk, const model::SkeletonPose& pose, const Eigen::Matrix3d& R_WF, int root,
                            const std::vector<bool>& simulated, const std::vector<bool>& named, std::vector<SegmentInfo>* info,
                            std::vector<bool>* attached) {
  const int ns = sk.num_segments();
  attached->assign(ns, false);
  bool any_unknown = false;
  for (int s = 0; s < ns; ++s) any_unknown |= simulated[s] && !named[s] && s != root;
  if (!any_unknown) return;
  std::vector<Eigen::Vector3d> p(ns);
  double lo = INFINITY, hi = -INFINITY;
  for (int s = 0; s < ns; ++s) {
    p[s] = R_WF * pose.segment_positions[s];
    lo = std::min(lo, p[s].z());
    hi = std::max(hi, p[s].z());
  }
  for (const auto& e : pose.end_site_positions) {
    const double z = (R_WF * e).z();
    lo = std::min(lo, z);
    hi = std::max(hi, z);
  }
  const double height = std::max(hi - lo, 1e-9);
  auto rel = [&](int s) { return (p[s].z() - lo) / height; };
  // How far (standing heights) the subtree of s (its joints and end sites) reaches from its
  // parent's joint.
  const std::vector<int> first_end = EndSiteBase(sk);
  auto reach = [&](int b) {
    const int parent = sk.parent_of(model::SegmentIndex(b)).value();
    double far = 0;
    for (int s = 0; s < ns; ++s) {
      int a = s;
      while (a >= 0 && a != b) a = sk.parent_of(model::SegmentIndex(a)).value();
      if (a != b) continue;
      far = std::max(far, (p[s] - p[parent]).norm());
      for (int e = first_end[s]; e < first_end[s + 1]; ++e) far = std::max(far, (R_WF * pose.end_site_positions[e] - p[parent]).norm());
    }
    return far / height;
  };
  // The central chain: from the root, always into the child whose subtree reaches highest.
  std::vector<double> top(ns, -INFINITY), bottom(ns, INFINITY);
  for (int s = ns - 1; s >= 0; --s) {
    top[s] = std::max(top[s], rel(s));
    bottom[s] = std::min(bottom[s], rel(s));
    const int parent = sk.parent_of(model::SegmentIndex(s)).value();
    if (parent >= 0) {
      top[parent] = std::max(top[parent], top[s]);
      bottom[parent] = std::min(bottom[parent], bottom[s]);
    }
  }
  // It ends at a segment whose own end site is higher than any child's subtree (a head whose
  // children are face bones); placeholder end sites (over 0.3 standing heights long) do not count.
  std::vector<double> end_top(ns, -INFINITY);
  for (int s = 0; s < ns; ++s) {
    for (int e = first_end[s]; e < first_end[s + 1]; ++e) {
      const Eigen::Vector3d x = R_WF * pose.end_site_positions[e];
      if ((x - p[s]).norm() <= 0.3 * height) end_top[s] = std::max(end_top[s], (x.z() - lo) / height);
    }
  }
  std::vector<int> central;
  for (int s = root;;) {
    central.push_back(s);
    int next = -1;
    for (model::JointIndex cj : sk.segments()[s].child_joints) {
      const int c = sk.joint(cj).child.value();
      if (rel(c) >= rel(s) - 0.02 && top[c] > end_top[s] && (next < 0 || top[c] > top[next])) next = c;
    }
    if (next < 0) break;
    s = next;
  }
  std::vector<bool> on_central(ns, false);
  for (int s : central) on_central[s] = true;
  // The reach of each side branch leaving the central chain (-1 for every other segment).
  std::vector<double> branch_reach(ns, -1.0);
  for (int s = 0; s < ns; ++s) {
    const int parent = sk.parent_of(model::SegmentIndex(s)).value();
    if (parent >= 0 && on_central[parent] && !on_central[s]) branch_reach[s] = reach(s);
  }
  // Where each segment's branch leaves the central chain, and its index along the branch.
  std::vector<int> branch_index(ns, -1);
  std::vector<bool> leg(ns, false);
  for (int s = 0; s < ns; ++s) {
    if (!simulated[s] || on_central[s] || s == root) continue;
    const int parent = sk.parent_of(model::SegmentIndex(s)).value();
    if (parent < 0) continue;
    if (on_central[parent]) {
      branch_index[s] = 0;
      // A branch of the root that never rises above it and reaches far below it.
      leg[s] = parent == root && top[s] <= rel(root) + 0.02 && bottom[s] < rel(root) - 0.2;
    } else if (branch_index[parent] >= 0) {
      branch_index[s] = branch_index[parent] + 1;
      leg[s] = leg[parent];
    }
  }
  // Left and right: the feet point forward (toe ahead of ankle) in the reference posture, and
  // left = up x forward. Without feet, the file's +X is left (the BVH convention: facing +Z).
  Eigen::Vector3d forward = Eigen::Vector3d::Zero();
  {
    int e = 0;
    for (int s = 0; s < ns; ++s) {
      const bool foot_level = leg[s] && rel(s) < 0.15;
      for (model::JointIndex cj : sk.segments()[s].child_joints) {
        if (foot_level) forward += R_WF * pose.segment_positions[sk.joint(cj).child.value()] - p[s];
      }
      for (size_t k = 0; k < sk.segments()[s].end_sites.size(); ++k, ++e) {
        if (foot_level) forward += R_WF * pose.end_site_positions[e] - p[s];
      }
    }
    forward.z() = 0;
  }
  const Eigen::Vector3d left = forward.norm() > 1e-9 ? Eigen::Vector3d(Eigen::Vector3d::UnitZ().cross(forward).normalized())
                                                     : Eigen::Vector3d(R_WF * Eigen::Vector3d::UnitX());
  std::function<int(int)> side_of = [&](int s) {
    const double x = (p[s] - p[root]).dot(left) / height;
    if (std::abs(x) < 0.02) {
      const auto& kids = sk.segments()[s].child_joints;
      return kids.empty() ? 0 : side_of(sk.joint(kids[0]).child.value());
    }
    return x > 0 ? 1 : -1;
  };
  // The highest central segment with two or more side branches that reach as far as limbs: where
  // the arms leave.
  int arms_at = -1;
  for (size_t k = 1; k < central.size(); ++k) {
    int branches = 0;
    for (model::JointIndex cj : sk.segments()[central[k]].child_joints) {
      const int c = sk.joint(cj).child.value();
      branches += branch_reach[c] >= kLimbReach ? 1 : 0;
    }
    if (branches >= 2) arms_at = static_cast<int>(k);
  }
  // Attachments: unnamed segments below a segment named as the head, and short side branches.
  for (int s = 0; s < ns; ++s) {
    if (!simulated[s] || s == root) continue;
    const int parent = sk.parent_of(model::SegmentIndex(s)).value();
    if (parent < 0) continue;
    const bool below_head = named[parent] && (*info)[parent].role == Role::kHead;
    (*attached)[s] = !named[s] && (below_head || (*attached)[parent] || (branch_reach[s] >= 0 && branch_reach[s] < kLimbReach));
  }
  for (int s = 0; s < ns; ++s) {
    if (!simulated[s] || named[s] || s == root) continue;
    SegmentInfo& in = (*info)[s];
    if ((*attached)[s]) {
      in.role = Role::kOther;
      in.side = 0;
      continue;
    }
    const bool leaf = sk.segments()[s].child_joints.empty();
    if (on_central[s]) {
      // Below the segment where the arms branch off: spine; that one: chest; above: neck; the
      // top: head. Without such a branch, by height.
      const int k = static_cast<int>(std::find(central.begin(), central.end(), s) - central.begin());
      if (arms_at >= 0) {
        in.role = k < arms_at ? Role::kSpine : k == arms_at ? Role::kChest : Role::kNeck;
      } else {
        const double h = rel(s);
        in.role = h > 0.92 ? Role::kHead : h > 0.84 ? Role::kNeck : h > 0.72 ? Role::kChest : Role::kSpine;
      }
      if (leaf || k + 1 == static_cast<int>(central.size())) in.role = Role::kHead;
      in.side = 0;
    } else if (leg[s]) {
      const double h = rel(s);
      const int parent = sk.parent_of(model::SegmentIndex(s)).value();
      const bool at_root = (p[s] - p[root]).norm() < 1e-6 * height;  // a hip connector (CMU's LHipJoint)
      in.role = branch_index[s] == 0 && at_root ? Role::kPelvis
                : h > 0.42                      ? Role::kThigh
                : h > 0.15                      ? Role::kShin
                : (*info)[parent].role == Role::kFoot ? Role::kToe
                                                      : Role::kFoot;
      in.side = side_of(s);
    } else if (branch_index[s] >= 0) {
      static const Role kArm[] = {Role::kClavicle, Role::kUpperArm, Role::kForearm, Role::kHand};
      in.role = branch_index[s] < 4 ? kArm[branch_index[s]] : Role::kFinger;
      in.side = side_of(s);
    }
  }
}

}  // namespace

double GeomLowestPoint(const mjModel* m, const mjData* d, int g) {
  const double* xm = d->geom_xmat + 9 * g;
  const double* sz = m->geom_size + 3 * g;
  const double z = d->geom_xpos[3 * g + 2];
  switch (m->geom_type[g]) {
    case mjGEOM_SPHERE: return z - sz[0];
    case mjGEOM_CAPSULE: return z - std::abs(xm[8]) * sz[1] - sz[0];
    case mjGEOM_BOX: return z - std::abs(xm[6]) * sz[0] - std::abs(xm[7]) * sz[1] - std::abs(xm[8]) * sz[2];
    default: return z;
  }
}

double LowestContactPoint(const mjModel* m, const mjData* d) {
  double lowest = INFINITY;
  for (int g = 0; g < m->ngeom; ++g) {
    if (!IsBodyGeom(m, g)) continue;
    lowest = std::min(lowest, GeomLowestPoint(m, d, g));
  }
  return lowest;
}

PhysicsOptions ReadPhysicsOptions(const YAML::Node& n, const std::string& f, bool sampling) {
  PhysicsOptions p;
  if (n["timestep"] && n["timestep"].IsScalar() && n["timestep"].Scalar() == "auto") {
    p.timestep = sampling ? kAutoTimestepSampling : kAutoTimestep;
  } else {
    try {
      p.timestep = n["timestep"].as<double>();
    } catch (const YAML::Exception&) {
      throw InputError(f, LineOf(n["timestep"]), "expected a number or auto for sim.timestep, got '" + (n["timestep"].IsScalar() ? n["timestep"].Scalar() : std::string("a list or map")) + "'");
    }
  }
  if (!(p.timestep > 0 && p.timestep <= 0.05)) throw InputError(f, LineOf(n["timestep"]), fmt::format("expected sim.timestep in (0, 0.05] s, got {}", p.timestep));
  p.integrator = ReadString(n["integrator"], f, "sim.integrator");
  if (p.integrator != "euler" && p.integrator != "implicit") {
    throw InputError(f, LineOf(n["integrator"]), "expected sim.integrator euler or implicit, got '" + p.integrator + "'");
  }
  p.iterations = ReadInt(n["iterations"], f, "sim.iterations");
  if (p.iterations < 1) throw InputError(f, LineOf(n["iterations"]), "expected sim.iterations >= 1");
  p.solver = ReadString(n["solver"], f, "sim.solver");
  if (p.solver != "newton" && p.solver != "cg" && p.solver != "pgs") {
    throw InputError(f, LineOf(n["solver"]), "expected sim.solver newton, cg or pgs, got '" + p.solver + "'");
  }
  p.cone = ReadString(n["cone"], f, "sim.cone");
  if (p.cone != "pyramidal" && p.cone != "elliptic") {
    throw InputError(f, LineOf(n["cone"]), "expected sim.cone pyramidal or elliptic, got '" + p.cone + "'");
  }
  p.tolerance = ReadDouble(n["tolerance"], f, "sim.tolerance");
  if (!(p.tolerance >= 0 && p.tolerance < 1)) throw InputError(f, LineOf(n["tolerance"]), fmt::format("expected sim.tolerance in [0, 1), got {}", p.tolerance));
  p.gravity = ReadDouble(n["gravity"], f, "sim.gravity");
  p.ground = ReadBool(n["ground"], f, "sim.ground");
  const std::string supports = ReadString(n["supports"], f, "sim.supports");
  if (supports != "auto" && supports != "off") throw InputError(f, LineOf(n["supports"]), "expected sim.supports auto or off, got '" + supports + "'");
  p.supports = supports == "auto";
  const std::string handholds = ReadString(n["handholds"], f, "sim.handholds");
  if (handholds != "auto" && handholds != "off") throw InputError(f, LineOf(n["handholds"]), "expected sim.handholds auto or off, got '" + handholds + "'");
  p.handholds = handholds == "auto";
  const std::string treadmill = ReadString(n["treadmill"], f, "sim.treadmill");
  if (treadmill != "auto" && treadmill != "off") throw InputError(f, LineOf(n["treadmill"]), "expected sim.treadmill auto or off, got '" + treadmill + "'");
  p.treadmill = treadmill == "auto";
  p.treadmill_inertia = ReadBool(n["treadmill_inertia"], f, "sim.treadmill_inertia");
  const std::string floor = ReadString(n["floor"], f, "sim.floor");
  if (floor != "auto" && floor != "stance" && floor != "lowest") {
    throw InputError(f, LineOf(n["floor"]), "expected sim.floor auto, stance or lowest, got '" + floor + "'");
  }
  p.floor_at_stance = floor == "stance" || (floor == "auto" && sampling);
  const std::string soles = ReadString(n["soles"], f, "sim.soles");
  if (soles != "auto" && soles != "off") throw InputError(f, LineOf(n["soles"]), "expected sim.soles auto or off, got '" + soles + "'");
  p.fit_soles = soles == "auto" && p.floor_at_stance;
  const std::string damping = ReadString(n["damping"], f, "sim.damping");
  if (damping != "controller" && damping != "integrator" && damping != "auto") {
    throw InputError(f, LineOf(n["damping"]), "expected sim.damping auto, integrator or controller, got '" + damping + "'");
  }
  p.damping_in_controller = damping == "controller";
  p.damping_auto = damping == "auto";
  return p;
}

double CompiledModel::total_mass() const {
  double m = 0;
  for (const auto& s : segments_) m += s.mass;
  return m;
}

void CompiledModel::PostureToQpos(const model::Posture& posture, const double* hint, double* qpos) const {
  // World transform (file frame) of the simulated root: walk down from the file root.
  Eigen::Vector3d p = posture.root_position;
  Eigen::Quaterniond q = posture.root_orientation;
  if (sim_root_ != 0) {
    const bool translated = posture.joint_translations.size() == posture.joint_rotations.size() && !posture.joint_translations.empty();
    for (const int s : root_chain_) {
      const int j = s - 1;
      const Eigen::Vector3d& attach = translated ? posture.joint_translations[j] : skeleton_.joints()[j].parent_attachment;
      p = p + q * attach;
      q = q * posture.joint_rotations[j];
    }
  }
  const Eigen::Vector3d pw = ToWorld(p);
  const Eigen::Quaterniond qw = (q_WF_ * q * q_WF_.conjugate()).normalized();
  qpos[0] = pw.x();
  qpos[1] = pw.y();
  qpos[2] = pw.z();
  qpos[3] = qw.w();
  qpos[4] = qw.x();
  qpos[5] = qw.y();
  qpos[6] = qw.z();
  for (size_t j = 0; j < joints_.size(); ++j) {
    const JointDofs& d = joints_[j];
    if (d.count == 0) continue;
    const Eigen::Quaterniond& r = posture.joint_rotations[j];
    double* out = qpos + d.qpos_adr;
    // Without a hint, the angles nearest to the middle of the joint's range: a constant
    // 180-degree rotation then lands inside [-190, 60], not at +180 outside it.
    if (d.type == DofType::kHinge3) {
      const Eigen::Vector3d centre(0.5 * (d.lower[0] + d.upper[0]), 0.5 * (d.lower[1] + d.upper[1]), 0.5 * (d.lower[2] + d.upper[2]));
      const Eigen::Vector3d a = model::QuaternionToEulerNear(
          r, d.order, hint ? Eigen::Vector3d(hint[d.qpos_adr], hint[d.qpos_adr + 1], hint[d.qpos_adr + 2]) : centre);
      out[0] = a[0];
      out[1] = a[1];
      out[2] = a[2];
    } else if (d.type == DofType::kHinge) {
      const Eigen::Quaterniond rn = r.normalized();
      double angle = 2.0 * std::atan2(rn.vec().dot(d.axis_file), rn.w());
      angle = WrapNear(angle, hint ? hint[d.qpos_adr] : 0.5 * (d.lower[0] + d.upper[0]));
      out[0] = angle;
    } else if (d.type == DofType::kBall) {
      Eigen::Quaterniond qb = (q_WF_ * r * q_WF_.conjugate()).normalized();
      if (hint && (qb.w() * hint[d.qpos_adr] + qb.x() * hint[d.qpos_adr + 1] + qb.y() * hint[d.qpos_adr + 2] + qb.z() * hint[d.qpos_adr + 3]) < 0) {
        qb.coeffs() = -qb.coeffs();
      }
      out[0] = qb.w();
      out[1] = qb.x();
      out[2] = qb.y();
      out[3] = qb.z();
    }
  }
}

void CompiledModel::QposToPosture(const double* qpos, const model::Posture& reference, model::Posture* out) const {
  *out = reference;
  const Eigen::Vector3d pw(qpos[0], qpos[1], qpos[2]);
  const Eigen::Quaterniond qw(qpos[3], qpos[4], qpos[5], qpos[6]);
  const Eigen::Vector3d p = R_WF_.transpose() * (pw - Eigen::Vector3d(0, 0, ground_shift_)) / scale_;
  const Eigen::Quaterniond q = (q_WF_.conjugate() * qw.normalized() * q_WF_).normalized();
  if (sim_root_ == 0) {
    out->root_position = p;
    out->root_orientation = q;
  } else {
    // Parent of the simulated root, from the reference (still or moving: the frames above the body).
    const int nj = skeleton_.num_joints();
    if (static_cast<int>(out->joint_translations.size()) != nj) {
      out->joint_translations.resize(nj);
      for (int j = 0; j < nj; ++j) out->joint_translations[j] = skeleton_.joints()[j].parent_attachment;
    }
    Eigen::Vector3d pp = reference.root_position;
    Eigen::Quaterniond qp = reference.root_orientation;
    for (size_t k = 0; k + 1 < root_chain_.size(); ++k) {  // all but the simulated root itself
      pp = pp + qp * out->joint_translations[root_chain_[k] - 1];
      qp = qp * reference.joint_rotations[root_chain_[k] - 1];
    }
    const int j = sim_root_ - 1;
    out->joint_translations[j] = qp.conjugate() * (p - pp);
    out->joint_rotations[j] = (qp.conjugate() * q).normalized();
  }
  for (size_t j = 0; j < joints_.size(); ++j) {
    const JointDofs& d = joints_[j];
    if (segments_[j + 1].body < 0 || static_cast<int>(j) + 1 == sim_root_) continue;
    const double* in = qpos + d.qpos_adr;
    switch (d.type) {
      case DofType::kHinge3: out->joint_rotations[j] = model::EulerToQuaternion(Eigen::Vector3d(in[0], in[1], in[2]), d.order); break;
      case DofType::kHinge: out->joint_rotations[j] = Eigen::Quaterniond(Eigen::AngleAxisd(in[0], d.axis_file)); break;
      case DofType::kBall:
        out->joint_rotations[j] = (q_WF_.conjugate() * Eigen::Quaterniond(in[0], in[1], in[2], in[3]).normalized() * q_WF_).normalized();
        break;
      case DofType::kFixed:
        if (!d.point) out->joint_rotations[j] = d.welded;
        break;
    }
  }
}

namespace {

// Supports the motion stood on above the floor. A foot or toe geom stands still at a frame when,
// over +-kStillWindow around it, its lowest point moves less than kStillRise vertically and its
// centre less than kStillSlide horizontally; it stands on a support when it is then also within
// kSupportTolerance of the body's lowest point and at least kSupportMin above the floor (the
// whole body is off the floor while a foot stays still: something carries it). The support's
// top in each cell the geom covers is the lowest such height, and never above the lowest point
// any colliding geom reached over that cell in any frame (a swing foot or a hand passing lower
// means the support is not there, or lower). The apex of a jump is not still (it drops 5 cm
// within 0.1 s); a raised foot held still is not the body's lowest point.
constexpr double kStillWindow = 0.1, kStillRise = 0.015, kStillSlide = 0.03;
// Still frames a foot's stance posture is chosen from (see Compile), at least.
constexpr size_t kStanceMinFrames = 5;
// Seconds a foot must stand still for its sole's hover to be measured (SoleHover), at least.
constexpr double kSoleMinStanding = 0.2;
constexpr double kSupportTolerance = 0.02, kSupportMin = 0.10, kSupportMargin = 0.10, kSupportMergeTolerance = 0.01;
// Handholds (InferHandholds): a hand's centre stays within kHoldSlide (m) sideways and kHoldRise
// up or down for kHoldMinSeconds or more while the centre of mass moves kHoldBodyMove (m) or
// more; a geom sinking more than kHoldSink (m) into the slab in some frame rules its cell out.
constexpr double kHoldSlide = 0.05, kHoldRise = 0.03, kHoldMinSeconds = 0.5, kHoldBodyMove = 0.08, kHoldSink = 0.005;
// A hand held lower than this (m) above the floor rests on the floor (mocap hands hover, as feet do).
constexpr double kHoldMinHeight = 0.3;
// A handhold is there this long (s) before and after its hold (a hand reaching for it lands on it).
constexpr double kHoldMargin = 0.1;
// A hand that lets go of a hold and takes hold again where its cells overlap within this long (s,
// from the one's end to the other's start, margins included) held on in between (InferHandholds).
constexpr double kHoldBridge = 1.0;
// Where a handhold is parked while no hand holds it (world m, far below the floor).
constexpr double kHoldParked = -100.0;

// A still window of +-`seconds` in sampled frames (at least one).
int StillWindow(const MotionSamples& ms, double seconds) { return std::max(1, static_cast<int>(std::lround(seconds / ms.frame_dt))); }

}  // namespace

MotionSamples SampleMotion(const CompiledModel& c, const model::Motion& motion) {
  const mjModel* m = c.model();
  MotionSamples ms;
  const int n_frames = motion.num_frames();
  const int stride = std::max(1, n_frames / 6000);
  const int n = (n_frames + stride - 1) / stride;
  ms.stride = stride;
  ms.frame_dt = stride * motion.frame_time;
  ms.still_window = StillWindow(ms, kStillWindow);
  for (int g = 0; g < m->ngeom; ++g) {
    if (!IsBodyGeom(m, g)) continue;
    ms.colliding.push_back(g);
    bool foot = false, hand = false;
    for (const SegmentInfo& seg : c.segments()) {
      if (seg.body != m->geom_bodyid[g]) continue;
      foot |= seg.role == Role::kFoot || seg.role == Role::kToe;
      hand |= seg.role == Role::kHand;
    }
    ms.foot.push_back(foot);
    ms.hand.push_back(hand);
    ms.body.push_back(m->geom_bodyid[g]);
  }
  ms.frames.assign(n, std::vector<GeomSample>(ms.colliding.size()));
  ms.body_low.assign(n, INFINITY);
  ms.com.assign(n, Eigen::Vector2d::Zero());
  MjDataPtr data(mj_makeData(m));
  std::vector<double> qpos(m->nq);
  for (int i = 0; i < n; ++i) {
    c.PostureToQpos(motion.frames[static_cast<size_t>(i) * stride], i == 0 ? nullptr : qpos.data(), qpos.data());
    std::copy(qpos.begin(), qpos.end(), data->qpos);
    mj_kinematics(m, data.get());
    mj_comPos(m, data.get());
    ms.com[i] = Eigen::Vector2d(data->subtree_com[0], data->subtree_com[1]);
    for (size_t k = 0; k < ms.colliding.size(); ++k) {
      const int g = ms.colliding[k];
      const double* xm = data->geom_xmat + 9 * g;
      const double* sz = m->geom_size + 3 * g;
      double ex = sz[0], ey = sz[0];
      if (m->geom_type[g] == mjGEOM_CAPSULE) {
        ex = std::abs(xm[2]) * sz[1] + sz[0];
        ey = std::abs(xm[5]) * sz[1] + sz[0];
      } else if (m->geom_type[g] == mjGEOM_BOX) {
        ex = std::abs(xm[0]) * sz[0] + std::abs(xm[1]) * sz[1] + std::abs(xm[2]) * sz[2];
        ey = std::abs(xm[3]) * sz[0] + std::abs(xm[4]) * sz[1] + std::abs(xm[5]) * sz[2];
      }
      ms.frames[i][k] = {GeomLowestPoint(m, data.get(), g), data->geom_xpos[3 * g], data->geom_xpos[3 * g + 1], ex, ey, data->geom_xpos[3 * g + 2]};
      ms.body_low[i] = std::min(ms.body_low[i], ms.frames[i][k].low);
    }
  }
  return ms;
}

namespace {

// Whether foot geom k stands at sampled frame i: still over +-still_window (see kStillWindow)
// and within kSupportTolerance of the body's lowest point.
// Whether geom k is still at sampled frame i over +-w sampled frames: its lowest point rises or
// sinks less than kStillRise and its centre slides less than kStillSlide.
bool StillAt(const MotionSamples& ms, int i, size_t k, int w) {
  if (i < w || i + w >= static_cast<int>(ms.frames.size())) return false;
  const GeomSample& s = ms.frames[i][k];
  for (int j = i - w; j <= i + w; ++j) {
    const GeomSample& o = ms.frames[j][k];
    if (std::abs(o.low - s.low) >= kStillRise || std::hypot(o.x - s.x, o.y - s.y) >= kStillSlide) return false;
  }
  return true;
}

bool StandsAt(const MotionSamples& ms, int i, size_t k) {
  return ms.foot[k] && i >= 0 && i < static_cast<int>(ms.frames.size()) && ms.frames[i][k].low <= ms.body_low[i] + kSupportTolerance &&
         StillAt(ms, i, k, ms.still_window);
}

// How far the sole of the foot on `body` hovers above the floor where the frames stand on it (m):
// the first quartile (a foot held raised and still for a while does not count) of its lowest
// point over the sampled frames where the body's first colliding geom is still (StillAt's
// kStillRise and kStillSlide over +-kStillWindow, or the shorter windows a run's stances need,
// until it stands for kSoleMinStanding s) below kSupportMin (higher, it stands on a support) and
// the centre of mass is not over another foot on the floor (a foot held up); frames on a moving
// belt (`belt_frames`, may be null) left out. NaN when the foot never stands that long. Unlike
// StandsAt, the foot need not be the body's lowest point: a foot that hovers while the other
// stands lower is the case it measures.
double SoleHover(const MotionSamples& ms, const mjModel* m, int body, const std::vector<char>* belt_frames) {
  size_t k = 0;
  while (k < ms.colliding.size() && m->geom_bodyid[ms.colliding[k]] != body) ++k;
  if (k == ms.colliding.size()) return NAN;
  const int n = static_cast<int>(ms.frames.size());
  for (const double window : {kStillWindow, kStillWindow / 2, kStillWindow / 4}) {
    const int w = StillWindow(ms, window);
    std::vector<double> heights;
    for (int i = w; i + w < n; ++i) {
      if (belt_frames && (*belt_frames)[static_cast<size_t>(i) * ms.stride]) continue;
      const GeomSample& g = ms.frames[i][k];
      if (g.low >= kSupportMin) continue;
      bool still = StillAt(ms, i, k, w);
      // Not while the centre of mass stands over another foot that stands on the floor: the
      // pose then balances on that foot, and this one is held up (a hop's free foot).
      for (size_t o = 0; o < ms.colliding.size() && still; ++o) {
        const GeomSample& s = ms.frames[i][o];
        if (o == k || !ms.foot[o] || m->geom_bodyid[ms.colliding[o]] == body || s.low > ms.body_low[i] + kSupportTolerance) continue;
        still = std::abs(ms.com[i].x() - s.x) > s.ex || std::abs(ms.com[i].y() - s.y) > s.ey;
      }
      if (still) heights.push_back(g.low);
    }
    if (heights.size() * ms.frame_dt < kSoleMinStanding) continue;
    const size_t q = heights.size() / 4;
    std::nth_element(heights.begin(), heights.begin() + q, heights.end());
    return heights[q];
  }
  return NAN;
}

}  // namespace

double FloorFromStances(std::vector<double> heights, int frames) {
  if (heights.empty() || heights.size() < kFloorMinStanding * frames) return NAN;
  std::sort(heights.begin(), heights.end());
  const double low = heights[heights.size() / 20];
  const auto band = std::upper_bound(heights.begin(), heights.end(), low + kFloorBand);
  const auto first = heights.begin() + heights.size() / 20;
  return first[(band - first - 1) / 2];
}

namespace {

// Per sampled frame where a foot stands (StandsAt), the lowest standing foot's lowest point;
// frames on a moving belt (`belt_frames`, may be null) are left out: the belt may be raised.
std::vector<double> StandingHeights(const MotionSamples& ms, const std::vector<char>* belt_frames) {
  std::vector<double> out;
  for (int i = 0; i < static_cast<int>(ms.frames.size()); ++i) {
    if (belt_frames && (*belt_frames)[static_cast<size_t>(i) * ms.stride]) continue;
    double h = INFINITY;
    for (size_t k = 0; k < ms.colliding.size(); ++k) {
      if (StandsAt(ms, i, k)) h = std::min(h, ms.frames[i][k].low);
    }
    if (std::isfinite(h)) out.push_back(h);
  }
  return out;
}

// The support cells a sampled geom covers: x0, x1, y0, y1 (inclusive).
std::array<int64_t, 4> CellRange(const GeomSample& s) {
  return {SupportCellIndex(s.x - s.ex), SupportCellIndex(s.x + s.ex), SupportCellIndex(s.y - s.ey), SupportCellIndex(s.y + s.ey)};
}

// Calls f with the key of each cell a sampled geom covers.
void ForEachCell(const GeomSample& s, const std::function<void(int64_t)>& f) {
  const auto r = CellRange(s);
  for (int64_t ix = r[0]; ix <= r[1]; ++ix) {
    for (int64_t iy = r[2]; iy <= r[3]; ++iy) f(SupportKey(ix, iy));
  }
}

// InferSupports on samples of a motion of `motion_frames` frames.
std::unordered_map<int64_t, double> InferSupportsFrom(const MotionSamples& ms, size_t motion_frames, const std::vector<char>* belt_frames) {
  const int n = static_cast<int>(ms.frames.size());
  // On a belt (taken off it), the foot in ground contact stands.
  std::vector<int> belt_contact(n, -1);
  if (belt_frames && belt_frames->size() == motion_frames) {
    const std::vector<int> contact = GroundContacts(ms, kBeltWindow);
    for (int i = 0; i < n; ++i) {
      if ((*belt_frames)[static_cast<size_t>(i) * ms.stride]) belt_contact[i] = contact[i];
    }
  }
  using Sample = GeomSample;
  std::unordered_map<int64_t, double> stand;
  for (size_t k = 0; k < ms.colliding.size(); ++k) {
    for (int i = 0; i < n; ++i) {
      const Sample& s = ms.frames[i][k];
      if (s.low < kSupportMin || (belt_contact[i] != static_cast<int>(k) && !StandsAt(ms, i, k))) continue;
      ForEachCell(s, [&](int64_t key) {
        auto [it, fresh] = stand.emplace(key, s.low);
        if (!fresh) it->second = std::min(it->second, s.low);
      });
    }
  }
  if (stand.empty()) return {};
  // The lowest point any colliding geom reached over each cell, in any frame.
  std::unordered_map<int64_t, double> reached;
  for (int i = 0; i < n; ++i) {
    for (const Sample& s : ms.frames[i]) {
      ForEachCell(s, [&](int64_t key) {
        auto [it, fresh] = reached.emplace(key, s.low);
        if (!fresh) it->second = std::min(it->second, s.low);
      });
    }
  }
  auto reached_at = [&](int64_t key) {
    const auto it = reached.find(key);
    return it == reached.end() ? INFINITY : it->second;
  };
  // The footprints show where the feet stood, not where the support ends: each support cell
  // reaches kSupportMargin further at its height, where nothing passed lower.
  std::unordered_map<int64_t, double> own, out;
  for (const auto& [key, stood] : stand) {
    const double top = std::min(stood, reached_at(key));
    if (top >= kSupportMin) own.emplace(key, top);
  }
  const int64_t r = static_cast<int64_t>(std::lround(kSupportMargin / kSupportCell));
  for (const auto& [key, top] : own) {
    const auto [ix, iy] = SupportCellOfKey(key);
    for (int64_t dx = -r; dx <= r; ++dx) {
      for (int64_t dy = -r; dy <= r; ++dy) {
        const int64_t k = SupportKey(ix + dx, iy + dy);
        if (own.count(k)) continue;
        const double h = std::min(top, reached_at(k));
        if (h < kSupportMin) continue;
        auto [it, fresh] = out.emplace(k, h);
        if (!fresh) it->second = std::max(it->second, h);
      }
    }
  }
  out.insert(own.begin(), own.end());
  return out;
}

}  // namespace

std::unordered_map<int64_t, double> InferSupports(const CompiledModel& c, const model::Motion& motion, const std::vector<char>* belt_frames) {
  return InferSupportsFrom(SampleMotion(c, motion), motion.frames.size(), belt_frames);
}

std::vector<Handhold> InferHandholds(const MotionSamples& ms) {
  const int n = static_cast<int>(ms.frames.size());
  const int min_frames = std::max(2, static_cast<int>(std::lround(kHoldMinSeconds / ms.frame_dt)));
  // The holds: per hand geom, runs of frames over which its centre stays within kHoldSlide
  // sideways and kHoldRise up or down of where the run began (a gripping hand's wrist turns), for
  // kHoldMinSeconds or more, kHoldMinHeight or more above the floor, while the centre of mass
  // moves kHoldBodyMove or more: the hand stays put in the world while the body moves on it.
  // Each covers the cells under the hand, at the lowest point the hand reaches, from kHoldMargin
  // before the run to kHoldMargin after it.
  const int margin = static_cast<int>(std::lround(kHoldMargin / ms.frame_dt));
  std::vector<Handhold> holds;
  std::vector<std::array<int, 2>> spans;  // sampled frames each hold is there
  std::vector<size_t> holder;              // each hold's hand geom (an index into ms.colliding)
  for (size_t k = 0; k < ms.colliding.size(); ++k) {
    if (!ms.hand[k]) continue;
    for (int i = 0; i < n;) {
      const GeomSample& a = ms.frames[i][k];
      int j = i + 1;
      double low = a.low, moved = 0;
      for (; j < n; ++j) {
        const GeomSample& b = ms.frames[j][k];
        if (std::hypot(b.x - a.x, b.y - a.y) > kHoldSlide || std::abs(b.z - a.z) > kHoldRise) break;
        low = std::min(low, b.low);
        moved = std::max(moved, (ms.com[j] - ms.com[i]).norm());
      }
      if (j - i < min_frames || moved < kHoldBodyMove || low < kHoldMinHeight) {
        ++i;
        continue;
      }
      Handhold h;
      h.body = ms.body[k];
      for (int f = i; f < j; ++f) {
        ForEachCell(ms.frames[f][k], [&](int64_t key) { h.cells.emplace(key, low); });
      }
      spans.push_back({std::max(0, i - margin), std::min(n - 1, j - 1 + margin)});
      holder.push_back(k);
      h.t0 = spans.back()[0] * ms.frame_dt;
      h.t1 = spans.back()[1] * ms.frame_dt;
      holds.push_back(std::move(h));
      i = j;
    }
  }
  // A hand that takes hold again where it held (their cells overlap) soon after letting go held on
  // in between: its grip changed, and so did the hand's height over the hold. louise's right hand
  // rests on the treadmill's rail at 0.96 m until 7.91 s and holds it at 1.04 m from 8.67 s; in
  // between it rises 8 cm while her weight is on it (her centre of mass 15 cm to that side of the
  // line through her stance foot and other hand). The later hold is there from the earlier one's
  // end, its top going from the earlier one's to its own.
  for (size_t b = 0; b < holds.size(); ++b) {
    for (size_t a = b; a-- > 0;) {
      if (holder[a] != holder[b] || spans[a][1] >= spans[b][0]) continue;
      if ((spans[b][0] - spans[a][1]) * ms.frame_dt > kHoldBridge) break;
      const bool overlap = std::any_of(holds[b].cells.begin(), holds[b].cells.end(), [&](const auto& cell) { return holds[a].cells.count(cell.first) > 0; });
      if (!overlap) continue;
      holds[b].rise = holds[a].cells.begin()->second - holds[b].cells.begin()->second;
      holds[b].rise_end = holds[b].t0;
      spans[b][0] = spans[a][1];
      holds[b].t0 = spans[b][0] * ms.frame_dt;
      break;
    }
  }
  // A cell any other colliding geom sinks into (more than kHoldSink below its top, above its
  // bottom) while the hold is there has no handhold: something passes through where the hold
  // would be. The holding hand itself does not count: where it dips under the top in the margin
  // before or after its hold (reaching for it, letting go), the slab only holds it up a little.
  for (size_t h = 0; h < holds.size(); ++h) {
    for (auto it = holds[h].cells.begin(); it != holds[h].cells.end();) {
      const auto [cx, cy] = SupportCellOfKey(it->first);
      bool clear = true;
      for (int i = spans[h][0]; i <= spans[h][1] && clear; ++i) {
        const double top = it->second + holds[h].TopOffset(i * ms.frame_dt);
        for (size_t g = 0; g < ms.frames[i].size(); ++g) {
          if (g == holder[h]) continue;
          const GeomSample& s = ms.frames[i][g];
          const auto r = CellRange(s);
          if (cx < r[0] || cx > r[1] || cy < r[2] || cy > r[3]) continue;
          const double high = 2 * s.z - s.low;
          if (s.low < top - kHoldSink && high > top - kHandholdThickness) {
            clear = false;
            break;
          }
        }
      }
      it = clear ? std::next(it) : holds[h].cells.erase(it);
    }
  }
  std::erase_if(holds, [](const Handhold& h) { return h.cells.empty(); });
  return holds;
}

int CompiledModel::num_handhold_cells() const {
  int n = 0;
  for (const Handhold& h : handholds_) n += static_cast<int>(h.cells.size());
  return n;
}

void CompiledModel::PlaceHandholds(mjData* d, double t) const {
  const Eigen::Vector2d shift = handholds_.empty() ? Eigen::Vector2d::Zero() : ShiftAt(hold_shift_, hold_shift_dt_, t);
  for (int a = num_joint_actuators_; a < model_->nu; ++a) d->ctrl[a] = 0;
  for (const Handhold& h : handholds_) {
    double* p = d->mocap_pos + 3 * h.mocap;
    const bool there = t >= h.t0 && t <= h.t1;
    p[0] = there ? shift.x() : 0.0;
    p[1] = there ? shift.y() : 0.0;
    p[2] = there ? h.TopOffset(t) : kHoldParked;
    if (there && h.grip >= 0) d->ctrl[h.grip] = 1;
  }
}

namespace {

// A contact geom's condim and friction attributes: sliding friction, and twisting friction where
// character.torsional_friction is set (condim 4; else condim 3, MuJoCo's default torsion unused).
std::string ContactAttributes(const CharacterConfig& character) {
  const bool twist = character.torsional_friction > 0;
  return fmt::format("condim=\"{}\" friction=\"{:.9g} {:.9g} 0.0001\"", twist ? 4 : 3, character.friction,
                     twist ? character.torsional_friction : 0.005);
}

// Cells of about the same height (within kSupportMergeTolerance) merge into rectangles, one box
// each at the lowest of their tops, the cells' heights lowered to it: a foot on 9 cell boxes had 9
// box-box collisions and their contact points (louise's assisted run was 3x slower), on one
// merged box it has one. Greedy, in cell order: the same MJCF every time. Appends the boxes' MJCF
// to *xml (each with the `contact` attributes) and returns their count.
int MergeSupportBoxes(std::unordered_map<int64_t, double>* supports, const std::string& contact, std::string* xml, const char* name = "support",
                      double thickness = 0) {
  std::map<std::pair<int64_t, int64_t>, double> cells;
  for (const auto& [key, top] : *supports) cells.emplace(SupportCellOfKey(key), top);
  std::set<std::pair<int64_t, int64_t>> taken;
  auto fits = [&](int64_t ix, int64_t iy, double h0) {
    const auto it = cells.find({ix, iy});
    return it != cells.end() && !taken.count({ix, iy}) && std::abs(it->second - h0) <= kSupportMergeTolerance;
  };
  int boxes = 0;
  for (const auto& [cell, h0] : cells) {
    if (taken.count(cell)) continue;
    const auto [x0, y0] = cell;
    int64_t y1 = y0;
    while (fits(x0, y1 + 1, h0)) ++y1;
    int64_t x1 = x0;
    for (bool row = true; row;) {
      for (int64_t y = y0; y <= y1 && row; ++y) row = fits(x1 + 1, y, h0);
      if (row) ++x1;
    }
    double top = INFINITY;
    for (int64_t x = x0; x <= x1; ++x) {
      for (int64_t y = y0; y <= y1; ++y) {
        taken.insert({x, y});
        top = std::min(top, cells.at({x, y}));
      }
    }
    for (int64_t x = x0; x <= x1; ++x) {
      for (int64_t y = y0; y <= y1; ++y) (*supports)[SupportKey(x, y)] = top;
    }
    // A support stands on the floor; a handhold is a slab `thickness` thick.
    const double half_z = thickness > 0 ? 0.5 * thickness : 0.5 * top;
    fmt::format_to(std::back_inserter(*xml),
                   "    <geom name=\"{}_{}_{}\" type=\"box\" pos=\"{:.9g} {:.9g} {:.9g}\" size=\"{:.9g} {:.9g} {:.9g}\" contype=\"1\" conaffinity=\"1\" "
                   "{} rgba=\"0.45 0.5 0.55 1\"/>\n",
                   name, x0, y0, 0.5 * (x0 + x1 + 1) * kSupportCell, 0.5 * (y0 + y1 + 1) * kSupportCell, top - half_z, 0.5 * (x1 - x0 + 1) * kSupportCell,
                   0.5 * (y1 - y0 + 1) * kSupportCell, half_z, contact);
    ++boxes;
  }
  return boxes;
}

}  // namespace

double CompiledModel::SupportHeight(double x, double y) const {
  if (supports_.empty()) return 0.0;
  const auto it = supports_.find(SupportKey(SupportCellIndex(x), SupportCellIndex(y)));
  return it == supports_.end() ? 0.0 : it->second;
}

double CompiledModel::GeomHeightAboveSupport(const mjData* d, int g) const {
  const double low = GeomLowestPoint(model_.get(), d, g);
  const double above = low - SupportHeight(d->geom_xpos[3 * g], d->geom_xpos[3 * g + 1]);
  // A hand over a handhold that is there (PlaceHandholds), not sunk through it: its height above
  // the hold.
  double height = above;
  if (!handholds_.empty() && g < static_cast<int>(hand_geom_.size()) && hand_geom_[g]) {
    for (const Handhold& h : handholds_) {
      const double* p = d->mocap_pos + 3 * h.mocap;
      if (p[2] == kHoldParked) continue;
      const auto it = h.cells.find(SupportKey(SupportCellIndex(d->geom_xpos[3 * g] - p[0]), SupportCellIndex(d->geom_xpos[3 * g + 1] - p[1])));
      if (it != h.cells.end() && low >= it->second + p[2] - kHandholdThickness) height = std::min(height, low - it->second - p[2]);
    }
  }
  return height;
}

CompiledModel Compile(const model::Skeleton& skeleton, const model::Units& units, const CharacterConfig& character,
                      const PhysicsOptions& physics, const model::Motion* motion, const std::vector<char>* belt_frames,
                      const std::vector<Eigen::Vector2d>* belt_shift) {
  if (belt_frames && (!motion || belt_frames->size() != motion->frames.size())) belt_frames = nullptr;  // not this motion's
  // The stance floor and the soles leave out the frames on a moving belt (a treadmill's deck may be
  // raised), but for a belt under every frame (an in-place loop): that belt is the floor. Without
  // them the floor fell back to the lowest point, 8 cm under eugene-hanada's loops' stance feet.
  const std::vector<char>* off_floor =
      belt_frames && std::all_of(belt_frames->begin(), belt_frames->end(), [](char moving) { return moving != 0; }) ? nullptr : belt_frames;
  CompiledModel c;
  c.skeleton_ = skeleton;
  const int ns = skeleton.num_segments();
  const int nj = skeleton.num_joints();
  c.R_WF_ = FileToWorld(units.up_axis);
  c.q_WF_ = Eigen::Quaterniond(c.R_WF_);
  const bool has_frames = motion && !motion->frames.empty();

  // Reference (standing) posture: the first frame, else the rest pose at the root offset.
  model::Posture ref = has_frames ? motion->frames.front() : model::Posture::Rest(nj);
  if (!has_frames) ref.root_position = skeleton.root_offset();
  model::SkeletonPose ref_pose;
  model::ForwardKinematics(skeleton, ref, &ref_pose);

  // Scale: file units to metres, times the character's height scale.
  c.scale_ = units.metres_per_unit * character.height_scale;
  const double height_m = std::max(0.3, units.height * c.scale_);
  const double size_scale = height_m / 1.75;

  // A file root that is a frame, not a body (one child, whose translation channels move): simulate
  // from that child (Bandai-style "joint_Root" ground frames). The root may stand still (the
  // Bandai walks: the hips carry the whole path) or carry the path itself (the Bandai runs, whose
  // hips bounce and sway in it): either way the body starts at the child, and the frames above
  // it are composed into its reference.
  c.sim_root_ = 0;
  if (has_frames) {
    while (true) {
      const model::Segment& s = skeleton.segments()[c.sim_root_];
      if (s.child_joints.size() != 1) break;
      const model::Posture& f0 = motion->frames.front();
      bool root_static = true, child_moves = false;
      const int cj = s.child_joints[0].value();
      for (const model::Posture& f : motion->frames) {
        if (c.sim_root_ == 0) {
          root_static &= (f.root_position - f0.root_position).norm() < 1e-9 && model::AngleBetween(f.root_orientation, f0.root_orientation) < 1e-9;
        } else {
          const int j = c.sim_root_ - 1;
          root_static &= model::AngleBetween(f.joint_rotations[j], f0.joint_rotations[j]) < 1e-9 &&
                         (f.joint_translations.empty() || (f.joint_translations[j] - f0.joint_translations[j]).norm() < 1e-9);
        }
        if (!f.joint_translations.empty()) child_moves |= (f.joint_translations[cj] - f0.joint_translations[cj]).norm() > 1e-6;
      }
      // A moving root is a frame only where its child is far from it (a quarter of the standing
      // height or more: the Bandai runs' hips are 0.94 m above their ground frame), not a pelvis
      // whose one child is a spine a few centimetres up.
      const bool far_child = !f0.joint_translations.empty() && f0.joint_translations[cj].norm() > 0.25 * units.height;
      if (!child_moves || !(root_static || far_child)) break;
      c.sim_root_ = skeleton.joints()[cj].child.value();
    }
  }
  for (int s = c.sim_root_; s != 0; s = skeleton.parent_of(model::SegmentIndex(s)).value()) c.root_chain_.push_back(s);
  std::reverse(c.root_chain_.begin(), c.root_chain_.end());
  std::vector<bool> simulated(ns, false);
  simulated[c.sim_root_] = true;
  for (int s = c.sim_root_ + 1; s < ns; ++s) {
    const int p = skeleton.parent_of(model::SegmentIndex(s)).value();
    simulated[s] = simulated[p];
  }

  // Roles and sides: from names, else from geometry, then the character's overrides.
  c.segments_.resize(ns);
  std::vector<bool> named(ns, false);
  for (int s = 0; s < ns; ++s) {
    if (const auto g = RoleFromName(skeleton.segments()[s].name)) {
      c.segments_[s].role = g->role;
      c.segments_[s].side = g->side;
      named[s] = true;
    } else {
      c.segments_[s].role = s == c.sim_root_ ? Role::kPelvis : Role::kOther;
    }
  }
  // Names of joints, not of segments (3ds Max's CMU export: LeftCollar -> LeftShoulder ->
  // LeftElbow; SMPL: L_Collar -> L_Shoulder, L_Ankle -> L_Foot, L_Wrist -> L_Hand): a segment
  // named for the same part as its parent on its side is the next part down the limb. A
  // "shoulder" below a collar is the upper arm, a "foot" below an ankle the toe, a "hand" below a
  // wrist a finger. (Roles are decided from the parents' names, not the corrected roles: a third
  // "foot" would be a toe too.)
  std::vector<Role> by_name(ns);
  for (int s = 0; s < ns; ++s) by_name[s] = c.segments_[s].role;
  for (int s = 1; s < ns; ++s) {
    const int p = skeleton.parent_of(model::SegmentIndex(s)).value();
    SegmentInfo& info = c.segments_[s];
    if (!named[s] || !named[p] || c.segments_[p].side != info.side || by_name[p] != by_name[s]) continue;
    if (info.role == Role::kClavicle) info.role = Role::kUpperArm;
    else if (info.role == Role::kFoot) info.role = Role::kToe;
    else if (info.role == Role::kHand) info.role = Role::kFinger;
  }
  // A trunk whose segments' names all read as one part: SMPL's Spine1, Spine2, Spine3 (every
  // "spineN" reads as the chest) or Unreal's spine_01, spine_02, spine_03 (all spine). Then the
  // lowest above the pelvis is the spine and the ones above it the chest.
  for (const Role all : {Role::kChest, Role::kSpine}) {
    const Role other = all == Role::kChest ? Role::kSpine : Role::kChest;
    if (std::any_of(c.segments_.begin(), c.segments_.end(), [&](const SegmentInfo& i) { return i.role == other; })) continue;
    for (int s = 1; s < ns; ++s) {
      const int p = skeleton.parent_of(model::SegmentIndex(s)).value();
      if (!named[s] || c.segments_[s].role != all || c.segments_[p].role != Role::kPelvis) continue;
      // The chain of `all` segments up from s (the first child of each that is one too).
      std::vector<int> chain{s};
      for (bool more = true; more;) {
        more = false;
        for (model::JointIndex cj : skeleton.segments()[chain.back()].child_joints) {
          const int k = skeleton.joint(cj).child.value();
          if (named[k] && c.segments_[k].role == all) {
            chain.push_back(k);
            more = true;
            break;
          }
        }
      }
      if (chain.size() < 2) continue;
      for (size_t i = 0; i < chain.size(); ++i) c.segments_[chain[i]].role = i == 0 ? Role::kSpine : Role::kChest;
    }
  }
  std::vector<bool> attached;
  GuessRolesFromGeometry(skeleton, ref_pose, c.R_WF_, c.sim_root_, simulated, named, &c.segments_, &attached);
  for (int s = 0; s < ns; ++s) {
    SegmentInfo& info = c.segments_[s];
    const std::string& name = skeleton.segments()[s].name;
    for (const JointOverride& o : character.joints) {
      if (o.role && GlobMatch(o.pattern, name)) info.role = *o.role;
    }
    if (s == c.sim_root_ && info.role == Role::kOther) info.role = Role::kPelvis;
  }
  // Every override must name at least one joint.
  for (const JointOverride& o : character.joints) {
    bool any = false;
    std::vector<std::string> names;
    for (const auto& seg : skeleton.segments()) {
      any |= GlobMatch(o.pattern, seg.name);
      names.push_back(seg.name);
    }
    if (!any) {
      const std::string near = NearestName(o.pattern, names);
      throw InputError(character.source, o.line,
                       "character.joints: '" + o.pattern + "' names no joint of this skeleton" + (near.empty() ? "" : " (did you mean '" + near + "'?)"));
    }
  }

  // An end site farther than 0.3 standing heights from its joint (de Leva's longest segments, thigh
  // and shank, are 0.25) is a placeholder and spans nothing (a 1.6 m hand).
  auto plausible_end = [&](const Eigen::Vector3d& v_file) {
    const double len = c.scale_ * v_file.norm();
    return len > 1e-6 && len <= 0.3 * height_m;
  };
  // An end site of segment s, as plausible_end, but for a made-up toe tip: a leaf of a foot whose
  // end site repeats the leaf's own offset, which is how Blender writes the tail of a leaf bone it
  // gave its parent's length (eugene-hanada's rigs end Foot -> ToeBase -> Toe_End, and Toe_End's end
  // site lies another 6.7 cm on: the foot's box ran that far past the toes and dug its end into the
  // floor as the heel rose, 8 cm below the stance). Hands keep theirs (fair1's HandEnd leaves repeat
  // too; a hand stands on nothing).
  auto plausible_end_of = [&](int s, const Eigen::Vector3d& v_file) {
    if (!plausible_end(v_file)) return false;
    const model::Segment& seg = skeleton.segments()[s];
    const Role r = c.segments_[s].role;
    if (s == 0 || !seg.child_joints.empty() || (r != Role::kFoot && r != Role::kToe)) return true;
    const Eigen::Vector3d o = skeleton.joint(seg.parent_joint).parent_attachment;
    return (v_file - o).norm() > 1e-4 * o.norm();
  };
  // A leaf whose end sites all sit at its joint is a point: a helper, mesh or IK bone, or a toe or
  // finger tip joint. Unless it is a hand, foot or head (a body part that is often a leaf), it is
  // welded (its rotation moves nothing), has no geometry and no mass, and is written with the
  // reference's rotation.
  auto is_point = [&](int s) {
    const model::Segment& seg = skeleton.segments()[s];
    const Role r = c.segments_[s].role;
    return simulated[s] && s != c.sim_root_ && seg.child_joints.empty() && seg.mass <= 0 && r != Role::kHand && r != Role::kFoot &&
           r != Role::kHead && std::all_of(seg.end_sites.begin(), seg.end_sites.end(), [&](const model::EndSite& e) { return c.scale_ * e.offset.norm() <= 1e-6; });
  };

  // Joint DoFs, limits, strength.
  const double mass_scale = character.mass / 45.0;  // DeepMimic's humanoid weighs 45 kg
  c.joints_.resize(nj);
  for (int j = 0; j < nj; ++j) {
    const model::Joint& joint = skeleton.joints()[j];
    const int child = joint.child.value();
    JointDofs& d = c.joints_[j];
    const RoleParams& rp = character.role(c.segments_[child].role);
    DofType type = rp.dof;
    const JointOverride* ov_limits = nullptr;
    const JointOverride* ov_strength = nullptr;
    double damping = rp.damping, armature = rp.armature;
    bool dof_given = false;
    for (const JointOverride& o : character.joints) {
      if (!GlobMatch(o.pattern, joint.name)) continue;
      if (o.dof) {
        type = *o.dof;
        dof_given = true;
      }
      if (!o.limits_deg.empty()) ov_limits = &o;
      if (!o.strength.empty()) ov_strength = &o;
      if (o.damping) damping = *o.damping;
      if (o.armature) armature = *o.armature;
    }
    if (joint.dof == 0 || !simulated[child] || child == c.sim_root_) type = DofType::kFixed;
    if (!dof_given && (is_point(child) || attached[child])) {
      type = DofType::kFixed;
      d.point = true;
    }
    if (type != DofType::kFixed && !dof_given && character.still_joints == "rigid" && has_frames) {
      bool still = true;
      for (const model::Posture& f : motion->frames) {
        if (model::AngleBetween(f.joint_rotations[j], Eigen::Quaterniond::Identity()) > kStillAngle) {
          still = false;
          break;
        }
      }
      if (still) {
        type = DofType::kFixed;
        d.still = true;
      }
    }
    if (joint.dof == 1 && type != DofType::kFixed) type = DofType::kHinge;
    d.type = type;
    d.order = joint.euler_order;
    d.damping = damping;
    d.armature = armature;
    d.count = type == DofType::kFixed ? 0 : type == DofType::kHinge ? 1 : 3;
    // A welded joint holds the motion's mean rotation, not the rest pose's: a capture's fingers are
    // often curled throughout, and welded straight they would be centimetres off in the simulation
    // and in the written BVH (Compile.AWeldedJointHoldsTheMotionsMeanRotation). Toes stay at rest:
    // their geom (which does not collide) counts in the controller's stance rules, and bent to
    // their mean it made CMU 12_01 track worse on 4 of 5 seeds (0.045 against 0.038 m).
    if (type == DofType::kFixed && has_frames && !d.still && !d.point && simulated[child] && child != c.sim_root_ &&
        c.segments_[child].role != Role::kToe) {
      std::vector<Eigen::Quaterniond> rotations;
      rotations.reserve(motion->frames.size());
      for (const model::Posture& f : motion->frames) rotations.push_back(f.joint_rotations[j]);
      d.welded = model::MeanRotation(rotations);
    }
    // The axis the motion rotates this joint about most: the principal direction of its rotation
    // vectors (most of the motion at positive angles), and the rms of their parts off that axis;
    // without motion, the file's X axis (the usual lateral axis).
    auto principal_axis = [&]() {
      std::vector<Eigen::Vector3d> v;
      if (has_frames) {
        v.reserve(motion->frames.size());
        for (const model::Posture& f : motion->frames) v.push_back(model::QuaternionToRotationVector(f.joint_rotations[j]));
      }
      Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
      for (const Eigen::Vector3d& r : v) scatter += r * r.transpose();
      if (!(scatter.trace() > 1e-8)) {
        d.axis_file = Eigen::Vector3d::UnitX();
        d.off_axis_rms = 0;
        return;
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(scatter);
      d.axis_file = es.eigenvectors().col(2).normalized();
      double sum = 0;
      for (const Eigen::Vector3d& r : v) sum += r.dot(d.axis_file);
      if (sum < 0) d.axis_file = -d.axis_file;
      // The scatter's two smaller eigenvalues are the squared off-axis parts summed over the frames.
      d.off_axis_rms = std::sqrt(std::max(0.0, es.eigenvalues()[0] + es.eigenvalues()[1]) / v.size());
    };
    if (type == DofType::kHinge) {
      if (joint.dof == 1) {
        d.axis_file = joint.axis;
      } else {
        principal_axis();
      }
    }
    // The motion's own range per DoF (continuous Euler angles, twist for a hinge, rotation angle
    // for a ball), from at most 2000 evenly spread frames.
    std::array<double, 3> seen_lo{0, 0, 0}, seen_hi{0, 0, 0};
    auto observe = [&](DofType as) {
      seen_lo = {0, 0, 0};
      seen_hi = {0, 0, 0};
      if (!has_frames) return;
      const int n = motion->num_frames();
      const int stride = std::max(1, n / 2000);
      Eigen::Vector3d prev = Eigen::Vector3d::Zero();
      for (int f = 0; f < n; f += stride) {
        const Eigen::Quaterniond& q = motion->frames[f].joint_rotations[j];
        Eigen::Vector3d v = Eigen::Vector3d::Zero();
        if (as == DofType::kHinge3) {
          v = model::QuaternionToEulerNear(q, joint.euler_order, prev);
        } else if (as == DofType::kHinge) {
          const Eigen::Quaterniond qn = q.normalized();
          v[0] = WrapNear(2.0 * std::atan2(qn.vec().dot(d.axis_file), qn.w()), prev[0]);
        } else {
          v[0] = model::AngleBetween(q, Eigen::Quaterniond::Identity());
        }
        prev = v;
        for (int k = 0; k < 3; ++k) {
          seen_lo[k] = std::min(seen_lo[k], v[k]);
          seen_hi[k] = std::max(seen_hi[k], v[k]);
        }
      }
    };
    if (type == DofType::kHinge3 && !dof_given && has_frames) {
      // Near gimbal lock (middle angle beyond 75 degrees) three hinges cannot follow the motion:
      // such joints become ball joints unless the character names their DoF type.
      observe(DofType::kHinge3);
      if (std::max(-seen_lo[1], seen_hi[1]) > 75.0 * kDegToRad) {
        type = DofType::kBall;
        d.type = type;
        d.count = 3;
        d.auto_ball = true;
      }
    }
    if (type != DofType::kFixed) observe(type);
    if (type == DofType::kBall && has_frames) principal_axis();
    for (int k = 0; k < d.count; ++k) {
      // Limits: character override, then the skeleton's own, then the role's symmetric default,
      // widened to the motion's own range plus 10 degrees (limits the reference itself breaks
      // would make it impossible to track).
      double lo = -rp.limit_deg * kDegToRad, hi = rp.limit_deg * kDegToRad;
      const int skel_k = (type == DofType::kHinge) ? 0 : k;
      if (joint.dof == d.count && joint.limits[skel_k].is_limited()) {
        lo = joint.limits[skel_k].lower;
        hi = joint.limits[skel_k].upper;
      }
      if (ov_limits) {
        const auto& l = ov_limits->limits_deg[std::min<size_t>(k, ov_limits->limits_deg.size() - 1)];
        lo = l[0] * kDegToRad;
        hi = l[1] * kDegToRad;
      } else if (!(joint.dof == d.count && joint.limits[skel_k].is_limited())) {
        const int axis = type == DofType::kBall ? 0 : k;
        const double margin = 10.0 * kDegToRad;
        if (seen_lo[axis] - margin < lo || seen_hi[axis] + margin > hi) d.widened = true;
        lo = std::min(lo, seen_lo[axis] - margin);
        hi = std::max(hi, seen_hi[axis] + margin);
        if (character.motion_limits_deg > 0 && has_frames) {
          // Narrowed to the motion's own range plus character.motion_limits (the same for any
          // axis convention): a 3-DoF joint's role limits are generous, and a search that
          // corrects the targets drifts into rotations no body makes (a foot turned 80 degrees).
          const double near = character.motion_limits_deg * kDegToRad;
          if (type != DofType::kBall) lo = std::max(lo, seen_lo[axis] - near);
          hi = std::min(hi, seen_hi[axis] + near);
        }
        if (type == DofType::kBall) hi = std::min(hi, kPi);
      }
      d.lower[k] = lo;
      d.upper[k] = hi;
      double strength = rp.strength * mass_scale;
      if (joint.dof == d.count && joint.strength[skel_k] > 0) strength = joint.strength[skel_k];
      if (ov_strength) strength = ov_strength->strength[std::min<size_t>(k, ov_strength->strength.size() - 1)];
      d.strength[k] = strength * character.strength_scale;
    }
  }

  // Geometry, in each body's frame (metres). Body frames are world-aligned at rest, so a
  // segment-frame offset v becomes scale * R_WF * v.
  auto local = [&](const Eigen::Vector3d& v_file) -> Eigen::Vector3d { return c.scale_ * (c.R_WF_ * v_file); };
  std::vector<std::vector<Geom>> geoms(ns);
  const std::vector<int> end_site_base = EndSiteBase(skeleton);
  // Foot points in the world: the ankle, the descendant point farthest ahead (the toe tip) and the
  // lowest descendant point.
  struct FootPoints {
    Eigen::Vector3d ankle, tip;
    double lowest;
  };
  auto foot_points = [&](const model::SkeletonPose& pose, int s) {
    FootPoints f;
    f.ankle = c.ToWorld(pose.segment_positions[s]);
    f.tip = f.ankle;
    f.lowest = f.ankle.z();
    std::vector<int> stack = {s};
    while (!stack.empty()) {
      const int t = stack.back();
      stack.pop_back();
      auto visit = [&](const Eigen::Vector3d& p) {
        if ((p - f.ankle).head<2>().norm() > (f.tip - f.ankle).head<2>().norm()) f.tip = p;
        f.lowest = std::min(f.lowest, p.z());
      };
      if (t != s) visit(c.ToWorld(pose.segment_positions[t]));
      for (size_t e = 0; e < skeleton.segments()[t].end_sites.size(); ++e) {
        if (plausible_end_of(t, skeleton.segments()[t].end_sites[e].offset)) visit(c.ToWorld(pose.end_site_positions[end_site_base[t] + e]));
      }
      for (model::JointIndex cj : skeleton.segments()[t].child_joints) stack.push_back(skeleton.joint(cj).child.value());
    }
    return f;
  };
  // Each foot's stance posture: the frame where ankle and toe tip are lowest together (the foot
  // flat on the ground) when the foot is still there (its ankle and toe tip rise or sink less
  // than kStillRise and slide less than kStillSlide over +-kStillWindow / 4); else that frame of
  // the frames where it stands still (over +-kStillWindow, or the shorter windows a run's stances
  // need, until the feet stand in kStanceMinFrames) with its lowest point within kFloorBand of
  // the standing feet's 5th percentile (no raised foot held still, no platform); else that frame
  // of all frames; from at most 1000 evenly spread frames; the reference posture without frames.
  // Until the thirty-second session it was that frame of all frames: a toe dipping through the
  // floor at a landing won it, and CMU 01_01's left foot was boxed flat in a pose pitched 41
  // degrees (standing: 7), so it stood on the box's edge with its sole 8 cm below the right foot's. (The median pitch of the standing frames was tried: the
  // mocapbank walk's right foot stands at 23 degrees half the time and at 70 the other half.)
  std::vector<model::SkeletonPose> stance_pose(ns);
  {
    for (int s = 0; s < ns; ++s) {
      if (c.segments_[s].role == Role::kFoot) stance_pose[s] = ref_pose;
    }
    if (has_frames) {
      const int n = motion->num_frames();
      const int stride = std::max(1, n / 1000);
      std::vector<int> frames;
      for (int f = 0; f < n; f += stride) frames.push_back(f);
      const int nf = static_cast<int>(frames.size());
      std::vector<std::vector<FootPoints>> points(ns);
      model::SkeletonPose pose;
      for (int i = 0; i < nf; ++i) {
        model::ForwardKinematics(skeleton, motion->frames[frames[i]], &pose);
        for (int s = 0; s < ns; ++s) {
          if (c.segments_[s].role == Role::kFoot && simulated[s]) points[s].push_back(foot_points(pose, s));
        }
      }
      auto still = [&](const std::vector<FootPoints>& p, int i, int w) {
        if (i < w || i + w >= nf) return false;
        for (int j = i - w; j <= i + w; ++j) {
          for (const auto& [a, b] : {std::pair{p[j].ankle, p[i].ankle}, std::pair{p[j].tip, p[i].tip}}) {
            if (std::abs(a.z() - b.z()) >= kStillRise || (a - b).head<2>().norm() >= kStillSlide) return false;
          }
        }
        return true;
      };
      const double sampled_dt = stride * motion->frame_time;
      // Each foot's frame of all where ankle and toe tip are lowest together; it is the stance
      // when the foot is still there over the shortest window.
      std::vector<int> best(ns, -1), lowest_frame(ns, 0);
      const int shortest = std::max(1, static_cast<int>(std::lround(kStillWindow / 4 / sampled_dt)));
      for (int s = 0; s < ns; ++s) {
        if (points[s].empty()) continue;
        const std::vector<FootPoints>& p = points[s];
        for (int i = 1; i < nf; ++i) {
          if (p[i].ankle.z() + p[i].tip.z() < p[lowest_frame[s]].ankle.z() + p[lowest_frame[s]].tip.z()) lowest_frame[s] = i;
        }
        if (still(p, lowest_frame[s], shortest)) best[s] = lowest_frame[s];
      }
      for (const double window : {kStillWindow, kStillWindow / 2, kStillWindow / 4}) {
        const int w = std::max(1, static_cast<int>(std::lround(window / sampled_dt)));
        std::vector<std::vector<int>> still_frames(ns);
        std::vector<double> lows;
        for (int s = 0; s < ns; ++s) {
          for (int i = 0; i < static_cast<int>(points[s].size()); ++i) {
            if (!still(points[s], i, w)) continue;
            still_frames[s].push_back(i);
            lows.push_back(points[s][i].lowest);
          }
        }
        if (lows.size() < kStanceMinFrames) continue;
        std::nth_element(lows.begin(), lows.begin() + lows.size() / 20, lows.end());
        const double low = lows[lows.size() / 20];
        std::vector<int> chosen(ns, -1);
        for (int s = 0; s < ns; ++s) {
          if (best[s] >= 0) continue;
          for (int i : still_frames[s]) {
            const FootPoints& p = points[s][i];
            if (p.lowest <= low + kFloorBand && (chosen[s] < 0 || p.ankle.z() + p.tip.z() < points[s][chosen[s]].ankle.z() + points[s][chosen[s]].tip.z())) chosen[s] = i;
          }
          best[s] = chosen[s];
        }
        break;
      }
      for (int s = 0; s < ns; ++s) {
        if (!points[s].empty()) model::ForwardKinematics(skeleton, motion->frames[frames[best[s] >= 0 ? best[s] : lowest_frame[s]]], &stance_pose[s]);
      }
    }
  }
  // A parent with a moving child spans its chain, not its welded leaves, which can sit anywhere
  // (MotionBuilder's *_RIGMESH helpers: one 1.04 m out along a forearm).
  // Attachments (see GuessRolesFromGeometry) count as welded leaves.
  std::vector<bool> welded_leaf(ns, false);
  for (int s = 0; s < ns; ++s) {
    welded_leaf[s] = simulated[s] && s != c.sim_root_ &&
                     ((skeleton.segments()[s].child_joints.empty() && c.joints_[s - 1].type == DofType::kFixed) || attached[s]);
  }
  // An actuated toe below a foot, with length (its tip ahead of its joint in the foot's stance
  // posture): the foot's box ends at its joint and it is a colliding box of its own.
  auto hinged_toe = [&](int s) {
    if (c.segments_[s].role != Role::kToe || !simulated[s] || s == c.sim_root_ || c.joints_[s - 1].count == 0) return false;
    const int parent = skeleton.joint(skeleton.segments()[s].parent_joint).parent.value();
    if (c.segments_[parent].role != Role::kFoot || !simulated[parent]) return false;
    const FootPoints toe = foot_points(stance_pose[parent], s);
    return (toe.tip - toe.ankle).head<2>().norm() > 0.02 * size_scale;
  };
  // The first hinged toe below foot segment s, or -1.
  auto hinged_toe_of = [&](int s) {
    for (model::JointIndex cj : skeleton.segments()[s].child_joints) {
      const int child = skeleton.joint(cj).child.value();
      if (hinged_toe(child)) return child;
    }
    return -1;
  };
  for (int s = 0; s < ns; ++s) {
    if (!simulated[s] || (s != c.sim_root_ && c.joints_[s - 1].point)) continue;
    const model::Segment& seg = skeleton.segments()[s];
    const SegmentInfo& info = c.segments_[s];
    double radius = character.role(info.role).radius * size_scale;
    for (const JointOverride& o : character.joints) {
      if (o.radius && GlobMatch(o.pattern, seg.name)) radius = *o.radius;
    }
    const bool moving_child = std::any_of(seg.child_joints.begin(), seg.child_joints.end(),
                                          [&](model::JointIndex cj) { return !welded_leaf[skeleton.joint(cj).child.value()]; });
    // Attachments (a face rig) are spanned only when nothing else is (a head without an end site).
    const bool other_end = moving_child || std::any_of(seg.end_sites.begin(), seg.end_sites.end(), [&](const model::EndSite& e) { return plausible_end_of(s, e.offset); });
    std::vector<Eigen::Vector3d> ends;
    for (model::JointIndex cj : seg.child_joints) {
      const int child = skeleton.joint(cj).child.value();
      if ((moving_child && welded_leaf[child]) || (other_end && attached[child])) continue;
      const Eigen::Vector3d v = local(skeleton.joint(cj).parent_attachment);
      if (v.norm() > 1e-6) ends.push_back(v);
    }
    for (const model::EndSite& e : seg.end_sites) {
      if (plausible_end_of(s, e.offset)) ends.push_back(local(e.offset));
    }
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& e : ends) mean += e;
    if (!ends.empty()) mean /= static_cast<double>(ends.size());
    Geom g;
    g.radius = radius;
    if (info.role == Role::kFoot || (info.role == Role::kToe && hinged_toe(s))) {
      // A box from heel to toe tip, flat on the ground in the foot's stance posture. A foot whose
      // toe is actuated (a toe that bends, given a DoF by the character) ends at the toe's joint,
      // and the toe is a box of the same width and sole from its joint to the tip.
      const int foot = info.role == Role::kFoot ? s : skeleton.joint(seg.parent_joint).parent.value();
      const model::SkeletonPose& fp = stance_pose[foot];
      const FootPoints whole = foot_points(fp, foot);
      const double foot_radius = info.role == Role::kFoot ? radius : character.role(Role::kFoot).radius * size_scale;
      const double lowest = std::min(whole.lowest, whole.ankle.z() - foot_radius);
      const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
      // The forward direction and length of the foot's whole box, ankle to tip.
      Eigen::Vector3d forward(whole.tip.x() - whole.ankle.x(), whole.tip.y() - whole.ankle.y(), 0.0);
      double length = forward.norm();
      if (length < 0.05 * size_scale) {
        forward = Eigen::Vector3d::UnitX();
        length = 0.15 * size_scale;
      }
      forward.normalize();
      const double heel = 0.3 * length;
      const double half_width = 0.2 * (length + heel) + 0.01;
      // The span along `forward` from the segment's joint: [-back, ahead].
      Eigen::Vector3d origin = whole.ankle;
      double back = heel, ahead = length;
      const int toe = info.role == Role::kFoot ? hinged_toe_of(foot) : s;  // a toe spans from its own joint
      if (toe >= 0) {
        const Eigen::Vector3d toe_joint = c.ToWorld(fp.segment_positions[toe]);
        const double at = (toe_joint - whole.ankle).dot(forward);
        if (info.role == Role::kFoot) {
          ahead = at;
        } else {
          origin = toe_joint;
          back = 0;
          ahead = length - at;
        }
      }
      const double height = info.role == Role::kFoot ? std::max(0.04 * size_scale, origin.z() - lowest) : std::max(0.02 * size_scale, origin.z() - lowest);
      const Eigen::Vector3d lateral = up.cross(forward);
      const Eigen::Vector3d centre_w = origin + forward * (ahead - back) / 2.0 + up * (lowest + height / 2.0 - origin.z());
      Eigen::Matrix3d box_w;
      box_w << forward, lateral, up;
      const Eigen::Quaterniond q_body_w = (c.q_WF_ * fp.segment_orientations[s] * c.q_WF_.conjugate()).normalized();
      g.type = "box";
      g.pos = q_body_w.conjugate() * (centre_w - origin);
      g.quat = (q_body_w.conjugate() * Eigen::Quaterniond(box_w)).normalized();
      g.half = Eigen::Vector3d((ahead + back) / 2.0, half_width, height / 2.0);
    } else if (info.role == Role::kHead || info.role == Role::kHand) {
      g.type = "sphere";
      g.pos = ends.empty() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(mean / 2.0);
      if (info.role == Role::kHand && !ends.empty()) g.radius = std::min(radius, std::max(0.02 * size_scale, mean.norm() * 0.5));
    } else if (info.role == Role::kPelvis && ends.size() >= 2) {
      // Between the two children farthest apart (the hips).
      double best = -1;
      for (size_t a = 0; a < ends.size(); ++a) {
        for (size_t b = a + 1; b < ends.size(); ++b) {
          if ((ends[a] - ends[b]).norm() > best) {
            best = (ends[a] - ends[b]).norm();
            g.from = ends[a];
            g.to = ends[b];
          }
        }
      }
      g.type = "capsule";
      if (best < 1e-3) {
        g.type = "sphere";
        g.pos = Eigen::Vector3d::Zero();
      }
    } else if (!ends.empty() && mean.norm() > 1e-3) {
      g.type = "capsule";
      g.from = Eigen::Vector3d::Zero();
      g.to = mean;
      // Keep the round ends inside the segment's span where it is long enough.
      const double len = mean.norm();
      if (len > 2.5 * radius) {
        g.from = mean / len * radius;
        g.to = mean - mean / len * radius;
      } else {
        g.radius = std::min(radius, std::max(0.5 * len, 0.01 * size_scale));
      }
    } else {
      // Nothing to span (a leaf, or all children at the origin as CMU's Hips): a sphere, of the
      // role's radius for the pelvis so that the root keeps a sensible inertia.
      g.type = "sphere";
      g.radius = info.role == Role::kPelvis ? radius : std::min(radius, 0.03 * size_scale);
    }
    if ((info.role == Role::kToe && !hinged_toe(s)) || info.role == Role::kFinger) g.contact = false;
    geoms[s].push_back(g);
  }

  // Masses: each role's fraction per side, shared by volume; roles without a fraction by
  // density; then all scaled to the total mass.
  std::vector<double> volume(ns, 0.0), mass(ns, 0.0);
  for (int s = 0; s < ns; ++s) {
    for (const Geom& g : geoms[s]) volume[s] += g.Volume();
  }
  // Limb roles have a fraction per side; trunk and head roles one for the whole body (CMU's
  // LHipJoint and RHipJoint share the pelvis with Hips).
  auto is_central = [](int r) {
    const Role role = static_cast<Role>(r);
    return role == Role::kPelvis || role == Role::kSpine || role == Role::kChest || role == Role::kNeck || role == Role::kHead;
  };
  // Each group's volume: a role on a side (side 0 for the trunk and head roles, and for limb
  // segments without a side).
  auto in_group = [&](int s, int r, int side) {
    return simulated[s] && static_cast<int>(c.segments_[s].role) == r && (is_central(r) || c.segments_[s].side == side);
  };
  auto group_volume = [&](int r, int side) {
    double vol = 0;
    for (int s = 0; s < ns; ++s) {
      if (in_group(s, r, side)) vol += volume[s];
    }
    return vol;
  };
  // A trunk or head role the skeleton lacks has its share of the body in the segments next to it
  // (de Leva's fractions are of the whole body): a trunk of pelvis and chest only carries the
  // spine's 16 % too, a head without a neck the neck's. Before the thirty-seventh session it went
  // to every segment alike: louise (no spine) had thighs of 11.8 kg instead of 9.8. The
  // neighbours in turn, the first the skeleton has. The limbs keep their shares as they were: a
  // foot without a toe given the toe's 0.27 % too made the run track worse (0.0574 / 0.0576 m on
  // seeds 0 / 1, against 0.0545 / 0.0538) and milad (0.034, against 0.028).
  std::array<std::array<double, 3>, kNumRoles> fraction{};  // [role][side + 1]
  for (int r = 0; r < kNumRoles; ++r) {
    for (int side = -1; side <= 1; ++side) fraction[r][side + 1] = character.roles[r].mass_fraction;
  }
  {
    using R = Role;
    auto neighbours = [](R r) -> std::vector<R> {
      switch (r) {
        case R::kPelvis: return {R::kSpine, R::kChest};
        case R::kSpine: return {R::kChest, R::kPelvis};
        case R::kChest: return {R::kSpine, R::kPelvis};
        case R::kNeck: return {R::kHead, R::kChest};
        case R::kHead: return {R::kNeck};
        default: return {};
      }
    };
    for (int r = 0; r < kNumRoles; ++r) {
      if (!is_central(r) || !(character.roles[r].mass_fraction > 0) || group_volume(r, 0) > 0) continue;
      for (const R n : neighbours(static_cast<R>(r))) {
        const int to = static_cast<int>(n);
        if (group_volume(to, 0) <= 0 || !(character.roles[to].mass_fraction > 0)) continue;
        fraction[to][1] += character.roles[r].mass_fraction;
        break;
      }
    }
  }
  for (int r = 0; r < kNumRoles; ++r) {
    for (int side = -1; side <= 1; ++side) {
      if (is_central(r) && side != 0) continue;
      const double vol = group_volume(r, side);
      if (vol <= 0) continue;
      const double share = fraction[r][side + 1];
      for (int s = 0; s < ns; ++s) {
        if (!in_group(s, r, side)) continue;
        mass[s] = share > 0 ? share * character.mass * volume[s] / vol : character.density * volume[s];
      }
    }
  }
  double total = 0;
  for (int s = 0; s < ns; ++s) {
    if (simulated[s]) total += mass[s];
  }
  for (int s = 0; s < ns; ++s) {
    if (!simulated[s]) continue;
    if (skeleton.segments()[s].mass > 0) continue;
    mass[s] *= character.mass / total;
  }
  for (int s = 0; s < ns; ++s) {
    if (skeleton.segments()[s].mass > 0 && simulated[s]) mass[s] = skeleton.segments()[s].mass;
    mass[s] = simulated[s] && !geoms[s].empty() ? std::max(mass[s], 1e-3) : 0.0;
    c.segments_[s].mass = mass[s];
    c.segments_[s].shape = geoms[s].empty() ? "" : geoms[s][0].type;
  }

  auto joint_name = [&](int j, int k) {
    const JointDofs& d = c.joints_[j];
    const std::string& n = skeleton.joints()[j].name;
    if (d.type == DofType::kHinge3) return n + "_" + static_cast<char>('x' + model::AxesOf(d.order)[k]);
    return n;
  };
  // Every contact geom's condim and friction (the ground, the bodies' default, the supports).
  const std::string contact_attributes = ContactAttributes(character);
  // MJCF text (written again when the soles are fitted, below).
  auto write_mjcf = [&]() {
    std::string x;
    x.reserve(1 << 16);
    fmt::format_to(std::back_inserter(x), "<mujoco model=\"charsim\">\n  <compiler angle=\"radian\" inertiafromgeom=\"true\"/>\n");
    const char* solver = physics.solver == "cg" ? "CG" : physics.solver == "pgs" ? "PGS" : "Newton";
    fmt::format_to(std::back_inserter(x), "  <option timestep=\"{:.17g}\" integrator=\"{}\" solver=\"{}\" iterations=\"{}\" tolerance=\"{:.9g}\" gravity=\"0 0 {:.9g}\"{}/>\n",
                   physics.timestep, physics.integrator == "euler" ? "Euler" : "implicit", solver, physics.iterations, physics.tolerance, physics.gravity,
                   physics.cone == "elliptic" ? " cone=\"elliptic\"" : "");
    fmt::format_to(std::back_inserter(x), "  <size njmax=\"{}\" nconmax=\"{}\"/>\n", 300 + 6 * ns, 100 + 2 * ns);
    fmt::format_to(std::back_inserter(x),
                   "  <default>\n    <joint limited=\"true\"/>\n    <geom contype=\"1\" conaffinity=\"0\" {} rgba=\"0.8 0.6 0.4 1\"/>\n"
                   "    <motor ctrllimited=\"true\" gear=\"1\"/>\n  </default>\n",
                   contact_attributes);
    x += "  <visual><global offwidth=\"1280\" offheight=\"720\"/></visual>\n";
    x += "  <worldbody>\n    <light directional=\"true\" pos=\"0 0 5\" dir=\"0 0 -1\"/>\n";
    if (physics.ground) {
      fmt::format_to(std::back_inserter(x),
                     "    <geom name=\"ground\" type=\"plane\" size=\"100 100 0.1\" contype=\"1\" conaffinity=\"1\" {} rgba=\"0.5 0.55 0.6 1\"/>\n",
                     contact_attributes);
    }
    std::string actuators;
    // Depth-first body tree from the simulated root.
    struct Item {
      int segment;
      int depth;
      bool close;
    };
    std::vector<Item> todo = {{c.sim_root_, 2, false}};
    while (!todo.empty()) {
      const Item it = todo.back();
      todo.pop_back();
      const std::string ind(static_cast<size_t>(it.depth) * 2, ' ');
      if (it.close) {
        x += ind + "</body>\n";
        continue;
      }
      const int s = it.segment;
      const model::Segment& seg = skeleton.segments()[s];
      const Eigen::Vector3d pos = s == c.sim_root_ ? Eigen::Vector3d::Zero() : local(skeleton.joints()[s - 1].parent_attachment);
      const bool welded = s != c.sim_root_ && c.joints_[s - 1].type == DofType::kFixed && c.joints_[s - 1].welded.coeffs() != Eigen::Quaterniond::Identity().coeffs();
      if (welded) {
        const Eigen::Quaterniond q = (c.q_WF_ * c.joints_[s - 1].welded * c.q_WF_.conjugate()).normalized();
        fmt::format_to(std::back_inserter(x), "{}<body name=\"{}\" pos=\"{}\" quat=\"{}\">\n", ind, XmlEscape(seg.name), V3(pos), Q4(q));
      } else {
        fmt::format_to(std::back_inserter(x), "{}<body name=\"{}\" pos=\"{}\">\n", ind, XmlEscape(seg.name), V3(pos));
      }
      if (s == c.sim_root_) {
        x += ind + "  <freejoint name=\"root\"/>\n";
      } else {
        const int j = s - 1;
        const JointDofs& d = c.joints_[j];
        for (int k = 0; k < d.count; ++k) {
          const std::string jn = XmlEscape(joint_name(j, k));
          if (d.type == DofType::kBall) {
            if (k == 0) {
              fmt::format_to(std::back_inserter(x), "{}  <joint name=\"{}\" type=\"ball\" range=\"0 {:.9g}\" damping=\"{:.9g}\" armature=\"{:.9g}\"/>\n", ind, jn,
                             std::min(kPi, std::max(std::abs(d.lower[0]), std::abs(d.upper[0]))), d.damping, d.armature);
            }
            const Eigen::Vector3d gear = Eigen::Vector3d::Unit(k);
            fmt::format_to(std::back_inserter(actuators), "    <motor name=\"{}_{}\" joint=\"{}\" gear=\"{} 0 0 0\" ctrlrange=\"{:.9g} {:.9g}\"/>\n", jn, k, jn,
                           V3(gear), -d.strength[k], d.strength[k]);
            continue;
          }
          const Eigen::Vector3d axis = d.type == DofType::kHinge ? Eigen::Vector3d(c.R_WF_ * d.axis_file)
                                                                 : Eigen::Vector3d(c.R_WF_.col(model::AxesOf(d.order)[k]));
          fmt::format_to(std::back_inserter(x),
                         "{}  <joint name=\"{}\" type=\"hinge\" axis=\"{}\" range=\"{:.17g} {:.17g}\" damping=\"{:.9g}\" armature=\"{:.9g}\"/>\n", ind, jn, V3(axis),
                         d.lower[k], d.upper[k], d.damping, d.armature);
          fmt::format_to(std::back_inserter(actuators), "    <motor name=\"{}\" joint=\"{}\" ctrlrange=\"{:.9g} {:.9g}\"/>\n", jn, jn, -d.strength[k], d.strength[k]);
        }
      }
      const double gm = mass[s] / std::max<size_t>(1, geoms[s].size());
      for (const Geom& g : geoms[s]) {
        const std::string contact = g.contact ? "" : " contype=\"0\" conaffinity=\"0\"";
        if (g.type == "capsule") {
          fmt::format_to(std::back_inserter(x), "{}  <geom type=\"capsule\" fromto=\"{} {}\" size=\"{:.9g}\" mass=\"{:.9g}\"{}/>\n", ind, V3(g.from), V3(g.to), g.radius, gm, contact);
        } else if (g.type == "sphere") {
          fmt::format_to(std::back_inserter(x), "{}  <geom type=\"sphere\" pos=\"{}\" size=\"{:.9g}\" mass=\"{:.9g}\"{}/>\n", ind, V3(g.pos), g.radius, gm, contact);
        } else {
          fmt::format_to(std::back_inserter(x), "{}  <geom type=\"box\" pos=\"{}\" quat=\"{}\" size=\"{}\" mass=\"{:.9g}\"{}/>\n", ind, V3(g.pos), Q4(g.quat), V3(g.half), gm, contact);
        }
      }
      todo.push_back({s, it.depth, true});
      for (auto cj = seg.child_joints.rbegin(); cj != seg.child_joints.rend(); ++cj) {
        todo.push_back({skeleton.joint(*cj).child.value(), it.depth + 1, false});
      }
    }
    x += "  </worldbody>\n";
    if (!actuators.empty()) x += "  <actuator>\n" + actuators + "  </actuator>\n";
    x += "</mujoco>\n";
    return x;
  };
  c.mjcf_ = write_mjcf();

  // Load through an in-memory VFS.
  auto load = [&](const std::string& xml) {
    auto vfs = std::make_unique<mjVFS>();
    mj_defaultVFS(vfs.get());
    const char* kName = "charsim_model.xml";
    if (mj_makeEmptyFileVFS(vfs.get(), kName, static_cast<int>(xml.size())) != 0) throw std::runtime_error("cannot create MuJoCo VFS file");
    const int idx = mj_findFileVFS(vfs.get(), kName);
    std::memcpy(vfs->filedata[idx], xml.data(), xml.size());
    std::string error(1024, '\0');
    mjModel* loaded = nullptr;
    {
      // MuJoCo 2.2.2's XML parser is not documented as thread-safe: one load at a time, so that
      // experiment runs may compile in parallel threads.
      static std::mutex load_mutex;
      const std::lock_guard<std::mutex> lock(load_mutex);
      loaded = mj_loadXML(kName, vfs.get(), error.data(), static_cast<int>(error.size()));
    }
    mj_deleteVFS(vfs.get());
    if (!loaded) {
      error.resize(std::strlen(error.c_str()));
      throw InputError(skeleton.segments()[0].name, 0, "MuJoCo rejected the compiled model: " + error);
    }
    c.model_.reset(loaded);
    if (physics.damping_in_controller) {
      c.controller_damping_.assign(loaded->dof_damping, loaded->dof_damping + loaded->nv);
      std::fill(loaded->dof_damping, loaded->dof_damping + loaded->nv, 0.0);
    }
  };
  load(c.mjcf_);
  const mjModel* m = c.model_.get();  // (a new one when the soles are fitted)
  c.num_joint_actuators_ = m->nu;
  // Addresses.
  for (int s = 0; s < ns; ++s) c.segments_[s].body = simulated[s] ? mj_name2id(m, mjOBJ_BODY, skeleton.segments()[s].name.c_str()) : -1;
  for (int j = 0; j < nj; ++j) {
    JointDofs& d = c.joints_[j];
    if (d.count == 0) continue;
    const int jid = mj_name2id(m, mjOBJ_JOINT, joint_name(j, 0).c_str());
    d.qpos_adr = m->jnt_qposadr[jid];
    d.dof_adr = m->jnt_dofadr[jid];
    const std::string an = d.type == DofType::kBall ? joint_name(j, 0) + "_0" : joint_name(j, 0);
    d.actuator_adr = mj_name2id(m, mjOBJ_ACTUATOR, an.c_str());
  }

  // Ground shift. First the lowest point any contact geom reaches over the clip (at most 500
  // evenly spread frames, the first included) touches z = 0. The first frame alone would put a clip
  // that starts in the air (mid-jump, a cartwheel) on the ground and push its later frames below
  // it. A 10th percentile of all frames' lowest points was tried: it presses stance frames into the
  // floor (the assisted Bandai dance then "fell" at 44.7 s). Then (sim.floor stance) the floor
  // rises to where the feet stand (FloorFromStances): mocap stance feet hover a few centimetres
  // above a clip's lowest point (a foot sunk once, a toe dipping at push-off; SFU's walk stands at
  // 4.5 cm, CMU 01_01 at 2.4 cm), and a simulated body that stands lower than its reference all
  // clip long is that far off in every joint (SFU 0005 sampling: mpjpe 0.079 -> 0.037 m, fair1
  // 0.073 -> 0.046). A first frame hovering a little above the floor is lowered onto it, one
  // sunk into it lifted, when the simulation starts (control/ InitialState).
  c.ground_shift_ = 0.0;
  MjDataPtr data(mj_makeData(m));
  double lowest = INFINITY;
  auto lowest_of = [&](const model::Posture& posture) {
    c.PostureToQpos(posture, nullptr, data->qpos);
    mj_kinematics(m, data.get());
    lowest = std::min(lowest, LowestContactPoint(m, data.get()));
  };
  // Frames the tracker skips do not count in the lowest floor: kevinxie4c's walk blends out of its
  // rest frame through frames 6 cm lower than any it simulates, which put the lowest floor 11 cm
  // under its stance feet (and 13 support boxes under them). With the floor at the stance the
  // lowest point is only where the stance floor is measured from, and every frame counts as
  // before: the floor is the same, and so are its last bits (they moved CMU 12_01's sampling
  // result from 0.0329 to 0.0293 m).
  // (The loop's first frame is the first one counted; without frames, the rest pose.)
  if (has_frames) {
    const int skipped = physics.floor_at_stance ? 0 : std::clamp(physics.skipped_frames, 0, motion->num_frames() - 1);
    const int n = motion->num_frames() - skipped;
    const int stride = std::max(1, n / 500);
    for (int f = 0; f < n; f += stride) lowest_of(motion->frames[static_cast<size_t>(skipped + f)]);
  } else {
    lowest_of(ref);
  }
  if (std::isfinite(lowest)) c.ground_shift_ = -lowest;
  if (physics.floor_at_stance && has_frames && std::isfinite(lowest)) {
    // A run's stance lasts about 0.1 s, less than kStillWindow's +-0.1 s: shorter windows are
    // tried in turn (on the same samples) until feet stand in enough frames.
    MotionSamples ms = SampleMotion(c, *motion);
    for (const double window : {kStillWindow, kStillWindow / 2, kStillWindow / 4}) {
      ms.still_window = StillWindow(ms, window);
      const double floor = FloorFromStances(StandingHeights(ms, off_floor), static_cast<int>(ms.frames.size()));
      if (!std::isfinite(floor)) continue;
      c.ground_shift_ -= floor;
      break;
    }
  }

  // Soles (sim.soles): where the frames hold a foot still above the floor, its sole is lowered
  // to the floor by the median height it hovers at (SoleHover), when that passes kSoleTolerance,
  // and the model is written and loaded again (the same bodies, joints and actuators). louise's
  // right foot stands 4.7 cm above its left while both stand still for 4.5 s: the simulated body
  // stood on one leg where the reference stands on two.
  if (physics.fit_soles && has_frames && std::isfinite(lowest)) {
    const MotionSamples ms = SampleMotion(c, *motion);
    bool fitted = false;
    for (int s = 0; s < ns; ++s) {
      if (c.segments_[s].role != Role::kFoot || c.segments_[s].body < 0 || geoms[s].empty() || geoms[s][0].type != "box") continue;
      const double hover = SoleHover(ms, m, c.segments_[s].body, off_floor);
      if (!(hover > kSoleTolerance)) continue;
      const double drop = std::min(hover, kSoleMaxDrop);
      Geom& g = geoms[s][0];
      g.half.z() += drop / 2;
      g.pos -= g.quat * Eigen::Vector3d(0, 0, drop / 2);
      c.segments_[s].sole_drop = drop;
      // A hinged toe's box shares the foot's sole.
      for (model::JointIndex cj : skeleton.segments()[s].child_joints) {
        const int toe = skeleton.joint(cj).child.value();
        if (c.segments_[toe].role != Role::kToe || geoms[toe].empty() || geoms[toe][0].type != "box" || !geoms[toe][0].contact) continue;
        Geom& t = geoms[toe][0];
        t.half.z() += drop / 2;
        t.pos -= t.quat * Eigen::Vector3d(0, 0, drop / 2);
      }
      fitted = true;
    }
    if (fitted) {
      c.mjcf_ = write_mjcf();
      load(c.mjcf_);
      m = c.model_.get();
    }
  }

  // Supports: boxes under the places where the motion stands still above the floor (see
  // InferSupports); the model is loaded again with them (world geoms: no body, joint or actuator
  // address changes).
  // Both read the same samples: the support boxes are world geoms and move no body geom.
  const bool supports = physics.ground && physics.supports && has_frames, handholds = physics.ground && physics.handholds && has_frames;
  const MotionSamples ms = supports || handholds ? SampleMotion(c, *motion) : MotionSamples{};
  if (supports) {
    c.supports_ = InferSupportsFrom(ms, motion->frames.size(), belt_frames);
    if (!c.supports_.empty()) {
      std::string boxes;
      c.support_boxes_ = MergeSupportBoxes(&c.supports_, contact_attributes, &boxes);
      const size_t at = c.mjcf_.rfind("  </worldbody>\n");
      c.mjcf_.insert(at, boxes);
      load(c.mjcf_);
      m = c.model_.get();
    }
  }
  // Handholds (sim.handholds): slabs under the places where a hand stays put while the body moves
  // on it (see InferHandholds).
  // They are found in the world: frames taken off a belt are moved back by its shift (a rail
  // the runner holds stands still in the world, and moves in the belt's frame).
  if (handholds) {
    const MotionSamples* held = &ms;
    MotionSamples world;  // ms off the belt's frame, when it was taken off a belt
    if (belt_shift && belt_shift->size() == motion->frames.size()) {
      world = ms;
      held = &world;
      for (size_t i = 0; i < world.frames.size(); ++i) {
        const Eigen::Vector2d& shift = (*belt_shift)[i * ms.stride];
        for (GeomSample& s : world.frames[i]) {
          s.x -= shift.x();
          s.y -= shift.y();
        }
        world.com[i] -= shift;
      }
      c.hold_shift_ = *belt_shift;
      c.hold_shift_dt_ = motion->frame_time;
    }
    c.handholds_ = InferHandholds(*held);
    if (!c.handholds_.empty()) {
      // Each a mocap body (placed by PlaceHandholds; parked at first) of slabs of negligible mass
      // (MuJoCo needs some; no joint moves them, and the body sums leave them out).
      std::string bodies;
      for (size_t h = 0; h < c.handholds_.size(); ++h) {
        std::string boxes;
        c.handhold_boxes_ += MergeSupportBoxes(&c.handholds_[h].cells, contact_attributes + " mass=\"1e-6\"", &boxes,
                                               fmt::format("handhold{}", h).c_str(), kHandholdThickness);
        fmt::format_to(std::back_inserter(bodies), "    <body name=\"handhold{}\" mocap=\"true\" pos=\"0 0 {:.9g}\">\n{}    </body>\n", h, kHoldParked,
                       boxes);
      }
      const size_t at = c.mjcf_.rfind("  </worldbody>\n");
      c.mjcf_.insert(at, bodies);
      // Each holding hand's grip (character.grip): an adhesion actuator on the hand's body, after
      // the joints' motors (their addresses do not change), one per hand, driven by PlaceHandholds.
      std::vector<int> gripping;  // the gripping hands' bodies, in their actuators' order
      if (character.grip > 0) {
        std::string grips;
        for (const Handhold& h : c.handholds_) {
          if (std::find(gripping.begin(), gripping.end(), h.body) != gripping.end()) continue;
          gripping.push_back(h.body);
          const char* name = mj_id2name(m, mjOBJ_BODY, h.body);
          fmt::format_to(std::back_inserter(grips), "    <adhesion name=\"grip_{}\" body=\"{}\" ctrlrange=\"0 1\" gain=\"{:.9g}\"/>\n", name, name,
                         character.grip);
        }
        const size_t end = c.mjcf_.rfind("  </actuator>\n");
        if (end != std::string::npos) {
          c.mjcf_.insert(end, grips);
        } else {
          c.mjcf_.insert(c.mjcf_.rfind("</mujoco>\n"), "  <actuator>\n" + grips + "  </actuator>\n");
        }
      }
      load(c.mjcf_);
      m = c.model_.get();
      for (size_t h = 0; h < c.handholds_.size(); ++h) {
        c.handholds_[h].mocap = m->body_mocapid[mj_name2id(m, mjOBJ_BODY, fmt::format("handhold{}", h).c_str())];
        const auto hand = std::find(gripping.begin(), gripping.end(), c.handholds_[h].body);
        if (hand != gripping.end()) c.handholds_[h].grip = c.num_joint_actuators_ + static_cast<int>(hand - gripping.begin());
      }
      c.hand_geom_.assign(m->ngeom, 0);
      for (int g = 0; g < m->ngeom; ++g) {
        for (const SegmentInfo& seg : c.segments_) c.hand_geom_[g] |= seg.body == m->geom_bodyid[g] && seg.role == Role::kHand;
      }
    }
  }
  return c;
}

std::string Summary(const CompiledModel& c) {
  std::string out;
  const auto& sk = c.skeleton();
  fmt::format_to(std::back_inserter(out), "{:<28} {:<10} {:>4} {:<8} {:>8}  {:<7} {:>4}  {:<24} {}\n", "segment", "role", "side", "shape", "mass_kg", "dof",
                 "n", "limits_deg", "strength_Nm");
  for (int s = 0; s < sk.num_segments(); ++s) {
    const SegmentInfo& info = c.segments()[s];
    std::string dof = "free", limits, strength;
    int n = 6;
    if (s != c.sim_root()) {
      if (s == 0 || info.body < 0) {
        dof = "static";
        n = 0;
      } else {
        const JointDofs& d = c.joints()[s - 1];
        dof = std::string(DofTypeName(d.type)) + (d.auto_ball ? "*" : "") + (d.widened ? "+" : "") + (d.still ? "~" : "") + (d.point ? "." : "");
        n = d.count;
        for (int k = 0; k < d.count; ++k) {
          if (d.type == DofType::kBall) {
            if (k == 0) limits += fmt::format("cone {:.0f} off {:.1f}", d.upper[0] * 180 / kPi, d.off_axis_rms * 180 / kPi);
          } else {
            limits += fmt::format("{}[{:.0f},{:.0f}]", k ? " " : "", d.lower[k] * 180 / kPi, d.upper[k] * 180 / kPi);
          }
          strength += fmt::format("{}{:.0f}", k ? " " : "", d.strength[k]);
        }
      }
    }
    fmt::format_to(std::back_inserter(out), "{:<28} {:<10} {:>4} {:<8} {:>8.3f}  {:<7} {:>4}  {:<24} {}\n", sk.segments()[s].name, RoleName(info.role),
                   info.side > 0 ? "L" : info.side < 0 ? "R" : "-", info.shape, info.mass, dof, n, limits, strength);
  }
  out += "(* a 3-DoF joint made a ball joint: its motion comes near gimbal lock; off: its motion's rms off its main axis, deg; + limits widened to the motion's range;\n"
         " ~ rigid: the motion never rotates it, character.still_joints; . a point: a leaf with nothing to span, welded, massless)\n";
  fmt::format_to(std::back_inserter(out), "total mass {:.3f} kg, {} bodies, nq {}, nv {}, {} actuators, scale {:.6g} m/unit, ground shift {:.4f} m{}\n",
                 c.total_mass(), c.model()->nbody - 1 - static_cast<int>(c.handholds().size()), c.model()->nq, c.model()->nv, c.num_joint_actuators(), c.scale(), c.ground_shift(),
                 c.num_support_boxes() > 0 ? fmt::format(", supports {} boxes ({} cells)", c.num_support_boxes(), c.num_support_cells()) : "");
  if (c.num_handhold_boxes() > 0) {
    fmt::format_to(std::back_inserter(out), "handholds {} slabs ({} cells), there at", c.num_handhold_boxes(), c.num_handhold_cells());
    for (const Handhold& h : c.handholds()) fmt::format_to(std::back_inserter(out), " {:.2f}-{:.2f} s", h.t0, h.t1);
    out += "\n";
    const int grips = c.model()->nu - c.num_joint_actuators();
    if (grips > 0) fmt::format_to(std::back_inserter(out), "grips: {} hands, each pulled onto its holds with {:.6g} N\n", grips, c.model()->actuator_gainprm[mjNGAIN * c.num_joint_actuators()]);
  }
  for (size_t s = 0; s < c.segments().size(); ++s) {
    if (c.segments()[s].sole_drop > 0) fmt::format_to(std::back_inserter(out), "sole of {} lowered {:.4f} m to the floor it stands on\n", c.skeleton().segments()[s].name, c.segments()[s].sole_drop);
  }
  return out;
}

}  // namespace charsim::sim
