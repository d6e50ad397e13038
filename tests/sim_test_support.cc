#include "tests/sim_test_support.h"

#include <algorithm>
#include <cmath>

#include "model/config.h"
#include "model/keyframe_io.h"
#include "sim/character.h"

namespace charsim::testing {

model::Clip MovedStand(const sim::CompiledModel& c, double seconds, const std::function<Eigen::Vector3d(double)>& world_offset) {
  model::Clip clip = model::ReadMotionFile("configs/motions/stand.yaml");
  const model::Posture base = clip.motion.frames.front();
  clip.keyframes.reset();
  clip.motion.frame_time = 1.0 / 60;
  clip.motion.frames.clear();
  for (int k = 0; k <= static_cast<int>(std::lround(seconds * 60)); ++k) {
    model::Posture p = base;
    p.root_position += c.R_WF().transpose() * world_offset(k / 60.0) / c.scale();
    clip.motion.frames.push_back(p);
  }
  return clip;
}

model::Clip MovedStand(double seconds, const std::function<Eigen::Vector3d(double)>& world_offset) {
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const YAML::Node config = DefaultConfig();
  const sim::CompiledModel c = sim::Compile(stand.skeleton, stand.units, sim::ReadCharacterConfig(config["character"], "defaults.yaml"),
                                            sim::ReadPhysicsOptions(config["sim"]), &stand.motion);
  return MovedStand(c, seconds, world_offset);
}

std::function<Eigen::Vector3d(double)> Hops(double g) {
  return [=](double t) {
    if (t < 1.0) return Eigen::Vector3d::Zero().eval();
    const double u = std::fmod(t - 1.0, 0.5);
    return Eigen::Vector3d(0, 0, u < 0.15 ? 0.0 : 0.5 * g * (u - 0.15) * (0.5 - u));
  };
}

Eigen::Vector3d SpeedingBeltTravel(double t) {
  const double r = std::clamp(t - 2.0, 0.0, 1.5);
  return Eigen::Vector3d(-(1.2 * t + 0.8 / 1.5 * 0.5 * r * r + 0.8 * std::max(0.0, t - 3.5)), 0, 0);
}

sim::Belt AcceleratingBelt(const Eigen::Vector2d& a, double seconds) {
  sim::Belt belt;
  belt.frame_time = 1.0 / 60;
  for (int k = 0; k <= static_cast<int>(std::lround(seconds * 60)); ++k) belt.shift.push_back(0.5 * a * std::pow(k / 60.0, 2));
  belt.moving.assign(belt.shift.size(), 1);
  return belt;
}

}  // namespace charsim::testing
