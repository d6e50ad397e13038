#include "sim/belt.h"

#include <algorithm>
#include <cmath>

#include "sim/samples.h"

namespace charsim::sim {
namespace {

// GroundContacts' thresholds (m, m/s).
constexpr double kContactHeight = 0.03, kContactRise = 0.3;
// GroundContacts' floor: this quantile of the body's lowest point over the window, not its
// minimum: mocap feet dip a few centimetres into the floor as they strike and push off (the
// PyMO sample walk's by 3-5 cm, a fifth of the time), and with the dips for the floor a flat
// stance foot stands too high to count, leaving the dips' moving feet for contacts. Taken over
// the frames where the lowest foot does not rise or sink (kContactRise), where there are three:
// a foot whose toes are welded into its box digs the box's toe end into the floor as the heel
// lifts, 8 cm below the stance in eugene-hanada's in-place loops, for a third of the frames.
constexpr double kContactFloorQuantile = 0.2;
// The belt's velocity is averaged over +-kSmoothing s, so that it starts and stops smoothly.
constexpr double kSmoothing = 0.25;

struct Velocity {
  double x = 0, y = 0;
  bool moving = false;
};

double Median(std::vector<double>* v) {
  auto mid = v->begin() + v->size() / 2;
  std::nth_element(v->begin(), mid, v->end());
  return *mid;
}

}  // namespace

std::vector<int> GroundContacts(const MotionSamples& ms, double window_s) {
  const int n = static_cast<int>(ms.frames.size());
  const double dt = ms.frame_dt;
  const int w = std::max(1, static_cast<int>(std::lround(window_s / dt)));
  std::vector<int> out(n, -1);
  // Per sampled frame: the lowest foot geom (-1: none), and whether it holds its height.
  std::vector<int> lowest(n, -1);
  std::vector<char> level(n, 0);
  for (int i = 1; i + 1 < n; ++i) {
    for (size_t k = 0; k < ms.colliding.size(); ++k) {
      if (ms.foot[k] && (lowest[i] < 0 || ms.frames[i][k].low < ms.frames[i][lowest[i]].low)) lowest[i] = static_cast<int>(k);
    }
    const int k = lowest[i];
    level[i] = k >= 0 && std::abs(ms.frames[i + 1][k].low - ms.frames[i - 1][k].low) <= 2 * dt * kContactRise;
  }
  std::vector<double> lows;
  for (int i = 1; i + 1 < n; ++i) {
    const int j0 = std::max(0, i - w), j1 = std::min(n - 1, i + w);
    lows.clear();
    for (int j = j0; j <= j1; ++j) {
      if (level[j]) lows.push_back(ms.body_low[j]);
    }
    if (lows.size() < 3) lows.assign(ms.body_low.begin() + j0, ms.body_low.begin() + j1 + 1);
    auto q = lows.begin() + static_cast<std::ptrdiff_t>(kContactFloorQuantile * static_cast<double>(lows.size() - 1));
    std::nth_element(lows.begin(), q, lows.end());
    const double floor = *q;
    if (level[i] && ms.frames[i][lowest[i]].low <= floor + kContactHeight) out[i] = lowest[i];
  }
  return out;
}

Eigen::Vector2d ShiftAt(const std::vector<Eigen::Vector2d>& shift, double frame_time, double t) {
  if (shift.empty()) return Eigen::Vector2d::Zero();
  const double u = std::clamp(t / frame_time, 0.0, static_cast<double>(shift.size() - 1));
  const size_t i = std::min(static_cast<size_t>(u), shift.size() - 1);
  if (i + 1 >= shift.size()) return shift.back();
  const double a = u - static_cast<double>(i);
  return (1 - a) * shift[i] + a * shift[i + 1];
}

Eigen::Vector2d Belt::At(double t) const { return ShiftAt(shift, frame_time, t); }

Eigen::Vector2d Belt::Acceleration(double t) const {
  const double end = frame_time * static_cast<double>(shift.size() > 0 ? shift.size() - 1 : 0);
  if (shift.size() < 3 || end <= 0) return Eigen::Vector2d::Zero();
  const double h = std::min(kBeltAccelStep, 0.5 * end);
  const double tc = std::clamp(t, h, end - h);
  return (At(tc + h) - 2 * At(tc) + At(tc - h)) / (h * h);
}

Belt InferBelt(const CompiledModel& c, const model::Motion& motion) {
  if (motion.num_frames() < 3) return {};
  const MotionSamples ms = SampleMotion(c, motion);
  const int n = static_cast<int>(ms.frames.size());
  const double dt = ms.frame_dt;
  if (n < 3) return {};
  const int w = std::max(1, static_cast<int>(std::lround(kBeltWindow / dt)));
  // The contact's horizontal velocity at each sampled frame that has one.
  const std::vector<int> contact = GroundContacts(ms, kBeltWindow);
  std::vector<Eigen::Vector2d> slide(n, Eigen::Vector2d::Zero());
  for (int i = 1; i + 1 < n; ++i) {
    if (contact[i] < 0) continue;
    const GeomSample &a = ms.frames[i - 1][contact[i]], &b = ms.frames[i + 1][contact[i]];
    slide[i] = {(b.x - a.x) / (2 * dt), (b.y - a.y) / (2 * dt)};
  }
  // The median contact velocity around each frame, where enough contacts agree on it (`slow`:
  // any speed down to kBeltHoldSpeed; `v`: from kBeltMinSpeed).
  std::vector<Velocity> v(n), slow(n);
  std::vector<double> xs, ys;
  for (int i = 0; i < n; ++i) {
    xs.clear();
    ys.clear();
    for (int j = std::max(0, i - w); j <= std::min(n - 1, i + w); ++j) {
      if (contact[j] < 0) continue;
      xs.push_back(slide[j].x());
      ys.push_back(slide[j].y());
    }
    if (xs.size() < 3) continue;
    const std::vector<double> all_x = xs, all_y = ys;
    const double mx = Median(&xs), my = Median(&ys), speed = std::hypot(mx, my);
    if (speed < kBeltHoldSpeed) continue;
    size_t agree = 0;
    for (size_t q = 0; q < all_x.size(); ++q) agree += (all_x[q] * mx + all_y[q] * my) / speed >= 0.5 * speed;
    if (agree < kBeltAgreement * all_x.size()) continue;
    slow[i] = {mx, my, true};
    if (speed >= kBeltMinSpeed) v[i] = slow[i];
  }
  // Runs of a moving belt; a gap between two runs of about the same velocity is bridged.
  auto same_way = [](const Velocity& a, const Velocity& b) {
    return a.x * b.x + a.y * b.y >= kBeltSameWay * std::hypot(a.x, a.y) * std::hypot(b.x, b.y);
  };
  std::vector<std::pair<int, int>> runs;  // [first, last]
  for (int i = 0; i < n; ++i) {
    if (!v[i].moving) continue;
    if (!runs.empty() && runs.back().second == i - 1) {
      runs.back().second = i;
      continue;
    }
    if (!runs.empty() && (i - runs.back().second) * dt <= kBeltMaxGap) {
      const Velocity& e = v[runs.back().second];
      const double speed = std::max(std::hypot(e.x, e.y), std::hypot(v[i].x, v[i].y));
      if (std::hypot(e.x - v[i].x, e.y - v[i].y) <= kBeltBridgeTolerance * speed || ((i - runs.back().second) * dt <= kBeltWindow && same_way(e, v[i]))) {
        const int g0 = runs.back().second;
        for (int j = g0 + 1; j < i; ++j) {
          const double a = static_cast<double>(j - g0) / (i - g0);
          v[j] = {(1 - a) * e.x + a * v[i].x, (1 - a) * e.y + a * v[i].y, true};
        }
        runs.back().second = i;
        continue;
      }
    }
    runs.emplace_back(i, i);
  }
  // Runs shorter than kBeltMinRun are no belt, but for one over the whole clip (an in-place loop).
  // One that starts (ends) within kBeltWindow of the clip's start (end) was moving there already:
  // the estimate needs contacts on both sides.
  runs.erase(std::remove_if(runs.begin(), runs.end(),
                            [&](const std::pair<int, int>& r) { return (r.second - r.first + 1) * dt < kBeltMinRun && !(r.first == 0 && r.second == n - 1); }),
             runs.end());
  // A run reaches on, both ways, while the belt moves the same way at kBeltHoldSpeed or more (a
  // treadmill speeding up or slowing down), across up to kBeltWindow where contacts of both
  // speeds mix and do not agree.
  // The next frame from `from` (exclusive) towards `limit` (inclusive), at most w frames on,
  // where the slow median moves the same way as v[from]; -1 if none.
  auto reach = [&](int from, int step, int limit) {
    for (int j = from + step, k = 0; k < w && (step < 0 ? j >= limit : j <= limit); j += step, ++k) {
      if (slow[j].moving) return same_way(slow[j], v[from]) ? j : -1;
    }
    return -1;
  };
  for (size_t r = 0; r < runs.size(); ++r) {
    const int floor_i = r == 0 ? 0 : runs[r - 1].second + 1, ceil_i = r + 1 == runs.size() ? n - 1 : runs[r + 1].first - 1;
    for (int step : {-1, +1}) {
      int& end = step < 0 ? runs[r].first : runs[r].second;
      for (int j; (j = reach(end, step, step < 0 ? floor_i : ceil_i)) >= 0;) {
        const Velocity a = v[end], b = slow[j];
        for (int k = end + step; k != j; k += step) {
          const double u = static_cast<double>(k - end) / (j - end);
          v[k] = {(1 - u) * a.x + u * b.x, (1 - u) * a.y + u * b.y, true};
        }
        v[j] = b;
        end = j;
      }
    }
  }
  if (!runs.empty() && runs.front().first <= w) {
    for (int j = 0; j < runs.front().first; ++j) v[j] = v[runs.front().first];
    runs.front().first = 0;
  }
  if (!runs.empty() && runs.back().second >= n - 1 - w) {
    for (int j = runs.back().second + 1; j < n; ++j) v[j] = v[runs.back().second];
    runs.back().second = n - 1;
  }
  std::vector<Eigen::Vector2d> belt(n, Eigen::Vector2d::Zero());
  std::vector<char> moving(n, 0);
  double moving_s = 0, speed_sum = 0;
  for (const auto& [first, last] : runs) {
    for (int i = first; i <= last; ++i) {
      belt[i] = {v[i].x, v[i].y};
      moving[i] = 1;
      speed_sum += std::hypot(v[i].x, v[i].y);
    }
    moving_s += (last - first + 1) * dt;
  }
  if (moving_s == 0) return {};
  // Smoothed, then integrated (trapezoid rule): the root goes against the belt.
  const int h = std::max(0, static_cast<int>(std::lround(kSmoothing / dt)));
  std::vector<Eigen::Vector2d> smooth(n, Eigen::Vector2d::Zero());
  for (int i = 0; i < n; ++i) {
    const int j0 = std::max(0, i - h), j1 = std::min(n - 1, i + h);
    for (int j = j0; j <= j1; ++j) smooth[i] += belt[j];
    smooth[i] /= (j1 - j0 + 1);
  }
  std::vector<Eigen::Vector2d> sampled(n, Eigen::Vector2d::Zero());
  for (int i = 1; i < n; ++i) sampled[i] = sampled[i - 1] - 0.5 * dt * (smooth[i - 1] + smooth[i]);
  Belt out;
  out.frame_time = motion.frame_time;
  out.moving_s = moving_s;
  out.speed_m_s = speed_sum * dt / moving_s;
  out.shift.resize(motion.num_frames());
  out.moving.resize(motion.num_frames());
  for (int f = 0; f < motion.num_frames(); ++f) {
    out.moving[f] = moving[std::min(f / ms.stride, n - 1)];
    const int i = std::min(f / ms.stride, n - 1), i1 = std::min(i + 1, n - 1);
    const double a = i1 == i ? 0.0 : static_cast<double>(f - i * ms.stride) / ms.stride;
    out.shift[f] = (1 - a) * sampled[i] + a * sampled[i1];
  }
  return out;
}

void ShiftRoots(const CompiledModel& c, const Belt& belt, double sign, model::Motion* motion) {
  if (!belt.found()) return;
  const Eigen::Matrix3d to_file = c.R_WF().transpose() / c.scale();
  for (int f = 0; f < motion->num_frames(); ++f) {
    const Eigen::Vector2d s = belt.At(f * motion->frame_time);
    motion->frames[f].root_position += sign * (to_file * Eigen::Vector3d(s.x(), s.y(), 0));
  }
}

}  // namespace charsim::sim
