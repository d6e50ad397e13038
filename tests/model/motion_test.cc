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

}  // namespace
}  // namespace charsim::model
