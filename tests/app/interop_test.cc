// What real clients read: Blender's own BVH importer (../shared/tools/blender_positions.py) must see
// the same joint positions in a file charsim wrote as in the original. Skipped without Blender
// (Debian's `blender`, not installed by install-deps: it is a check for developers) or ../shared.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "tests/test_support.h"

namespace charsim {
namespace {

using Positions = std::map<std::pair<int, std::string>, std::array<double, 3>>;

Positions ReadCsv(const std::string& path) {
  Positions out;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string frame, joint, x, y, z;
    std::getline(ss, frame, ',');
    std::getline(ss, joint, ',');
    std::getline(ss, x, ',');
    std::getline(ss, y, ',');
    std::getline(ss, z, ',');
    out[{std::stoi(frame), joint}] = {std::stod(x), std::stod(y), std::stod(z)};
  }
  return out;
}

TEST(Interop, BlenderReadsOurBvhLikeTheOriginal) {
  CHARSIM_REQUIRE_SHARED();
  if (charsim::testing::RunCommand("command -v blender") != 0) GTEST_SKIP() << "blender is not installed: skipping the Blender interop check";
  const std::string tool = charsim::testing::SharedDir() + "/tools/blender_positions.py";
  charsim::testing::TempDir dir;
  for (const char* clip : {"train/cmu_131_03_hop_3dsmax.bvh", "train/milad_6ch_xyz.bvh", "edge/pybvh_rotation_first_root.bvh"}) {
    SCOPED_TRACE(clip);
    const std::string src = charsim::testing::SharedDir() + "/mocap/" + clip;
    std::string out;
    ASSERT_EQ(charsim::testing::RunCommand(charsim::testing::CharsimBinary() + " convert " + src + " " + dir.file("rt.bvh"), &out), 0) << out;
    for (const auto& [in, csv] : {std::pair{src, dir.file("a.csv")}, std::pair{dir.file("rt.bvh"), dir.file("b.csv")}}) {
      ASSERT_EQ(charsim::testing::RunCommand("blender -b --factory-startup --python " + tool + " -- " + in + " " + csv + " 25", &out), 0) << out;
    }
    const Positions a = ReadCsv(dir.file("a.csv")), b = ReadCsv(dir.file("b.csv"));
    ASSERT_EQ(a.size(), b.size());
    ASSERT_GT(a.size(), 0u);
    double worst = 0;
    for (const auto& [key, p] : a) {
      const auto it = b.find(key);
      ASSERT_NE(it, b.end()) << key.second;
      worst = std::max(worst, std::hypot(p[0] - it->second[0], p[1] - it->second[1], p[2] - it->second[2]));
    }
    EXPECT_LT(worst, 1e-3);  // file units; Blender keeps float32
  }
}

}  // namespace
}  // namespace charsim
