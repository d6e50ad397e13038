// Euler <-> quaternion <-> matrix in all six orders, including gimbal lock.
#include <gtest/gtest.h>

#include <numbers>
#include <random>

#include "model/rotation.h"
#include "tests/test_support.h"

namespace charsim::model {
namespace {

using charsim::testing::SameRotation;

constexpr EulerOrder kOrders[] = {EulerOrder::kXYZ, EulerOrder::kXZY, EulerOrder::kYXZ, EulerOrder::kYZX, EulerOrder::kZXY, EulerOrder::kZYX};

Eigen::Matrix3d Axis(int axis, double angle) { return Eigen::AngleAxisd(angle, Eigen::Vector3d::Unit(axis)).toRotationMatrix(); }

TEST(Rotation, EulerToQuaternionIsTheIntrinsicProductInChannelOrder) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (EulerOrder o : kOrders) {
    const Eigen::Vector3i a = AxesOf(o);
    for (int i = 0; i < 100; ++i) {
      const Eigen::Vector3d e(u(rng), u(rng), u(rng));
      const Eigen::Matrix3d expected = Axis(a[0], e[0]) * Axis(a[1], e[1]) * Axis(a[2], e[2]);
      EXPECT_TRUE(SameRotation(EulerToQuaternion(e, o), Eigen::Quaterniond(expected), 1e-12)) << ToString(o);
    }
  }
}

TEST(Rotation, EulerRoundTripReproducesAnglesInThePrincipalRange) {
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> outer(-3.1, 3.1), middle(-1.55, 1.55);
  for (EulerOrder o : kOrders) {
    for (int i = 0; i < 200; ++i) {
      const Eigen::Vector3d e(outer(rng), middle(rng), outer(rng));
      const Eigen::Vector3d back = QuaternionToEuler(EulerToQuaternion(e, o), o);
      EXPECT_NEAR((back - e).norm(), 0.0, 1e-9) << ToString(o);
      // Matrix path gives the same angles.
      EXPECT_NEAR((MatrixToEuler(EulerToQuaternion(e, o).toRotationMatrix(), o) - e).norm(), 0.0, 1e-9);
    }
  }
}

TEST(Rotation, GimbalLockKeepsTheRotation) {
  const double half_pi = std::numbers::pi / 2;
  for (EulerOrder o : kOrders) {
    for (double mid : {half_pi, -half_pi}) {
      for (double a : {-2.0, 0.3, 1.0}) {
        const Eigen::Vector3d e(a, mid, 0.7);
        const Eigen::Quaterniond q = EulerToQuaternion(e, o);
        const Eigen::Vector3d back = QuaternionToEuler(q, o);
        EXPECT_NEAR(std::abs(back[1]), half_pi, 1e-6) << ToString(o);
        EXPECT_TRUE(SameRotation(EulerToQuaternion(back, o), q, 1e-9)) << ToString(o);
        // With a hint, the hint's third angle is kept and the angles are reproduced.
        const Eigen::Vector3d near = QuaternionToEulerNear(q, o, e);
        EXPECT_NEAR((near - e).norm(), 0.0, 1e-6) << ToString(o);
      }
    }
  }
}

TEST(Rotation, NearestBranchFollowsTheHintAcrossWraps) {
  for (EulerOrder o : kOrders) {
    // 200 degrees on the first axis is -160 in the principal range; the hint brings it back.
    const Eigen::Vector3d e(200 * std::numbers::pi / 180, 0.2, -0.4);
    const Eigen::Quaterniond q = EulerToQuaternion(e, o);
    EXPECT_NEAR((QuaternionToEulerNear(q, o, e) - e).norm(), 0.0, 1e-9);
    // The other branch (a + pi, pi - b, c + pi) is found when the hint is near it.
    const Eigen::Vector3d other(e[0] + std::numbers::pi, std::numbers::pi - e[1], e[2] + std::numbers::pi);
    EXPECT_NEAR((QuaternionToEulerNear(q, o, other) - other).norm(), 0.0, 1e-9);
  }
}

TEST(Rotation, OrderNamesParse) {
  for (EulerOrder o : kOrders) EXPECT_EQ(ParseEulerOrder(ToString(o)), o);
  EXPECT_EQ(ParseEulerOrder("zxy"), EulerOrder::kZXY);
  EXPECT_FALSE(ParseEulerOrder("XXY").has_value());
  EXPECT_FALSE(ParseEulerOrder("XY").has_value());
}

TEST(Rotation, RotationVectorRoundTripAndShortestArc) {
  std::mt19937_64 rng(5);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Quaterniond q = charsim::testing::RandomRotation(rng);
    const Eigen::Vector3d v = QuaternionToRotationVector(q);
    EXPECT_LE(v.norm(), std::numbers::pi + 1e-12);
    EXPECT_TRUE(SameRotation(RotationVectorToQuaternion(v), q, 1e-12));
    // -q is the same rotation and gives the same vector.
    Eigen::Quaterniond neg(-q.w(), -q.x(), -q.y(), -q.z());
    EXPECT_NEAR((QuaternionToRotationVector(neg) - v).norm(), 0.0, 1e-9);
  }
  EXPECT_NEAR(QuaternionToRotationVector(Eigen::Quaterniond::Identity()).norm(), 0.0, 1e-15);
}

TEST(Rotation, MeanRotationTakesEachQuaternionOnOneSide) {
  const Eigen::Vector3d axis = Eigen::Vector3d(1, 2, -0.5).normalized();
  const auto about = [&](double deg) { return Eigen::Quaterniond(Eigen::AngleAxisd(deg * std::numbers::pi / 180.0, axis)); };
  // 40, 60 and 80 degrees about one axis, the second given as -q (the same rotation): 60 degrees.
  Eigen::Quaterniond flipped = about(60);
  flipped.coeffs() *= -1.0;
  const Eigen::Quaterniond mean = MeanRotation({about(40), flipped, about(80)});
  EXPECT_NEAR(AngleBetween(mean, about(60)), 0.0, 1e-12);
  EXPECT_NEAR(AngleBetween(MeanRotation({about(-170), about(170)}), about(180)), 0.0, 1e-12);
  EXPECT_NEAR(AngleBetween(MeanRotation({}), Eigen::Quaterniond::Identity()), 0.0, 0.0);
}

}  // namespace
}  // namespace charsim::model
