#include "model/motion.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "model/rotation.h"

namespace charsim::model {
namespace {

Eigen::Quaterniond Slerp(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b, double t) {
  if (t <= 0.0) return a;
  if (t >= 1.0) return b;
  return a.slerp(t, b);  // Eigen's slerp takes the shortest arc.
}

}  // namespace

void BlendPostures(const Posture& a, const Posture& b, double t, Posture* out) {
  assert(a.joint_rotations.size() == b.joint_rotations.size());
  out->joint_rotations.resize(a.joint_rotations.size());
  out->root_position = a.root_position + t * (b.root_position - a.root_position);
  if (t <= 0.0) out->root_position = a.root_position;
  if (t >= 1.0) out->root_position = b.root_position;
  out->root_orientation = Slerp(a.root_orientation, b.root_orientation, t);
  for (size_t j = 0; j < a.joint_rotations.size(); ++j) {
    out->joint_rotations[j] = Slerp(a.joint_rotations[j], b.joint_rotations[j], t);
  }
  if (a.joint_translations.size() == b.joint_translations.size()) {
    out->joint_translations.resize(a.joint_translations.size());
    for (size_t j = 0; j < a.joint_translations.size(); ++j) {
      out->joint_translations[j] = t <= 0.0   ? a.joint_translations[j]
                                   : t >= 1.0 ? b.joint_translations[j]
                                              : a.joint_translations[j] +
                                                    t * (b.joint_translations[j] - a.joint_translations[j]);
    }
  } else {
    out->joint_translations = t < 0.5 ? a.joint_translations : b.joint_translations;
  }
}

void Motion::Sample(double t, Posture* out) const {
  assert(!frames.empty());
  if (frames.size() == 1 || t <= 0.0) {
    *out = frames.front();
    return;
  }
  const double u = t / frame_time;
  const size_t last = frames.size() - 1;
  if (u >= static_cast<double>(last)) {
    *out = frames.back();
    return;
  }
  const size_t i = static_cast<size_t>(std::floor(u));
  BlendPostures(frames[i], frames[i + 1], u - static_cast<double>(i), out);
}

void KeyframeMotion::Sample(double t, Posture* out) const {
  assert(!keys.empty());
  if (keys.size() == 1 || t <= keys.front().time) {
    *out = keys.front().posture;
    return;
  }
  if (t >= keys.back().time) {
    *out = keys.back().posture;
    return;
  }
  // First key with time > t; t lies in [keys[i].time, keys[i+1].time).
  const auto it = std::upper_bound(keys.begin(), keys.end(), t,
                                   [](double v, const Key& k) { return v < k.time; });
  const size_t i = static_cast<size_t>(it - keys.begin()) - 1;
  const Key& k0 = keys[i];
  const Key& k1 = keys[i + 1];
  const double h = k1.time - k0.time;
  const double s = (t - k0.time) / h;
  BlendPostures(k0.posture, k1.posture, s, out);
  if (s == 0.0) {
    *out = k0.posture;
    return;
  }
  if (root_interpolation == RootInterpolation::kCatmullRom && keys.size() > 2) {
    // Cubic Hermite with finite-difference (Catmull-Rom) tangents, one-sided at the ends.
    auto tangent = [&](size_t k) -> Eigen::Vector3d {
      const size_t lo = k == 0 ? 0 : k - 1;
      const size_t hi = k + 1 == keys.size() ? k : k + 1;
      return (keys[hi].posture.root_position - keys[lo].posture.root_position) /
             (keys[hi].time - keys[lo].time);
    };
    const Eigen::Vector3d m0 = tangent(i) * h, m1 = tangent(i + 1) * h;
    const double s2 = s * s, s3 = s2 * s;
    out->root_position = (2 * s3 - 3 * s2 + 1) * k0.posture.root_position + (s3 - 2 * s2 + s) * m0 +
                         (-2 * s3 + 3 * s2) * k1.posture.root_position + (s3 - s2) * m1;
  }
}

KeySpacing DetectKeySpacing(const Motion& motion) {
  constexpr int kMaxPeriod = 8;
  constexpr int kMinKeys = 3;
  constexpr double kKeyShare = 0.8;
  const int n = motion.num_frames();
  if (n < 3) return {};
  const size_t joints = motion.frames.front().joint_rotations.size();
  // bend[k]: at frame k (1 .. n-2), the summed change of the rotations' per-step turns.
  std::vector<double> bend(n, 0.0);
  std::vector<Eigen::Vector3d> before(joints + 1), after(joints + 1);
  auto turns = [&](int k, std::vector<Eigen::Vector3d>* out) {
    const Posture& a = motion.frames[k];
    const Posture& b = motion.frames[k + 1];
    (*out)[0] = QuaternionToRotationVector(a.root_orientation.conjugate() * b.root_orientation);
    for (size_t j = 0; j < joints && j < a.joint_rotations.size() && j < b.joint_rotations.size(); ++j) {
      (*out)[j + 1] = QuaternionToRotationVector(a.joint_rotations[j].conjugate() * b.joint_rotations[j]);
    }
  };
  turns(0, &before);
  double total = 0.0;
  for (int k = 1; k + 1 < n; ++k) {
    turns(k, &after);
    for (size_t j = 0; j <= joints; ++j) bend[k] += (after[j] - before[j]).norm();
    total += bend[k];
    std::swap(before, after);
  }
  if (!(total > 1e-9)) return {};
  for (int period = kMaxPeriod; period >= 2; --period) {
    for (int phase = 0; phase < period; ++phase) {
      double on_keys = 0.0;
      int keys = 0;
      for (int k = phase; k + 1 < n; k += period) {
        if (k < 1) continue;
        on_keys += bend[k];
        ++keys;
      }
      if (keys < kMinKeys || on_keys < kKeyShare * total) continue;
      // Most keys bend (a twice finer grid on these keys would have every other one straight).
      int bending = 0;
      for (int k = phase; k + 1 < n; k += period) bending += k >= 1 && bend[k] > 0.05 * on_keys / keys;
      if (bending >= kMinKeys && 2 * bending > keys) return {period, phase};
    }
  }
  return {};
}

Motion KeyframeMotion::ToMotion(double frame_time) const {
  Motion m;
  m.frame_time = frame_time;
  if (keys.empty()) return m;
  const double t0 = keys.front().time;
  const int n = static_cast<int>(std::floor(duration() / frame_time + 1e-9)) + 1;
  m.frames.resize(n);
  for (int k = 0; k < n; ++k) Sample(t0 + k * frame_time, &m.frames[k]);
  return m;
}

}  // namespace charsim::model
