// Forward kinematics on hand-computed chains.
#include <gtest/gtest.h>

#include <numbers>

#include "model/kinematics.h"
#include "tests/test_support.h"

namespace charsim::model {
namespace {

using charsim::testing::NearVector;

Skeleton Chain() {
  RawSkeleton raw;
  RawSkeleton::Node root;
  root.name = "root";
  raw.nodes.push_back(root);
  RawSkeleton::Node a;
  a.name = "a";
  a.parent = 0;
  a.offset = {0, 1, 0};
  raw.nodes.push_back(a);
  RawSkeleton::Node b;
  b.name = "b";
  b.parent = 1;
  b.offset = {0, 2, 0};
  b.end_sites.push_back({"b_end", {1, 0, 0}});
  raw.nodes.push_back(b);
  return Skeleton::Build(raw);
}

TEST(Kinematics, HandComputedTwoLinkChain) {
  const Skeleton sk = Chain();
  Posture p = Posture::Rest(sk.num_joints());
  p.root_position = {1, 0, 0};
  // Root turned 90 degrees about Z: its +Y points to -X.
  p.root_orientation = Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ());
  // Joint a (attaching segment a) turned -90 degrees about Z: segment a's +Y points back to +Y.
  p.joint_rotations[0] = Eigen::AngleAxisd(-std::numbers::pi / 2, Eigen::Vector3d::UnitZ());
  SkeletonPose pose;
  ForwardKinematics(sk, p, &pose);
  EXPECT_TRUE(NearVector(pose.segment_positions[0], {1, 0, 0}, 1e-12));
  EXPECT_TRUE(NearVector(pose.joint_positions[0], {0, 0, 0}, 1e-12));   // 1 along root's +Y = -X
  EXPECT_TRUE(NearVector(pose.joint_positions[1], {0, 2, 0}, 1e-12));   // 2 along a's +Y = +Y
  EXPECT_TRUE(NearVector(pose.end_site_positions[0], {1, 2, 0}, 1e-12));  // b has a's orientation
  EXPECT_EQ(sk.num_dofs(), 6);
}

TEST(Kinematics, JointTranslationsReplaceOffsets) {
  const Skeleton sk = Chain();
  Posture p = Posture::Rest(sk.num_joints());
  p.joint_translations = {{0, 5, 0}, {3, 0, 0}};
  SkeletonPose pose;
  ForwardKinematics(sk, p, &pose);
  EXPECT_TRUE(NearVector(pose.joint_positions[1], {3, 5, 0}, 1e-12));
}

TEST(Kinematics, SkeletonValidationNamesTheProblem) {
  RawSkeleton raw;
  raw.source = "s.yaml";
  RawSkeleton::Node root;
  root.name = "root";
  root.line = 1;
  raw.nodes.push_back(root);
  RawSkeleton::Node a;
  a.name = "root";
  a.parent = 0;
  a.line = 4;
  raw.nodes.push_back(a);
  try {
    Skeleton::Build(raw);
    FAIL() << "expected an error";
  } catch (const std::exception& e) {
    EXPECT_STREQ(e.what(), "s.yaml:4: duplicate joint name 'root'");
  }
  raw.nodes[1].name = "a";
  raw.nodes[1].limits[0] = {1.0, -1.0};
  EXPECT_THROW(Skeleton::Build(raw), std::exception);
}

}  // namespace
}  // namespace charsim::model
