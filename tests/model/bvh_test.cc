// BVH import and export: formats the wild produces, malformed input, exact round trips.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <sstream>

#include "model/bvh.h"
#include "model/error.h"
#include "model/keyframe_io.h"
#include "model/kinematics.h"
#include "tests/test_support.h"

namespace charsim::model {
namespace {

using charsim::testing::NearVector;
using charsim::testing::SameRotation;

constexpr const char* kSimple = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
  JOINT Leg
  {
    OFFSET 3 -2 0
    CHANNELS 1 Xrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 90 2 0 0 0 0 0 0 0
1.5 91 2 90 0 0 10 20 30 -45
)";

Clip Parse(const std::string& text, const std::string& name = "test.bvh") {
  std::istringstream in(text);
  return ReadBvh(in, name);
}

std::string ErrorOf(const std::string& text) {
  try {
    Parse(text);
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

TEST(Bvh, ReadsHierarchyChannelsAndFrames) {
  const Clip c = Parse(kSimple);
  ASSERT_EQ(c.skeleton.num_segments(), 3);
  EXPECT_EQ(c.skeleton.segments()[1].name, "Spine");
  EXPECT_EQ(c.skeleton.joints()[0].dof, 3);
  EXPECT_EQ(c.skeleton.joints()[0].euler_order, EulerOrder::kZXY);
  EXPECT_EQ(c.skeleton.joints()[1].dof, 1);
  EXPECT_TRUE(NearVector(c.skeleton.joints()[1].axis, Eigen::Vector3d::UnitX(), 0));
  EXPECT_EQ(c.layout.num_channels(), 10);
  ASSERT_EQ(c.motion.num_frames(), 2);
  EXPECT_DOUBLE_EQ(c.motion.frame_time, 0.0333333);
  const Posture& f = c.motion.frames[1];
  EXPECT_TRUE(NearVector(f.root_position, {1.5, 91, 2}, 0));
  EXPECT_TRUE(SameRotation(f.root_orientation, Eigen::Quaterniond(Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ())), 1e-12));
  const double d = std::numbers::pi / 180;
  const Eigen::Quaterniond spine = Eigen::AngleAxisd(10 * d, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(20 * d, Eigen::Vector3d::UnitX()) *
                                   Eigen::AngleAxisd(30 * d, Eigen::Vector3d::UnitY());
  EXPECT_TRUE(SameRotation(f.joint_rotations[0], spine, 1e-12));
  EXPECT_TRUE(SameRotation(f.joint_rotations[1], Eigen::Quaterniond(Eigen::AngleAxisd(-45 * d, Eigen::Vector3d::UnitX())), 1e-12));
  EXPECT_EQ(c.skeleton.segments()[1].end_sites.at(0).name, "Spine_end");
}

TEST(Bvh, AcceptsWhatTheWildWrites) {
  // Tabs, CRLF, blank lines, trailing spaces, lower-case keywords, scientific notation, '+',
  // '{' on the name line, "Frames:" and "Frame Time:" with odd spacing.
  const std::string odd =
      "hierarchy\r\n\r\nroot Hips {\r\n\toffset\t0\t0\t0  \r\n\tchannels 3 Xposition Yposition Zposition\r\n"
      "\tend site\r\n\t{\r\n\t\tOFFSET 0 1e1 0\r\n\t}\r\n}\r\nmotion\r\n\r\nFrames:\t2\r\nFrame Time:   0.04\r\n"
      "1.5e0 +2 -3E-1\r\n\r\n4 5 6   \r\n";
  const Clip c = Parse(odd);
  ASSERT_EQ(c.motion.num_frames(), 2);
  EXPECT_TRUE(NearVector(c.motion.frames[0].root_position, {1.5, 2, -0.3}, 1e-15));
  EXPECT_TRUE(NearVector(c.skeleton.segments()[0].end_sites[0].offset, {0, 10, 0}, 0));
  EXPECT_EQ(c.skeleton.num_joints(), 0);
}

TEST(Bvh, ZeroFramesAndNoMotionSection) {
  std::string zero = kSimple;
  zero = zero.substr(0, zero.find("Frames:")) + "Frames: 0\nFrame Time: 0.01\n";
  EXPECT_EQ(Parse(zero).motion.num_frames(), 0);
  std::string none = kSimple;
  none = none.substr(0, none.find("MOTION"));
  const Clip c = Parse(none);
  EXPECT_EQ(c.motion.num_frames(), 0);
  EXPECT_EQ(c.skeleton.num_segments(), 3);
}

TEST(Bvh, PositionChannelsOnJointsReplaceTheOffset) {
  const std::string text = R"(HIERARCHY
ROOT Root
{
  OFFSET 100 0 0
  CHANNELS 6 Zrotation Xrotation Yrotation Xposition Yposition Zposition
  JOINT Child
  {
    OFFSET 0 10 0
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.1
0 0 0 7 8 9 0 12 0 0 0 0
)";
  const Clip c = Parse(text);
  const Posture& p = c.motion.frames[0];
  EXPECT_TRUE(NearVector(p.root_position, {7, 8, 9}, 0));  // channels replace the root OFFSET
  ASSERT_EQ(p.joint_translations.size(), 1u);
  EXPECT_TRUE(NearVector(p.joint_translations[0], {0, 12, 0}, 0));
  SkeletonPose pose;
  ForwardKinematics(c.skeleton, p, &pose);
  EXPECT_TRUE(NearVector(pose.joint_positions[0], {7, 20, 9}, 1e-12));
}

TEST(Bvh, MalformedInputNamesFileLineAndWhatWasExpected) {
  const std::string s = kSimple;
  auto replace = [&](const std::string& from, const std::string& to) {
    std::string t = s;
    t.replace(t.find(from), from.size(), to);
    return t;
  };
  EXPECT_EQ(ErrorOf(""), "test.bvh: expected HIERARCHY, got an empty file");
  EXPECT_EQ(ErrorOf("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n"), "test.bvh:4: unexpected end of file: expected '}' (1 still open)");
  EXPECT_EQ(ErrorOf(replace("1.5 91 2 90 0 0 10 20 30 -45", "1.5 91 2 90 0 0 10 20 30")), "test.bvh:29: expected 10 values in frame 1, got 9");
  EXPECT_EQ(ErrorOf(replace("1.5 91 2 90 0 0 10 20 30 -45\n", "")), "test.bvh:28: unexpected end of file: expected 2 frames, got 1");
  EXPECT_EQ(ErrorOf(replace("1.5 91", "1.5x 91")), "test.bvh:29: expected a number, got '1.5x'");
  EXPECT_EQ(ErrorOf(replace("1.5 91", "nan 91")), "test.bvh:29: expected a number, got 'nan'");
  EXPECT_EQ(ErrorOf(replace("JOINT Leg", "JOINT Spine")), "test.bvh:15: duplicate joint name 'Spine'");
  EXPECT_EQ(ErrorOf(replace("  JOINT Leg", "  BONE Leg")), "test.bvh:15: expected ROOT, JOINT, End Site, OFFSET, CHANNELS, '{', '}' or MOTION, got 'BONE'");
  EXPECT_EQ(ErrorOf(replace("CHANNELS 1 Xrotation", "CHANNELS 2 Xrotation")), "test.bvh:18: expected 2 channel names, got 1");
  EXPECT_EQ(ErrorOf(replace("CHANNELS 1 Xrotation", "CHANNELS 1 Wrotation")), "test.bvh:18: expected a channel name (Xposition ... Zrotation), got 'Wrotation'");
  EXPECT_EQ(ErrorOf(replace("OFFSET 3 -2 0", "OFFSET 3 -2")), "test.bvh:17: expected 3 numbers after OFFSET, got 2");
  EXPECT_EQ(ErrorOf(replace("Frames: 2", "Frames: two")), "test.bvh:26: expected a whole number of frames, got 'two'");
  EXPECT_EQ(ErrorOf(replace("Frame Time: 0.0333333", "Frame Time: 0")), "test.bvh:27: expected a positive frame time, got '0'");
  EXPECT_EQ(ErrorOf(s + "ROOT B\n"), "no error");  // rows after the declared frames are ignored with a warning
  EXPECT_EQ(ErrorOf(replace("MOTION", "ROOT Other\n{\nOFFSET 0 0 0\n}\nMOTION")), "test.bvh:25: multiple ROOT hierarchies are not supported");
}

TEST(Bvh, ExtraRowsAreReportedAsAWarning) {
  const Clip c = Parse(std::string(kSimple) + "1 2 3 4 5 6 7 8 9 10\n");
  EXPECT_EQ(c.motion.num_frames(), 2);
  ASSERT_EQ(c.warnings.size(), 1u);
  EXPECT_EQ(c.warnings[0], "test.bvh: declares 2 frames but has 1 more data rows; they were ignored");
}

TEST(Bvh, AbsurdHeadersAreRefusedBeforeAllocating) {
  // 10^12 frames declared in a tiny file: refused as truncated, without reserving them.
  std::string s = kSimple;
  s.replace(s.find("Frames: 2"), 9, "Frames: 1000000000000");
  EXPECT_EQ(ErrorOf(s), "test.bvh:29: unexpected end of file: expected 1000000000000 frames, got 2");
  // Deep nesting.
  std::string deep = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n";
  for (int i = 0; i < 1100; ++i) deep += "JOINT j" + std::to_string(i) + "\n{\nOFFSET 0 1 0\n";
  EXPECT_NE(ErrorOf(deep).find("nesting deeper than 1000 levels is not supported"), std::string::npos);
}

// Writes `c` with its own layout and raw channels as hints, reads it back, and compares every
// channel to 1e-6 of its magnitude.
void ExpectExactRoundTrip(const Clip& c) {
  std::ostringstream out;
  BvhWriteOptions wo;
  wo.hint_channels = &c.raw_channels;
  wo.hint_frame_time = c.motion.frame_time;
  WriteBvh(out, c.skeleton, c.layout, c.motion, wo);
  const Clip back = Parse(out.str(), c.source + " (written)");
  ASSERT_EQ(back.skeleton.num_segments(), c.skeleton.num_segments());
  ASSERT_EQ(back.layout.channels, c.layout.channels);
  ASSERT_EQ(back.motion.num_frames(), c.motion.num_frames());
  EXPECT_DOUBLE_EQ(back.motion.frame_time, c.motion.frame_time);
  for (int s = 0; s < c.skeleton.num_segments(); ++s) EXPECT_EQ(back.skeleton.segments()[s].name, c.skeleton.segments()[s].name);
  for (int j = 0; j < c.skeleton.num_joints(); ++j) {
    EXPECT_TRUE(NearVector(back.skeleton.joints()[j].parent_attachment, c.skeleton.joints()[j].parent_attachment, 1e-9));
  }
  const int nc = c.layout.num_channels();
  size_t bad = 0;
  double worst = 0;
  for (size_t i = 0; i < c.raw_channels.size(); ++i) {
    const double a = c.raw_channels[i], b = back.raw_channels[i];
    const double err = std::abs(a - b) / std::max(1.0, std::abs(a));
    // Exactly at gimbal lock (middle angle +-90) only the sum of the outer angles is defined; the
    // rotation still matches (checked below).
    if (err > 1e-6) ++bad;
    worst = std::max(worst, err);
  }
  EXPECT_EQ(bad, 0u) << c.source << ": worst relative channel error " << worst << " over " << nc << " channels";
  for (int f = 0; f < c.motion.num_frames(); f += std::max(1, c.motion.num_frames() / 50)) {
    for (int j = 0; j < c.skeleton.num_joints(); ++j) {
      EXPECT_TRUE(SameRotation(back.motion.frames[f].joint_rotations[j], c.motion.frames[f].joint_rotations[j], 1e-7));
    }
  }
}

TEST(Bvh, RoundTripReproducesEveryChannel) { ExpectExactRoundTrip(Parse(kSimple)); }

TEST(Bvh, WriterKeepsCurvesContinuousWithoutHints) {
  Clip c = Parse(kSimple);
  // A root yaw sweeping past 180 degrees.
  c.motion.frames.resize(40, c.motion.frames[0]);
  for (int f = 0; f < 40; ++f) c.motion.frames[f].root_orientation = Eigen::AngleAxisd(f * 0.15, Eigen::Vector3d::UnitY());
  std::ostringstream out;
  WriteBvh(out, c.skeleton, c.layout, c.motion);
  const Clip back = Parse(out.str());
  // Yrotation is root channel 5: it keeps growing beyond 180 instead of wrapping to -180.
  for (int f = 1; f < 40; ++f) {
    const double prev = back.raw_channels[(f - 1) * 10 + 5], cur = back.raw_channels[f * 10 + 5];
    EXPECT_NEAR(cur - prev, 0.15 * 180 / std::numbers::pi, 1e-3) << f;
  }
}

}  // namespace
}  // namespace charsim::model

namespace charsim::model {
namespace {

TEST(Bvh, AMillionJointsAreRefusedEarly) {
  // Only the first 10 001 joints are ever read: the header is refused before the rest is parsed.
  std::string text = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n";
  for (int i = 0; i < 20000; ++i) text += "JOINT j" + std::to_string(i) + "\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}\n";
  text += "}\nMOTION\nFrames: 0\nFrame Time: 0.1\n";
  std::istringstream in(text);
  try {
    ReadBvh(in, "many.bvh");
    FAIL() << "expected an error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("too many joints: more than 10000 are not supported"), std::string::npos) << e.what();
  }
}

TEST(Bvh, ARootTranslationInOtherUnitsThanTheOffsetsIsScaledToThem) {
  // The keyframed walk (feet planted) written with its root moving 8 times too little: a file
  // re-exported with a scale on its bones only. Its stance feet slide through every step.
  const Clip walk = ReadMotionFile("configs/motions/walk.yaml");
  const int up = walk.units.up_axis;
  const TranslationScaleFit as_is = FitTranslationScale(walk.skeleton, walk.motion, up);
  EXPECT_FALSE(as_is.confident);
  EXPECT_NEAR(as_is.scale, 1.0, 0.02);
  Motion shrunk = walk.motion;
  ScaleRootTranslation(1.0 / 8, &shrunk);
  const TranslationScaleFit fit = FitTranslationScale(walk.skeleton, shrunk, up);
  EXPECT_TRUE(fit.confident);
  EXPECT_NEAR(fit.scale, 8.0, 0.08);
  EXPECT_GT(fit.still_scaled, fit.still_as_written + 0.3);

  // Units a file may mix: a root in cm under OFFSETs in m, or in m under OFFSETs in mm.
  for (const double k : {0.01, 1000.0}) {
    Motion mixed = walk.motion;
    ScaleRootTranslation(1.0 / k, &mixed);
    const TranslationScaleFit f = FitTranslationScale(walk.skeleton, mixed, up);
    EXPECT_TRUE(f.confident) << k;
    EXPECT_NEAR(f.scale, k, 0.01 * k);
  }

  std::ostringstream text;
  WriteBvh(text, walk.skeleton, walk.layout, shrunk);
  const Clip read = Parse(text.str(), "shrunk.bvh");
  EXPECT_DOUBLE_EQ(read.units.translation_scale, fit.scale);
  ASSERT_EQ(read.warnings.size(), 1u);
  EXPECT_EQ(read.warnings[0].rfind("shrunk.bvh: the root's translation is in other units than the OFFSETs: scaled by 7.99", 0), 0u) << read.warnings[0];
  ASSERT_EQ(read.motion.num_frames(), walk.motion.num_frames());
  for (int f = 0; f < walk.motion.num_frames(); f += 10) {
    const Eigen::Vector3d& p = walk.motion.frames[f].root_position;
    EXPECT_TRUE(NearVector(read.motion.frames[f].root_position, p, 0.01 * p.norm() + 1e-6)) << "frame " << f;
  }
  // Written back with the reader's scale, the file's own translation comes out.
  std::ostringstream back;
  BvhWriteOptions wo;
  wo.translation_scale = read.units.translation_scale;
  WriteBvh(back, read.skeleton, read.layout, read.motion, wo);
  // Given a scale, the reader takes it and fits nothing.
  BvhReadOptions keep;
  keep.translation_scale = 1.0;
  std::istringstream in(text.str()), in_back(back.str());
  const Clip kept = ReadBvh(in, "shrunk.bvh", keep);
  const Clip kept_back = ReadBvh(in_back, "back.bvh", keep);
  ASSERT_EQ(kept_back.raw_channels.size(), kept.raw_channels.size());
  int differ = 0;
  for (size_t i = 0; i < kept.raw_channels.size(); ++i) {
    differ += std::abs(kept_back.raw_channels[i] - kept.raw_channels[i]) > 1e-9 * std::max(1.0, std::abs(kept.raw_channels[i]));
  }
  EXPECT_EQ(differ, 0);
  EXPECT_TRUE(kept.warnings.empty());
  EXPECT_EQ(kept.units.translation_scale, 1.0);
  EXPECT_TRUE(NearVector(kept.motion.frames.back().root_position, shrunk.frames.back().root_position, 1e-6));
  // The walk as it is keeps its translation.
  std::ostringstream same;
  WriteBvh(same, walk.skeleton, walk.layout, walk.motion);
  const Clip consistent = Parse(same.str());
  EXPECT_EQ(consistent.units.translation_scale, 1.0);
  EXPECT_TRUE(consistent.warnings.empty());
}

}  // namespace
}  // namespace charsim::model
