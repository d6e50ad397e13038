#include "sim/plausibility.h"

#include <mujoco/mujoco.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

namespace charsim::sim {
namespace {

// Twice the quadratic coefficient of the least-squares parabola z(t) = a + b t + c t² through
// heights[first..last] at `dt` apart, negated: the downward acceleration; *rms the heights' RMS
// residual about it.
double FallAcceleration(const std::vector<double>& heights, int first, int last, double dt, double* rms) {
  Eigen::Matrix3d normal = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  const double mid = 0.5 * (first + last);
  for (int f = first; f <= last; ++f) {
    const double t = (f - mid) * dt;  // centred: a better-conditioned system
    const Eigen::Vector3d basis(1, t, t * t);
    normal += basis * basis.transpose();
    rhs += basis * heights[f];
  }
  const Eigen::Vector3d coef = normal.ldlt().solve(rhs);
  double sum = 0;
  for (int f = first; f <= last; ++f) {
    const double t = (f - mid) * dt;
    const double r = heights[f] - (coef[0] + coef[1] * t + coef[2] * t * t);
    sum += r * r;
  }
  *rms = std::sqrt(sum / (last - first + 1));
  return -2 * coef[2];
}

// Per frame of `motion`: the centre of mass's height and the body's lowest geom's distance to what
// it could stand on (beyond kProbeMargin: its height over the floor or support under it), counted
// from `level` (see AssessReference). False when the body has no colliding geom.
struct FrameHeights {
  std::vector<double> com_z, lowest;
  double level = 0;
};
bool MeasureFrames(const CompiledModel& c, const model::Motion& motion, FrameHeights* out) {
  const mjModel* m = c.model();
  const int n = motion.num_frames();
  out->com_z.assign(n, 0.0);
  out->lowest.assign(n, 0.0);
  // The body's geoms get a margin of kProbeMargin in a copy of the model, so that MuJoCo's
  // collision finds each within it of the floor, a support box or a handhold's slab, with the
  // distance: the real shapes (a foot half on a box stands on it), not a height over a cell.
  std::unique_ptr<mjModel, void (*)(mjModel*)> probe(mj_copyModel(nullptr, m), mj_deleteModel);
  for (int g = 0; g < m->ngeom; ++g) {
    if (IsBodyGeom(m, g)) probe->geom_margin[g] = kProbeMargin;
  }
  if (std::none_of(probe->geom_margin, probe->geom_margin + m->ngeom, [](mjtNum v) { return v == kProbeMargin; })) return false;  // no body geom
  MjDataPtr data(mj_makeData(probe.get()));
  mjData* d = data.get();
  double body_mass = 0;
  for (int b = 0; b < m->nbody; ++b) {
    if (!IsWorldBody(m, b)) body_mass += m->body_mass[b];
  }
  std::vector<double> hint(m->nq, 0.0);
  for (int f = 0; f < n; ++f) {
    c.PostureToQpos(motion.frames[f], f > 0 ? hint.data() : nullptr, d->qpos);
    std::copy(d->qpos, d->qpos + m->nq, hint.begin());
    c.PlaceHandholds(d, f * motion.frame_time);
    mj_kinematics(probe.get(), d);
    mj_collision(probe.get(), d);
    double z = 0;
    for (int b = 0; b < m->nbody; ++b) {
      if (!IsWorldBody(m, b)) z += m->body_mass[b] * d->xipos[3 * b + 2];
    }
    out->com_z[f] = body_mass > 0 ? z / body_mass : 0.0;
    double low = std::numeric_limits<double>::infinity();
    for (int i = 0; i < d->ncon; ++i) {
      const mjContact& con = d->contact[i];
      if (IsWorldBody(m, m->geom_bodyid[con.geom1]) != IsWorldBody(m, m->geom_bodyid[con.geom2])) low = std::min(low, con.dist);
    }
    if (!std::isfinite(low) || d->ncon >= probe->nconmax) {
      // Nothing within the margin (or more contacts than MuJoCo keeps): the lowest geom's height
      // over the floor or support under it.
      for (int g = 0; g < m->ngeom; ++g) {
        if (IsBodyGeom(m, g)) low = std::min(low, c.GeomHeightAboveSupport(d, g));
      }
    }
    out->lowest[f] = low;
  }
  // Heights count from the level the body is down to in kStandingQuantile of the frames, where
  // that is above the floor: sim.floor lowest puts the floor under the deepest dip of a mocap foot,
  // a few centimetres under every stance.
  std::vector<double> sorted = out->lowest;
  const size_t q = std::min(sorted.size() - 1, static_cast<size_t>(kStandingQuantile * sorted.size()));
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(q), sorted.end());
  out->level = std::isfinite(sorted[q]) ? std::max(0.0, sorted[q]) : 0.0;
  return true;
}

// The airborne runs of the measured frames, each fitted and classed.
std::vector<AirborneRun> FindRuns(const FrameHeights& h, double dt, double gravity) {
  const int n = static_cast<int>(h.lowest.size());
  std::vector<AirborneRun> runs;
  auto airborne = [&](int f) { return h.lowest[f] - h.level > kAirborneHeight; };
  for (int f = 0; f < n;) {
    if (!airborne(f)) {
      ++f;
      continue;
    }
    int last = f;
    while (last + 1 < n && airborne(last + 1)) ++last;
    const int frames = last - f + 1;
    if (frames >= kAirborneMinFrames && (frames - 1) * dt >= kAirborneMinSeconds) {
      AirborneRun run;
      run.first = f;
      run.last = last;
      run.fall_accel = FallAcceleration(h.com_z, f, last, dt, &run.fit_rms);
      run.flight = run.fall_accel >= kFlightGravityFraction * gravity && run.fit_rms <= kFlightFitRms;
      runs.push_back(run);
    }
    f = last + 1;
  }
  return runs;
}

}  // namespace

ReferencePhysics AssessReference(const CompiledModel& c, const model::Motion& motion) {
  ReferencePhysics out;
  out.gravity = -c.model()->opt.gravity[2];
  FrameHeights h;
  if (motion.num_frames() == 0 || !MeasureFrames(c, motion, &h)) return out;
  const double dt = motion.frame_time;
  out.runs = FindRuns(h, dt, out.gravity);
  double flight_weighted = 0;
  int flight_frames = 0, floating_frames = 0;
  for (const AirborneRun& run : out.runs) {
    const int frames = run.last - run.first + 1;
    if (run.flight) {
      flight_frames += frames;
      flight_weighted += frames * run.fall_accel;
    } else {
      floating_frames += frames;
    }
  }
  out.flight_s = flight_frames * dt;
  out.floating_s = floating_frames * dt;
  out.flight_accel = flight_frames > 0 ? flight_weighted / flight_frames : 0.0;
  if (out.flight_s >= kTimeScaleMinFlight && out.gravity > 0 && std::abs(out.flight_accel / out.gravity - 1) > kTimeScaleTolerance) {
    out.time_scale = std::sqrt(out.flight_accel / out.gravity);
  }
  return out;
}

}  // namespace charsim::sim
