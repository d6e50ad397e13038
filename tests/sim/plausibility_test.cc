// How physically a reference moves (sim/plausibility.h): hops whose centre of mass falls at gravity
// are flights at gravity; the same hops played faster fall faster, by the square of the speed-up,
// which the assessment turns back into the frame time they would need; a body lifted off the floor
// without falling floats, one standing on a step (a support box) does not. Then the train clips:
// their real jumps fall at gravity, mass_run's flights do not.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>

#include "model/bvh.h"
#include "model/config.h"
#include "model/keyframe_io.h"
#include "sim/compile.h"
#include "sim/plausibility.h"
#include "tests/sim_test_support.h"
#include "tests/test_support.h"

namespace charsim::sim {
namespace {

CharacterConfig Character() { return ReadCharacterConfig(DefaultConfig()["character"], "test.yaml"); }
PhysicsOptions Physics(const char* floor = "stance") {
  YAML::Node sim = YAML::Clone(DefaultConfig()["sim"]);
  sim["floor"] = floor;
  return ReadPhysicsOptions(sim);
}

using testing::Hops;

TEST(Plausibility, HopsAtGravityAreFlightsAndPlayedFasterTheyFallFaster) {
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  const double g = -c.model()->opt.gravity[2];
  ASSERT_NEAR(g, 9.81, 1e-9);
  // The stand itself: never off the floor.
  const ReferencePhysics still = AssessReference(c, testing::MovedStand(c, 3.0, [](double) { return Eigen::Vector3d::Zero(); }).motion);
  EXPECT_TRUE(still.runs.empty());
  EXPECT_EQ(still.flight_s, 0.0);
  EXPECT_EQ(still.floating_s, 0.0);
  EXPECT_EQ(still.time_scale, 1.0);

  // Eight hops at gravity: eight flights, each falling at gravity (a parabola through 60 Hz
  // frames: exact to rounding), none floating.
  const ReferencePhysics hops = AssessReference(c, testing::MovedStand(c, 5.0, Hops(g)).motion);
  ASSERT_EQ(hops.runs.size(), 8u);
  for (const AirborneRun& run : hops.runs) {
    EXPECT_TRUE(run.flight);
    EXPECT_NEAR(run.fall_accel, g, 1e-6 * g);
    EXPECT_LT(run.fit_rms, 1e-9);
    // Airborne while the feet are 3 cm up: the middle 0.28 s of each 0.35 s flight.
    EXPECT_GT((run.last - run.first) / 60.0, 0.2);
    EXPECT_LT((run.last - run.first) / 60.0, 0.35);
  }
  EXPECT_NEAR(hops.flight_accel, g, 1e-6 * g);
  EXPECT_EQ(hops.floating_s, 0.0);
  EXPECT_EQ(hops.time_scale, 1.0);

  // The same hops played 1.2 times faster (the frames of a capture at 50 Hz written at 60 Hz): they
  // fall at 1.44 g, and the frame time would have to be 1.2 times longer.
  const ReferencePhysics fast = AssessReference(c, testing::MovedStand(c, 5.0, Hops(1.44 * g)).motion);
  ASSERT_EQ(fast.runs.size(), 8u);
  EXPECT_NEAR(fast.flight_accel, 1.44 * g, 1e-6 * g);
  EXPECT_NEAR(fast.time_scale, 1.2, 1e-6);
  // Slower by 1.2: 1/1.44 of gravity (0.69 g, still a flight).
  const ReferencePhysics slow = AssessReference(c, testing::MovedStand(c, 5.0, Hops(g / 1.44)).motion);
  EXPECT_NEAR(slow.flight_accel, g / 1.44, 1e-6 * g);
  EXPECT_NEAR(slow.time_scale, 1 / 1.2, 1e-6);
  // 10 % faster is within the tolerance (real jumps fall at 8.7-10.7 m/s²).
  EXPECT_EQ(AssessReference(c, testing::MovedStand(c, 5.0, Hops(1.21 * g)).motion).time_scale, 1.0);
}

TEST(Plausibility, ABodyLiftedOffTheFloorWithoutFallingFloats) {
  // 10 cm up from 1.0 to 1.6 s (0.05 s ramps): off the floor and not falling.
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  auto lift = [](double t) {
    const double up = std::clamp(std::min(t - 1.0, 1.6 - t) / 0.05, 0.0, 1.0);
    return Eigen::Vector3d(0, 0, 0.1 * up);
  };
  const ReferencePhysics r = AssessReference(c, testing::MovedStand(c, 3.0, lift).motion);
  ASSERT_EQ(r.runs.size(), 1u);
  EXPECT_FALSE(r.runs[0].flight);
  EXPECT_NEAR(r.runs[0].fall_accel, 0.0, 2.0);
  EXPECT_NEAR(r.floating_s, 0.6 - 0.03, 0.04);  // less where the ramps are under 3 cm
  EXPECT_EQ(r.flight_s, 0.0);
  EXPECT_EQ(r.time_scale, 1.0);
  // A floor put under the lowest point (sim.floor lowest) puts it under every stance here too: the
  // same run.
  const CompiledModel lowest = Compile(stand.skeleton, stand.units, Character(), Physics("lowest"), &stand.motion);
  const ReferencePhysics l = AssessReference(lowest, testing::MovedStand(lowest, 3.0, lift).motion);
  EXPECT_NEAR(l.floating_s, r.floating_s, 1.0 / 60);
}

TEST(Plausibility, ABodyStandingOnAPlatformStandsOnItsSupport) {
  // Standing 20 cm higher and 0.6 m further from 2.5 s (on a step): the step is a support box
  // (sim.supports), which the feet stand on, so nothing floats; on a model without supports the
  // same frames float.
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel base = Compile(stand.skeleton, stand.units, Character(), Physics(), &stand.motion);
  const model::Clip up = testing::MovedStand(base, 4.0, [](double t) { return t < 2.5 ? Eigen::Vector3d::Zero() : Eigen::Vector3d(0.6, 0, 0.2); });
  const CompiledModel c = Compile(up.skeleton, up.units, Character(), Physics(), &up.motion);
  ASSERT_GT(c.num_support_boxes(), 0);
  const ReferencePhysics on = AssessReference(c, up.motion);
  EXPECT_EQ(on.floating_s, 0.0);
  EXPECT_TRUE(on.runs.empty());
  YAML::Node sim = YAML::Clone(DefaultConfig()["sim"]);
  sim["floor"] = "stance";
  sim["supports"] = "off";
  const CompiledModel bare = Compile(up.skeleton, up.units, Character(), ReadPhysicsOptions(sim), &up.motion);
  ASSERT_EQ(bare.num_support_boxes(), 0);
  EXPECT_NEAR(AssessReference(bare, up.motion).floating_s, 4.0 - 2.5, 0.1);
}

TEST(Plausibility, TrainJumpsFallAtGravityAndMassRunsFlightsFaster) {
  CHARSIM_REQUIRE_SHARED();
  auto assess = [&](const std::string& name) {
    const model::Clip clip = model::ReadMotionFile(testing::SharedDir() + "/mocap/train/" + name + ".bvh");
    // The sampling tracker's physics (sim.floor auto: the stances' floor).
    const CompiledModel c = Compile(clip.skeleton, clip.units, Character(), ReadPhysicsOptions(DefaultConfig()["sim"], "test", true), &clip.motion);
    return AssessReference(c, clip.motion);
  };
  // CMU 01_01's ten jumps: 9.5-10.7 m/s² each (9.77 over all 3.6 s of them).
  const ReferencePhysics jumps = assess("cmu_01_01_jumps_turn");
  EXPECT_GE(jumps.runs.size(), 10u);
  EXPECT_GT(jumps.flight_s, 3.0);
  EXPECT_NEAR(jumps.flight_accel, 9.81, 0.3);
  EXPECT_EQ(jumps.time_scale, 1.0);
  // mass_run's two flights fall at 13-14 m/s²: it plays about 1.2 times faster than it was run.
  const ReferencePhysics run = assess("mass_run");
  EXPECT_GT(run.flight_accel, 12.5);
  EXPECT_GT(run.time_scale, 1.12);
}

}  // namespace
}  // namespace charsim::sim
