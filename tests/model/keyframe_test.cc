// Skeleton and keyframe YAML: the embedded samples, and errors naming file, line and key.
#include <gtest/gtest.h>

#include <numbers>

#include "model/bvh.h"
#include "model/error.h"
#include "model/keyframe_io.h"
#include "model/kinematics.h"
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

TEST(Keyframes, TheWalksStanceFeetStayWhereTheyArePutDown) {
  // The shipped walk (scripts/make_motions.py: legs by inverse kinematics) walks over still
  // ground. Sampled at 120 Hz, between keys as well: while a toe stays within 8 mm of its lowest
  // height it stays within 1 cm of where it stood at the middle of that stance (the walk before
  // the sixteenth session slid its stance feet 30-40 cm, at up to 2 m/s). Each foot stands 50-70 %
  // of the time and puts itself down at least 5 times, one at least always stands, and the root
  // goes 4 m.
  const Clip c = ReadMotionFile("configs/motions/walk.yaml");
  ASSERT_TRUE(c.keyframes.has_value());
  const double dt = 1.0 / 120, duration = c.keyframes->keys.back().time;
  const int n = static_cast<int>(duration / dt);
  const int toes[2] = {c.skeleton.FindSegment("LeftToeBase").value(), c.skeleton.FindSegment("RightToeBase").value()};
  std::vector<Eigen::Vector3d> toe[2], root;
  Posture posture;
  SkeletonPose pose;
  for (int i = 0; i <= n; ++i) {
    c.keyframes->Sample(i * dt, &posture);
    ForwardKinematics(c.skeleton, posture, &pose);
    for (int f = 0; f < 2; ++f) toe[f].push_back(pose.segment_positions[toes[f]]);
    root.push_back(posture.root_position);
  }
  const auto horizontal = [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return std::hypot(a.x() - b.x(), a.z() - b.z()); };
  std::vector<bool> stands[2];
  for (int f = 0; f < 2; ++f) {
    double lowest = 1e9;
    for (const auto& p : toe[f]) lowest = std::min(lowest, p.y());
    for (const auto& p : toe[f]) stands[f].push_back(p.y() < lowest + 0.008);
    int stances = 0, standing = 0, counted = 0;
    double slide = 0;
    for (int i = 0; i <= n;) {
      if (!stands[f][i]) {
        ++i;
        continue;
      }
      int j = i;
      while (j <= n && stands[f][j]) ++j;  // one stance: samples [i, j)
      ++stances;
      for (int k = i; k < j; ++k) slide = std::max(slide, horizontal(toe[f][k], toe[f][(i + j) / 2]));
      i = j;
    }
    for (int i = 0; i <= n; ++i) {
      if (i * dt < 1.0) continue;  // after the first steps
      standing += stands[f][i];
      ++counted;
    }
    EXPECT_LT(slide, 0.01) << "foot " << f;
    EXPECT_GE(stances, 5) << "foot " << f;
    EXPECT_GT(standing, 0.5 * counted) << "foot " << f;
    EXPECT_LT(standing, 0.7 * counted) << "foot " << f;
  }
  for (int i = 0; i <= n; ++i) EXPECT_TRUE(stands[0][i] || stands[1][i]) << "both feet up at " << i * dt << " s";
  EXPECT_GT(root.back().z() - root.front().z(), 4.0);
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
