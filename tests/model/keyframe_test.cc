// Skeleton and keyframe YAML: the embedded samples, and errors naming file, line and key.
#include <gtest/gtest.h>

#include <numbers>

#include "model/bvh.h"
#include "model/error.h"
#include "model/keyframe_io.h"
#include "tests/test_support.h"

namespace charsim::model {
namespace {

using charsim::testing::SameRotation;

TEST(Keyframes, EmbeddedDefaultsLoad) {
  const Clip human = ReadSkeletonYaml("configs/skeletons/human.yaml");
  EXPECT_GE(human.skeleton.num_segments(), 20);
  EXPECT_EQ(human.skeleton.joint(human.skeleton.FindJoint("LeftLeg")).dof, 1);
  EXPECT_EQ(human.skeleton.joint(human.skeleton.FindJoint("RightForeArm")).dof, 1);
  EXPECT_EQ(human.skeleton.joint(human.skeleton.FindJoint("LeftUpLeg")).dof, 3);
  EXPECT_GT(human.skeleton.joint(human.skeleton.FindJoint("LeftLeg")).strength[0], 0);
  EXPECT_NEAR(human.skeleton.joint(human.skeleton.FindJoint("LeftLeg")).limits[0].upper, 150 * std::numbers::pi / 180, 1e-12);
  for (const char* m : {"stand", "squat", "wave", "walk"}) {
    const Clip c = ReadMotionFile(std::string("configs/motions/") + m + ".yaml");
    EXPECT_TRUE(c.keyframes.has_value()) << m;
    EXPECT_GT(c.motion.num_frames(), 30) << m;
    EXPECT_NEAR(c.units.height, 1.66, 0.05) << m;
  }
  EXPECT_GE(ReadMotionFile("configs/motions/walk.yaml").duration(), 4.0);
}

TEST(Keyframes, UnnamedJointsHoldTheirPreviousKey) {
  charsim::testing::TempDir dir;
  charsim::testing::WriteText(dir.file("k.yaml"), R"(skeleton: )" + charsim::testing::SourceDir() + R"(/configs/skeletons/human.yaml
fps: 10
keys:
  - {time: 0, joints: {LeftUpLeg: [0, -30, 0], LeftLeg: 40}}
  - {time: 1, joints: {LeftLeg: 10}}
)");
  const Clip c = ReadKeyframes(dir.file("k.yaml"));
  ASSERT_EQ(c.keyframes->keys.size(), 2u);
  const int hip = c.skeleton.FindJoint("LeftUpLeg").value();
  const int knee = c.skeleton.FindJoint("LeftLeg").value();
  const auto& k1 = c.keyframes->keys[1].posture;
  EXPECT_TRUE(SameRotation(k1.joint_rotations[hip], c.keyframes->keys[0].posture.joint_rotations[hip], 0));
  EXPECT_TRUE(SameRotation(k1.joint_rotations[knee], Eigen::Quaterniond(Eigen::AngleAxisd(10 * std::numbers::pi / 180, Eigen::Vector3d::UnitX())), 1e-12));
  EXPECT_EQ(c.motion.num_frames(), 11);
  // Converting to BVH and reading back gives the same frames.
  std::ostringstream out;
  WriteBvh(out, c.skeleton, c.layout, c.motion);
  std::istringstream in(out.str());
  const Clip back = ReadBvh(in, "k.bvh");
  for (int f = 0; f < c.motion.num_frames(); ++f) {
    for (int j = 0; j < c.skeleton.num_joints(); ++j) {
      EXPECT_TRUE(SameRotation(back.motion.frames[f].joint_rotations[j], c.motion.frames[f].joint_rotations[j], 1e-8));
    }
  }
}

TEST(Keyframes, ErrorsNameFileLineAndKey) {
  charsim::testing::TempDir dir;
  const std::string skel = "skeleton: " + charsim::testing::SourceDir() + "/configs/skeletons/human.yaml\n";
  auto error_of = [&](const std::string& body) -> std::string {
    charsim::testing::WriteText(dir.file("bad.yaml"), skel + body);
    try {
      ReadKeyframes(dir.file("bad.yaml"));
    } catch (const InputError& e) {
      return std::string(e.what()).substr(dir.file("").size());
    }
    return "no error";
  };
  EXPECT_EQ(error_of("keys:\n  - {time: 0, joints: {LeftLegg: 3}}\n"), "bad.yaml:3: unknown joint 'LeftLegg' (did you mean 'LeftLeg'?)");
  EXPECT_EQ(error_of("keys:\n  - {time: 1}\n  - {time: 0.5}\n"), "bad.yaml:4: expected key times to increase, got 0.5 after 1");
  EXPECT_EQ(error_of("keys:\n  - {time: 0, joints: {LeftUpLeg: [1, 2]}}\n"), "bad.yaml:3: expected a list of 3 numbers for joint 'LeftUpLeg'");
  EXPECT_EQ(error_of("keys:\n  - {tim: 0}\n"), "bad.yaml:3: unknown key 'tim' in a key (did you mean 'time'?)");
  EXPECT_EQ(error_of("fps: fast\nkeys: []\n"), "bad.yaml:2: expected a number for fps, got 'fast'");
  EXPECT_EQ(error_of("keys:\n  - {time: 0, joints: {LeftLeg: x}}\n"), "bad.yaml:3: expected a number for joint 'LeftLeg', got 'x'");
  EXPECT_EQ(error_of("keys: [\n"), "bad.yaml:3: YAML syntax error: end of sequence flow not found");
}

}  // namespace
}  // namespace charsim::model
