#include "model/clip.h"

#include <algorithm>
#include <cmath>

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

TranslationScaleFit FitTranslationScale(const Skeleton& skeleton, const Motion& motion, int up_axis) {
  TranslationScaleFit fit;
  const int nf = motion.num_frames();
  if (nf < 30 || motion.frame_time <= 0) return fit;
  // Foot points: segment origins and end sites in the first frame's lowest 12 % of its height.
  SkeletonPose pose;
  ForwardKinematics(skeleton, motion.frames[0], &pose);
  std::vector<Eigen::Vector3d> points = pose.segment_positions;
  points.insert(points.end(), pose.end_site_positions.begin(), pose.end_site_positions.end());
  double lo = points[0][up_axis], hi = lo;
  for (const auto& p : points) {
    lo = std::min(lo, p[up_axis]);
    hi = std::max(hi, p[up_axis]);
  }
  const double height = hi - lo;
  if (height <= 0) return fit;
  std::vector<int> feet;
  for (int i = 1; i < static_cast<int>(points.size()); ++i) {
    if (points[i][up_axis] < lo + 0.12 * height) feet.push_back(i);
  }
  if (feet.empty()) return fit;
  // At most the 64 lowest (a skeleton of thousands of flat helper bones).
  constexpr size_t kMaxFeet = 64;
  if (feet.size() > kMaxFeet) {
    std::stable_sort(feet.begin(), feet.end(), [&](int a, int b) { return points[a][up_axis] < points[b][up_axis]; });
    feet.resize(kMaxFeet);
  }
  // Per frame step: the root's displacement, and each foot point's displacement relative to the
  // root. With the root scaled by k a foot moves k * dr + dq. Long clips are strided to 20 000
  // steps, and to 1 000 000 foot displacements (24 MB).
  const int max_steps = std::min<int>(20000, 1000000 / static_cast<int>(feet.size()));
  const int stride = std::max(1, (nf - 1 + max_steps - 1) / max_steps);
  std::vector<Eigen::Vector3d> dr, dq;
  std::vector<Eigen::Vector3d> prev(feet.size()), cur(feet.size());
  auto relative = [&](int f, std::vector<Eigen::Vector3d>* out) {
    ForwardKinematics(skeleton, motion.frames[f], &pose);
    const int ns = static_cast<int>(pose.segment_positions.size());
    for (size_t i = 0; i < feet.size(); ++i) {
      const int p = feet[i];
      (*out)[i] = (p < ns ? pose.segment_positions[p] : pose.end_site_positions[p - ns]) - motion.frames[f].root_position;
    }
  };
  relative(0, &prev);
  double travel = 0;
  for (int f = stride; f < nf; f += stride) {
    relative(f, &cur);
    dr.push_back(motion.frames[f].root_position - motion.frames[f - stride].root_position);
    travel += dr.back().norm();
    for (size_t i = 0; i < feet.size(); ++i) dq.push_back(cur[i] - prev[i]);
    std::swap(prev, cur);
  }
  if (travel < 1e-6 * height) return fit;  // the root stays put: nothing to scale
  const double still = 0.1 * height * motion.frame_time * stride;
  const double still2 = still * still;
  const size_t steps = dr.size(), nfeet = feet.size();
  // Truncated squared speed of the stillest foot per step (each step counts at most `still`²).
  auto cost = [&](double k, int* still_steps) {
    double c = 0;
    int n = 0;
    for (size_t t = 0; t < steps; ++t) {
      double best = still2;
      for (size_t i = 0; i < nfeet; ++i) best = std::min(best, (k * dr[t] + dq[t * nfeet + i]).squaredNorm());
      if (best < still2) ++n;
      c += best;
    }
    if (still_steps) *still_steps = n;
    return c;
  };
  // 1/1000 to 1000 covers every pair of the usual units (mm, cm, inch, m, CMU's), a factor 1.05 apart.
  constexpr int kGrid = 281;
  const double log_lo = std::log(1e-3), log_hi = std::log(1e3);
  auto grid = [&](int i) { return std::exp(log_lo + (log_hi - log_lo) * i / (kGrid - 1)); };
  int best_i = 0;
  double best_c = cost(grid(0), nullptr);
  for (int i = 1; i < kGrid; ++i) {
    const double c = cost(grid(i), nullptr);
    if (c < best_c) best_c = c, best_i = i;
  }
  // Golden-section search between the best grid point's neighbours (in log k).
  double a = std::log(grid(std::max(0, best_i - 1))), b = std::log(grid(std::min(kGrid - 1, best_i + 1)));
  const double g = (std::sqrt(5.0) - 1) / 2;
  double x1 = b - g * (b - a), x2 = a + g * (b - a);
  double c1 = cost(std::exp(x1), nullptr), c2 = cost(std::exp(x2), nullptr);
  for (int it = 0; it < 30; ++it) {
    if (c1 < c2) {
      b = x2, x2 = x1, c2 = c1;
      x1 = b - g * (b - a), c1 = cost(std::exp(x1), nullptr);
    } else {
      a = x1, x1 = x2, c1 = c2;
      x2 = a + g * (b - a), c2 = cost(std::exp(x2), nullptr);
    }
  }
  double k = std::exp(c1 < c2 ? x1 : x2);
  const double ck = std::min(c1, c2);
  int n1 = 0, nk = 0;
  const double c_one = cost(1.0, &n1);
  if (std::min(ck, best_c) >= c_one) k = 1.0;
  else if (best_c < ck) k = grid(best_i);
  cost(k, &nk);
  fit.scale = k;
  fit.still_as_written = static_cast<double>(n1) / steps;
  fit.still_scaled = static_cast<double>(nk) / steps;
  fit.confident = (k > 2.0 || k < 0.5) && fit.still_scaled >= 2 * fit.still_as_written &&
                  fit.still_scaled >= fit.still_as_written + 0.1;
  return fit;
}

void ScaleRootTranslation(double scale, Motion* motion) {
  for (Posture& p : motion->frames) p.root_position *= scale;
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
