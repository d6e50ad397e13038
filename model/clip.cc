#include "model/clip.h"

#include <algorithm>

#include "model/kinematics.h"

namespace charsim::model {

std::optional<double> MetresPerUnit(const std::string& name) {
  if (name == "m") return 1.0;
  if (name == "cm") return 0.01;
  if (name == "mm") return 0.001;
  if (name == "inch" || name == "in") return 0.0254;
  if (name == "cmu") return 0.0254 / 0.45;  // CMU ASF length unit: 1/0.45 inch
  return std::nullopt;
}

Units DetectUnits(const Skeleton& skeleton, const Posture& posture) {
  SkeletonPose pose;
  ForwardKinematics(skeleton, posture, &pose);
  // The body: the subtree of the first segment with two or more children, so that a static
  // reference root far from the body (Bandai's joint_Root at the origin) does not count.
  int body = 0;
  while (skeleton.segments()[body].child_joints.size() == 1) body = skeleton.joints()[skeleton.segments()[body].child_joints[0].value()].child.value();
  if (skeleton.segments()[body].child_joints.empty()) body = 0;
  std::vector<bool> in_body(skeleton.num_segments(), false);
  in_body[body] = true;
  for (int s = body + 1; s < skeleton.num_segments(); ++s) {
    const int parent = skeleton.parent_of(SegmentIndex(s)).value();
    in_body[s] = parent >= 0 && in_body[parent];
  }
  Eigen::Vector3d lo = pose.segment_positions[body], hi = lo;
  auto grow = [&](const Eigen::Vector3d& p) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  };
  int e = 0;
  for (int s = 0; s < skeleton.num_segments(); ++s) {
    if (in_body[s]) grow(pose.segment_positions[s]);
    for (size_t k = 0; k < skeleton.segments()[s].end_sites.size(); ++k, ++e) {
      if (in_body[s]) grow(pose.end_site_positions[e]);
    }
  }
  const Eigen::Vector3d extent = hi - lo;
  Units u;
  u.detected = true;
  u.up_axis = extent.z() > extent.y() ? 2 : 1;
  u.height = extent[u.up_axis];
  // Plausible human heights (0.5 to 2.5 m) in each unit decide the unit.
  const double h = u.height;
  if (h < 3.0) u.name = "m";
  else if (h < 40.0) u.name = "cmu";   // CMU: about 30 units for an adult
  else if (h < 100.0) u.name = "inch";
  else if (h < 400.0) u.name = "cm";
  else u.name = "mm";
  u.metres_per_unit = *MetresPerUnit(u.name);
  return u;
}

const char* ChannelName(ChannelType c) {
  static const char* kNames[] = {"Xposition", "Yposition", "Zposition",
                                 "Xrotation", "Yrotation", "Zrotation"};
  return kNames[static_cast<int>(c)];
}

int BvhLayout::num_channels() const {
  int n = 0;
  for (const auto& c : channels) n += static_cast<int>(c.size());
  return n;
}

BvhLayout DefaultLayout(const Skeleton& skeleton, EulerOrder root_order) {
  BvhLayout layout;
  layout.channels.resize(skeleton.num_segments());
  auto rotations = [](EulerOrder order, std::vector<ChannelType>* out) {
    const Eigen::Vector3i axes = AxesOf(order);
    for (int i = 0; i < 3; ++i) out->push_back(static_cast<ChannelType>(3 + axes[i]));
  };
  layout.channels[0] = {ChannelType::kXposition, ChannelType::kYposition, ChannelType::kZposition};
  rotations(root_order, &layout.channels[0]);
  for (const Joint& j : skeleton.joints()) {
    if (j.dof > 0) rotations(j.euler_order, &layout.channels[j.child.value()]);
  }
  return layout;
}

void Clip::Sample(double t, Posture* out) const {
  if (keyframes) {
    keyframes->Sample(t + keyframes->keys.front().time, out);
  } else {
    motion.Sample(t, out);
  }
}

}  // namespace charsim::model
