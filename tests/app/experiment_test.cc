// charsim experiment: a 2x2 sweep over two project clips, shards merged equal the full run,
// --resume re-runs nothing, a bad key fails before any run starts, the shipped files load.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <set>
#include <vector>

#include "app/experiment.h"
#include "model/bvh.h"
#include "tests/test_support.h"

namespace charsim {
namespace {

using charsim::testing::ReadText;
using charsim::testing::RunCommand;
using charsim::testing::WriteText;

std::string Cli() { return charsim::testing::CharsimBinary(); }

std::string ExperimentYaml(const std::string& sweep_key = "control.kp_scale") {
  return "motions: [configs/motions/stand.yaml, configs/motions/wave.yaml]\n"
         "base:\n  set: {output.fps: 10}\n"
         "sweep:\n  " + sweep_key + ": [0.5, 1.0]\n  character.strength_scale: [0.8, 1.0]\n"
         "seeds: [3]\n";
}

TEST(Experiment, SweepShardsMergeAndResume) {
  charsim::testing::TempDir dir;
  WriteText(dir.file("exp.yaml"), ExperimentYaml());
  std::string out;
  ASSERT_EQ(RunCommand(Cli() + " experiment " + dir.file("exp.yaml") + " --jobs 2 --out " + dir.file("full"), &out), 0) << out;
  EXPECT_NE(out.find("8 runs in this shard (8 of 8 total), 8 run, 0 resumed, 0 failed"), std::string::npos) << out;
  EXPECT_NE(out.find("best: "), std::string::npos) << out;
  const std::string run = dir.file("full/wave__control.kp_scale=0.5__character.strength_scale=0.8__seed3");
  for (const char* f : {"out.bvh", "report.json", "config.yaml"}) EXPECT_TRUE(std::filesystem::exists(run + "/" + f)) << f;
  EXPECT_NE(ReadText(run + "/config.yaml").find("seed: 3"), std::string::npos);
  const std::string full = ReadText(dir.file("full/results.jsonl"));
  EXPECT_EQ(std::count(full.begin(), full.end(), '\n'), 8);

  // Two shards, merged, equal the unsharded run row for row; thread count does not matter.
  ASSERT_EQ(RunCommand(Cli() + " experiment " + dir.file("exp.yaml") + " --quiet --jobs 1 --shard 0/2 --out " + dir.file("s0"), &out), 0) << out;
  ASSERT_EQ(RunCommand(Cli() + " experiment " + dir.file("exp.yaml") + " --quiet --jobs 2 --shard 1/2 --out " + dir.file("s1"), &out), 0) << out;
  ASSERT_EQ(RunCommand(Cli() + " experiment merge " + dir.file("s0") + " " + dir.file("s1") + " --out " + dir.file("merged"), &out), 0) << out;
  EXPECT_EQ(ReadText(dir.file("merged/results.jsonl")), full);
  EXPECT_EQ(ReadText(dir.file("merged/results.csv")), ReadText(dir.file("full/results.csv")));
  // Same seed and config: the BVH of a run is byte-identical whichever shard and job count ran it.
  // (run index 4: shard 0 of 2, which ran with one job.)
  const std::string sharded_bvh = ReadText(dir.file("s0/wave__control.kp_scale=0.5__character.strength_scale=0.8__seed3/out.bvh"));
  EXPECT_GT(sharded_bvh.size(), 1000u);
  EXPECT_TRUE(sharded_bvh == ReadText(run + "/out.bvh"));

  // --resume re-runs nothing and leaves the reports as they were.
  const auto before = std::filesystem::last_write_time(run + "/report.json");
  ASSERT_EQ(RunCommand(Cli() + " experiment " + dir.file("exp.yaml") + " --resume --out " + dir.file("full"), &out), 0) << out;
  EXPECT_NE(out.find("0 run, 8 resumed"), std::string::npos) << out;
  EXPECT_EQ(std::filesystem::last_write_time(run + "/report.json"), before);
  EXPECT_EQ(ReadText(dir.file("full/results.jsonl")), full);
}

TEST(Experiment, ABadKeyFailsBeforeAnyRun) {
  charsim::testing::TempDir dir;
  WriteText(dir.file("bad.yaml"), ExperimentYaml("control.kpscale"));
  std::string out;
  EXPECT_EQ(RunCommand(Cli() + " experiment " + dir.file("bad.yaml") + " --out " + dir.file("o"), &out), 2);
  EXPECT_NE(out.find("bad.yaml:5: sweep: unknown key 'control.kpscale' (did you mean 'control.kp_scale'?)"), std::string::npos) << out;
  EXPECT_FALSE(std::filesystem::exists(dir.file("o")));
  WriteText(dir.file("bad2.yaml"), "motions: [configs/motions/stand.yaml]\nsweeps: {}\n");
  EXPECT_EQ(RunCommand(Cli() + " experiment " + dir.file("bad2.yaml") + " --out " + dir.file("o"), &out), 2);
  EXPECT_NE(out.find("unknown key 'sweeps' in the experiment (did you mean 'sweep'?)"), std::string::npos) << out;
  EXPECT_EQ(RunCommand(Cli() + " experiment " + dir.file("bad2.yaml") + " --shard 2/2", &out), 2);
}

TEST(Experiment, ARunsTranslationScaleIsTheOneItsConfigSets) {
  // The keyframed walk with its root moving 8 times too little for its OFFSETs: auto scales it
  // back, 1 keeps it, and each run writes its BVH in the file's own units.
  charsim::testing::TempDir dir;
  const model::Motion shrunk = charsim::testing::WriteShrunkWalk(dir.file("shrunk.bvh"));
  WriteText(dir.file("exp.yaml"), "motions: [" + dir.file("shrunk.bvh") + "]\nbase:\n  set: {output.fps: 10, control.assist.enabled: true}\n"
                                   "sweep:\n  character.translation_scale: [auto, 1]\n");
  std::string out;
  ASSERT_EQ(RunCommand(Cli() + " experiment " + dir.file("exp.yaml") + " --quiet --out " + dir.file("o"), &out), 0) << out;
  for (const auto& [id, scale] : {std::pair<const char*, const char*>{"auto", "\"translation_scale\": 7.99"}, {"1", "\"translation_scale\": 1.0"}}) {
    const std::string run = dir.file(std::string("o/shrunk__character.translation_scale=") + id + "__seed0");
    EXPECT_NE(ReadText(run + "/report.json").find(scale), std::string::npos) << id;
    model::BvhReadOptions as_written;
    as_written.translation_scale = 1.0;
    const model::Clip sim = model::ReadBvhFile(run + "/out.bvh", as_written);
    EXPECT_NEAR(sim.motion.frames[0].root_position.y(), shrunk.frames[0].root_position.y(), 0.002) << id;
  }
}

}  // namespace
}  // namespace charsim

namespace charsim {
namespace {

TEST(Experiment, MotionGlobsExpandSorted) {
  charsim::testing::TempDir dir;
  charsim::testing::WriteText(dir.file("glob.yaml"), "motions: [" + charsim::testing::SourceDir() + "/configs/motions/s*.yaml]\n");
  std::string out;
  ASSERT_EQ(charsim::testing::RunCommand(Cli() + " experiment " + dir.file("glob.yaml") + " --jobs 2 --out " + dir.file("o"), &out), 0) << out;
  const std::string rows = charsim::testing::ReadText(dir.file("o/results.jsonl"));
  const size_t squat = rows.find("\"run_id\":\"squat__seed0\""), stand = rows.find("\"run_id\":\"stand__seed0\"");
  ASSERT_NE(squat, std::string::npos) << rows;
  ASSERT_NE(stand, std::string::npos) << rows;
  EXPECT_LT(squat, stand);
  charsim::testing::WriteText(dir.file("none.yaml"), "motions: [" + charsim::testing::SourceDir() + "/configs/motions/zz*.yaml]\n");
  EXPECT_EQ(charsim::testing::RunCommand(Cli() + " experiment " + dir.file("none.yaml"), &out), 2);
  EXPECT_NE(out.find("matches no file"), std::string::npos) << out;
}

// The experiment files shipped in configs/experiments load and check: every key and swept value,
// and every motion found (a clip renamed in ../shared, or a key renamed in the schema, fails here
// rather than an hour into a batch). Files that read ../shared are skipped when it is absent.
TEST(Experiment, ShippedFilesLoad) {
  const bool shared = !charsim::testing::TrainClips().empty();
  int loaded = 0, skipped = 0;
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(charsim::testing::SourceDir() + "/configs/experiments")) {
    if (entry.path().extension() == ".yaml") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 4u);
  for (const auto& file : files) {
    if (!shared && ReadText(file.string()).find("shared/mocap") != std::string::npos) {
      ++skipped;
      continue;
    }
    const app::Experiment e = app::LoadExperiment(file.string());
    EXPECT_FALSE(e.runs.empty()) << file;
    ++loaded;
    if (file.stem() != "sampling_targets") continue;
    // Issue 5's grid: the six short clips x seeds 0-2, every run with the sampling tracker.
    EXPECT_EQ(e.runs.size(), 18u);
    std::set<std::string> motions;
    for (const app::ExperimentRun& run : e.runs) {
      EXPECT_EQ(run.config["control"]["tracker"].as<std::string>(), "sampling") << run.id;
      EXPECT_TRUE(std::filesystem::exists(run.motion)) << run.motion;
      motions.insert(std::filesystem::path(run.motion).filename().string());
    }
    EXPECT_EQ(motions.size(), 6u);
  }
  EXPECT_GT(loaded, 0) << "gains.yaml reads only the project's own motions";
  if (skipped > 0) std::cout << skipped << " shipped experiment(s) read ../shared/mocap, which is absent: not loaded\n";
}

}  // namespace
}  // namespace charsim
