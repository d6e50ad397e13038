// The sampling tracker: byte-identical results for any thread count, zero external force, exact
// replay of the search's choices, state copies that continue a simulation bit for bit.
#include <gtest/gtest.h>

#include <algorithm>
#include <initializer_list>
#include <functional>
#include <sstream>

#include "control/internal.h"
#include "control/sampling.h"
#include "control/tracker.h"
#include "model/bvh.h"
#include "model/config.h"
#include "model/error.h"
#include "model/keyframe_io.h"
#include "model/kinematics.h"
#include "tests/sim_test_support.h"
#include "tests/test_support.h"

namespace charsim::control {
namespace {

// The embedded keyframed walk cut to its first `seconds`, as fixed-interval frames.
model::Clip ShortWalk(double seconds) {
  model::Clip clip = model::ReadMotionFile("configs/motions/walk.yaml");
  clip.keyframes.reset();
  const int n = static_cast<int>(seconds / clip.motion.frame_time) + 1;
  clip.motion.frames.resize(std::min<size_t>(n, clip.motion.frames.size()));
  return clip;
}

// Sets each "key=value" of `values` in `config`.
void SetAll(YAML::Node& config, std::initializer_list<const char*> values) {
  for (const char* v : values) SetConfigValue(config, v);
}

// A copy of `base` with "key=value" `set` in it.
YAML::Node With(const YAML::Node& base, const std::string& set) {
  YAML::Node config = YAML::Clone(base);
  SetConfigValue(config, set);
  return config;
}

// A small search (fast enough for a unit test) on the sampling tracker: one line of windows
// (survivors 1) with the same samples when backed up, one search (flight_restarts 1) and no
// polish (flight_polish_passes 0), unless a test says otherwise.
YAML::Node SmallSearch(uint64_t seed = 7) {
  YAML::Node config = DefaultConfig();
  for (const std::string s : {"control.tracker=sampling", "control.sampling.samples=6", "control.sampling.iterations=2",
                              "control.sampling.elites=2", "control.sampling.lookahead=0.1", "control.sampling.survivors=1",
                              "control.sampling.backtrack_samples=1", "control.sampling.flight_restarts=1",
                              "control.sampling.flight_polish_passes=0"}) {
    SetConfigValue(config, s);
  }
  SetConfigValue(config, "seed=" + std::to_string(seed));
  return config;
}

// SmallSearch with lost poses backed up past `lost_pose` (m) on a budget of 3, falls on one of 2.
YAML::Node LostPoseSearch(const std::string& lost_pose) {
  YAML::Node config = SmallSearch();
  SetAll(config, {"control.sampling.max_backtracks=2", "control.sampling.max_lost_backtracks=3", "control.sampling.backtracks_per_second=0",
                  "control.sampling.lost_backtracks_per_second=0"});
  SetConfigValue(config, "control.sampling.lost_pose=" + lost_pose);
  return config;
}

// No backtracks, for falls or lost poses: each window is searched once.
void NoBacktracks(YAML::Node& config) {
  SetAll(config, {"control.sampling.max_backtracks=0", "control.sampling.backtracks_per_second=0", "control.sampling.max_lost_backtracks=0",
                  "control.sampling.lost_backtracks_per_second=0"});
}

TrackHooks Threads(int n) {
  TrackHooks hooks;
  hooks.threads = n;
  return hooks;
}

std::string Bvh(const model::Clip& clip, const TrackResult& r) {
  std::ostringstream out;
  model::WriteBvh(out, clip.skeleton, clip.layout, r.motion);
  return out.str();
}

TEST(Sampling, SameSeedGivesByteIdenticalBvhWithOneAndTwoThreads) {
  const model::Clip clip = ShortWalk(0.6);
  const TrackHooks one = Threads(1), two = Threads(2);
  const TrackResult a = Track(clip, SmallSearch(), one);
  const TrackResult b = Track(clip, SmallSearch(), two);
  EXPECT_EQ(Bvh(clip, a), Bvh(clip, b));
  for (const char* key : {"mpjpe_m", "cost_final", "rollout_steps", "backtracks", "windows"}) EXPECT_EQ(a.report[key], b.report[key]) << key;
  // A different seed draws different samples, so the run differs.
  const TrackResult c = Track(clip, SmallSearch(8), two);
  EXPECT_NE(Bvh(clip, a), Bvh(clip, c));
}

TEST(Sampling, TheFootRotationWeightTurnsTheFeetAsTheReferenceDoes) {
  // weights.foot_rotation scores the feet's world orientation against the reference's. Set high,
  // the search keeps the simulated feet turned closer to the reference's than without it.
  const model::Clip clip = ShortWalk(0.6);
  const sim::CompiledModel compiled = CompileForTrack(clip, ReadTrackConfig(SmallSearch()));
  std::vector<int> feet;
  for (size_t i = 0; i < compiled.segments().size(); ++i) {
    if (compiled.segments()[i].role == sim::Role::kFoot) feet.push_back(static_cast<int>(i));
  }
  ASSERT_EQ(feet.size(), 2u);
  auto foot_error = [&](const std::string& weight) {
    YAML::Node config = SmallSearch();
    SetConfigValue(config, "control.sampling.weights.foot_rotation=" + weight);
    const TrackResult r = Track(clip, config);
    EXPECT_TRUE(r.report["success"].get<bool>()) << weight;
    model::SkeletonPose sim_pose, ref_pose;
    double sum = 0;
    int n = 0;
    for (int k = 0; k < r.motion.num_frames(); ++k) {
      model::ForwardKinematics(clip.skeleton, r.motion.frames[k], &sim_pose);
      model::ForwardKinematics(clip.skeleton, clip.motion.frames[k], &ref_pose);
      for (int s : feet) {
        const double angle = sim_pose.segment_orientations[s].angularDistance(ref_pose.segment_orientations[s]);
        sum += angle * angle;
        ++n;
      }
    }
    return sum / n;  // rad²
  };
  const double without = foot_error("0"), with = foot_error("50");
  EXPECT_LT(with, 0.7 * without) << with << " vs " << without;
}

TEST(Sampling, TheBodyWeightKeepsEveryBodyNearerTheReference) {
  // weights.body scores every body's world position against the reference's (the measure the
  // mpjpe averages, squared). Off, the search weighs joint angles, the root, the COM and the end
  // effectors only; on, the simulated bodies stay nearer the reference's.
  // (With the welded support, cop off: with sole, the default for a walk, the short walk's bodies
  // stay nearer without it too, 0.0563 -> 0.0526 m.)
  const model::Clip clip = ShortWalk(0.6);
  auto run = [&](const std::string& weight) {
    YAML::Node config = SmallSearch();
    SetConfigValue(config, "control.support.cop=off");
    SetConfigValue(config, "control.sampling.weights.body=" + weight);
    const TrackResult r = Track(clip, config);
    EXPECT_TRUE(r.report["success"].get<bool>()) << weight;
    EXPECT_EQ(r.report["config"]["control"]["sampling"]["weights"]["body"].get<double>(), std::stod(weight));
    return r.report["mpjpe_m"].get<double>();
  };
  const double without = run("0"), with = run("300");
  EXPECT_LT(with, 0.85 * without) << with << " vs " << without;
}

TEST(Sampling, UsesNoExternalForceAndReplaysItsSearchExactly) {
  const model::Clip clip = ShortWalk(0.6);
  const TrackResult r = Track(clip, SmallSearch());
  const auto& rep = r.report;
  EXPECT_EQ(rep["tracker"], "sampling");
  EXPECT_EQ(rep["assist_impulse_Ns"].get<double>(), 0.0);
  EXPECT_TRUE(rep["replay_exact"].get<bool>()) << rep.dump(2);
  EXPECT_EQ(rep["samples_per_window"].get<int>(), 12);
  EXPECT_EQ(rep["windows"].get<int>(), 6);  // 0.6 s in 0.1 s windows
  EXPECT_GT(rep["rollout_steps"].get<long>(), 12L * 6 * 0.2 * 600 * 0.5);
  EXPECT_GE(rep["backtracks"].get<int>(), 0);
  EXPECT_GT(rep["cost_final"].get<double>(), 0.0);
  EXPECT_GT(rep["corrected_dofs"].get<int>(), 10);
  EXPECT_LE(rep["max_torque_ratio"].get<double>(), 1.0);
  // Rollouts apply the tracker's own fall test at every step, so a run whose committed windows
  // never fell in the search cannot fall when replayed.
  EXPECT_EQ(rep["failed_windows"].get<int>(), 0);
  EXPECT_TRUE(rep["success"].get<bool>());
}

TEST(Sampling, TheLookAheadEndsWithTheClip) {
  // A clip of exactly one window: there is nothing past its end to look ahead to, so each of the
  // 12 rollouts (6 samples x 2 iterations) covers the window only (0.1 s = 60 physics steps at
  // the default 1/600 s), and the commit the window once more. A look-ahead past the end would
  // add 12 x 60 steps.
  const model::Clip clip = ShortWalk(0.1);
  YAML::Node config = SmallSearch();
  SetConfigValue(config, "control.sampling.prune=false");  // every rollout runs to its end
  const TrackResult r = Track(clip, config);
  ASSERT_EQ(r.report["windows"].get<int>(), 1) << r.report.dump(2);
  ASSERT_EQ(r.report["backtracks"].get<int>(), 0);
  ASSERT_EQ(r.report["timestep_s"].get<double>(), 1.0 / 600);  // sim.timestep auto, sampling
  ASSERT_EQ(r.report["sim_steps"].get<long>(), 60);
  EXPECT_EQ(r.report["rollout_steps"].get<long>(), 12L * 60 + 60);
}

TEST(Sampling, PruningChangesNoBitAndRollsOutLess) {
  // Pruned rollouts could be neither elites nor survivors: the same choices, the same bits, for
  // any thread count; fewer physics steps. The default search (survivors 3, so each survivor's
  // elites and the global survivors both bound), shortened.
  const model::Clip clip = ShortWalk(0.6);
  YAML::Node config = DefaultConfig();
  for (const std::string s : {"control.tracker=sampling", "control.sampling.samples=12", "control.sampling.elites=4", "control.sampling.lookahead=0.2"}) {
    SetConfigValue(config, s);
  }
  YAML::Node whole = With(config, "control.sampling.prune=false");
  const TrackResult pruned = Track(clip, config, Threads(2));
  const TrackResult pruned_one = Track(clip, config, Threads(1));
  const TrackResult full = Track(clip, whole, Threads(2));
  EXPECT_EQ(Bvh(clip, pruned), Bvh(clip, full));
  EXPECT_EQ(Bvh(clip, pruned_one), Bvh(clip, full));
  EXPECT_EQ(pruned.report["cost_final"], full.report["cost_final"]);
  EXPECT_EQ(pruned.report["rollout_steps"], pruned_one.report["rollout_steps"]);
  EXPECT_EQ(pruned.report["pruned_rollouts"], pruned_one.report["pruned_rollouts"]);
  EXPECT_EQ(full.report["pruned_rollouts"].get<long>(), 0);
  EXPECT_GT(pruned.report["pruned_rollouts"].get<long>(), 0);
  EXPECT_LT(pruned.report["rollout_steps"].get<long>(), full.report["rollout_steps"].get<long>());
}

TEST(Sampling, ScreeningIsDeterministicAndRollsOutLess) {
  const model::Clip clip = ShortWalk(0.4);
  YAML::Node config = SmallSearch();
  SetConfigValue(config, "control.sampling.lookahead=0.2");
  YAML::Node screened = With(config, "control.sampling.screen=0.5");
  const TrackHooks one = Threads(1), two = Threads(2);
  const TrackResult full = Track(clip, config, one);
  const TrackResult a = Track(clip, screened, one);
  const TrackResult b = Track(clip, screened, two);
  EXPECT_EQ(Bvh(clip, a), Bvh(clip, b));
  EXPECT_TRUE(a.report["replay_exact"].get<bool>());
  // Half the samples skip the 0.2 s look-ahead of each 0.3 s rollout.
  const double ratio = static_cast<double>(a.report["rollout_steps"].get<long>()) / full.report["rollout_steps"].get<long>();
  EXPECT_LT(ratio, 0.8);
  EXPECT_GT(ratio, 0.5);
}

TEST(Sampling, IdBaseIsDeterministicAcrossThreadsAndReplaysExactly) {
  // The inverse-dynamics base (with root-target corrections): the same guarantees.
  const model::Clip clip = ShortWalk(0.4);
  YAML::Node config = SmallSearch();
  SetConfigValue(config, "control.sampling.base=id");
  SetConfigValue(config, "control.sampling.sigma_root_position=0.02");
  const TrackHooks one = Threads(1), two = Threads(2);
  const TrackResult a = Track(clip, config, one);
  const TrackResult b = Track(clip, config, two);
  EXPECT_EQ(Bvh(clip, a), Bvh(clip, b));
  EXPECT_EQ(a.report["assist_impulse_Ns"].get<double>(), 0.0);
  EXPECT_TRUE(a.report["replay_exact"].get<bool>()) << a.report.dump(2);
  // Root position corrections (3) join the joint ones.
  const TrackResult spd = Track(clip, SmallSearch(), one);
  EXPECT_EQ(a.report["corrected_dofs"].get<int>(), spd.report["corrected_dofs"].get<int>() + 3);
  // The mixed base: each window's best sample picks its law; the replay runs the same laws.
  YAML::Node mixed = SmallSearch();
  SetConfigValue(mixed, "control.sampling.base=mixed");
  const TrackResult c = Track(clip, mixed, one);
  const TrackResult d = Track(clip, mixed, two);
  EXPECT_EQ(Bvh(clip, c), Bvh(clip, d));
  EXPECT_TRUE(c.report["replay_exact"].get<bool>()) << c.report.dump(2);
  EXPECT_EQ(c.report["assist_impulse_Ns"].get<double>(), 0.0);
  ASSERT_TRUE(c.report.contains("id_windows"));
  EXPECT_LE(c.report["id_windows"].get<long>(), c.report["windows"].get<long>());
  YAML::Node bad = SmallSearch();
  SetConfigValue(bad, "control.sampling.base=pid");
  EXPECT_THROW(Track(clip, bad), InputError);
}

TEST(Sampling, SearchKeepsTheKeyframedWalkUpLongerThanStablePd) {
  // Stable PD alone falls at 1.02 s; the search, with the same strength and no external force,
  // must get past it.
  const model::Clip clip = ShortWalk(1.4);
  YAML::Node spd = DefaultConfig();
  const TrackResult plain = Track(clip, spd);
  ASSERT_TRUE(plain.report["fell"].get<bool>());
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.tracker=sampling");
  const TrackResult searched = Track(clip, config);
  EXPECT_EQ(searched.report["assist_impulse_Ns"].get<double>(), 0.0);
  const double plain_fall = plain.report["fall_time_s"].get<double>();
  const double searched_fall = searched.report["fell"].get<bool>() ? searched.report["fall_time_s"].get<double>() : 1e9;
  EXPECT_GT(searched_fall, plain_fall + 0.2) << searched.report.dump(2);
}

TEST(Sampling, SurvivorsAreDeterministicAndReplayTheirLineExactly) {
  // Three survivors share the 6 samples (2 each); the committed run is the best last survivor's
  // line of ancestors, which the replay must reproduce bit for bit, with any thread count.
  const model::Clip clip = ShortWalk(0.5);
  YAML::Node config = SmallSearch();
  SetConfigValue(config, "control.sampling.survivors=3");
  const TrackHooks one = Threads(1), two = Threads(2);
  const TrackResult a = Track(clip, config, one);
  const TrackResult b = Track(clip, config, two);
  EXPECT_EQ(Bvh(clip, a), Bvh(clip, b));
  for (const char* key : {"mpjpe_m", "cost_final", "rollout_steps", "backtracks"}) EXPECT_EQ(a.report[key], b.report[key]) << key;
  EXPECT_TRUE(a.report["replay_exact"].get<bool>()) << a.report.dump(2);
  EXPECT_EQ(a.report["assist_impulse_Ns"].get<double>(), 0.0);
  EXPECT_EQ(a.report["survivors"].get<int>(), 3);
  // Another search than the single line's.
  const TrackResult single = Track(clip, SmallSearch(), one);
  EXPECT_NE(Bvh(clip, a), Bvh(clip, single));
}

TEST(Sampling, BackedUpWindowsSearchWithMoreSamples) {
  // A root drift limit of 1 mm makes every sample fall, so every window is backed up to its limit
  // of 3 attempts; with backtrack_samples 2 those searches draw 2, 4 and 8 times the samples (14/3
  // as many; a rollout ends at its fall, so the steps grow less and by an amount that depends on
  // how soon the samples fall).
  const model::Clip clip = ShortWalk(0.3);
  YAML::Node config = SmallSearch();
  SetConfigValue(config, "fall.root_drift=0.001");
  YAML::Node more = With(config, "control.sampling.backtrack_samples=2");
  const TrackResult a = Track(clip, config, Threads(1));
  const TrackResult b = Track(clip, more, Threads(1));
  const TrackResult c = Track(clip, more, Threads(2));
  ASSERT_GT(a.report["backtracks"].get<int>(), 0) << a.report.dump(2);
  EXPECT_EQ(a.report["backtracks"], b.report["backtracks"]);
  EXPECT_GT(b.report["rollout_steps"].get<long>(), 1.5 * a.report["rollout_steps"].get<long>());
  EXPECT_EQ(Bvh(clip, b), Bvh(clip, c));
  EXPECT_TRUE(b.report["replay_exact"].get<bool>());
}

TEST(Sampling, ALostPosesBacktrackKeepsTheSpread) {
  // The walk loses a 2 cm pose (as in AWindowThatLosesThePoseIsBackedUpOnItsOwnBudget), so windows
  // are searched again with more samples but the same spread, whatever backtrack_spread (which
  // widens the search after falls): the same plan with 1, 2 and 4, no committed correction past
  // 3 x 0.15 rad (3 sigma of the largest role sigma), and the same plan with 2 threads.
  const model::Clip clip = ShortWalk(0.6);
  const auto search = [&](const char* spread, int threads) {
    YAML::Node config = LostPoseSearch("0.02");
    SetConfigValue(config, std::string("control.sampling.backtrack_spread=") + spread);
    const TrackConfig tc = ReadTrackConfig(config);
    const sim::CompiledModel compiled = CompileForTrack(clip, tc);
    const double dt = compiled.model()->opt.timestep;
    const int control_every = internal::ControlEvery(compiled.model(), tc);
    const long n_steps = static_cast<long>(std::ceil(clip.duration() / dt - 1e-9));
    return internal::SearchCorrections(clip, compiled, tc, 0.0, n_steps, control_every, {nullptr, nullptr, threads});
  };
  const internal::SamplingOutcome a = search("2", 1);
  ASSERT_EQ(a.lost_backtracks, 3);
  ASSERT_EQ(a.backtracks, 3);
  double most = 0;
  for (const auto& knot : a.plan.knots) {
    for (double v : knot) most = std::max(most, std::abs(v));
  }
  EXPECT_LE(most, 3 * 0.15 + 1e-12);
  EXPECT_EQ(a.plan.knots, search("1", 1).plan.knots);
  EXPECT_EQ(a.plan.knots, search("4", 1).plan.knots);
  EXPECT_EQ(a.plan.knots, search("2", 2).plan.knots);
}

TEST(Sampling, FurtherBacktracksFromOneWindowBackUpFarther) {
  // Every sample falls (a root drift limit of 1 mm): with backtrack_farther 2 the second and third
  // backtrack from a window back up 4 and 8 windows instead of 2, so more windows are searched
  // again for as many backtracks or fewer; still deterministic, still an exact replay.
  const model::Clip clip = ShortWalk(1.2);
  YAML::Node config = SmallSearch();
  SetConfigValue(config, "fall.root_drift=0.001");
  SetConfigValue(config, "control.sampling.lookahead=0");
  SetConfigValue(config, "control.sampling.samples=2");
  SetConfigValue(config, "control.sampling.elites=1");
  YAML::Node farther = YAML::Clone(config);
  SetConfigValue(config, "control.sampling.backtrack_farther=1");
  SetConfigValue(farther, "control.sampling.backtrack_farther=2");  // the default
  const TrackResult a = Track(clip, config, Threads(1));
  const TrackResult b = Track(clip, farther, Threads(1));
  const TrackResult c = Track(clip, farther, Threads(2));
  ASSERT_GT(a.report["backtracks"].get<int>(), 0) << a.report.dump(2);
  const double per_backtrack_a = static_cast<double>(a.report["window_searches"].get<int>() - a.report["windows"].get<int>()) / a.report["backtracks"].get<int>();
  const double per_backtrack_b = static_cast<double>(b.report["window_searches"].get<int>() - b.report["windows"].get<int>()) / b.report["backtracks"].get<int>();
  // A backtrack of k windows searches k + 1 again (those it backed over and its own); k <= 2 without
  // backing up farther (less at the clip's start), up to 8 with it.
  EXPECT_LE(per_backtrack_a, 3.0);
  EXPECT_GT(per_backtrack_a, 2.5);
  EXPECT_GT(per_backtrack_b, per_backtrack_a + 1.0) << per_backtrack_b;
  EXPECT_EQ(Bvh(clip, b), Bvh(clip, c));
  EXPECT_TRUE(b.report["replay_exact"].get<bool>());
}

TEST(Sampling, AWindowThatLosesThePoseIsBackedUpOnItsOwnBudget) {
  // The walk's pose error (the bodies' mean distance from the reference's, relative to the root)
  // passes 2 cm in its windows: each window where it does is backed up, up to 3 times, while the
  // lost poses' budget (max_lost_backtracks 3) lasts; nothing falls, so the falls' budget
  // (max_backtracks 2) is untouched.
  // Deterministic across threads, an exact replay; a threshold no pose reaches changes nothing.
  const model::Clip clip = ShortWalk(0.6);
  const YAML::Node config = LostPoseSearch("0"), lost = LostPoseSearch("0.02"), far = LostPoseSearch("10");
  const TrackResult off = Track(clip, config, Threads(1));
  const TrackResult a = Track(clip, lost, Threads(1));
  const TrackResult b = Track(clip, lost, Threads(2));
  const TrackResult never = Track(clip, far, Threads(1));
  ASSERT_EQ(off.report["backtracks"].get<int>(), 0) << off.report.dump(2);
  EXPECT_EQ(off.report["lost_backtracks"].get<int>(), 0);
  EXPECT_EQ(a.report["lost_backtracks"].get<int>(), 3) << a.report.dump(2);
  EXPECT_EQ(a.report["backtracks"].get<int>(), 3);
  EXPECT_GT(a.report["window_searches"].get<int>(), off.report["window_searches"].get<int>());
  EXPECT_TRUE(a.report["replay_exact"].get<bool>());
  EXPECT_TRUE(Bvh(clip, a) == Bvh(clip, b));
  EXPECT_FALSE(Bvh(clip, a) == Bvh(clip, off));
  EXPECT_TRUE(Bvh(clip, never) == Bvh(clip, off));
  EXPECT_EQ(never.report["lost_backtracks"].get<int>(), 0);
}

TEST(Sampling, AWindowStartingOffThePoseSearchesWithMoreSamples) {
  // escalate_pose: a window whose best start state was reached with a pose error (the lost-pose
  // measure) past the threshold draws escalate_samples x the samples. No lost-pose backtracks
  // here (lost_pose 0), so escalation alone differs. At 2 mm every window but the first starts
  // off the pose; at 10 m none does, and not a bit differs from the search without it.
  const model::Clip clip = ShortWalk(0.6);
  const YAML::Node off = LostPoseSearch("0");
  YAML::Node tight = YAML::Clone(off), never = YAML::Clone(off), once = YAML::Clone(off);
  SetConfigValue(tight, "control.sampling.escalate_pose=0.002");
  SetConfigValue(never, "control.sampling.escalate_pose=10");
  SetConfigValue(once, "control.sampling.escalate_pose=0.002");
  SetConfigValue(once, "control.sampling.escalate_samples=1");
  const TrackResult a = Track(clip, off, Threads(1));
  const TrackResult b = Track(clip, tight, Threads(1));
  const TrackResult c = Track(clip, tight, Threads(2));
  const TrackResult n = Track(clip, never, Threads(1));
  const TrackResult one = Track(clip, once, Threads(1));
  ASSERT_EQ(a.report["backtracks"].get<int>(), 0) << a.report.dump(2);
  ASSERT_EQ(b.report["backtracks"].get<int>(), 0) << b.report.dump(2);
  EXPECT_EQ(a.report["escalated_searches"].get<int>(), 0);
  EXPECT_EQ(b.report["escalated_searches"].get<int>(), b.report["window_searches"].get<int>() - 1) << b.report.dump(2);
  // Twice the samples in all windows but the first: nearly twice the rollout steps (pruning
  // stops some of either run's rollouts early).
  EXPECT_GT(b.report["rollout_steps"].get<long>(), 1.5 * a.report["rollout_steps"].get<long>());
  EXPECT_FALSE(Bvh(clip, a) == Bvh(clip, b));
  EXPECT_TRUE(Bvh(clip, b) == Bvh(clip, c));
  EXPECT_TRUE(b.report["replay_exact"].get<bool>());
  EXPECT_TRUE(Bvh(clip, n) == Bvh(clip, a));
  EXPECT_EQ(n.report["escalated_searches"].get<int>(), 0);
  // escalate_samples 1 counts the windows and draws the same samples: the same bits as off.
  EXPECT_EQ(one.report["escalated_searches"], b.report["escalated_searches"]);
  EXPECT_TRUE(Bvh(clip, one) == Bvh(clip, a));
}

TEST(Sampling, AWalkThatLostItsPoseIsFoundAgain) {
  // SFU's walk with seed 3: without the lost-pose backtrack, its knees twist from 1.4 s on and
  // the pose error reaches 0.35 m (0.189 m over the clip, measured in the thirteenth session);
  // backing up the windows where the best sample's pose error passes lost_pose (7 cm then, 5 cm
  // since the thirtieth session) keeps it on track.
  // (With the feet's orientation scored, weights.foot_rotation 0.25, or every body's position,
  // weights.body 100 since the twenty-eighth session, this seed no longer loses its pose: the
  // test pins the costs that did, 0, whatever the defaults.)
  CHARSIM_REQUIRE_SHARED();
  CHARSIM_SKIP_WHEN_SANITIZED();
  const model::Clip clip = model::ReadMotionFile(charsim::testing::SharedDir() + "/mocap/train/sfu_0005_walking001.bvh");
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.tracker=sampling");
  SetConfigValue(config, "seed=3");
  SetConfigValue(config, "control.sampling.weights.foot_rotation=0");
  SetConfigValue(config, "control.sampling.weights.body=0");
  const TrackResult r = Track(clip, config, Threads(2));
  EXPECT_TRUE(r.report["success"].get<bool>()) << r.report.dump(2);
  EXPECT_GT(r.report["lost_backtracks"].get<int>(), 0);
  EXPECT_LT(r.report["mpjpe_m"].get<double>(), 0.05);
  EXPECT_TRUE(r.report["replay_exact"].get<bool>());
}

TEST(Sampling, AnUnseenWalkDriftingOffIsBackedUpAtFiveCentimetres) {
  // The Mixamo walk (an edge file, never tuned on) with seed 1: its pose error stays just under
  // 7 cm while the body drifts away, so with lost_pose 0.07 (the default until the thirtieth
  // session) no window is backed up and the clip ends at 0.069 m; at 0.05 the drift is searched
  // again (0.048 m in the thirtieth session). With the welded support (cop off): with sole, the
  // default for a walk since the forty-sixth session, it does not drift so (0.038 m either way).
  CHARSIM_REQUIRE_SHARED();
  CHARSIM_SKIP_WHEN_SANITIZED();
  const model::Clip clip = model::ReadMotionFile(charsim::testing::SharedDir() + "/mocap/edge/bvhpython_freebvh_mixamo_colon_names.bvh");
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.tracker=sampling");
  SetConfigValue(config, "seed=1");
  SetConfigValue(config, "control.support.cop=off");
  YAML::Node before = With(config, "control.sampling.lost_pose=0.07");
  const TrackResult r = Track(clip, config, Threads(2));
  const TrackResult b = Track(clip, before, Threads(2));
  EXPECT_TRUE(r.report["success"].get<bool>()) << r.report.dump(2);
  EXPECT_GT(r.report["lost_backtracks"].get<int>(), 0);
  EXPECT_EQ(b.report["lost_backtracks"].get<int>(), 0);
  EXPECT_LT(r.report["mpjpe_m"].get<double>(), 0.05);
  EXPECT_LT(r.report["mpjpe_m"].get<double>(), b.report["mpjpe_m"].get<double>() - 0.01);
  EXPECT_TRUE(r.report["replay_exact"].get<bool>());
}

// A 1.2 s walk searched twice where `trigger` backs up every window: once with the budget
// control.sampling.max_<kind> 2 and <kind>_per_second 0, once with <kind>_per_second 5.
struct BudgetRuns {
  TrackResult fixed, per_second;
  double length = 0;  // s simulated
};
BudgetRuns SpendTheBudget(const std::string& trigger, const std::string& kind) {
  // (The welded support, cop off: with two samples and no look-ahead the walk falls a few times
  // with sole, and the lost poses' test wants none.)
  const model::Clip clip = ShortWalk(1.2);
  YAML::Node config = SmallSearch();
  SetConfigValue(config, "control.support.cop=off");
  for (const std::string& s : {trigger, std::string("control.sampling.lookahead=0"), std::string("control.sampling.samples=2"),
                              std::string("control.sampling.elites=1"), "control.sampling.max_" + kind + "=2",
                              "control.sampling." + kind + "_per_second=0"}) {
    SetConfigValue(config, s);
  }
  YAML::Node longer = With(config, "control.sampling." + kind + "_per_second=5");
  BudgetRuns r{Track(clip, config, Threads(1)), Track(clip, longer, Threads(1))};
  r.length = r.per_second.report["simulated_s"].get<double>();
  return r;
}

TEST(Sampling, TheBacktrackBudgetGrowsWithTheClipsLength) {
  // Every sample falls (a root drift limit of 1 mm), so the search spends its whole budget:
  // max_backtracks on a short clip, backtracks_per_second x the clip's length where that is more.
  const BudgetRuns r = SpendTheBudget("fall.root_drift=0.001", "backtracks");
  const auto& a = r.fixed.report;
  const auto& b = r.per_second.report;
  EXPECT_EQ(a["backtrack_budget"].get<int>(), 2);
  EXPECT_EQ(a["backtracks"].get<int>(), 2);
  EXPECT_NEAR(b["backtrack_budget"].get<int>(), 5 * r.length, 0.5) << r.length;
  EXPECT_GT(b["backtrack_budget"].get<int>(), 2);
  EXPECT_EQ(b["backtracks"], b["backtrack_budget"]);
}

TEST(Sampling, TheLostPoseBudgetGrowsWithTheClipsLength) {
  // Every window loses the pose (lost_pose 0.1 mm) and nothing falls, so the search spends the
  // lost poses' whole budget: max_lost_backtracks on a short clip, lost_backtracks_per_second x
  // the clip's length where that is more; the falls' budget is left alone.
  const BudgetRuns r = SpendTheBudget("control.sampling.lost_pose=0.0001", "lost_backtracks");
  const auto& a = r.fixed.report;
  const auto& b = r.per_second.report;
  EXPECT_EQ(a["lost_backtrack_budget"].get<int>(), 2);
  EXPECT_EQ(a["lost_backtracks"].get<int>(), 2);
  EXPECT_NEAR(b["lost_backtrack_budget"].get<int>(), 5 * r.length, 0.5) << r.length;
  EXPECT_GT(b["lost_backtrack_budget"].get<int>(), 2);
  EXPECT_EQ(b["lost_backtracks"], b["lost_backtrack_budget"]);
  EXPECT_EQ(b["backtracks"], b["lost_backtracks"]);
  EXPECT_EQ(b["backtrack_budget"].get<int>(), 40);
}

TEST(Sampling, ReferenceVelocityOfLowRateFramesIsContinuous) {
  // Every joint swings smoothly, 0.5 sin(2 pi t) rad about x, in frames at 120 Hz and at 30 Hz.
  // Frames interpolate linearly, so a velocity grid finer than the frames steps at every frame
  // (by about acceleration x frame interval); on the frames' own grid it changes by about
  // acceleration x control step at any frame rate.
  const model::Clip walk = ShortWalk(0.1);
  auto frames_at = [&](double rate) {
    model::Clip c = walk;
    c.motion.frame_time = 1.0 / rate;
    c.motion.frames.clear();
    for (int k = 0; k <= static_cast<int>(1.2 * rate); ++k) {
      model::Posture p = walk.motion.frames.front();
      const double angle = 0.5 * std::sin(2 * M_PI * k / rate);
      for (auto& q : p.joint_rotations) q = Eigen::Quaterniond(Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitX()));
      c.motion.frames.push_back(p);
    }
    return c;
  };
  const TrackConfig tc = ReadTrackConfig(DefaultConfig());
  auto max_step = [&](const model::Clip& clip) {
    const sim::CompiledModel compiled = CompileForTrack(clip, tc);
    const int nv = compiled.model()->nv;
    internal::ReferenceStream stream(clip, compiled, 0.0, 1.0 / 600);
    std::vector<double> prev = stream.Next(0).v;
    double worst = 0;
    for (long k = 1; k < 600; ++k) {
      const std::vector<double>& v = stream.Next(k).v;
      for (int i = 6; i < nv; ++i) worst = std::max(worst, std::abs(v[i] - prev[i]));
      prev = v;
    }
    return worst;
  };
  const double fine = max_step(frames_at(120)), coarse = max_step(frames_at(30));
  const double expected = 0.5 * 4 * M_PI * M_PI / 600;  // peak acceleration x control step
  EXPECT_NEAR(fine, expected, 0.3 * expected);
  EXPECT_LT(coarse, 1.5 * fine) << "120 Hz: " << fine << " rad/s per step, 30 Hz: " << coarse;
}

// A Controller driving the embedded `motion` in the air (sim.ground false, and `sets`) for 300
// control steps (0.5 s), in the frame of `belt` (null: a still one). `on_control` sees each
// control step's reference and controller statistics after that step's mj_step2. Returns the
// centre of mass's velocity gained per second.
using ControlObserver = std::function<void(const mjData*, const internal::RefStep&, const internal::ControlStats&, const internal::Controller&)>;
Eigen::Vector3d ControlInTheAir(const std::string& motion, const std::vector<std::string>& sets, const sim::Belt* belt, const ControlObserver& on_control) {
  const model::Clip clip = model::ReadMotionFile("configs/motions/" + motion + ".yaml");
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "sim.ground=false");
  for (const std::string& s : sets) SetConfigValue(config, s);
  const TrackConfig tc = ReadTrackConfig(config);
  const sim::CompiledModel compiled = CompileForTrack(clip, tc);
  const mjModel* m = compiled.model();
  const int control_every = internal::ControlEvery(m, tc);
  internal::ReferenceStream stream(clip, compiled, 0.0, control_every * m->opt.timestep, false, belt);
  internal::Controller controller(compiled, tc);
  sim::MjDataPtr data(mj_makeData(m));
  mjData* d = data.get();
  internal::InitialState(m, stream.Next(0), d);
  auto com_vel = [&] {
    mj_forward(m, d);
    mj_subtreeVel(m, d);
    return Eigen::Vector3d(d->subtree_linvel);
  };
  const Eigen::Vector3d v0 = com_vel();
  const long steps = 300L * control_every;
  for (long i = 0; i < steps; ++i) {
    mj_step1(m, d);
    internal::ControlStats stats;
    const internal::RefStep* ref = nullptr;
    if (i % control_every == 0) {
      ref = &stream.Next(i / control_every);
      controller.Apply(d, *ref, nullptr, &stats);
    }
    mj_step2(m, d);
    if (ref) on_control(d, *ref, stats, controller);
  }
  return (com_vel() - v0) / (steps * m->opt.timestep);
}

// The feet's positions relative to the root after `steps` control steps in the air from the
// reference's state at control step k0 (the stream run up to it in order), changed by `perturb`
// first.
std::vector<Eigen::Vector3d> FeetAfterControl(const model::Clip& clip, const TrackConfig& tc, long k0, long steps,
                                              const std::function<void(mjData*, const internal::RefStep&)>& perturb) {
  const sim::CompiledModel compiled = CompileForTrack(clip, tc);
  const mjModel* m = compiled.model();
  const int every = internal::ControlEvery(m, tc);
  internal::ReferenceStream stream(clip, compiled, 0.0, every * m->opt.timestep);
  internal::Controller controller(compiled, tc);
  sim::MjDataPtr data(mj_makeData(m));
  mjData* d = data.get();
  for (long k = 0; k < k0; ++k) stream.Next(k);
  const internal::RefStep& start = stream.Next(k0);
  internal::InitialState(m, start, d);
  perturb(d, start);
  for (long i = 0; i < steps * every; ++i) {
    mj_step1(m, d);
    if (i % every == 0) controller.Apply(d, stream.Next(k0 + i / every), nullptr, nullptr);
    mj_step2(m, d);
  }
  std::vector<Eigen::Vector3d> feet;
  for (const sim::SegmentInfo& seg : compiled.segments()) {
    if (seg.body >= 0 && seg.role == sim::Role::kFoot) feet.push_back(Eigen::Vector3d(d->xpos + 3 * seg.body) - Eigen::Vector3d(d->qpos));
  }
  return feet;
}

TEST(Sampling, BalanceDriftLandsTheSwingFootTheOffsetsWay) {
  // The walk's reference state moved 10 cm along +x (forward), then 0.2 s of control in the air
  // (no ground, so no support: foot placement alone differs), with control.balance.drift 0.5 and
  // 0: the swing foot placed the offset's way, relative to the root, to brake the body back.
  const model::Clip clip = model::ReadMotionFile("configs/motions/walk.yaml");
  auto feet_after = [&](double drift, long k0, int axis) {
    YAML::Node config = DefaultConfig();
    SetConfigValue(config, "control.tracker=sampling");
    SetConfigValue(config, "sim.ground=false");
    SetConfigValue(config, "control.balance.drift=" + std::to_string(drift));
    return FeetAfterControl(clip, ReadTrackConfig(config), k0, 120, [&](mjData* d, const internal::RefStep&) { d->qpos[axis] += 0.1; });
  };
  // At 0.75 s and 1.25 s the reference stands on one foot: the swing foot goes the offset's way
  // (and the stance foot the other, as the legs push apart in the air). At 0.5, 1.0 and 1.5 s it
  // stands on both, and foot placement leaves them alone: not a bit differs.
  for (const long k0 : {450L, 750L}) {
    const std::vector<Eigen::Vector3d> without = feet_after(0.0, k0, 0), with = feet_after(0.5, k0, 0);
    ASSERT_EQ(without.size(), 2u);
    const double a = (with[0] - without[0]).x(), b = (with[1] - without[1]).x();
    EXPECT_GT(std::max(a, b), 0.003) << k0;
    EXPECT_LT(a * b, 0) << k0;
  }
  for (const long k0 : {300L, 600L, 900L}) EXPECT_EQ(feet_after(0.0, k0, 0), feet_after(0.5, k0, 0)) << k0;
}

// The standing posture's vertical jumps: 0.2 s on the ground, then 0.4 s of ballistic flight
// (0.2 m high), every 0.6 s.
Eigen::Vector3d JumpOffset(double t) {
  const double g = 9.81, p = std::fmod(t, 0.6) - 0.2;
  return Eigen::Vector3d(0, 0, p > 0 ? g * 0.2 * p - 0.5 * g * p * p : 0.0);
}

// The standing posture 10 cm up, then lowered onto the floor at 0.2 m/s from 0.5 s: no foot
// down for a while, but nothing falls freely.
Eigen::Vector3d LoweredOffset(double t) { return Eigen::Vector3d(0, 0, 0.1 - 0.2 * std::clamp(t - 0.5, 0.0, 0.5)); }

// The walk's posture at 0.8 s (on its left foot, the right foot up), the right knee bent
// `knee_bend` further, jumping as JumpOffset does: 0.2 s on the ground, then 0.4 s in the air.
model::Clip OneLeggedJumps(double knee_bend) {
  model::Clip hop = model::ReadMotionFile("configs/motions/walk.yaml");
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.tracker=sampling");
  const sim::CompiledModel c = CompileForTrack(hop, ReadTrackConfig(config));
  model::Posture one_leg;
  hop.Sample(0.8, &one_leg);
  Eigen::Quaterniond& knee = one_leg.joint_rotations[hop.skeleton.FindJoint("RightLeg").value()];
  knee = knee * Eigen::Quaterniond(Eigen::AngleAxisd(knee_bend, Eigen::Vector3d::UnitX()));
  hop.keyframes.reset();
  hop.motion.frame_time = 1.0 / 60;
  hop.motion.frames.clear();
  for (int k = 0; k <= 120; ++k) {
    model::Posture p = one_leg;
    p.root_position += c.R_WF().transpose() * JumpOffset(k / 60.0) / c.scale();
    hop.motion.frames.push_back(p);
  }
  return hop;
}

// The sampling tracker's config for foot placement tested in the air (no ground, so no support),
// with one control.balance setting ("key=value").
TrackConfig FootPlacementInTheAir(const std::string& balance) {
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.tracker=sampling");
  SetConfigValue(config, "sim.ground=false");
  SetConfigValue(config, "character.still_joints=actuated");  // a held posture's hips still move
  // The walk's single-support posture held still on the ground for 0.2 s at a time holds its swing
  // foot still a few centimetres up: sim.soles would take it for a hovering stance foot.
  SetConfigValue(config, "sim.soles=off");
  SetConfigValue(config, "control.balance." + balance);
  return ReadTrackConfig(config);
}

TEST(Sampling, BalanceInFlightPlacesTheLandingFeetByTheVelocityError) {
  // The simulated body given 0.5 m/s more forward velocity than the reference, then 0.1 s of
  // control in the air (no ground) from a state of the reference, with control.balance.flight and
  // without. In a jump's flight (the standing posture jumping: it lands on both feet) both feet
  // move forward relative to the root, as the capture point does. Not a bit differs on the ground
  // (both feet down), hovering before a slow descent (no foot down and a touchdown ahead, but no
  // free fall), or in a flight that lands on one foot (the walk's posture at 0.8 s, its swing
  // knee bent 90°, jumping the same way: a hop's or a run's landing).
  const double g = 9.81;
  const model::Clip jump = testing::MovedStand(2.0, JumpOffset);
  const model::Clip hover = testing::MovedStand(2.0, LoweredOffset);
  auto track_config = [](bool flight) { return FootPlacementInTheAir(std::string("flight=") + (flight ? "true" : "false")); };
  const model::Clip hop = OneLeggedJumps(M_PI / 2);
  auto feet_after = [&](const model::Clip& clip, bool flight, double t0) {
    const TrackConfig tc = track_config(flight);
    return FeetAfterControl(clip, tc, std::lround(t0 * tc.rate), 60, [&](mjData* d, const internal::RefStep& start) {
      if (&clip != &hover && t0 > 0.25 && t0 < 0.55) {
        EXPECT_NEAR(start.com_accel.z(), -g, 0.2);
      }
      d->qvel[0] += 0.5;
    });
  };
  const std::vector<Eigen::Vector3d> without = feet_after(jump, false, 0.3), with = feet_after(jump, true, 0.3);
  ASSERT_EQ(without.size(), 2u);
  for (int i = 0; i < 2; ++i) EXPECT_GT((with[i] - without[i]).x(), 0.01) << i;
  EXPECT_EQ(feet_after(jump, false, 0.05), feet_after(jump, true, 0.05));
  EXPECT_EQ(feet_after(hover, false, 0.3), feet_after(hover, true, 0.3));
  EXPECT_EQ(feet_after(hop, false, 0.3), feet_after(hop, true, 0.3));
}

TEST(Sampling, FootPlacementMovesOnlyAWalksSwingFoot) {
  // control.balance.walk_steps: the simulated body given 0.5 m/s more forward velocity than the
  // reference, then 0.1 s of control in the air (no ground, so no support) from a single-support
  // state of the reference. The walk at 0.75 s lands its swing foot before its stance foot lifts:
  // that foot is placed (the feet differ from foot placement off), with the key or without. The
  // one-legged jumps at 0.05 s lift the stance foot first, and their swing foot lands after the
  // flight (the knee as the walk has it: a run's stride) or not at all (bent 90° more: a hop's
  // held-up foot): with the key they move exactly as with foot placement off, without it they do
  // not.
  auto feet_after = [&](const model::Clip& clip, const char* balance, double t0) {
    const TrackConfig tc = FootPlacementInTheAir(balance);
    return FeetAfterControl(clip, tc, std::lround(t0 * tc.rate), 60, [](mjData* d, const internal::RefStep&) { d->qvel[0] += 0.5; });
  };
  const model::Clip walk = model::ReadMotionFile("configs/motions/walk.yaml");
  const std::vector<Eigen::Vector3d> walk_off = feet_after(walk, "enabled=false", 0.75), walk_on = feet_after(walk, "walk_steps=true", 0.75);
  ASSERT_EQ(walk_off.size(), 2u);
  EXPECT_GT(std::max((walk_on[0] - walk_off[0]).norm(), (walk_on[1] - walk_off[1]).norm()), 0.005);
  EXPECT_EQ(walk_on, feet_after(walk, "walk_steps=false", 0.75));
  for (const double bend : {0.0, M_PI / 2}) {
    const model::Clip jumps = OneLeggedJumps(bend);
    const std::vector<Eigen::Vector3d> off = feet_after(jumps, "enabled=false", 0.05), every = feet_after(jumps, "walk_steps=false", 0.05);
    ASSERT_EQ(off.size(), 2u);
    EXPECT_EQ(feet_after(jumps, "walk_steps=true", 0.05), off) << bend;
    EXPECT_GT(std::max((every[0] - off[0]).norm(), (every[1] - off[1]).norm()), 0.005) << bend;
  }
}

TEST(Sampling, AWindowWhoseReferenceIsInFlightSearchesWithMoreSamples) {
  // escalate_flight: the standing posture's jumps (0.2 s on the ground, then 0.4 s in the air,
  // every 0.6 s), 1.2 s in 0.1 s windows with 0.1 s of look-ahead. Of the 12 windows, those at
  // 0 s and 0.6 s and their look-aheads stay on the ground; the other 10 reach into a flight and
  // draw escalate_samples x the samples. Neither the stand nor a body lowered onto the floor from
  // 10 cm (its feet above 3 cm for 0.85 s, but nothing falls freely) escalates, and neither
  // changes a bit. (The straight-legged stand cannot make those jumps: it falls, and nothing is
  // backed up, so that each window is searched once.)
  const model::Clip jump = testing::MovedStand(1.2, JumpOffset);
  const model::Clip stand = testing::MovedStand(1.2, [](double) { return Eigen::Vector3d::Zero(); });
  const model::Clip hover = testing::MovedStand(1.2, LoweredOffset);
  YAML::Node off = SmallSearch();
  NoBacktracks(off);
  SetConfigValue(off, "control.sampling.escalate_flight=false");
  YAML::Node on = With(off, "control.sampling.escalate_flight=true");
  const TrackResult a = Track(jump, off, Threads(1));
  const TrackResult b = Track(jump, on, Threads(1));
  const TrackResult c = Track(jump, on, Threads(2));
  ASSERT_EQ(a.report["backtracks"].get<int>(), 0) << a.report.dump(2);
  ASSERT_EQ(b.report["backtracks"].get<int>(), 0) << b.report.dump(2);
  EXPECT_EQ(a.report["escalated_searches"].get<int>(), 0);
  EXPECT_EQ(b.report["window_searches"].get<int>(), 12);
  EXPECT_EQ(b.report["escalated_searches"].get<int>(), 10) << b.report.dump(2);
  // Twice the samples in 10 of the 12 windows (pruning stops some rollouts early).
  EXPECT_GT(b.report["rollout_steps"].get<long>(), 1.4 * a.report["rollout_steps"].get<long>());
  EXPECT_TRUE(Bvh(jump, b) == Bvh(jump, c));
  EXPECT_TRUE(b.report["replay_exact"].get<bool>());
  for (const model::Clip* clip : {&stand, &hover}) {
    const TrackResult x = Track(*clip, off, Threads(1)), y = Track(*clip, on, Threads(1));
    EXPECT_EQ(y.report["escalated_searches"].get<int>(), 0) << y.report.dump(2);
    EXPECT_TRUE(Bvh(*clip, x) == Bvh(*clip, y));
  }
}

TEST(Sampling, ABeltFramesInertiaActsOnTheBodyAsGravityDoes) {
  // In a belt's frame that accelerates at a (a belt speeding up), a body in the air gains a x t of
  // velocity on top of gravity's, whatever its joints do: the controller's torques are internal
  // and cannot move its centre of mass. Without the belt it gains gravity's alone.
  const Eigen::Vector2d a(1.5, -0.5);
  const sim::Belt belt = testing::AcceleratingBelt(a, 2.0);
  const Eigen::Vector3d still = ControlInTheAir("wave", {}, nullptr, [](const mjData*, const internal::RefStep&, const internal::ControlStats&, const internal::Controller&) {});
  const Eigen::Vector3d moving = ControlInTheAir("wave", {}, &belt, [&](const mjData*, const internal::RefStep& ref, const internal::ControlStats&, const internal::Controller&) {
    EXPECT_NEAR((ref.frame_accel - Eigen::Vector3d(a.x(), a.y(), 0)).norm(), 0.0, 1e-9);
  });
  EXPECT_NEAR(still.head<2>().norm(), 0.0, 0.01) << still.transpose();
  EXPECT_NEAR(still.z(), -9.81, 0.01);
  EXPECT_NEAR((moving - Eigen::Vector3d(a.x(), a.y(), -9.81)).norm(), 0.0, 0.01) << moving.transpose();
}

TEST(Sampling, TheStablePdPredictsTheStepInAnAcceleratingFrame) {
  // Stable PD solves for the acceleration its torques will produce; in a belt's frame that
  // accelerates, the frame's inertia is one of the forces it must count. The walk in the air (no
  // contacts, no joint at a limit, no torque at its strength): the prediction is MuJoCo's step's
  // qacc, the root's rows included. Without the frame's force it was off by |a| = 1.58 m/s².
  const sim::Belt belt = testing::AcceleratingBelt(Eigen::Vector2d(1.5, -0.5), 2.0);
  int compared = 0;
  double worst = 0, root_worst = 0;
  ControlInTheAir("walk", {"sim.damping=controller"}, &belt,
                  [&](const mjData* d, const internal::RefStep&, const internal::ControlStats& stats, const internal::Controller& controller) {
                    if (stats.saturated > 0 || d->nefc > 0) return;  // nothing at its strength or limit
                    ++compared;
                    const Eigen::VectorXd& predicted = controller.predicted_acceleration();
                    for (int k = 0; k < predicted.size(); ++k) worst = std::max(worst, std::abs(predicted[k] - d->qacc[k]) / (1 + std::abs(d->qacc[k])));
                    root_worst = std::max(root_worst, (predicted.head<2>() - Eigen::Map<const Eigen::Vector2d>(d->qacc)).norm());
                  });
  EXPECT_GT(compared, 150);
  EXPECT_LT(worst, 1e-6);
  EXPECT_LT(root_worst, 1e-6);
}

TEST(Sampling, TheReferenceStreamMeasuresTheCentreOfMasssAcceleration) {
  // The standing posture moved along a parabola (0.8 m/s² forward, 1.5 m/s² up) at 60 Hz: the
  // stream's com_accel (control.support.com_accel feeds it forward) is that acceleration at every
  // refresh, the clip's ends included (the difference is taken inside the clip there); standing
  // still, zero.
  const TrackConfig tc = ReadTrackConfig(DefaultConfig());
  const Eigen::Vector3d a(0.8, 0, 1.5);
  for (const Eigen::Vector3d& accel : {a, Eigen::Vector3d::Zero().eval()}) {
    const model::Clip m = testing::MovedStand(2.0, [&](double t) { return Eigen::Vector3d(0.5 * accel * t * t); });
    const sim::CompiledModel compiled = CompileForTrack(m, tc);
    internal::ReferenceStream stream(m, compiled, 0.0, 1.0 / 600);
    int refreshes = 0;
    for (long k = 0; k <= 1200; ++k) {
      const internal::RefStep& ref = stream.Next(k);
      if (k % internal::kGeometryEvery != 0) continue;
      EXPECT_NEAR((ref.com_accel - accel).norm(), 0.0, 1e-6) << k << ": " << ref.com_accel.transpose();
      ++refreshes;
    }
    EXPECT_EQ(refreshes, 1200 / internal::kGeometryEvery + 1);
  }
}

TEST(Sampling, TheStartVelocityFitAveragesOutTheFirstFramesJitter) {
  // The standing posture moved forward at 1.2 m/s and up with 3 m/s² (60 Hz frames), the second
  // frame 4 mm off to the side (a marker's jitter). The first frame interval's slope (the
  // default) carries that jitter divided by the frame time, 0.24 m/s; control.start_velocity_fit
  // fits a quadratic through the frames of the next 0.1 s, and its slope at the start is the
  // motion's own within the jitter's share of the fit. Without the jitter the fit is exact. The
  // joints jittered on the same frame keep their slopes: the fit is the root translation's only.
  const TrackConfig tc = ReadTrackConfig(DefaultConfig());
  const Eigen::Vector3d v0(1.2, 0, 0), a(0, 0, 3);
  auto path = [&](double t) { return Eigen::Vector3d(v0 * t + 0.5 * a * t * t); };
  for (const double jitter : {0.0, 0.004}) {
    model::Clip clip = testing::MovedStand(1.0, path);
    const sim::CompiledModel compiled = CompileForTrack(clip, tc);
    clip.motion.frames[1].root_position += compiled.R_WF().transpose() * Eigen::Vector3d(0, jitter, 0) / compiled.scale();
    for (Eigen::Quaterniond& r : clip.motion.frames[1].joint_rotations) r = Eigen::Quaterniond(Eigen::AngleAxisd(10 * jitter, Eigen::Vector3d::UnitX())) * r;
    std::vector<double> joints[2];
    auto start_velocity = [&](double fit) {
      internal::ReferenceStream stream(clip, compiled, 0.0, 1.0 / 600, false, nullptr, fit);
      const std::vector<double>& v = stream.Next(0).v;
      joints[fit > 0].assign(v.begin() + 6, v.end());
      return Eigen::Vector3d(v[0], v[1], v[2]);
    };
    const Eigen::Vector3d slope = start_velocity(0), fitted = start_velocity(0.1);
    EXPECT_EQ(joints[0], joints[1]);
    if (jitter > 0) {
      double most = 0;
      for (const double w : joints[0]) most = std::max(most, std::abs(w));
      EXPECT_GT(most, 1.0) << "the jittered joints' slope";
    }
    // The slope is the first interval's: v0 + a h / 2, plus the jitter over h.
    EXPECT_NEAR((slope - (v0 + a / 120 + Eigen::Vector3d(0, jitter * 60, 0))).norm(), 0.0, 1e-9) << slope.transpose();
    if (jitter == 0) {
      EXPECT_NEAR((fitted - v0).norm(), 0.0, 1e-9) << fitted.transpose();
    } else {
      EXPECT_LT((fitted - v0).norm(), 0.35 * (slope - v0).norm()) << fitted.transpose() << " against " << slope.transpose();
    }
    // Only the start's velocity moves: the next control step's is the grid's in both.
    internal::ReferenceStream plain(clip, compiled, 0.0, 1.0 / 600), fit(clip, compiled, 0.0, 1.0 / 600, false, nullptr, 0.1);
    plain.Next(0);
    fit.Next(0);
    EXPECT_EQ(plain.Next(1).v, fit.Next(1).v);
  }
  YAML::Node bad = DefaultConfig();
  SetConfigValue(bad, "control.start_velocity_fit=-0.1");
  EXPECT_THROW(ReadTrackConfig(bad), InputError);
}

// Steps `d` (from the stream's first state) under `base` for `control_steps` control steps; at
// each, `visit` sees the reference and the state base.Apply left (before mj_step2), for the
// other controllers to be applied to copies of it.
void StepUnder(const mjModel* m, mjData* d, internal::ReferenceStream& stream, internal::Controller& base, int every, long control_steps,
               const std::function<void(const internal::RefStep&)>& visit) {
  internal::InitialState(m, stream.Next(0), d);
  for (long i = 0; i < control_steps * every; ++i) {
    mj_step1(m, d);
    if (i % every == 0) {
      const internal::RefStep& ref = stream.Next(i / every);
      base.Apply(d, ref, nullptr, nullptr);
      visit(ref);
    }
    mj_step2(m, d);
  }
}

TEST(Sampling, TheSupportFeedsForwardTheAccelerationBeyondItsDeadband) {
  // The standing posture accelerating at |a| = 1.70 m/s² (0.8 forward, 1.5 up), the body on its
  // feet: with control.support.com_accel 1 the support's force gains m (1 - min / |a|) a over the
  // same state's force without it, for com_accel_min 0 and 0.5; at 2 (beyond |a|) nothing. The
  // gain comes on top of max_force's cap: the standing body lags the reference, and its PD force
  // reaches the cap within the second.
  const Eigen::Vector3d a(0.8, 0, 1.5);
  const model::Clip clip = testing::MovedStand(1.0, [&](double t) { return Eigen::Vector3d(0.5 * a * t * t); });
  auto config = [](const std::vector<std::string>& sets) {
    YAML::Node c = DefaultConfig();
    SetConfigValue(c, "control.support.enabled=true");
    for (const std::string& s : sets) SetConfigValue(c, s);
    return ReadTrackConfig(c);
  };
  const TrackConfig plain = config({});
  const sim::CompiledModel compiled = CompileForTrack(clip, plain);
  const mjModel* m = compiled.model();
  double mass = 0;
  for (int b = 1; b < m->nbody; ++b) mass += m->body_mass[b];
  const int every = internal::ControlEvery(m, plain);
  internal::ReferenceStream stream(clip, compiled, 0.0, every * m->opt.timestep);
  internal::Controller base(compiled, plain);
  const std::vector<double> mins = {0.0, 0.5, 2.0};
  std::vector<std::unique_ptr<internal::Controller>> fed;
  for (const double min : mins) fed.push_back(std::make_unique<internal::Controller>(compiled, config({"control.support.com_accel=1", "control.support.com_accel_min=" + std::to_string(min)})));
  sim::MjDataPtr data(mj_makeData(m)), scratch(mj_makeData(m));
  mjData* d = data.get();
  int compared = 0;
  StepUnder(m, d, stream, base, every, 200, [&](const internal::RefStep& ref) {
    const bool foot_down = !base.support_force().isZero();
    for (size_t k = 0; foot_down && k < mins.size(); ++k) {
      mj_copyData(scratch.get(), m, d);
      fed[k]->Apply(scratch.get(), ref, nullptr, nullptr);
      const double gain = std::max(0.0, 1.0 - mins[k] / a.norm());
      EXPECT_NEAR((fed[k]->support_force() - base.support_force() - mass * gain * a).norm(), 0.0, 1e-6 * mass) << ref.time << " min " << mins[k];
      ++compared;
    }
  });
  EXPECT_GT(compared, 3 * 150);
}

TEST(Sampling, TheSupportAsksNoMoreOfAFootThanItsSoleStandsOn) {
  // The standing posture's reference glides 15 cm sideways in 0.3 s: the support pulls the root
  // after it, and, as if the feet were welded to the floor, asks each foot for a free moment that
  // tips it onto its edge. With control.support.cop `full` the moment across the floor stays
  // within what a centre of pressure inside the foot's contacts gives (r x f, r over their
  // extent); with `roll` its part about the sole's long axis does; with `sole` the moment across
  // the floor stays within the foot box's own footprint (where it could press if it lay flat),
  // which allows more than its contacts do. The contacts and boxes are read from the state itself;
  // `off` passes the bounds by far.
  const model::Clip clip = testing::MovedStand(0.8, [](double t) { return Eigen::Vector3d(0, 0.15 * std::min(1.0, t / 0.3), 0); });
  auto config = [](const std::string& cop) {
    YAML::Node c = DefaultConfig();
    SetConfigValue(c, "control.support.enabled=true");
    SetConfigValue(c, "control.support.cop=" + cop);
    return ReadTrackConfig(c);
  };
  const TrackConfig off = config("off");
  const sim::CompiledModel compiled = CompileForTrack(clip, off);
  const mjModel* m = compiled.model();
  const int every = internal::ControlEvery(m, off);
  internal::ReferenceStream stream(clip, compiled, 0.0, every * m->opt.timestep);
  internal::Controller base(compiled, off), full(compiled, config("full")), roll(compiled, config("roll")), sole(compiled, config("sole"));
  sim::MjDataPtr data(mj_makeData(m)), scratch(mj_makeData(m));
  mjData* d = data.get();
  // How far each share's moment passes its bound (N·m): across the floor (x, y), about the
  // sole's long axis, and across the floor by the box's footprint.
  auto excess = [&](const internal::Controller& c, const mjData* state) {
    std::array<double, 3> worst = {0, 0, 0};
    for (const internal::Controller::SupportShare& s : c.support_shares()) {
      std::vector<Eigen::Vector3d> pts, corners;
      for (int k = 0; k < state->ncon; ++k) {
        const mjContact& con = state->contact[k];
        const int g = m->geom_bodyid[con.geom1] == s.body ? con.geom1 : m->geom_bodyid[con.geom2] == s.body ? con.geom2 : -1;
        if (g < 0) continue;
        pts.emplace_back(con.pos);
        if (!corners.empty()) continue;
        EXPECT_EQ(m->geom_type[g], mjGEOM_BOX);
        for (int i = 0; i < 8; ++i) {
          Eigen::Vector3d corner(state->geom_xpos + 3 * g);
          for (int a = 0; a < 3; ++a) {
            const double h = (i >> a & 1 ? 1 : -1) * m->geom_size[3 * g + a];
            for (int r = 0; r < 3; ++r) corner[r] += state->geom_xmat[9 * g + 3 * r + a] * h;
          }
          corners.push_back(corner);
        }
      }
      EXPECT_EQ(pts.size(), s.contacts.size());
      const double fz = std::max(0.0, s.force.z());
      const Eigen::Vector3d l = s.across.normalized(), u = l.cross(Eigen::Vector3d::UnitZ());
      double lo[5] = {0, 0, 0, 0, 0}, hi[5] = {0, 0, 0, 0, 0};
      for (const Eigen::Vector3d& p : pts) {
        const Eigen::Vector3d r = p - s.point;
        const double a[3] = {r.x(), r.y(), r.dot(l)};
        for (int i = 0; i < 3; ++i) lo[i] = std::min(lo[i], a[i]), hi[i] = std::max(hi[i], a[i]);
      }
      for (const Eigen::Vector3d& p : corners) {
        const Eigen::Vector3d r = p - s.point;
        for (int i = 0; i < 2; ++i) lo[3 + i] = std::min(lo[3 + i], r[i]), hi[3 + i] = std::max(hi[3 + i], r[i]);
      }
      auto past = [](double v, double a, double b) { return std::max({0.0, a - v, v - b}); };
      worst[0] = std::max({worst[0], past(s.moment.x(), fz * lo[1], fz * hi[1]), past(s.moment.y(), -fz * hi[0], -fz * lo[0])});
      worst[1] = std::max(worst[1], past(s.moment.dot(u), fz * lo[2], fz * hi[2]));
      worst[2] = std::max({worst[2], past(s.moment.x(), fz * lo[4], fz * hi[4]), past(s.moment.y(), -fz * hi[3], -fz * lo[3])});
    }
    return worst;
  };
  double off_worst = 0, off_sole_worst = 0, sole_past_contacts = 0;
  int shares = 0;
  StepUnder(m, d, stream, base, every, 300, [&](const internal::RefStep& ref) {
    off_worst = std::max(off_worst, excess(base, d)[0]);
    off_sole_worst = std::max(off_sole_worst, excess(base, d)[2]);
    mj_copyData(scratch.get(), m, d);
    sole.Apply(scratch.get(), ref, nullptr, nullptr);
    EXPECT_LT(excess(sole, scratch.get())[2], 1e-9) << ref.time;
    sole_past_contacts = std::max(sole_past_contacts, excess(sole, scratch.get())[0]);
    mj_copyData(scratch.get(), m, d);
    full.Apply(scratch.get(), ref, nullptr, nullptr);
    EXPECT_LT(excess(full, scratch.get())[0], 1e-9) << ref.time;
    mj_copyData(scratch.get(), m, d);
    roll.Apply(scratch.get(), ref, nullptr, nullptr);
    EXPECT_LT(excess(roll, scratch.get())[1], 1e-9) << ref.time;
    shares += static_cast<int>(roll.support_shares().size());
    for (const auto& s : roll.support_shares()) EXPECT_GT(s.across.norm(), 0.9);  // the feet are boxes, level
  });
  EXPECT_GT(shares, 500);  // both feet down throughout (600)
  EXPECT_GT(off_worst, 200.0);  // measured: 770 N·m
  EXPECT_GT(off_sole_worst, 200.0);  // measured: 765 N·m
  EXPECT_GT(sole_past_contacts, 5.0);  // more than the contacts allow (measured: 18 N·m)
}

TEST(Sampling, TheReferenceStreamMeasuresHowFastEachGeomMoves) {
  // The first frame of a walk glided at 1.3 m/s along x for 0.5 s: every geom moves at 1.3 m/s
  // after the first geometry refresh (0 there); held in place: 0 throughout.
  const model::Clip walk = ShortWalk(0.1);
  const TrackConfig tc = ReadTrackConfig(DefaultConfig());
  for (const double speed : {1.3, 0.0}) {
    model::Clip c = walk;
    c.keyframes.reset();
    c.motion.frame_time = 1.0 / 120;
    c.motion.frames.clear();
    const sim::CompiledModel probe = CompileForTrack(walk, tc);
    for (int k = 0; k <= 60; ++k) {
      model::Posture p = walk.motion.frames.front();
      p.root_position += probe.R_WF().transpose() * Eigen::Vector3d(speed * k / 120.0, 0, 0) / probe.scale();
      c.motion.frames.push_back(p);
    }
    const sim::CompiledModel compiled = CompileForTrack(c, tc);
    internal::ReferenceStream stream(c, compiled, 0.0, 1.0 / 600);
    for (long k = 0; k < 280; ++k) {
      const internal::RefStep& ref = stream.Next(k);
      if (k % internal::kGeometryEvery != 0) continue;
      for (int g = 1; g < compiled.model()->ngeom; ++g) {
        if (compiled.model()->geom_bodyid[g] == 0) continue;
        EXPECT_NEAR(ref.geom_speed[g], k == 0 ? 0.0 : speed, 1e-6) << "step " << k << " geom " << g;
      }
      // The same step again (the stream allows it) measures the same.
      const std::vector<double> speeds = ref.geom_speed;
      EXPECT_EQ(stream.Next(k).geom_speed, speeds);
    }
  }
}

// The stance rules that control.balance.stance and control.sampling.contact_stance choose from:
// a foot hovering 6 cm up in its own stance is held but not within 3 cm; a sliding foot on the
// floor is within 3 cm but not slow.
TEST(Sampling, StanceRulesTellHoveringAndSlidingFeet) {
  using Stance = BalanceConfig::Stance;
  internal::RefStep ref;
  ref.geom_low = {0.06, 0.01, 0.01};
  ref.geom_held = {1, 1, 0};
  ref.geom_speed = {0.1, 0.9, 0.1};
  const bool expected[3][3] = {{false, true, false}, {true, true, false}, {true, false, true}};  // height, held, slow
  for (int g = 0; g < 3; ++g) {
    EXPECT_EQ(internal::ReferenceStands(ref, g, Stance::kHeight), expected[g][0]) << g;
    EXPECT_EQ(internal::ReferenceStands(ref, g, Stance::kHeld), expected[g][1]) << g;
    EXPECT_EQ(internal::ReferenceStands(ref, g, Stance::kSlow), expected[g][2]) << g;
  }
  // The held flags are computed only in a stream made for them: contact_stance held asks for it.
  TrackConfig tc = ReadTrackConfig(DefaultConfig());
  tc.tracker = TrackerKind::kSampling;
  tc.balance.enabled = false;
  EXPECT_FALSE(internal::NeedsIdReference(tc));
  tc.sampling.contact_stance = Stance::kHeld;
  EXPECT_TRUE(internal::NeedsIdReference(tc));
}

// The standing posture thrown up at its take-off at 1.96 m/s (0.2 m high, 0.4 s in the air,
// JumpOffset from its 0.2 s), then standing, as 10 Hz frames: the first frame's velocity (the
// first interval's slope) is g x 0.05 s = 0.49 m/s short of the take-off's, and no correction of
// the PD targets moves the centre of mass in flight.
model::Clip ThrownStandAt10Hz() {
  const model::Clip fine = testing::MovedStand(0.5, [](double t) { return JumpOffset(t + 0.2); });
  model::Clip clip = fine;
  clip.motion.frame_time = 0.1;
  clip.motion.frames.clear();
  for (size_t k = 0; k < fine.motion.frames.size(); k += 6) clip.motion.frames.push_back(fine.motion.frames[k]);
  return clip;
}

TEST(Sampling, TheSearchedStartVelocityFindsTheTakeOffTheFramesMiss) {
  // control.sampling.sigma_start_velocity: the first window's samples also move the start's root
  // velocity (that spread per world axis), refined by the cross-entropy iterations as the
  // corrections are. From the frames' own velocity the body flies 8 cm lower at its apex and
  // lands 0.1 s early, with its reference's feet 15 cm up: a fall at 0.3 s. The
  // search keeps a start that flies up faster (the stand's pose is the first frame's either way),
  // and the run tracks the flight. The kept start is in the report, and Track replays it exactly.
  const model::Clip thrown = ThrownStandAt10Hz();
  YAML::Node one = SmallSearch();
  NoBacktracks(one);
  SetAll(one, {"control.sampling.samples=24", "control.sampling.elites=6", "control.sampling.lookahead=0.3",
               "control.sampling.flight_sigma_start_velocity=0"});
  YAML::Node many = With(one, "control.sampling.sigma_start_velocity=0.5");
  const TrackResult a = Track(thrown, one, Threads(1));
  const TrackResult b = Track(thrown, many, Threads(1));
  const TrackResult c = Track(thrown, many, Threads(2));
  EXPECT_EQ(a.report["start_velocity_offset_m_s"].get<std::vector<double>>(), std::vector<double>(3, 0.0));
  EXPECT_FALSE(a.report["success"].get<bool>()) << a.report.dump(2);
  const std::vector<double> offset = b.report["start_velocity_offset_m_s"].get<std::vector<double>>();
  ASSERT_EQ(offset.size(), 3u);
  // Up (the world's z) by about the 0.49 m/s the frames miss (seed 7: 0.48), little sideways.
  EXPECT_NEAR(offset[2], 0.49, 0.1) << b.report.dump(2);
  EXPECT_LT(std::hypot(offset[0], offset[1]), 0.15);
  EXPECT_TRUE(b.report["success"].get<bool>()) << b.report.dump(2);
  EXPECT_LT(b.report["mpjpe_m"].get<double>(), 0.5 * a.report["mpjpe_m"].get<double>());  // 0.016 m, 0.050 m
  EXPECT_EQ(b.report["assist_impulse_Ns"].get<double>(), 0.0);
  EXPECT_TRUE(b.report["replay_exact"].get<bool>());
  EXPECT_EQ(Bvh(thrown, b), Bvh(thrown, c));
  // The written first frame is the first frame's pose whichever start was kept.
  auto first_frame = [](const std::string& bvh) {
    const size_t at = bvh.find('\n', bvh.find("Frame Time")) + 1;
    return bvh.substr(at, bvh.find('\n', at) - at);
  };
  EXPECT_EQ(first_frame(Bvh(thrown, a)), first_frame(Bvh(thrown, b)));
  EXPECT_NE(Bvh(thrown, a), Bvh(thrown, b));
  // flight_sigma_start_velocity: the same spread where the reference is in flight within the
  // first window or its look-ahead, as the thrown stand is; the walk never is, and keeps its bits.
  YAML::Node flight = With(one, "control.sampling.flight_sigma_start_velocity=0.5");
  const TrackResult d = Track(thrown, flight, Threads(2));
  EXPECT_EQ(d.report["start_velocity_sigma_m_s"].get<double>(), 0.5);
  EXPECT_EQ(Bvh(thrown, d), Bvh(thrown, b));
  const model::Clip walk = ShortWalk(0.6);
  const TrackResult e = Track(walk, SmallSearch(), Threads(1)), f = Track(walk, [] {
    YAML::Node config = SmallSearch();
    SetConfigValue(config, "control.sampling.flight_sigma_start_velocity=0.5");
    return config;
  }(), Threads(1));
  EXPECT_EQ(f.report["start_velocity_sigma_m_s"].get<double>(), 0.0);
  EXPECT_EQ(Bvh(walk, e), Bvh(walk, f));
}

TEST(Sampling, RestartsKeepTheLowestCostSearch) {
  // control.sampling.restarts: whole searches with streams of their own, the lowest cost_final
  // kept (none of the walk's windows falls). The first search is the seed's own, so its cost is a
  // single search's to the bit; the result does not depend on the threads.
  const model::Clip walk = ShortWalk(0.6);
  const TrackResult one = Track(walk, SmallSearch(), Threads(1));
  YAML::Node three = SmallSearch();
  SetConfigValue(three, "control.sampling.restarts=3");
  SetConfigValue(three, "control.sampling.restart_pick=cost");
  const TrackResult a = Track(walk, three, Threads(1));
  const TrackResult b = Track(walk, three, Threads(2));
  EXPECT_EQ(Bvh(walk, a), Bvh(walk, b));
  const std::vector<double> costs = a.report["restart_costs"].get<std::vector<double>>();
  ASSERT_EQ(costs.size(), 3u);
  EXPECT_EQ(costs[0], one.report["cost_final"].get<double>());
  EXPECT_NE(costs[0], costs[1]);
  EXPECT_NE(costs[1], costs[2]);
  ASSERT_EQ(a.report["failed_windows"].get<int>(), 0);
  const int chosen = a.report["restart_chosen"].get<int>();
  EXPECT_EQ(a.report["cost_final"].get<double>(), costs[chosen]);
  EXPECT_EQ(costs[chosen], *std::min_element(costs.begin(), costs.end()));
  EXPECT_EQ(chosen == 0, Bvh(walk, a) == Bvh(walk, one));
  EXPECT_TRUE(a.report["replay_exact"].get<bool>());
  // rollout_steps counts all three searches.
  EXPECT_GT(a.report["rollout_steps"].get<long>(), 2 * one.report["rollout_steps"].get<long>());
  // flight_restarts: only where the reference is in flight somewhere. The walk never is: one
  // search, the same bits; the jumping stand is (see the test above): three.
  YAML::Node flight = SmallSearch();
  SetConfigValue(flight, "control.sampling.flight_restarts=3");
  const TrackResult c = Track(walk, flight, Threads(1));
  EXPECT_EQ(c.report["restart_costs"].size(), 1u);
  EXPECT_EQ(Bvh(walk, c), Bvh(walk, one));
  YAML::Node quick = YAML::Clone(flight);
  NoBacktracks(quick);
  const model::Clip jump = testing::MovedStand(0.6, JumpOffset);
  const TrackResult d = Track(jump, quick, Threads(1));
  EXPECT_EQ(d.report["restart_costs"].size(), 3u) << d.report.dump(2);
}

TEST(Sampling, RestartsCanBePickedByTheirWorldError) {
  // restart_pick: error (the default) keeps the search whose committed motion is nearest the
  // reference in the world (restart_errors_m, the mpjpe's measure at the scored steps), whatever
  // its cost; cost keeps the lowest cost_final. Each
  // search's error is that of its own committed motion: the kept one's is near the report's mpjpe.
  const model::Clip walk = ShortWalk(0.6);
  // Seed 1, the welded support (cop off): the lowest cost is the fourth search, the lowest error
  // the second.
  YAML::Node by_error = SmallSearch(1);
  SetConfigValue(by_error, "control.support.cop=off");
  SetConfigValue(by_error, "control.sampling.restarts=4");
  YAML::Node by_cost = With(by_error, "control.sampling.restart_pick=cost");
  const TrackResult a = Track(walk, by_cost, Threads(1));
  const TrackResult b = Track(walk, by_error, Threads(2));
  const std::vector<double> errors = b.report["restart_errors_m"].get<std::vector<double>>();
  ASSERT_EQ(errors.size(), 4u);
  // The searches are the same whichever is kept.
  EXPECT_EQ(a.report["restart_errors_m"].get<std::vector<double>>(), errors);
  EXPECT_EQ(a.report["restart_costs"], b.report["restart_costs"]);
  ASSERT_EQ(b.report["failed_windows"].get<int>(), 0);
  const int chosen = b.report["restart_chosen"].get<int>();
  EXPECT_EQ(errors[chosen], *std::min_element(errors.begin(), errors.end()));
  EXPECT_NE(chosen, a.report["restart_chosen"].get<int>());
  for (double e : errors) EXPECT_GT(e, 0.0);
  EXPECT_NEAR(b.report["mpjpe_m"].get<double>(), errors[chosen], 0.25 * errors[chosen]);
  EXPECT_LT(b.report["mpjpe_m"].get<double>(), a.report["mpjpe_m"].get<double>());
  EXPECT_TRUE(b.report["replay_exact"].get<bool>());
  YAML::Node bad = With(by_cost, "control.sampling.restart_pick=mpjpe");
  EXPECT_THROW(Track(walk, bad), InputError);
}

TEST(Sampling, PolishingNeverMovesTheMotionFartherFromTheReference) {
  // polish_passes: the kept search's plan is drawn again window by window, each sample rolled out
  // to the clip's end with the plan's later knots, and the one nearest the reference in the world
  // kept (the plan as it is competes in every draw, so the error never grows). It starts from
  // the search's own motion (polish_error_before_m is the search's world error, bit for bit), the
  // replay is exact, and the BVH is the same with 1 and 2 threads.
  const model::Clip walk = ShortWalk(0.8);
  const YAML::Node plain = SmallSearch(3);
  YAML::Node polished = With(plain, "control.sampling.polish_passes=2");
  SetConfigValue(polished, "control.sampling.polish_samples=6");
  SetConfigValue(polished, "control.sampling.polish_budget=0");  // no cap (the capped run is below)
  const TrackResult a = Track(walk, plain, Threads(1));
  const TrackResult b = Track(walk, polished, Threads(2));
  const TrackResult c = Track(walk, polished, Threads(1));
  EXPECT_EQ(a.report["polish_passes"].get<int>(), 0);
  EXPECT_EQ(b.report["polish_passes"].get<int>(), 2);
  EXPECT_EQ(b.report["polish_error_before_m"].get<double>(), a.report["search_world_error_m"].get<double>());
  const double before = b.report["polish_error_before_m"].get<double>(), after = b.report["search_world_error_m"].get<double>();
  EXPECT_GT(b.report["polish_changes"].get<int>(), 0);
  EXPECT_LT(after, before);
  EXPECT_LT(b.report["mpjpe_m"].get<double>(), a.report["mpjpe_m"].get<double>());
  EXPECT_TRUE(b.report["replay_exact"].get<bool>());
  EXPECT_TRUE(b.report["success"].get<bool>());
  EXPECT_EQ(b.report["assist_impulse_Ns"].get<double>(), 0.0);
  EXPECT_EQ(Bvh(walk, b), Bvh(walk, c));
  // Over a horizon the samples are compared there, and the best kept only if it is nearer to the
  // clip's end too: the error still never grows.
  YAML::Node horizon = With(polished, "control.sampling.polish_horizon=0.2");
  const TrackResult h = Track(walk, horizon, Threads(2));
  EXPECT_EQ(h.report["polish_error_before_m"].get<double>(), before);
  EXPECT_LE(h.report["search_world_error_m"].get<double>(), before);
  EXPECT_TRUE(h.report["replay_exact"].get<bool>());
  // polish_budget caps the polish's rollout steps at a fraction of the search's: it stops at a
  // window's start once past it, with the plan as it stands (still no farther off, still exact).
  EXPECT_FALSE(b.report["polish_budget_spent"].get<bool>());
  const double search_steps = b.report["rollout_steps"].get<double>() - b.report["polish_steps"].get<double>();
  YAML::Node capped = With(polished, "control.sampling.polish_budget=0.05");
  const TrackResult g = Track(walk, capped, Threads(2));
  EXPECT_TRUE(g.report["polish_budget_spent"].get<bool>());
  EXPECT_LT(g.report["polish_steps"].get<double>(), b.report["polish_steps"].get<double>());
  EXPECT_GT(g.report["polish_steps"].get<double>(), 0.05 * search_steps);
  EXPECT_LE(g.report["search_world_error_m"].get<double>(), before);
  EXPECT_TRUE(g.report["replay_exact"].get<bool>());
  // flight_polish_passes applies only where the reference flies: not to a walk.
  YAML::Node flight = With(plain, "control.sampling.flight_polish_passes=2");
  const TrackResult f = Track(walk, flight, Threads(1));
  EXPECT_EQ(f.report["polish_passes"].get<int>(), 0);
  EXPECT_EQ(Bvh(walk, f), Bvh(walk, a));
}

TEST(Sampling, PolishingSeveralSearchesKeepsTheNearestPolished) {
  // polish_searches: the best that many of the whole searches are each polished, with the same
  // passes and budget, and the one nearest the reference after its polish kept. The best ranked
  // search's polish is the one polish_searches 1 runs, bit for bit (the same searches, the same
  // draws), so the kept error is never above that; the replay is exact and the BVH the same with
  // 1 and 2 threads.
  const model::Clip walk = ShortWalk(0.6);
  YAML::Node one = SmallSearch(3);
  SetAll(one, {"control.sampling.restarts=3", "control.sampling.polish_passes=2", "control.sampling.polish_samples=6",
               "control.sampling.polish_budget=0"});
  YAML::Node three = With(one, "control.sampling.polish_searches=3");
  const TrackResult a = Track(walk, one, Threads(1));
  const TrackResult b = Track(walk, three, Threads(2));
  const TrackResult c = Track(walk, three, Threads(1));
  const std::vector<double> pa = a.report["polished_errors_m"].get<std::vector<double>>();
  const std::vector<double> pb = b.report["polished_errors_m"].get<std::vector<double>>();
  ASSERT_EQ(pa.size(), 1u);
  ASSERT_EQ(pb.size(), 3u);
  EXPECT_EQ(a.report["restart_errors_m"], b.report["restart_errors_m"]);
  EXPECT_EQ(pb[0], pa[0]);
  EXPECT_EQ(pa[0], a.report["search_world_error_m"].get<double>());
  ASSERT_EQ(b.report["failed_windows"].get<int>(), 0);
  EXPECT_EQ(b.report["search_world_error_m"].get<double>(), *std::min_element(pb.begin(), pb.end()));
  EXPECT_LE(b.report["search_world_error_m"].get<double>(), a.report["search_world_error_m"].get<double>());
  // Each polish starts from its own search's motion: they differ, and so do their errors.
  EXPECT_NE(pb[0], pb[1]);
  EXPECT_NE(pb[1], pb[2]);
  // The searches cost the same; the three polishes about three times one.
  EXPECT_EQ(a.report["rollout_steps"].get<long>() - a.report["polish_steps"].get<long>(),
            b.report["rollout_steps"].get<long>() - b.report["polish_steps"].get<long>());
  EXPECT_GT(b.report["polish_steps"].get<long>(), 2 * a.report["polish_steps"].get<long>());
  EXPECT_TRUE(b.report["replay_exact"].get<bool>());
  EXPECT_EQ(Bvh(walk, b), Bvh(walk, c));
  // Without a polish there is nothing to compare: the best ranked search is kept, as with one.
  YAML::Node unpolished = With(three, "control.sampling.polish_passes=0");
  YAML::Node unpolished_one = With(one, "control.sampling.polish_passes=0");
  const TrackResult u = Track(walk, unpolished, Threads(2));
  EXPECT_EQ(Bvh(walk, u), Bvh(walk, Track(walk, unpolished_one, Threads(2))));
  EXPECT_TRUE(u.report["polished_errors_m"].empty());
}

TEST(Sampling, BadSettingsAreErrors) {
  const model::Clip clip = ShortWalk(0.2);
  for (const std::string bad : {"control.assist.enabled=true", "control.sampling.elites=100", "control.sampling.samples=0",
                                "control.sampling.window=0", "control.sampling.sigma.thigh=-1", "control.sampling.weights.root=-2",
                                "control.sampling.screen=0", "control.sampling.screen=1.5", "control.sampling.survivors=0",
                                "control.sampling.survivors=7", "control.sampling.backtrack_samples=0", "control.sampling.backtrack_spread=0.5", "control.sampling.backtracks_per_second=-1",
                                "control.sampling.lost_pose=-0.1",
                                "control.sampling.max_lost_backtracks=-1", "control.sampling.lost_backtracks_per_second=-1", "control.sampling.escalate_pose=-0.01",
                                "control.sampling.escalate_samples=0", "control.sampling.escalate_samples=1.5",
                                "control.sampling.restarts=0", "control.sampling.flight_restarts=1.5", "control.sampling.sigma_start_velocity=-0.1",
                                "control.sampling.flight_sigma_start_velocity=6", "control.sampling.polish_passes=-1", "control.sampling.polish_searches=0",
                                "control.sampling.polish_samples=0", "control.sampling.polish_spread=-0.5", "control.sampling.polish_horizon=-1",
                                "control.sampling.polish_budget=-1",
                                "control.sampling.contact_stance=hover", "control.sampling.weights.local=-1", "control.balance.stance=fast"}) {
    YAML::Node config = SmallSearch();
    SetConfigValue(config, bad);
    EXPECT_THROW(Track(clip, config), InputError) << bad;
  }
}

TEST(Sampling, SavedStateContinuesBitForBit) {
  const model::Clip clip = ShortWalk(0.5);
  const TrackConfig tc = ReadTrackConfig(DefaultConfig());
  const sim::CompiledModel compiled = CompileForTrack(clip, tc);
  const mjModel* m = compiled.model();
  sim::MjDataPtr a(mj_makeData(m)), b(mj_makeData(m));
  internal::ReferenceStream stream(clip, compiled, 0.0, 2 * m->opt.timestep);
  internal::InitialState(m, stream.Next(0), a.get());
  for (int a_ = 0; a_ < m->nu; ++a_) a->ctrl[a_] = 5.0 * std::sin(a_);
  for (int i = 0; i < 200; ++i) mj_step(m, a.get());
  internal::SimState saved;
  saved.Save(m, a.get());
  // b has run something else first: stale contacts and constraint rows must not matter.
  for (int i = 0; i < 30; ++i) mj_step(m, b.get());
  saved.Load(m, b.get());
  for (int i = 0; i < 300; ++i) {
    mj_step(m, a.get());
    mj_step(m, b.get());
  }
  for (int k = 0; k < m->nq; ++k) ASSERT_EQ(a->qpos[k], b->qpos[k]) << k;
  for (int k = 0; k < m->nv; ++k) ASSERT_EQ(a->qvel[k], b->qvel[k]) << k;
}

TEST(Sampling, CorrectionPlanRampsBetweenKnots) {
  internal::CorrectionPlan plan;
  plan.window_steps = 4;
  plan.dims = 1;
  plan.knots = {{0.4}, {-0.4}};
  double c = 0;
  const double expected[] = {0.1, 0.2, 0.3, 0.4, 0.2, 0.0, -0.2, -0.4, -0.4, -0.4};
  for (int k = 0; k < 10; ++k) {
    plan.At(k, &c);
    EXPECT_NEAR(c, expected[k], 1e-15) << k;
  }
}

}  // namespace
}  // namespace charsim::control
