// How physically a reference motion itself moves, with the compiled body's masses, before any
// simulation (the report's reference_* keys). A body under gravity that leaves everything it stands
// on falls: its centre of mass follows a parabola of the world's gravity. A clip whose centre of
// mass falls faster in its flights plays faster than it was captured (its frame time is too short);
// one whose body is off everything without falling floats (hovering mocap feet). No simulation can
// follow either exactly; these numbers say how far off the input is.
#pragma once

#include <vector>

#include "model/motion.h"
#include "sim/compile.h"

namespace charsim::sim {

// A frame is airborne when no colliding geom of the body is within kAirborneHeight (m) of what it
// could stand on (the floor, a support box, the slab of a handhold that is there), as MuJoCo's
// collision measures it with the body's geoms given a margin of kProbeMargin (m).
inline constexpr double kAirborneHeight = 0.03, kProbeMargin = 0.1;
// ... counted from the height the body's lowest geom is at or below in this fraction of the frames,
// where that is above what it stands on (a floor put under the deepest dip of a mocap foot).
inline constexpr double kStandingQuantile = 0.2;
// Airborne runs of fewer frames than this, or shorter than kAirborneMinSeconds, are not assessed:
// a parabola through fewer frames is noise.
inline constexpr int kAirborneMinFrames = 4;
inline constexpr double kAirborneMinSeconds = 0.05;
// An airborne run whose centre of mass falls at this fraction of gravity or more, on a parabola its
// heights keep to within kFlightFitRms (m, RMS), is a flight; any other floats (it falls slower or
// not at all, or only for part of the run: feet hovering before and after a small jump).
inline constexpr double kFlightGravityFraction = 0.6, kFlightFitRms = 0.005;

// One run of airborne frames.
struct AirborneRun {
  int first = 0, last = 0;  // frames
  // The downward acceleration (m/s²) of the centre of mass over the run: twice the quadratic
  // coefficient of the least-squares parabola through its heights.
  double fall_accel = 0;
  double fit_rms = 0;  // m, the heights' RMS residual about that parabola
  bool flight = false;  // fall_accel >= kFlightGravityFraction of gravity, fit_rms <= kFlightFitRms
};

struct ReferencePhysics {
  std::vector<AirborneRun> runs;  // in time order
  double flight_s = 0;            // frames in flights times the frame time
  double flight_accel = 0;        // the flights' fall_accel, weighted by their frames (0 without flights)
  double floating_s = 0;          // frames in the other runs times the frame time
  double gravity = 0;             // the model's (m/s², positive)
  // When the flights (at least kTimeScaleMinFlight s of them) fall more than kTimeScaleTolerance
  // off gravity (the train clips' real jumps fall at 8.7-10.7 m/s²): the factor the frame time
  // would need to be multiplied by for them to fall at it, sqrt(flight_accel / gravity); else 1.
  double time_scale = 1;
};
inline constexpr double kTimeScaleMinFlight = 0.1, kTimeScaleTolerance = 0.25;

// Assesses every frame of `motion` (the clip the compiled model follows, in its frame) with
// `c`'s masses, floor, supports and handholds.
ReferencePhysics AssessReference(const CompiledModel& c, const model::Motion& motion);

}  // namespace charsim::sim
