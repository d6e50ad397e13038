// Skeleton: segments (rigid parts) and joints (connections between two segments), kept in
// separate arrays as the founding lecture recommends. Built once from an editable RawSkeleton,
// validated, and immutable afterwards (the ozz-animation split of authoring and runtime data).
#pragma once

#include <Eigen/Core>
#include <array>
#include <compare>
#include <limits>
#include <string>
#include <vector>

#include "model/rotation.h"

namespace charsim::model {

// A typed index, so that segment, joint and DoF indices cannot be mixed up. -1 means "none".
template <class Tag>
class Index {
 public:
  constexpr Index() = default;
  constexpr explicit Index(int value) : value_(value) {}
  // The raw array position; -1 when invalid.
  constexpr int value() const { return value_; }
  constexpr bool is_valid() const { return value_ >= 0; }
  auto operator<=>(const Index&) const = default;

 private:
  int value_ = -1;
};
using SegmentIndex = Index<struct SegmentTag>;
using JointIndex = Index<struct JointTag>;

// A point carried by a segment with no joint beyond it (BVH "End Site"): a fingertip, the top of
// the head, the tip of a toe.
struct EndSite {
  // Name used in position outputs: "<segment>_end" for BVH end sites.
  std::string name;
  // Position in the owning segment's frame, skeleton length units.
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
};

// A rigid part of the body. Its frame's origin is where its parent joint attaches it (for BVH, the
// node's own position); axes are the skeleton's axes in the rest posture.
struct Segment {
  // Unique name (for BVH: the ROOT/JOINT name).
  std::string name;
  // The joint that attaches this segment to its parent; invalid for the root segment.
  JointIndex parent_joint;
  // Joints attaching this segment's children, in file order.
  std::vector<JointIndex> child_joints;
  // End sites carried by this segment (at most one in BVH; any number here).
  std::vector<EndSite> end_sites;
  // Mass in kg; 0 means "derive from the character config".
  double mass = 0.0;
};

// Range of one rotational degree of freedom, radians. Unlimited by default.
struct JointLimit {
  double lower = -std::numeric_limits<double>::infinity();
  double upper = std::numeric_limits<double>::infinity();
  bool is_limited() const { return std::isfinite(lower) || std::isfinite(upper); }
};

// A joint between a parent-side and a child-side segment.
struct Joint {
  // Unique name; for BVH it is the child segment's node name.
  std::string name;
  // Parent-side and child-side segments.
  SegmentIndex parent;
  SegmentIndex child;
  // Where the joint sits, in the parent segment's frame (BVH OFFSET), length units.
  Eigen::Vector3d parent_attachment = Eigen::Vector3d::Zero();
  // Where the joint sits in the child segment's frame (zero for BVH skeletons), length units.
  Eigen::Vector3d child_attachment = Eigen::Vector3d::Zero();
  // Rotational degrees of freedom: 0 (welded), 1 (hinge about `axis`) or 3.
  int dof = 3;
  // Unit hinge axis in the child frame; used when dof == 1.
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();
  // Order in which this joint's Euler angles are given (BVH channel order); used when dof == 3.
  EulerOrder euler_order = EulerOrder::kZXY;
  // Limits per DoF in radians: for dof 3, per axis of `euler_order` in channel order; for dof 1,
  // limits[0] about `axis`.
  std::array<JointLimit, 3> limits{};
  // Maximum torque per DoF in N·m (muscle strength), ordered as `limits`; 0 means "derive from the
  // character config".
  std::array<double, 3> strength{0.0, 0.0, 0.0};
};

// Editable skeleton description, checked and turned into a Skeleton by Skeleton::Build.
struct RawSkeleton {
  struct Node {
    std::string name;
    // Index of the parent node in `nodes`, -1 for the root. Must be smaller than this node's index.
    int parent = -1;
    // Offset from the parent node in the parent's frame (for the root: its rest position), length units.
    Eigen::Vector3d offset = Eigen::Vector3d::Zero();
    // Joint data for the joint attaching this node to its parent (ignored for the root).
    int dof = 3;
    Eigen::Vector3d axis = Eigen::Vector3d::UnitX();
    EulerOrder euler_order = EulerOrder::kZXY;
    std::array<JointLimit, 3> limits{};
    std::array<double, 3> strength{0.0, 0.0, 0.0};
    double mass = 0.0;
    std::vector<EndSite> end_sites;
    // Source line (for error messages), 0 if unknown.
    int line = 0;
  };
  std::vector<Node> nodes;
  // File the skeleton came from, for error messages.
  std::string source;
};

// Validated, immutable skeleton. Segment 0 is the root; segments are in depth-first order, so a
// parent always precedes its children. Joint j attaches segment j + 1 to its parent.
class Skeleton {
 public:
  Skeleton() = default;

  // Checks `raw` (one root first, parents before children, unique non-empty names, dof in {0,1,3},
  // unit axes, lower <= upper, non-negative strength and mass) and builds the skeleton.
  // Throws InputError naming raw.source and the node's line on the first problem.
  static Skeleton Build(const RawSkeleton& raw);

  const std::vector<Segment>& segments() const { return segments_; }
  const std::vector<Joint>& joints() const { return joints_; }
  int num_segments() const { return static_cast<int>(segments_.size()); }
  int num_joints() const { return static_cast<int>(joints_.size()); }
  const Segment& segment(SegmentIndex i) const { return segments_[i.value()]; }
  const Joint& joint(JointIndex j) const { return joints_[j.value()]; }
  SegmentIndex root() const { return SegmentIndex(0); }
  // Rest position of the root segment (BVH ROOT OFFSET), length units. Root position channels,
  // where a file has them, replace it.
  const Eigen::Vector3d& root_offset() const { return root_offset_; }
  // Parent segment of segment i; invalid for the root.
  SegmentIndex parent_of(SegmentIndex i) const;

  // Segment or joint by exact name; invalid index when absent.
  SegmentIndex FindSegment(const std::string& name) const;
  JointIndex FindJoint(const std::string& name) const;

  // Total number of end sites over all segments.
  int num_end_sites() const { return num_end_sites_; }
  // Sum over joints of `dof`.
  int num_dofs() const;

 private:
  std::vector<Segment> segments_;
  std::vector<Joint> joints_;
  int num_end_sites_ = 0;
  Eigen::Vector3d root_offset_ = Eigen::Vector3d::Zero();
};

}  // namespace charsim::model
