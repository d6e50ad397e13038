// Helpers shared by the sim and control tests: clips made by moving the standing posture, and
// belts of a given travel. They need a compiled model (its world-to-file transform), so they
// live apart from test_support, which links only model.
#pragma once

#include <Eigen/Core>
#include <functional>

#include "model/clip.h"
#include "sim/belt.h"
#include "sim/compile.h"

namespace charsim::testing {

// The embedded standing posture (configs/motions/stand.yaml) as a 60 Hz frame clip of `seconds`,
// frame k's root moved by `world_offset(k / 60)` (world m) through `c`'s world-to-file
// transform: the feet carried over the floor with it.
model::Clip MovedStand(const sim::CompiledModel& c, double seconds, const std::function<Eigen::Vector3d(double)>& world_offset);
// The same through the standing posture's own model with the default character and sim.
model::Clip MovedStand(double seconds, const std::function<Eigen::Vector3d(double)>& world_offset);

// A world offset for MovedStand: standing for 1 s, then hopping every 0.5 s, 0.15 s stances and
// 0.35 s flights on the parabola of gravity `g` (m/s²): 15 cm high at g = 9.81.
std::function<Eigen::Vector3d(double)> Hops(double g);

// A belt's travel (world m, along -x) at time t: 1.2 m/s for 2 s, speeding up steadily to
// 2.0 m/s over 1.5 s (0.53 m/s²), then 2.0 m/s.
Eigen::Vector3d SpeedingBeltTravel(double t);

// A 60 Hz belt moving throughout for `seconds` whose shift is 0.5 a t²: its frame accelerates
// at a from the start.
sim::Belt AcceleratingBelt(const Eigen::Vector2d& a, double seconds);

}  // namespace charsim::testing
