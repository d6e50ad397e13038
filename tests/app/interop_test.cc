// What real clients read: Blender's own BVH importer (../shared/tools/blender_positions.py) must see
// the same joint positions in a file charsim wrote as in the original. Skipped without Blender
// (Debian's `blender`, not installed by install-deps: it is a check for developers) or ../shared.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <algorithm>
#include <map>
#include <vector>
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

// A CSV with a header naming frame, joint, x, y, z among its columns (charsim positions adds time).
Positions ReadCsvByHeader(const std::string& path) {
  Positions out;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> names;
  {
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) names.push_back(c);
  }
  auto col = [&](const char* n) { return static_cast<size_t>(std::find(names.begin(), names.end(), n) - names.begin()); };
  const size_t fi = col("frame"), ji = col("joint"), xi = col("x");
  while (std::getline(in, line)) {
    std::vector<std::string> v;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) v.push_back(c);
    if (v.size() < names.size()) continue;
    out[{std::stoi(v[fi]), v[ji]}] = {std::stod(v[xi]), std::stod(v[xi + 1]), std::stod(v[xi + 2])};
  }
  return out;
}

double WorstDistance(const Positions& ref, const Positions& got, size_t* compared) {
  double worst = 0;
  *compared = 0;
  for (const auto& [key, p] : got) {
    const auto it = ref.find(key);
    if (it == ref.end()) continue;
    ++*compared;
    worst = std::max(worst, std::hypot(p[0] - it->second[0], p[1] - it->second[1], p[2] - it->second[2]));
  }
  return worst;
}

// charsim export of the keyframed walk into DIR/walk.glb, and our own joint positions of it in
// DIR/ref.csv.
void ExportWalkWithReference(const charsim::testing::TempDir& dir) {
  std::string out;
  const std::string cli = charsim::testing::CharsimBinary();
  ASSERT_EQ(charsim::testing::RunCommand(cli + " export configs/motions/walk.yaml -o " + dir.file("walk.glb"), &out), 0) << out;
  ASSERT_EQ(charsim::testing::RunCommand(cli + " positions configs/motions/walk.yaml -o " + dir.file("ref.csv"), &out), 0) << out;
}

// charsim export's .glb read by Blender's glTF importer and by three.js's GLTFLoader: every bone
// where our own kinematics puts the joint, every frame (the keyframed walk is in metres, Y up, as
// glTF is).
TEST(Interop, BlenderReadsOurGlbLikeOurKinematics) {
  if (charsim::testing::RunCommand("command -v blender") != 0) GTEST_SKIP() << "blender is not installed: skipping the Blender glTF check";
  if (charsim::testing::RunCommand("/usr/bin/python3 -c 'import numpy'") != 0) GTEST_SKIP() << "python3-numpy is absent: Blender's glTF importer needs it";
  charsim::testing::TempDir dir;
  ASSERT_NO_FATAL_FAILURE(ExportWalkWithReference(dir));
  std::string out;
  const std::string tool = charsim::testing::SourceDir() + "/scripts/interop/blender_gltf_positions.py";
  ASSERT_EQ(charsim::testing::RunCommand("blender -b --factory-startup --python " + tool + " -- " + dir.file("walk.glb") + " " + dir.file("bl.csv") + " 30", &out), 0) << out;
  ASSERT_NE(out.find("charsim-interop: 21 bones, frames 0..150, 1 meshes"), std::string::npos) << out;
  size_t n = 0;
  const double worst = WorstDistance(ReadCsvByHeader(dir.file("ref.csv")), ReadCsvByHeader(dir.file("bl.csv")), &n);
  EXPECT_EQ(n, 151u * 21u);
  EXPECT_LT(worst, 1e-5);  // metres; float32 in the file
}

TEST(Interop, ThreejsReadsOurGlbLikeOurKinematics) {
  const std::string three = charsim::testing::SourceDir() + "/build/interop";
  if (charsim::testing::RunCommand("command -v node >/dev/null && test -d " + three + "/node_modules/three") != 0) {
    GTEST_SKIP() << "node or three.js is absent: run scripts/interop/setup-threejs.sh to check the glb with three.js's GLTFLoader";
  }
  charsim::testing::TempDir dir;
  ASSERT_NO_FATAL_FAILURE(ExportWalkWithReference(dir));
  std::string out;
  ASSERT_EQ(charsim::testing::RunCommand("cd " + three + " && node threejs_gltf_positions.mjs " + dir.file("walk.glb") + " " + dir.file("t.csv"), &out), 0) << out;
  ASSERT_NE(out.find("charsim-interop: 21 bones, 151 samples"), std::string::npos) << out;
  size_t n = 0;
  const double worst = WorstDistance(ReadCsvByHeader(dir.file("ref.csv")), ReadCsvByHeader(dir.file("t.csv")), &n);
  EXPECT_EQ(n, 151u * 21u);
  EXPECT_LT(worst, 1e-5);
}

TEST(Interop, KhronosValidatorAcceptsOurGlb) {
  const std::string dir_js = charsim::testing::SourceDir() + "/build/interop";
  if (charsim::testing::RunCommand("command -v node >/dev/null && test -d " + dir_js + "/node_modules/gltf-validator") != 0) {
    GTEST_SKIP() << "node or gltf-validator is absent: run scripts/interop/setup-threejs.sh to validate the glb";
  }
  charsim::testing::TempDir dir;
  std::string out;
  const std::string cli = charsim::testing::CharsimBinary();
  // Metres and Y up as glTF is, and a Z-up clip in inches that export converts.
  std::vector<std::string> inputs = {"configs/motions/walk.yaml"};
  const std::string fair = charsim::testing::SharedDir() + "/mocap/train/animdraw_fair1_jumping.bvh";
  if (std::filesystem::exists(fair)) inputs.push_back(fair);
  for (const std::string& in : inputs) {
    ASSERT_EQ(charsim::testing::RunCommand(cli + " export " + in + " -o " + dir.file("a.glb"), &out), 0) << out;
    ASSERT_EQ(charsim::testing::RunCommand("cd " + dir_js + " && node validate_gltf.mjs " + dir.file("a.glb"), &out), 0) << out;
    EXPECT_NE(out.find("\"errors\":0,\"warnings\":0"), std::string::npos) << in << ": " << out;
  }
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
