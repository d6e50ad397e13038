// charsim benchmarks. Run: build/charsim_bench (or `make bench`).
//   BM_ParseBvh          MB/s reading the largest train clip (a generated 120 Hz clip without ../shared)
//   BM_ForwardKinematics postures/s on that clip's skeleton
//   BM_BareStep          mj_step alone on the compiled model of the CMU walk (or the keyframed walk)
//   BM_TrackedStep       the full track job on the same model and clip: control, recording, metrics
// The ratio TrackedStep / BareStep per step is the controller's and recorder's cost.
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <fstream>
#include <sstream>

#include "control/tracker.h"
#include "model/bvh.h"
#include "model/config.h"
#include "model/keyframe_io.h"
#include "model/kinematics.h"

namespace {

namespace fs = std::filesystem;
using namespace charsim;

// The largest BVH in ../shared/mocap/train, or a generated one (the keyframed walk at 120 Hz,
// written 10 times over) when ../shared is absent.
const std::string& BenchBvhText(std::string* name) {
  static std::string text, source;
  if (text.empty()) {
    const fs::path dir = fs::path(CHARSIM_SHARED_DIR) / "mocap/train";
    std::error_code ec;
    uintmax_t best = 0;
    if (fs::is_directory(dir, ec)) {
      for (const auto& e : fs::directory_iterator(dir)) {
        if (e.path().extension() == ".bvh" && e.file_size() > best) {
          best = e.file_size();
          source = e.path().string();
        }
      }
    }
    if (!source.empty()) {
      std::ifstream in(source, std::ios::binary);
      std::ostringstream ss;
      ss << in.rdbuf();
      text = ss.str();
    } else {
      const model::Clip walk = model::ReadMotionFile("configs/motions/walk.yaml");
      model::Motion m = walk.keyframes->ToMotion(1.0 / 120.0);
      const size_t n = m.frames.size();
      for (int r = 1; r < 10; ++r) m.frames.insert(m.frames.end(), m.frames.begin(), m.frames.begin() + n);
      std::ostringstream out;
      model::WriteBvh(out, walk.skeleton, walk.layout, m);
      text = out.str();
      source = "generated walk (120 Hz x 10)";
    }
  }
  if (name) *name = source;
  return text;
}

void BM_ParseBvh(benchmark::State& state) {
  std::string name;
  const std::string& text = BenchBvhText(&name);
  for (auto _ : state) {
    std::istringstream in(text);
    const model::Clip c = model::ReadBvh(in, name, {}, text.size());
    benchmark::DoNotOptimize(c.motion.frames.data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * text.size()));
  state.SetLabel(fs::path(name).filename().string());
}
BENCHMARK(BM_ParseBvh)->Unit(benchmark::kMillisecond);

void BM_ForwardKinematics(benchmark::State& state) {
  std::string name;
  std::istringstream in(BenchBvhText(&name));
  const model::Clip c = model::ReadBvh(in, name);
  model::SkeletonPose pose;
  size_t f = 0;
  for (auto _ : state) {
    model::ForwardKinematics(c.skeleton, c.motion.frames[f], &pose);
    benchmark::DoNotOptimize(pose.joint_positions.data());
    f = (f + 1) % c.motion.frames.size();
  }
  state.counters["postures/s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.SetLabel(fmt::format("{} segments", c.skeleton.num_segments()));
}
BENCHMARK(BM_ForwardKinematics);

model::Clip TrackClip() {
  const fs::path cmu = fs::path(CHARSIM_SHARED_DIR) / "mocap/train/cmu_12_01_walk.bvh";
  std::error_code ec;
  return fs::exists(cmu, ec) ? model::ReadBvhFile(cmu.string()) : model::ReadMotionFile("configs/motions/walk.yaml");
}

// The tracked run and a replay of it with bare mj_step (same model, initial state, controls and
// steps): their difference is what control, reference sampling, recording and metrics cost.
struct Replay {
  model::Clip clip;
  YAML::Node config;
  control::TrackLog log;
  sim::CompiledModel compiled;
};

Replay& GetReplay(bool assisted) {
  static std::unique_ptr<Replay> cache[2];
  std::unique_ptr<Replay>& r = cache[assisted ? 1 : 0];
  if (!r) {
    r = std::make_unique<Replay>();
    r->clip = TrackClip();
    r->config = DefaultConfig();
    if (assisted) SetConfigValue(r->config, "control.assist.enabled=true");
    control::TrackHooks hooks;
    hooks.log = &r->log;
    control::Track(r->clip, r->config, hooks);
    const control::TrackConfig tc = control::ReadTrackConfig(r->config);
    r->compiled = control::CompileForTrack(r->clip, tc);  // the model Track itself simulates
  }
  return *r;
}

// Steps a fresh state through the logged controls with bare mj_step.
void ReplayOnce(const Replay& r, mjData* d) {
  const mjModel* m = r.compiled.model();
  mj_resetData(m, d);
  std::copy(r.log.qpos0.begin(), r.log.qpos0.end(), d->qpos);
  std::copy(r.log.qvel0.begin(), r.log.qvel0.end(), d->qvel);
  for (long i = 0; i < r.log.steps; ++i) {
    if (i % r.log.control_every == 0) {
      const size_t k = static_cast<size_t>(i / r.log.control_every);
      std::copy_n(r.log.ctrl.begin() + k * m->nu, m->nu, d->ctrl);
      std::copy_n(r.log.root_force.begin() + k * 6, 6, d->qfrc_applied);
    }
    mj_step(m, d);
  }
}

void BM_BareStep(benchmark::State& state) {
  Replay& r = GetReplay(state.range(0) == 1);
  const mjModel* m = r.compiled.model();
  sim::MjDataPtr d(mj_makeData(m));
  for (auto _ : state) {
    ReplayOnce(r, d.get());
    benchmark::DoNotOptimize(d->qpos);
  }
  // The replay must retrace the tracked run exactly, or the comparison means nothing.
  double drift = 0;
  for (int k = 0; k < m->nq; ++k) drift = std::max(drift, std::abs(d->qpos[k] - r.log.qpos_end[k]));
  state.counters["replay_drift"] = drift;
  state.counters["steps"] = static_cast<double>(r.log.steps);
  state.SetLabel(std::string(state.range(0) ? "assisted " : "unassisted ") + fs::path(r.clip.source).filename().string());
}
BENCHMARK(BM_BareStep)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_TrackedStep(benchmark::State& state) {
  Replay& r = GetReplay(state.range(0) == 1);
  for (auto _ : state) {
    const control::TrackResult result = control::Track(r.clip, r.config);
    benchmark::DoNotOptimize(result.motion.frames.data());
    // The stepping loop only (compiling the model is timed apart, as `compile_s`).
    state.SetIterationTime(result.report["loop_s"].get<double>());
  }
  state.counters["steps"] = static_cast<double>(r.log.steps);
  state.SetLabel(std::string(state.range(0) ? "assisted " : "unassisted ") + fs::path(r.clip.source).filename().string());
}
BENCHMARK(BM_TrackedStep)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseManualTime();

// Both in one iteration, alternating, so that machine noise hits them alike: the counter
// `overhead` is tracked loop time / bare replay time - 1 over all iterations.
void BM_TrackingOverhead(benchmark::State& state) {
  Replay& r = GetReplay(state.range(0) == 1);
  const mjModel* m = r.compiled.model();
  sim::MjDataPtr d(mj_makeData(m));
  double bare_total = 0, tracked_total = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    ReplayOnce(r, d.get());
    bare_total += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const control::TrackResult result = control::Track(r.clip, r.config);
    tracked_total += result.report["loop_s"].get<double>();
    state.SetIterationTime(result.report["loop_s"].get<double>());
  }
  state.counters["bare_ms"] = 1e3 * bare_total / state.iterations();
  state.counters["tracked_ms"] = 1e3 * tracked_total / state.iterations();
  state.counters["overhead"] = tracked_total / bare_total - 1.0;
  state.SetLabel(std::string(state.range(0) ? "assisted " : "unassisted ") + fs::path(r.clip.source).filename().string());
}
BENCHMARK(BM_TrackingOverhead)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseManualTime()->Iterations(6);

// The sampling tracker (no external force) on a walk: clip seconds per wall second with the
// default settings on all cores (`clip_s_per_wall_s`), and the physics steps per second of all
// its rollouts. The CMU walk from ../shared when present, else the embedded keyframed walk.
void BM_SamplingWalk(benchmark::State& state) {
  const std::string cmu = std::string(CHARSIM_SHARED_DIR) + "/mocap/train/" + (state.range(0) ? "sfu_0005_walking001.bvh" : "cmu_12_01_walk.bvh");
  const model::Clip clip = model::ReadMotionFile(fs::exists(cmu) ? cmu : std::string("configs/motions/walk.yaml"));
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.tracker=sampling");
  double clip_s = 0, wall_s = 0, steps = 0, search_s = 0;
  for (auto _ : state) {
    const control::TrackResult result = control::Track(clip, config);
    clip_s += result.report["duration_s"].get<double>();
    wall_s += result.report["wall_s"].get<double>();
    search_s += result.report["search_s"].get<double>();
    steps += result.report["rollout_steps"].get<double>();
    state.SetIterationTime(result.report["wall_s"].get<double>());
    state.counters["success"] = result.report["success"].get<bool>() ? 1 : 0;
    state.counters["mpjpe_m"] = result.report["mpjpe_m"].get<double>();
  }
  state.counters["clip_s_per_wall_s"] = clip_s / wall_s;
  state.counters["rollout_steps_per_s"] = steps / search_s;
  state.SetLabel(fs::path(clip.source).filename().string());
}
BENCHMARK(BM_SamplingWalk)->Arg(0)->Arg(1)->Unit(benchmark::kSecond)->UseManualTime()->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
