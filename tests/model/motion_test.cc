// Sampling frames and keyframes.
#include <gtest/gtest.h>

#include <numbers>

#include "model/motion.h"
#include "tests/test_support.h"

namespace charsim::model {
namespace {

using charsim::testing::NearVector;
using charsim::testing::SameRotation;

Posture Make(double x, double angle) {
  Posture p = Posture::Rest(1);
  p.root_position = {x, 0, 0};
  p.joint_rotations[0] = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ());
  return p;
}

TEST(Motion, FramesBlendLinearlyAndSlerp) {
  Motion m;
  m.frame_time = 0.5;
  m.frames = {Make(0, 0), Make(2, 1.0)};
  Posture out;
  m.Sample(0.25, &out);
  EXPECT_TRUE(NearVector(out.root_position, {1, 0, 0}, 1e-12));
  EXPECT_TRUE(SameRotation(out.joint_rotations[0], Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ())), 1e-12));
  m.Sample(-1, &out);
  EXPECT_TRUE(NearVector(out.root_position, {0, 0, 0}, 0));
  m.Sample(9, &out);
  EXPECT_TRUE(NearVector(out.root_position, {2, 0, 0}, 0));
  EXPECT_DOUBLE_EQ(m.duration(), 0.5);
}

TEST(Motion, KeyframesAreExactAtKeysAndTakeTheShortestArc) {
  KeyframeMotion k;
  k.keys = {{0.0, Make(0, 0)}, {1.0, Make(1, 3.0)}, {3.0, Make(5, -3.0)}};
  Posture out;
  for (const auto& key : k.keys) {
    k.Sample(key.time, &out);
    EXPECT_TRUE(NearVector(out.root_position, key.posture.root_position, 0));
    EXPECT_TRUE(SameRotation(out.joint_rotations[0], key.posture.joint_rotations[0], 0));
  }
  // 3.0 rad to -3.0 rad: the short way passes through pi, not through 0.
  k.Sample(2.0, &out);
  EXPECT_TRUE(SameRotation(out.joint_rotations[0], Eigen::Quaterniond(Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitZ())), 1e-9));
}

TEST(Motion, CatmullRomRootIsSmoothAndLinearIsLinear) {
  KeyframeMotion k;
  k.keys = {{0.0, Make(0, 0)}, {1.0, Make(1, 0)}, {2.0, Make(4, 0)}, {3.0, Make(9, 0)}};
  Posture out;
  k.root_interpolation = RootInterpolation::kLinear;
  k.Sample(1.5, &out);
  EXPECT_NEAR(out.root_position.x(), 2.5, 1e-12);
  k.root_interpolation = RootInterpolation::kCatmullRom;
  // Hermite with tangents m1 = (4-0)/2 = 2, m2 = (9-1)/2 = 4 over [1, 2]: value at the middle is
  // (p1 + p2) / 2 + (m1 - m2) / 8 = 2.5 - 0.25.
  k.Sample(1.5, &out);
  EXPECT_NEAR(out.root_position.x(), 2.25, 1e-12);
  // Continuity of the first derivative across a key.
  Posture a, b;
  const double h = 1e-6;
  k.Sample(1.0 - h, &a);
  k.Sample(1.0 + h, &b);
  const double left = (1.0 - a.root_position.x()) / h, right = (b.root_position.x() - 1.0) / h;
  EXPECT_NEAR(left, right, 1e-4);
}

TEST(Motion, ToMotionSamplesAtTheFrameTime) {
  KeyframeMotion k;
  k.keys = {{0.0, Make(0, 0)}, {1.0, Make(1, 0)}};
  const Motion m = k.ToMotion(0.25);
  ASSERT_EQ(m.num_frames(), 5);
  EXPECT_NEAR(m.frames[2].root_position.x(), 0.5, 1e-12);
  EXPECT_NEAR(m.frames[4].root_position.x(), 1.0, 0);
}

// A swing of one joint and the root, sampled every frame at `rate` (a capture), or keyed every
// `period`-th frame from `phase` with slerped in-betweens (a slower solve written at `rate`).
Motion Swing(double rate, int frames, int period = 1, int phase = 0) {
  auto pose = [&](double t) {
    Posture p = Make(0.3 * t, 0.8 * std::sin(2 * std::numbers::pi * 1.3 * t));
    p.root_orientation = Eigen::AngleAxisd(0.4 * std::sin(2 * std::numbers::pi * 0.7 * t), Eigen::Vector3d::UnitY());
    return p;
  };
  Motion m;
  m.frame_time = 1.0 / rate;
  for (int k = 0; k < frames; ++k) {
    const int key = k - ((k - phase) % period + period) % period;  // the key at or before k
    const double s = static_cast<double>(k - key) / period;
    Posture p;
    BlendPostures(pose(key / rate), pose((key + period) / rate), s, &p);
    m.frames.push_back(p);
  }
  return m;
}

TEST(Motion, KeySpacingFindsInBetweenFrames) {
  for (const auto& [period, phase] : std::vector<std::pair<int, int>>{{4, 0}, {4, 3}, {2, 1}, {3, 0}, {8, 5}}) {
    const KeySpacing keys = DetectKeySpacing(Swing(120, 80, period, phase));
    EXPECT_EQ(keys.period, period) << period << " " << phase;
    EXPECT_EQ(keys.phase, phase) << period << " " << phase;
  }
  // A capture bends at every frame; so does a keyed motion with a little jitter (up to 0.01 rad)
  // on every other frame: its bending is no longer on the keys alone.
  EXPECT_EQ(DetectKeySpacing(Swing(120, 80)).period, 1);
  EXPECT_EQ(DetectKeySpacing(Swing(30, 40)).period, 1);
  Motion noisy = Swing(120, 80, 4);
  for (int k = 1; k < 80; k += 2) noisy.frames[k].joint_rotations[0] *= Eigen::Quaterniond(Eigen::AngleAxisd(0.01 * (k % 3 - 1), Eigen::Vector3d::UnitX()));
  EXPECT_EQ(DetectKeySpacing(noisy).period, 1);
  // Too few keys to tell (2 inside the motion), a still motion, one frame.
  EXPECT_EQ(DetectKeySpacing(Swing(120, 12, 4)).period, 1);
  Motion still;
  still.frames.assign(20, Make(1, 0.5));
  EXPECT_EQ(DetectKeySpacing(still).period, 1);
  still.frames.resize(1);
  EXPECT_EQ(DetectKeySpacing(still).period, 1);
}

}  // namespace
}  // namespace charsim::model
