// Every real clip in ../shared/mocap: it reads, its units are plausible, it round-trips exactly.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "model/bvh.h"
#include "model/error.h"
#include "tests/test_support.h"

namespace charsim::model {
namespace {

TEST(SharedData, EveryTrainClipReadsWithAPlausibleHeight) {
  CHARSIM_REQUIRE_SHARED();
  for (const std::string& path : charsim::testing::TrainClips()) {
    const Clip c = ReadBvhFile(path);
    EXPECT_GT(c.motion.num_frames(), 10) << path;
    const double height_m = c.units.height * c.units.metres_per_unit;
    EXPECT_GT(height_m, 0.9) << path << " unit " << c.units.name;
    EXPECT_LT(height_m, 2.3) << path << " unit " << c.units.name;
  }
}

TEST(SharedData, UpAxisAndUnitsAreDetected) {
  CHARSIM_REQUIRE_SHARED();
  const std::string dir = charsim::testing::SharedDir() + "/mocap/train/";
  EXPECT_EQ(ReadBvhFile(dir + "animdraw_fair1_jumping.bvh").units.up_axis, 2);
  EXPECT_EQ(ReadBvhFile(dir + "cmu_12_01_walk.bvh").units.name, "cmu");
  EXPECT_EQ(ReadBvhFile(dir + "mass_run.bvh").units.name, "cm");
  EXPECT_EQ(ReadBvhFile(dir + "sfu_0005_walking001.bvh").units.name, "inch");
  BvhReadOptions o;
  o.unit = "m";
  EXPECT_EQ(ReadBvhFile(dir + "mass_run.bvh", o).units.metres_per_unit, 1.0);
}

TEST(SharedData, OnlyTheFileWithInconsistentScalesHasItsRootTranslationScaled) {
  CHARSIM_REQUIRE_SHARED();
  // rgbd_102_01cc's OFFSETs are about 9.5 times CMU's, its root translation still in CMU units
  // (../shared/mocap/SOURCES.md). Every other file's translation agrees with its offsets.
  std::vector<std::string> files = charsim::testing::TrainClips();
  for (const std::string& e : charsim::testing::EdgeClips()) files.push_back(e);
  int scaled = 0;
  for (const std::string& path : files) {
    Clip c;
    try {
      c = ReadBvhFile(path);
    } catch (const InputError&) {
      continue;  // the malformed edge files: EveryEdgeFileReadsOrFailsWithALocation
    }
    if (path.find("inconsistent_scale") != std::string::npos) {
      EXPECT_GT(c.units.translation_scale, 8.5) << path;
      EXPECT_LT(c.units.translation_scale, 10.5) << path;
      ++scaled;
    } else {
      EXPECT_EQ(c.units.translation_scale, 1.0) << path;
    }
  }
  EXPECT_EQ(scaled, 1);
}

TEST(SharedData, EveryEdgeFileReadsOrFailsWithALocation) {
  CHARSIM_REQUIRE_SHARED();
  for (const std::string& path : charsim::testing::EdgeClips()) {
    try {
      const Clip c = ReadBvhFile(path);
      EXPECT_GT(c.skeleton.num_segments(), 1) << path;
    } catch (const InputError& e) {
      ADD_FAILURE() << path << ": " << e.what();
    }
  }
  const std::string dir = charsim::testing::SharedDir() + "/mocap/edge/";
  const Clip extra = ReadBvhFile(dir + "assimp_Boxing_Toes_extra_row.bvh");
  EXPECT_EQ(extra.motion.num_frames(), 3069);
  EXPECT_EQ(extra.warnings.size(), 1u);
  EXPECT_EQ(ReadBvhFile(dir + "raz_hierarchy_only_no_motion.bvh").motion.num_frames(), 0);
  EXPECT_DOUBLE_EQ(ReadBvhFile(dir + "pybvh_full_precision_frame_time.bvh").motion.frame_time, 0.0417083750417);
  EXPECT_EQ(ReadBvhFile(dir + "rgbd_02_03_165_joints_25fps.bvh").skeleton.num_segments(), 165);
  EXPECT_EQ(ReadBvhFile(dir + "bvhpython_freebvh_mixamo_colon_names.bvh").skeleton.segments()[0].name, "mixamorig:Hips");
}

TEST(SharedData, EveryClipRoundTripsThroughTheWriter) {
  CHARSIM_REQUIRE_SHARED();
  std::vector<std::string> all = charsim::testing::TrainClips();
  for (const auto& e : charsim::testing::EdgeClips()) all.push_back(e);
  for (const std::string& path : all) {
    SCOPED_TRACE(path);
    const Clip c = ReadBvhFile(path);
    std::ostringstream out;
    BvhWriteOptions wo;
    wo.hint_channels = &c.raw_channels;
    wo.hint_frame_time = c.motion.frame_time;
    wo.translation_scale = c.units.translation_scale;
    WriteBvh(out, c.skeleton, c.layout, c.motion, wo);
    std::istringstream in(out.str());
    const Clip back = ReadBvh(in, path + " (written)");
    ASSERT_EQ(back.raw_channels.size(), c.raw_channels.size());
    ASSERT_EQ(back.layout.channels, c.layout.channels);
    size_t bad = 0;
    double worst = 0;
    for (size_t i = 0; i < c.raw_channels.size(); ++i) {
      const double a = c.raw_channels[i], b = back.raw_channels[i];
      const double err = std::abs(a - b) / std::max(1.0, std::abs(a));
      worst = std::max(worst, err);
      if (err > 1e-6) ++bad;
    }
    EXPECT_EQ(bad, 0u) << "worst relative error " << worst;
  }
}

}  // namespace
}  // namespace charsim::model
