// Forward kinematics: a posture to world transforms of every segment, joint and end site.
#pragma once

#include <Eigen/Geometry>
#include <vector>

#include "model/posture.h"
#include "model/skeleton.h"

namespace charsim::model {

// World-frame result of forward kinematics, in the skeleton's axes and length units.
// Reuse one instance across calls: ForwardKinematics allocates only when its sizes change.
struct SkeletonPose {
  // Per segment (num_segments): origin position and orientation of the segment frame.
  std::vector<Eigen::Vector3d> segment_positions;
  std::vector<Eigen::Quaterniond> segment_orientations;
  // Per joint (num_joints): world position of the joint.
  std::vector<Eigen::Vector3d> joint_positions;
  // Per end site, segments in order and each segment's end sites in order.
  std::vector<Eigen::Vector3d> end_site_positions;
};

// Computes `out` for `posture` of `skeleton`. `posture.joint_rotations` must have
// skeleton.num_joints() entries (asserted).
void ForwardKinematics(const Skeleton& skeleton, const Posture& posture, SkeletonPose* out);

}  // namespace charsim::model
