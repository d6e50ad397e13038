// Motions: fixed-interval frames, and keyframes evaluated by interpolation.
#pragma once

#include <vector>

#include "model/posture.h"

namespace charsim::model {

// Blends two postures of the same skeleton: slerp (shortest arc) for rotations, linear for
// positions. `t` in [0, 1]; t = 0 gives `a` exactly, t = 1 gives `b` exactly. `out` is resized
// only if its size differs (no allocation when reused).
void BlendPostures(const Posture& a, const Posture& b, double t, Posture* out);

// Fixed-interval motion: frame k is at time k * frame_time.
struct Motion {
  // Seconds between frames (> 0 when there are frames).
  double frame_time = 1.0 / 30.0;
  std::vector<Posture> frames;

  int num_frames() const { return static_cast<int>(frames.size()); }
  // Time of the last frame, seconds (0 for fewer than two frames).
  double duration() const { return frames.size() < 2 ? 0.0 : (frames.size() - 1) * frame_time; }
  // Posture at time `t` seconds, clamped to [0, duration], blended between the two nearest frames.
  // Requires at least one frame.
  void Sample(double t, Posture* out) const;
};

// How a keyframed root position is interpolated between keys.
enum class RootInterpolation { kLinear, kCatmullRom };

// Keyframed motion: postures at increasing key times, sampled at any time. Rotations are slerped
// on the shortest arc; the root position is linear or Catmull-Rom (a C1 Hermite spline with
// finite-difference tangents). Sampling exactly at a key returns that key.
struct KeyframeMotion {
  struct Key {
    double time = 0.0;  // seconds, strictly increasing over keys
    Posture posture;
  };
  std::vector<Key> keys;
  RootInterpolation root_interpolation = RootInterpolation::kCatmullRom;

  double duration() const { return keys.empty() ? 0.0 : keys.back().time - keys.front().time; }
  // Posture at time `t` (clamped to the first and last keys). Requires at least one key.
  void Sample(double t, Posture* out) const;
  // Samples at a fixed frame time from the first key to the last (inclusive when it falls on a
  // frame).
  Motion ToMotion(double frame_time) const;
};

}  // namespace charsim::model
