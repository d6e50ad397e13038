// The body's colliding geoms sampled over a motion's frames (not installed API): what the
// inference of supports (compile.cc) and of a treadmill's belt (belt.cc) read the motion from.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "model/motion.h"
#include "sim/compile.h"

namespace charsim::sim {

struct GeomSample {
  double low, x, y, ex, ey;  // world m: lowest point; centre; horizontal half extents
  double z = 0;              // world m: the centre's height
};
struct MotionSamples {
  std::vector<int> colliding;                   // geom ids
  std::vector<bool> foot;                       // per colliding geom: of a foot or toe segment
  std::vector<bool> hand;                       // per colliding geom: of a hand segment
  std::vector<int> body;                        // per colliding geom: its body's id
  std::vector<std::vector<GeomSample>> frames;  // per sampled frame, per colliding geom
  std::vector<double> body_low;                 // per sampled frame: the body's lowest point
  std::vector<Eigen::Vector2d> com;             // per sampled frame: the centre of mass, horizontal
  int stride = 1;                               // motion frames between sampled frames
  double frame_dt = 0;                          // s between sampled frames
  int still_window = 1;                         // compile.cc's still window, in sampled frames
};

// Every colliding geom of the body at every `stride`-th frame (at most about 6000 sampled frames,
// evenly spread), placed by `c` (its ground shift included).
MotionSamples SampleMotion(const CompiledModel& c, const model::Motion& motion);

// Per sampled frame, the foot or toe geom (an index into `colliding`) that touches the ground, or
// -1: the lowest foot geom, when its lowest point is within 3 cm of the floor, or whatever the
// body stands on, around the frame (the 20th percentile of the body's lowest point within
// +-window_s: mocap feet dip below it as they strike and push off) and it rises or sinks slower
// than 0.3 m/s. Only the lowest: a swing foot skimming the floor moves at twice the body's speed.
// (Defined in belt.cc.)
std::vector<int> GroundContacts(const MotionSamples& ms, double window_s);

}  // namespace charsim::sim
