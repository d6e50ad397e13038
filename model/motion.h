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

// Where a motion's real samples lie among its frames. A capture solved or keyed at 30 Hz and
// written at 120 Hz has a key every 4th frame and, between keys, frames on the straight line
// (the slerp) from one key to the next: its velocity is a step at every key and constant
// between. `period` 1: every frame is a sample of its own.
struct KeySpacing {
  int period = 1;  // frames from one key to the next
  int phase = 0;   // the first key's frame, in [0, period)
};

// Finds the key spacing of `motion`: the largest period from 2 to 8 (and its phase) whose keys
// carry at least 80 % of the motion's bending (the change of each rotation's per-frame turn, the
// root's and every joint's, summed) and more than half of which bend. In-betweens do not bend; a
// captured motion bends at every frame, about 1 / period of it on any one phase. Needs 3 bending
// keys inside the motion; a still motion, or one too short to tell, is period 1.
KeySpacing DetectKeySpacing(const Motion& motion);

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
