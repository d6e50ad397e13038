// The charsim command line: exit codes, messages, no output on bad input, help everywhere.
#include <gtest/gtest.h>
#include <fmt/format.h>

#include <filesystem>

#include "model/bvh.h"
#include "tests/test_support.h"

namespace charsim {
namespace {

using charsim::testing::RunCommand;

std::string Cli() { return charsim::testing::CharsimBinary(); }

TEST(Cli, HelpOnEverySubcommand) {
  for (const char* c : {"info", "convert", "positions", "config show", "compile", "track", "export", "render", "view", "experiment"}) {
    std::string out;
    EXPECT_EQ(RunCommand(Cli() + " " + c + " --help", &out), 0) << c;
    EXPECT_NE(out.find("Usage"), std::string::npos) << c << ": " << out;
  }
  std::string out;
  EXPECT_EQ(RunCommand(Cli() + " --version", &out), 0);
  EXPECT_EQ(RunCommand(Cli() + " frobnicate", &out), 2);
}

TEST(Cli, MalformedBvhGivesLocationExitTwoAndNoOutput) {
  charsim::testing::TempDir dir;
  charsim::testing::WriteText(dir.file("bad.bvh"), "HIERARCHY\nROOT a\n{\n  OFFSET 0 0\n}\n");
  std::string out;
  EXPECT_EQ(RunCommand(Cli() + " convert " + dir.file("bad.bvh") + " " + dir.file("out.bvh"), &out), 2);
  EXPECT_EQ(out, "charsim: error: " + dir.file("bad.bvh") + ":4: expected 3 numbers after OFFSET, got 2\n");
  EXPECT_FALSE(std::filesystem::exists(dir.file("out.bvh")));
  EXPECT_EQ(RunCommand(Cli() + " track " + dir.file("bad.bvh") + " -o " + dir.file("t.bvh") + " --report " + dir.file("r.json"), &out), 2);
  EXPECT_FALSE(std::filesystem::exists(dir.file("t.bvh")));
  EXPECT_FALSE(std::filesystem::exists(dir.file("r.json")));
  EXPECT_EQ(RunCommand(Cli() + " info " + dir.file("missing.bvh"), &out), 2);
  EXPECT_NE(out.find("missing.bvh: cannot open file"), std::string::npos) << out;
}

TEST(Cli, BadConfigFailsBeforeAnyOutput) {
  charsim::testing::TempDir dir;
  std::string out;
  EXPECT_EQ(RunCommand(Cli() + " track --set control.kp_scal=2 -o " + dir.file("t.bvh") + " --report " + dir.file("r.json"), &out), 2);
  EXPECT_EQ(out, "charsim: error: --set control.kp_scal: unknown key 'control.kp_scal' (did you mean 'control.kp_scale'?)\n");
  EXPECT_FALSE(std::filesystem::exists(dir.file("r.json")));
  charsim::testing::WriteText(dir.file("c.yaml"), "mass: 70\nroles:\n  thigh: {strength: -5}\n");
  EXPECT_EQ(RunCommand(Cli() + " compile configs/motions/stand.yaml --character " + dir.file("c.yaml"), &out), 2);
  EXPECT_NE(out.find("expected a positive character.roles.thigh.strength, got -5"), std::string::npos) << out;
}

TEST(Cli, ConvertInfoPositionsAndRefusingToOverwriteTheInput) {
  charsim::testing::TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Cli() + " convert configs/motions/wave.yaml " + dir.file("wave.bvh"), &out), 0) << out;
  ASSERT_EQ(RunCommand(Cli() + " info --json " + dir.file("wave.bvh"), &out), 0) << out;
  EXPECT_NE(out.find("\"frames\": 121"), std::string::npos) << out;
  EXPECT_NE(out.find("\"unit\": \"m\""), std::string::npos) << out;
  ASSERT_EQ(RunCommand(Cli() + " convert " + dir.file("wave.bvh") + " " + dir.file("wave60.bvh") + " --fps 60 --rotation-order XYZ", &out), 0) << out;
  ASSERT_EQ(RunCommand(Cli() + " info --json " + dir.file("wave60.bvh"), &out), 0);
  EXPECT_NE(out.find("\"frames\": 241"), std::string::npos) << out;
  // Resampling keeps rotations on their slerps: the 30 Hz walk written at 120 Hz has a key every
  // 4th frame and straight in-betweens, which info tells; its 30 Hz frames are all keys.
  ASSERT_EQ(RunCommand(Cli() + " convert configs/motions/walk.yaml " + dir.file("walk.bvh"), &out), 0) << out;
  ASSERT_EQ(RunCommand(Cli() + " convert " + dir.file("walk.bvh") + " " + dir.file("walk120.bvh") + " --fps 120", &out), 0) << out;
  ASSERT_EQ(RunCommand(Cli() + " info --json " + dir.file("walk.bvh"), &out), 0);
  EXPECT_NE(out.find("\"key_period_frames\": 1,"), std::string::npos) << out;
  ASSERT_EQ(RunCommand(Cli() + " info " + dir.file("walk120.bvh"), &out), 0);
  EXPECT_NE(out.find("keyed at 30 Hz: a key every 4 frames from frame 0, linear in-betweens"), std::string::npos) << out;
  ASSERT_EQ(RunCommand(Cli() + " positions " + dir.file("wave.bvh") + " -o " + dir.file("p.csv"), &out), 0) << out;
  const std::string csv = charsim::testing::ReadText(dir.file("p.csv"));
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "frame,time,joint,x,y,z");
  EXPECT_NE(csv.find("0,0.000000,Hips,0.000000,0.950000,0.000000"), std::string::npos);
  EXPECT_EQ(RunCommand(Cli() + " convert " + dir.file("wave.bvh") + " " + dir.file("wave.bvh"), &out), 2);
  EXPECT_NE(out.find("refusing to overwrite the input file"), std::string::npos);
}

TEST(Cli, TrackWritesBvhReportAndFramesAndIsDeterministic) {
  charsim::testing::TempDir dir;
  std::string out;
  for (const char* name : {"a", "b"}) {
    const std::string base = dir.file(name);
    ASSERT_EQ(RunCommand(Cli() + " track configs/motions/stand.yaml --quiet -o " + base + ".bvh --report " + base + ".json --frames-csv " + base + ".csv", &out), 0)
        << out;
  }
  EXPECT_EQ(charsim::testing::ReadText(dir.file("a.bvh")), charsim::testing::ReadText(dir.file("b.bvh")));
  EXPECT_EQ(charsim::testing::ReadText(dir.file("a.csv")), charsim::testing::ReadText(dir.file("b.csv")));
  const std::string report = charsim::testing::ReadText(dir.file("a.json"));
  EXPECT_NE(report.find("\"success\": true"), std::string::npos);
  // No temporary files are left behind.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path())) files += e.is_regular_file();
  EXPECT_EQ(files, 6);
}

TEST(Cli, TrackWritesARescaledRootTranslationBackInTheFilesOwnUnits) {
  charsim::testing::TempDir dir;
  const model::Motion shrunk = charsim::testing::WriteShrunkWalk(dir.file("shrunk.bvh"));
  std::string out;
  // Root assistance keeps the body on the reference: this is about where the output puts it.
  ASSERT_EQ(RunCommand(Cli() + " track " + dir.file("shrunk.bvh") + " --quiet --set control.assist.enabled=true -o " + dir.file("t.bvh") + " --report " + dir.file("r.json"), &out), 0) << out;
  EXPECT_NE(out.find("the root's translation is in other units than the OFFSETs: scaled by 7.99"), std::string::npos) << out;
  const std::string report = charsim::testing::ReadText(dir.file("r.json"));
  EXPECT_NE(report.find("\"translation_scale\": 7.99"), std::string::npos) << report.substr(0, 400);
  // Read as written, the output's root moves as the input's does: by 1/8 of the walk's.
  model::BvhReadOptions as_written;
  as_written.translation_scale = 1.0;
  const model::Clip sim = model::ReadBvhFile(dir.file("t.bvh"), as_written);
  ASSERT_EQ(sim.motion.num_frames(), shrunk.num_frames());
  // (The body settles onto the ground by a few mm in the first step; 8 times less as written.)
  EXPECT_TRUE(charsim::testing::NearVector(sim.motion.frames[0].root_position, shrunk.frames[0].root_position, 0.002));
  const Eigen::Vector3d travel_in = shrunk.frames.back().root_position - shrunk.frames[0].root_position;
  const Eigen::Vector3d travel_out = sim.motion.frames.back().root_position - sim.motion.frames[0].root_position;
  EXPECT_GT(travel_in.norm(), 0.1);
  EXPECT_NEAR(travel_out.norm(), travel_in.norm(), 0.1 * travel_in.norm());
  // With the file's own scale kept, nothing is rescaled.
  ASSERT_EQ(RunCommand(Cli() + " track " + dir.file("shrunk.bvh") + " --quiet --set character.translation_scale=1 -o " + dir.file("k.bvh") + " --report " + dir.file("k.json"), &out), 0) << out;
  EXPECT_EQ(out.find("other units"), std::string::npos) << out;
  EXPECT_NE(charsim::testing::ReadText(dir.file("k.json")).find("\"translation_scale\": 1.0"), std::string::npos);
}

}  // namespace
}  // namespace charsim

namespace charsim {
namespace {

// The MJCF that `charsim compile` writes loads in MuJoCo's own tools (mujoco-testxml, from
// Debian's libmujoco-samples, which install-deps installs): load, save, reload, compare.
TEST(Cli, CompileShowsTheModelTrackSimulatesForATreadmillClip) {
  // arena_louise runs on a treadmill: compile writes the model of the clip in the belt's frame (its
  // deck a support along the run) and says so; with sim.treadmill off, the clip as it is.
  CHARSIM_REQUIRE_SHARED();
  const std::string louise = charsim::testing::SharedDir() + "/mocap/train/arena_louise.bvh";
  charsim::testing::TempDir dir;
  std::string on, off;
  ASSERT_EQ(charsim::testing::RunCommand(Cli() + " compile " + louise + " -o " + dir.file("on.xml") + " --summary", &on), 0) << on;
  ASSERT_EQ(charsim::testing::RunCommand(Cli() + " compile " + louise + " -o " + dir.file("off.xml") + " --summary --set sim.treadmill=off", &off), 0) << off;
  EXPECT_NE(on.find("treadmill: the belt moves for"), std::string::npos) << on;
  EXPECT_EQ(off.find("treadmill"), std::string::npos) << off;
  auto boxes = [](const std::string& mjcf) {
    size_t n = 0;
    for (size_t at = mjcf.find("name=\"support_"); at != std::string::npos; at = mjcf.find("name=\"support_", at + 1)) ++n;
    return n;
  };
  EXPECT_GT(boxes(charsim::testing::ReadText(dir.file("on.xml"))), 5 * boxes(charsim::testing::ReadText(dir.file("off.xml"))));
}

TEST(Cli, CompiledMjcfLoadsInMujocoTestxml) {
  if (charsim::testing::RunCommand("command -v mujoco-testxml") != 0) GTEST_SKIP() << "mujoco-testxml is not installed";
  charsim::testing::TempDir dir;
  std::string out;
  ASSERT_EQ(charsim::testing::RunCommand(Cli() + " compile configs/motions/walk.yaml -o " + dir.file("walk.xml") + " --summary", &out), 0) << out;
  EXPECT_NE(out.find("total mass 70.000 kg"), std::string::npos) << out;
  ASSERT_EQ(charsim::testing::RunCommand("cd " + dir.path().string() + " && mujoco-testxml walk.xml", &out), 0) << out;
  EXPECT_NE(out.find("Comparison of original and saved model"), std::string::npos) << out;
}

}  // namespace
}  // namespace charsim

namespace charsim {
namespace {

// Explicit PD at 50x gains and a 10 ms step diverges within a fraction of a second: the run stops
// there, says so, exits 1 and writes the report but no BVH, unless --keep-partial.
TEST(Cli, DivergenceStopsTheRunWithoutABvh) {
  charsim::testing::TempDir dir;
  const std::string run = Cli() + " track configs/motions/stand.yaml --set control.tracker=pd --set control.kp_scale=50 "
                          "--set sim.timestep=0.01 --set control.rate=100 --report " + dir.file("r.json") + " -o " + dir.file("d.bvh");
  std::string out;
  EXPECT_EQ(charsim::testing::RunCommand(run, &out), 1) << out;
  EXPECT_NE(out.find("The simulation DIVERGED at"), std::string::npos) << out;
  EXPECT_FALSE(std::filesystem::exists(dir.file("d.bvh")));
  const std::string report = charsim::testing::ReadText(dir.file("r.json"));
  EXPECT_NE(report.find("\"status\": \"diverged\""), std::string::npos) << report;
  EXPECT_NE(report.find("\"output\": null"), std::string::npos) << report;
  EXPECT_EQ(charsim::testing::RunCommand(run + " --keep-partial", &out), 1) << out;
  ASSERT_TRUE(std::filesystem::exists(dir.file("d.bvh")));
  const std::string bvh = charsim::testing::ReadText(dir.file("d.bvh"));
  const size_t frames_at = bvh.find("Frames: ");
  ASSERT_NE(frames_at, std::string::npos);
  EXPECT_LT(std::stoi(bvh.substr(frames_at + 8)), 91);  // fewer than the clip's frames
}

}  // namespace
}  // namespace charsim

namespace charsim {
namespace {

// A run killed while it writes leaves no half-written output under the output's name: outputs go
// to a temporary name and are renamed when complete.
TEST(Cli, AKilledRunLeavesNoHalfWrittenOutput) {
  charsim::testing::TempDir dir;
  // The keyframed walk resampled at 1000 Hz: a large BVH whose writing takes a while.
  const std::string big = dir.file("big.bvh");
  std::string out;
  ASSERT_EQ(charsim::testing::RunCommand(Cli() + " convert configs/motions/walk.yaml " + big + " --fps 1000", &out), 0) << out;
  for (int delay_ms : {5, 20, 60}) {
    const std::string target = dir.file("copy.bvh");
    std::filesystem::remove(target);
    // (Built with fmt: GCC 12 warns of a false -Wrestrict overlap in "(" + std::string.)
    charsim::testing::RunCommand(fmt::format("({} convert {} {} --fps 2000 & pid=$!; sleep {}; kill -9 $pid; wait $pid) 2>/dev/null", Cli(), big,
                                             target, delay_ms / 1000.0));
    if (std::filesystem::exists(target)) {
      // Finished before the kill: then it must be complete and readable.
      EXPECT_EQ(charsim::testing::RunCommand(Cli() + " info " + target, &out), 0) << out;
    }
  }
}

}  // namespace
}  // namespace charsim
