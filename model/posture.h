// Posture: one pose of a skeleton (root position and orientation plus one rotation per joint).
#pragma once

#include <Eigen/Geometry>
#include <vector>

namespace charsim::model {

// One pose. Many postures share one Skeleton; a posture does not know its skeleton, only its size.
struct Posture {
  // Root segment origin in the skeleton's axes and length units.
  Eigen::Vector3d root_position = Eigen::Vector3d::Zero();
  // Root segment orientation relative to the skeleton's axes.
  Eigen::Quaterniond root_orientation = Eigen::Quaterniond::Identity();
  // Rotation of each joint's child segment relative to its parent segment (num_joints entries).
  std::vector<Eigen::Quaterniond> joint_rotations;
  // Either empty (every joint sits at its rest attachment) or num_joints translations replacing
  // each joint's parent attachment (BVH position channels on non-root joints).
  std::vector<Eigen::Vector3d> joint_translations;

  // A rest posture for a skeleton with `num_joints` joints: identity rotations, root at origin.
  static Posture Rest(int num_joints) {
    Posture p;
    p.joint_rotations.assign(num_joints, Eigen::Quaterniond::Identity());
    return p;
  }
};

}  // namespace charsim::model
