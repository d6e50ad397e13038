#include "model/kinematics.h"

#include <cassert>

namespace charsim::model {

void ForwardKinematics(const Skeleton& skeleton, const Posture& posture, SkeletonPose* out) {
  const int ns = skeleton.num_segments();
  const int nj = skeleton.num_joints();
  assert(static_cast<int>(posture.joint_rotations.size()) == nj);
  out->segment_positions.resize(ns);
  out->segment_orientations.resize(ns);
  out->joint_positions.resize(nj);
  out->end_site_positions.resize(skeleton.num_end_sites());
  const bool translated = static_cast<int>(posture.joint_translations.size()) == nj;

  out->segment_positions[0] = posture.root_position;
  out->segment_orientations[0] = posture.root_orientation;
  // Depth-first order: joint j attaches segment j + 1, whose parent is already computed.
  for (int j = 0; j < nj; ++j) {
    const Joint& joint = skeleton.joints()[j];
    const int p = joint.parent.value();
    const int c = joint.child.value();
    const Eigen::Vector3d& attach = translated ? posture.joint_translations[j] : joint.parent_attachment;
    const Eigen::Vector3d p_joint = out->segment_positions[p] + out->segment_orientations[p] * attach;
    const Eigen::Quaterniond q_child = out->segment_orientations[p] * posture.joint_rotations[j];
    out->joint_positions[j] = p_joint;
    out->segment_orientations[c] = q_child;
    out->segment_positions[c] = p_joint - q_child * joint.child_attachment;
  }
  int e = 0;
  for (int s = 0; s < ns; ++s) {
    for (const EndSite& site : skeleton.segments()[s].end_sites) {
      out->end_site_positions[e++] = out->segment_positions[s] + out->segment_orientations[s] * site.offset;
    }
  }
}

}  // namespace charsim::model
