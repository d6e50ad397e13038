// Treadmill clips (sim/belt.h): the belt under a body it carries is found, at its speed, and
// taking the clip off it holds the feet still; short or turning slides, still ground and the
// real captures on still ground have none, the treadmill capture has one.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>

#include "model/bvh.h"
#include "model/config.h"
#include "model/keyframe_io.h"
#include "sim/belt.h"
#include "sim/compile.h"
#include "tests/sim_test_support.h"
#include "tests/test_support.h"

namespace charsim::sim {
namespace {

CharacterConfig Character() { return ReadCharacterConfig(DefaultConfig()["character"], "test.yaml"); }
PhysicsOptions Physics() { return ReadPhysicsOptions(DefaultConfig()["sim"]); }

// The root's world horizontal position in frame k.
Eigen::Vector2d RootXY(const CompiledModel& c, const model::Motion& m, int k) { return c.ToWorld(m.frames[k].root_position).head<2>(); }

using testing::MovedStand;

// Every `period` s the body lurches `step` m along +x in `dip` s, sinking `depth` m as it goes.
std::function<Eigen::Vector3d(double)> Lurches(double period, double dip, double step, double depth) {
  return [=](double t) {
    const double k = std::floor(t / period), u = std::clamp((t - k * period) / dip, 0.0, 1.0);
    return Eigen::Vector3d(step * (k + u - std::sin(2 * M_PI * u) / (2 * M_PI)), 0, -depth * std::pow(std::sin(M_PI * u), 2));
  };
}

TEST(Belt, ABodyCarriedByABeltIsTakenOffIt) {
  // Standing on a belt that runs at 1.2 m/s along -x for 5 s: the feet slide with it.
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  const Eigen::Vector3d v(-1.2, 0, 0);
  const model::Clip on_belt = MovedStand(c, 5.0, [&](double t) { return v * t; });
  const Belt belt = InferBelt(c, on_belt.motion);
  ASSERT_TRUE(belt.found());
  ASSERT_EQ(belt.shift.size(), on_belt.motion.frames.size());
  // Moving over the whole clip but the ends (the estimate needs contacts on both sides of a frame).
  EXPECT_GT(belt.moving_s, 4.0);
  EXPECT_NEAR(belt.speed_m_s, 1.2, 0.05);
  // Off the belt the body stands still in the middle of the clip (the belt's start and stop are
  // smoothed over +-0.25 s at its ends).
  model::Motion off = on_belt.motion;
  ShiftRoots(c, belt, +1, &off);
  const int a = 90, b = 210;  // 1.5 s and 3.5 s
  EXPECT_GT((RootXY(c, on_belt.motion, b) - RootXY(c, on_belt.motion, a)).norm(), 2.3);
  EXPECT_LT((RootXY(c, off, b) - RootXY(c, off, a)).norm(), 0.02);
  // The shift is the belt's travel: 1.2 m/s x t against it, give or take the ramp at the start.
  EXPECT_NEAR((belt.At(3.5) - belt.At(1.5)).x(), 2.4, 0.03);
  EXPECT_NEAR(belt.At(1e9).x(), belt.shift.back().x(), 0);
  EXPECT_EQ(belt.At(-1).x(), 0.0);
  // Off the belt no belt is left; back on it, the clip is the treadmill clip again (to rounding).
  EXPECT_FALSE(InferBelt(c, off).found());
  ShiftRoots(c, belt, -1, &off);
  for (int k = 0; k < off.num_frames(); ++k) {
    EXPECT_LT((off.frames[k].root_position - on_belt.motion.frames[k].root_position).norm(), 1e-9) << k;
  }
}

TEST(Belt, ABeltSpeedingUpIsFollowedFromItsSlowStart) {
  // 1.5 s still, 1.5 s creeping at 0.25 m/s (under kBeltMinSpeed), then 4 s at 1.2 m/s: the run
  // found at speed reaches back over the creep, and off the belt the body stands still through it.
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  auto travel = [](double t) {
    const double creep = 0.25 * std::clamp(t - 1.5, 0.0, 1.5), fast = 1.2 * std::max(0.0, t - 3.0);
    return Eigen::Vector3d(-(creep + fast), 0, 0);
  };
  const model::Clip on_belt = MovedStand(c, 7.0, travel);
  const Belt belt = InferBelt(c, on_belt.motion);
  ASSERT_TRUE(belt.found());
  EXPECT_EQ(belt.moving[60], 0);   // 1.0 s: still
  EXPECT_EQ(belt.moving[150], 1);  // 2.5 s: creeping
  model::Motion off = on_belt.motion;
  ShiftRoots(c, belt, +1, &off);
  // Over the creep's middle second (1.75-2.75 s) the body moved 0.25 m on the belt; off it, under 3 cm.
  EXPECT_LT((RootXY(c, off, 165) - RootXY(c, off, 105)).norm(), 0.03);
  EXPECT_NEAR((RootXY(c, on_belt.motion, 165) - RootXY(c, on_belt.motion, 105)).norm(), 0.25, 1e-6);
}

TEST(Belt, ItsFramesAccelerationIsTheBeltsChangeOfSpeed) {
  // 1.2 m/s along -x for 2 s, speeding up to 2.0 m/s over 1.5 s, then 2.0 m/s to 6 s. Off the
  // belt the body is in a frame that accelerates at the belt's rate (along +x: the shift grows
  // against the belt), 0.53 m/s² in the ramp, and not at all where the speed is steady.
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  const Belt belt = InferBelt(c, MovedStand(c, 6.0, testing::SpeedingBeltTravel).motion);
  ASSERT_TRUE(belt.found());
  const double rate = 0.8 / 1.5;
  EXPECT_NEAR(belt.Acceleration(2.75).x(), rate, 0.02 * rate);
  EXPECT_NEAR(belt.Acceleration(2.75).y(), 0.0, 1e-6);
  for (double t : {0.0, 1.0, 1.6, 4.0, 5.0, 6.0, 7.0}) EXPECT_NEAR(belt.Acceleration(t).norm(), 0.0, 1e-6) << t;
  // Summed over the clip, the frame's acceleration is the belt's change of speed.
  double dv = 0;
  for (double t = 0.005; t < 6.0; t += 0.01) dv += 0.01 * belt.Acceleration(t).x();
  EXPECT_NEAR(dv, 0.8, 0.01);
  // No belt, no acceleration.
  EXPECT_EQ(Belt{}.Acceleration(1.0).norm(), 0.0);
}

TEST(Belt, ARaisedBeltIsASupportUnderTheFeetsContacts) {
  // Hopping in place on a belt 0.2 m above the floor that runs at 1.2 m/s, after 1 s on the
  // floor: 0.12 s stances, 0.38 s flights. Off the belt the stances are too short to be still for
  // +-0.1 s, so only the belt's contacts make the deck a support; its top is where they stand.
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  auto height = [](double t) {
    if (t < 1.0) return 0.0;
    const double u = std::fmod(t - 1.0, 0.5);
    return u < 0.12 ? 0.2 : 0.2 + 0.5 * 9.81 * (u - 0.12) * (0.5 - u);
  };
  const model::Clip on_belt = MovedStand(c, 6.0, [&](double t) { return Eigen::Vector3d(-1.2 * std::max(0.0, t - 1.0), 0, height(t)); });
  const Belt belt = InferBelt(c, on_belt.motion);
  ASSERT_TRUE(belt.found());
  EXPECT_NEAR(belt.speed_m_s, 1.2, 0.05);
  ASSERT_EQ(belt.moving.size(), on_belt.motion.frames.size());
  EXPECT_EQ(belt.moving[30], 0);   // 0.5 s: on the floor
  EXPECT_EQ(belt.moving[210], 1);  // 3.5 s
  model::Clip off = on_belt;
  ShiftRoots(c, belt, +1, &off.motion);
  const CompiledModel without = Compile(off.skeleton, off.units, Character(), Physics(), &off.motion);
  EXPECT_EQ(without.num_support_cells(), 0);
  const CompiledModel with = Compile(off.skeleton, off.units, Character(), Physics(), &off.motion, &belt.moving);
  ASSERT_GT(with.num_support_cells(), 10);
  // Under the feet at a stance in the middle of the belt's run, the deck's top is the feet's
  // lowest point, 0.2 m up; off the belt's path there is none.
  const mjModel* m = with.model();
  MjDataPtr d(mj_makeData(m));
  with.PostureToQpos(off.motion.frames[180], nullptr, d->qpos);  // 3.0 s: a stance
  mj_kinematics(m, d.get());
  int feet = 0;
  for (int g = 0; g < m->ngeom; ++g) {
    bool foot = false;
    for (const SegmentInfo& seg : with.segments()) foot = foot || (seg.body == m->geom_bodyid[g] && seg.body > 0 && seg.role == Role::kFoot);
    if (!foot) continue;
    ++feet;
    const double x = d->geom_xpos[3 * g], y = d->geom_xpos[3 * g + 1];
    EXPECT_NEAR(with.SupportHeight(x, y), GeomLowestPoint(m, d.get(), g), 0.01);
    EXPECT_NEAR(GeomLowestPoint(m, d.get(), g), 0.2, 0.02);
    EXPECT_EQ(with.SupportHeight(x, y + 1.0), 0.0);
  }
  EXPECT_EQ(feet, 2);
}

TEST(Belt, NoBeltUnderSlidesThatAreShortOrChangeDirection) {
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  // Standing still.
  EXPECT_FALSE(InferBelt(c, MovedStand(c, 5.0, [](double) { return Eigen::Vector3d::Zero(); }).motion).found());
  // A 2 s glide at 1.2 m/s between two still seconds (shorter than kBeltMinRun).
  EXPECT_FALSE(InferBelt(c, MovedStand(c, 4.0, [](double t) { return Eigen::Vector3d(1.2 * std::clamp(t - 1.0, 0.0, 2.0), 0, 0); }).motion).found());
  // Sliding back and forth at 1 m/s, turning every 1.5 s, for 6 s.
  auto zigzag = [](double t) {
    const double u = std::fmod(t, 3.0);
    return Eigen::Vector3d(u < 1.5 ? u : 3.0 - u, 0, 0);
  };
  EXPECT_FALSE(InferBelt(c, MovedStand(c, 6.0, zigzag).motion).found());
  // The same 4 s glide is a belt once it lasts kBeltMinRun.
  EXPECT_TRUE(InferBelt(c, MovedStand(c, 6.0, [](double t) { return Eigen::Vector3d(1.2 * std::clamp(t - 1.0, 0.0, 4.0), 0, 0); }).motion).found());
}

TEST(Belt, FeetDippingIntoTheFloorAsTheyMoveAreNoBelt) {
  // Standing on a still floor, the body lurches 12 cm forward every 0.5 s, in 0.15 s, sinking
  // 4 cm into the floor as it goes (mocap feet dip below the floor as they strike and push off).
  // The dips are the body's lowest points, and the feet move through their bottoms at 1.6 m/s;
  // between them the feet stand still on the floor. Taken for the floor, the dips would leave
  // only their bottoms, moving, for contacts: a belt at 1.6 m/s.
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  const auto lurches = Lurches(0.5, 0.15, 0.12, 0.04);
  const model::Clip clip = MovedStand(c, 6.0, lurches);
  EXPECT_FALSE(InferBelt(c, clip.motion).found());
  // The same lurches, 4 cm over a belt that carries the feet back at 1.2 m/s: the belt is found.
  const model::Clip on_belt = MovedStand(c, 6.0, [&](double t) -> Eigen::Vector3d { return lurches(t) + Eigen::Vector3d(-1.2 * t, 0, 0.04); });
  const Belt belt = InferBelt(c, on_belt.motion);
  ASSERT_TRUE(belt.found());
  EXPECT_NEAR(belt.speed_m_s, 1.2, 0.05);
}

TEST(Belt, AnInPlaceLoopShorterThanTheMinimumRunIsOnABelt) {
  // A game engine's walk cycle in place, 1.2 s long: the feet slide back at 1.2 m/s from its
  // first frame to its last. Its run is shorter than kBeltMinRun, but it is the whole clip.
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  const model::Clip loop = MovedStand(c, 1.2, [](double t) { return Eigen::Vector3d(-1.2 * t, 0, 0); });
  const Belt belt = InferBelt(c, loop.motion);
  ASSERT_TRUE(belt.found());
  EXPECT_NEAR(belt.speed_m_s, 1.2, 0.05);
  EXPECT_TRUE(std::all_of(belt.moving.begin(), belt.moving.end(), [](char m) { return m != 0; }));
  // Off the belt the feet stand still.
  model::Motion off = loop.motion;
  ShiftRoots(c, belt, +1, &off);
  EXPECT_LT((RootXY(c, off, 54) - RootXY(c, off, 18)).norm(), 0.02);  // 0.3 s to 0.9 s
  // A 1.5 s glide after a still second, 2.5 s in all: shorter than kBeltMinRun and not the whole
  // clip, no belt.
  EXPECT_FALSE(InferBelt(c, MovedStand(c, 2.5, [](double t) { return Eigen::Vector3d(-1.2 * std::max(0.0, t - 1.0), 0, 0); }).motion).found());
}

TEST(Belt, FeetDippingForAThirdOfTheTimeDoNotHideTheStance) {
  // On a belt at 1.2 m/s, every 0.6 s the body lurches 15 cm forward in 0.25 s, sinking 8 cm as it
  // goes (a foot box whose welded toes dig into the floor as the heel lifts: eugene-hanada's
  // in-place loops dip 8 cm for a third of their frames). The dips' bottoms stand still in the
  // world. Over all frames, the contacts' floor is in the dips, the stance stands too high over
  // it to count, and the dips' still bottoms are no belt; over the frames where the lowest foot
  // holds its height, the floor is the stance's, and the stance slides with the belt.
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  const auto lurches = Lurches(0.6, 0.25, 0.15, 0.08);
  auto travel = [&](double t) -> Eigen::Vector3d { return lurches(t) + Eigen::Vector3d(-1.2 * t, 0, 0); };
  const Belt belt = InferBelt(c, MovedStand(c, 5.0, travel).motion);
  ASSERT_TRUE(belt.found());
  EXPECT_NEAR(belt.speed_m_s, 1.2, 0.05);
  EXPECT_NEAR((belt.At(4.0) - belt.At(1.0)).x(), 3.6, 0.1);
}

TEST(Belt, NoBeltUnderTheShippedMotions) {
  // The walk's stance feet stay where they were put down, as a walk over still ground does.
  for (const char* name : {"stand", "squat", "wave", "walk"}) {
    const model::Clip clip = model::ReadMotionFile(std::string("configs/motions/") + name + ".yaml");
    const CompiledModel c = Compile(clip.skeleton, clip.units, Character(), Physics(), &clip.motion);
    EXPECT_FALSE(InferBelt(c, clip.motion).found()) << name;
  }
}

TEST(Belt, OnlyTheTreadmillCaptureAmongTheSharedClipsHasABelt) {
  // arena_louise runs on a treadmill from about 9 s to its end (30 s) at about 1.35 m/s; every
  // other clip (walks, runs, jumps, dances, a cartwheel) moves over still ground.
  CHARSIM_REQUIRE_SHARED();
  int treadmills = 0;
  for (const std::string& path : charsim::testing::TrainClips()) {
    const model::Clip clip = model::ReadMotionFile(path);
    const CompiledModel c = Compile(clip.skeleton, clip.units, Character(), Physics(), &clip.motion);
    const Belt belt = InferBelt(c, clip.motion);
    if (path.find("louise") == std::string::npos) {
      EXPECT_FALSE(belt.found()) << path << ": " << belt.moving_s << " s at " << belt.speed_m_s << " m/s";
      continue;
    }
    ++treadmills;
    ASSERT_TRUE(belt.found()) << path;
    EXPECT_GT(belt.moving_s, 15.0);
    EXPECT_GT(belt.speed_m_s, 1.0);
    EXPECT_LT(belt.speed_m_s, 2.0);
  }
  EXPECT_EQ(treadmills, 1);
  // Nor do the edge files that have frames (a 30 s boxing capture, walks, Mixamo, MakeHuman).
  int edge = 0;
  for (const std::string& path : charsim::testing::EdgeClips()) {
    model::Clip clip;
    try {
      clip = model::ReadMotionFile(path);
    } catch (const std::exception&) {
      continue;  // the malformed ones (tests/model)
    }
    if (clip.motion.num_frames() < 3) continue;
    const CompiledModel c = Compile(clip.skeleton, clip.units, Character(), Physics(), &clip.motion);
    EXPECT_FALSE(InferBelt(c, clip.motion).found()) << path;
    ++edge;
  }
  EXPECT_GE(edge, 5);
}

}  // namespace
}  // namespace charsim::sim
