#include "model/skeleton.h"

#include <cmath>
#include <unordered_set>

#include "model/error.h"

namespace charsim::model {

Skeleton Skeleton::Build(const RawSkeleton& raw) {
  auto fail = [&](const RawSkeleton::Node& n, const std::string& what) {
    throw InputError(raw.source, n.line, what);
  };
  if (raw.nodes.empty()) throw InputError(raw.source, 0, "expected a skeleton, got no segments");
  Skeleton s;
  std::unordered_set<std::string> names;
  s.segments_.resize(raw.nodes.size());
  s.joints_.reserve(raw.nodes.size() - 1);
  for (size_t i = 0; i < raw.nodes.size(); ++i) {
    const RawSkeleton::Node& n = raw.nodes[i];
    if (n.name.empty()) fail(n, "expected a segment name, got an empty one");
    if (!names.insert(n.name).second) fail(n, "duplicate joint name '" + n.name + "'");
    if (i == 0 && n.parent != -1) fail(n, "expected the first segment to be the root");
    if (i > 0 && (n.parent < 0 || n.parent >= static_cast<int>(i))) {
      fail(n, "segment '" + n.name + "' must come after its parent");
    }
    if (!n.offset.allFinite()) fail(n, "expected a finite offset for '" + n.name + "'");
    if (!(n.mass >= 0.0)) fail(n, "expected a non-negative mass for '" + n.name + "'");
    Segment& seg = s.segments_[i];
    seg.name = n.name;
    seg.end_sites = n.end_sites;
    seg.mass = n.mass;
    for (const EndSite& e : n.end_sites) {
      if (!e.offset.allFinite()) fail(n, "expected a finite end site offset");
    }
    s.num_end_sites_ += static_cast<int>(n.end_sites.size());
    if (i == 0) {
      s.root_offset_ = n.offset;
      continue;
    }
    if (n.dof != 0 && n.dof != 1 && n.dof != 3) {
      fail(n, "expected dof 0, 1 or 3 for '" + n.name + "', got " + std::to_string(n.dof));
    }
    if (n.dof == 1 && std::abs(n.axis.norm() - 1.0) > 1e-6) {
      fail(n, "expected a unit hinge axis for '" + n.name + "'");
    }
    for (int k = 0; k < n.dof; ++k) {
      if (std::isnan(n.limits[k].lower) || std::isnan(n.limits[k].upper) ||
          n.limits[k].lower > n.limits[k].upper) {
        fail(n, "expected lower <= upper limit for '" + n.name + "' axis " + std::to_string(k));
      }
      if (!(n.strength[k] >= 0.0)) fail(n, "expected non-negative strength for '" + n.name + "'");
    }
    Joint j;
    j.name = n.name;
    j.parent = SegmentIndex(n.parent);
    j.child = SegmentIndex(static_cast<int>(i));
    j.parent_attachment = n.offset;
    j.dof = n.dof;
    j.axis = n.axis;
    j.euler_order = n.euler_order;
    j.limits = n.limits;
    j.strength = n.strength;
    const JointIndex ji(static_cast<int>(s.joints_.size()));
    s.joints_.push_back(j);
    seg.parent_joint = ji;
    s.segments_[n.parent].child_joints.push_back(ji);
  }
  return s;
}

SegmentIndex Skeleton::parent_of(SegmentIndex i) const {
  const JointIndex j = segments_[i.value()].parent_joint;
  return j.is_valid() ? joints_[j.value()].parent : SegmentIndex();
}

SegmentIndex Skeleton::FindSegment(const std::string& name) const {
  for (size_t i = 0; i < segments_.size(); ++i) {
    if (segments_[i].name == name) return SegmentIndex(static_cast<int>(i));
  }
  return SegmentIndex();
}

JointIndex Skeleton::FindJoint(const std::string& name) const {
  for (size_t i = 0; i < joints_.size(); ++i) {
    if (joints_[i].name == name) return JointIndex(static_cast<int>(i));
  }
  return JointIndex();
}

int Skeleton::num_dofs() const {
  int n = 0;
  for (const Joint& j : joints_) n += j.dof;
  return n;
}

}  // namespace charsim::model
