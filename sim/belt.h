// Treadmill clips (sim.treadmill auto). A capture on a treadmill runs in place while the stance
// feet slide backwards with the belt: on a floor that stands still no body can do that, and a
// tracker falls behind at the first stance. Running on a belt of steady speed is the same physics
// as running over still ground in the frame that moves with the belt, so the clip is tracked in
// that frame: every frame's root moves by the distance the belt carried the feet, the stance feet
// stand still, and the simulated motion is moved back onto the belt for the output.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "model/motion.h"
#include "sim/compile.h"

namespace charsim::sim {

// A belt is found where the feet in ground contact slide at a steady velocity: at least
// kBeltMinSpeed (m/s), the median of the contact samples within +-kBeltWindow s, agreed on by
// kBeltAgreement of them (each moving at least half that speed along it), for at least kBeltMinRun
// s in a row. Stretches of a run where too few feet touch (flight, a change of step) are bridged
// by a linear change of velocity when they last at most kBeltWindow s and the velocities on both
// sides are within 25 degrees of each other (kBeltSameWay: the cosine), or when the belt's
// velocity on both sides differs by less than kBeltBridgeTolerance of its speed and they last at
// most kBeltMaxGap s. A run that starts (ends) within kBeltWindow of the clip's start (end) is
// taken to move from the start (to the end). A run found reaches on both ways while the median
// moves the same way at kBeltHoldSpeed or more, agreed on as above, across up to kBeltWindow s
// where it is not agreed on (a treadmill speeding up or slowing down: louise's belt creeps at
// 0.2 m/s over 9-10 s, then speeds up to 1 m/s). Deliberate slides (a dance's glide) last less than
// kBeltMinRun or change direction, and walking on still ground slides a few cm/s at most. A run
// over every frame of a clip shorter than kBeltMinRun is a belt as well: an in-place loop (a game
// engine's walk cycle, whose stance feet slide back at the walk's speed while the root stays).
inline constexpr double kBeltMinSpeed = 0.5, kBeltWindow = 1.0, kBeltAgreement = 0.6, kBeltMinRun = 3.0;
inline constexpr double kBeltAccelStep = 0.05;
inline constexpr double kBeltBridgeTolerance = 0.25, kBeltMaxGap = 3.0, kBeltSameWay = 0.9, kBeltHoldSpeed = 0.15;

struct Belt {
  // Per frame of the motion it was inferred from: the world horizontal shift (m) that holds the
  // stance feet still (minus the belt's travel so far); empty when no belt was found.
  std::vector<Eigen::Vector2d> shift;
  // Per frame: 1 where the belt moves (inside a run), else 0; empty when no belt was found.
  std::vector<char> moving;
  double frame_time = 0;  // s between the entries of `shift`
  double moving_s = 0;    // seconds with the belt moving
  double speed_m_s = 0;   // its mean speed while moving
  bool found() const { return !shift.empty(); }
  // The shift at time t (s): linear between frames, clamped to the motion.
  Eigen::Vector2d At(double t) const;
  // The belt's frame's acceleration against the world at time t (m/s², horizontal): the shift's
  // second difference over +-kBeltAccelStep s (taken inside the motion near its ends). A body
  // tracked in that frame feels m x it, as it feels gravity (zero where the belt's speed is steady).
  Eigen::Vector2d Acceleration(double t) const;
};

// The belt under `motion`'s feet, from the contacts of the foot and toe geoms of `c` (its
// sampled frames, see samples.h); not found for fewer than 3 frames.
Belt InferBelt(const CompiledModel& c, const model::Motion& motion);

// Moves every frame's root by `sign` x the belt's shift at the frame's time (file axes and units
// of `c`): +1 takes a clip off the belt, -1 puts a simulated motion back on it.
void ShiftRoots(const CompiledModel& c, const Belt& belt, double sign, model::Motion* motion);

}  // namespace charsim::sim
