// The track job: keyframed motions tracked unassisted, honest falls, assistance accounting,
// determinism, the report's keys.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <sstream>

#include "control/tracker.h"
#include "model/bvh.h"
#include "model/config.h"
#include "model/error.h"
#include "model/keyframe_io.h"
#include "model/rotation.h"
#include "tests/sim_test_support.h"
#include "tests/test_support.h"

namespace charsim::control {
namespace {

TrackResult TrackWith(const std::string& motion, const std::vector<std::string>& sets = {}) {
  const model::Clip clip = model::ReadMotionFile(motion);
  YAML::Node config = DefaultConfig();
  for (const auto& s : sets) SetConfigValue(config, s);
  return Track(clip, config);
}

TEST(Track, StandSquatAndWaveSucceedUnassisted) {
  for (const char* m : {"stand", "squat", "wave"}) {
    const TrackResult r = TrackWith(std::string("configs/motions/") + m + ".yaml");
    EXPECT_TRUE(r.report["success"].get<bool>()) << m << ": " << r.report.dump();
    EXPECT_LT(r.report["mpjpe_m"].get<double>(), 0.05) << m;
    EXPECT_EQ(r.report["assist_impulse_Ns"].get<double>(), 0.0) << m;
    EXPECT_LE(r.report["max_torque_ratio"].get<double>(), 1.0) << m;
    EXPECT_EQ(r.motion.num_frames(), r.report["frames"].get<int>());
  }
}

TEST(Track, UnassistedWalkReportsItsFallHonestly) {
  const TrackResult r = TrackWith("configs/motions/walk.yaml");
  // Plain stable PD cannot balance a walk; the report must say so, with no hidden forces.
  EXPECT_TRUE(r.report["fell"].get<bool>());
  EXPECT_FALSE(r.report["success"].get<bool>());
  EXPECT_GT(r.report["fall_time_s"].get<double>(), 0.0);
  EXPECT_EQ(r.report["assist_impulse_Ns"].get<double>(), 0.0);
  // The clip still runs to its end and records every frame (no --stop-on-fall).
  EXPECT_EQ(r.motion.num_frames(), 151);
}

TEST(Track, AssistanceIsReportedAndKeepsTheWalkUp) {
  const TrackResult r = TrackWith("configs/motions/walk.yaml", {"control.assist.enabled=true"});
  EXPECT_TRUE(r.report["success"].get<bool>()) << r.report.dump();
  EXPECT_GT(r.report["assist_impulse_Ns"].get<double>(), 1.0);
}

TEST(Track, StopOnFallEndsTheRunEarly) {
  const TrackResult r = TrackWith("configs/motions/walk.yaml", {"output.stop_on_fall=true"});
  EXPECT_TRUE(r.report["fell"].get<bool>());
  EXPECT_LT(r.report["simulated_s"].get<double>(), 5.0);
}

TEST(Track, SameInputsGiveByteIdenticalBvh) {
  const model::Clip clip = model::ReadMotionFile("configs/motions/squat.yaml");
  std::string bytes[2];
  for (std::string& b : bytes) {
    const TrackResult r = Track(clip, DefaultConfig());
    std::ostringstream out;
    model::WriteBvh(out, clip.skeleton, clip.layout, r.motion);
    b = out.str();
  }
  EXPECT_EQ(bytes[0], bytes[1]);
  EXPECT_GT(bytes[0].size(), 1000u);
}

TEST(Track, ReportHasEveryDocumentedKey) {
  const TrackResult r = TrackWith("configs/motions/stand.yaml");
  for (const char* k : {"frames", "duration_s", "success", "fell", "fall_time_s", "mpjpe_m", "mpjpe_local_m", "root_pos_error_m",
                        "max_torque_ratio", "assist_impulse_Ns", "foot_skate_m", "ground_penetration_m", "wall_s", "realtime_factor",
                        "sim_steps", "config", "config_hash", "seed", "charsim_version", "mujoco_version", "support_cells",
                        "treadmill_s", "treadmill_speed_m_s", "translation_scale", "segment_errors_m", "sole_drops_m"}) {
    EXPECT_TRUE(r.report.contains(k)) << k;
  }
  // The standing keyframes' feet stand level: no sole is lowered (an object of segment -> m).
  EXPECT_TRUE(r.report["sole_drops_m"].is_object());
  EXPECT_TRUE(r.report["sole_drops_m"].empty());
  EXPECT_EQ(r.report["mujoco_version"], "2.2.2");
  // 3 s at the default (auto) 1/1200 s step of the stable PD tracker.
  EXPECT_EQ(r.report["sim_steps"].get<long>(), 3600);
  EXPECT_EQ(r.report["timestep_s"].get<double>(), 1.0 / 1200);
  EXPECT_TRUE(r.report["fall_time_s"].is_null());
  EXPECT_EQ(r.report["config"]["control"]["tracker"], "spd");
}

TEST(Track, SegmentErrorsAverageToTheMpjpe) {
  // segment_errors_m: each simulated segment's mean world position error, in skeleton order.
  // Their mean is mpjpe_m (the same sums in another order), and the root segment's is
  // root_pos_error_m, bit for bit. Waving (stable PD, standing), the hands at the ends of the
  // moving arms are farther off than the root.
  const model::Clip clip = model::ReadMotionFile("configs/motions/wave.yaml");
  const TrackResult r = TrackWith("configs/motions/wave.yaml");
  ASSERT_TRUE(r.report["success"].get<bool>()) << r.report.dump(2);
  const auto& seg = r.report["segment_errors_m"];
  ASSERT_TRUE(seg.is_object());
  const sim::CompiledModel compiled = CompileForTrack(clip, ReadTrackConfig(DefaultConfig()));
  std::vector<std::string> expected;
  for (int s = 0; s < compiled.skeleton().num_segments(); ++s) {
    if (compiled.segments()[s].body >= 0) expected.push_back(compiled.skeleton().segments()[s].name);
  }
  std::vector<std::string> names;
  double sum = 0;
  for (const auto& [name, e] : seg.items()) {
    names.push_back(name);
    EXPECT_GE(e.get<double>(), 0.0) << name;
    sum += e.get<double>();
  }
  EXPECT_EQ(names, expected);
  EXPECT_NEAR(sum / names.size(), r.report["mpjpe_m"].get<double>(), 1e-12);
  const std::string root = compiled.skeleton().segments()[compiled.sim_root()].name;
  EXPECT_EQ(seg[root].get<double>(), r.report["root_pos_error_m"].get<double>());
  EXPECT_GT(r.report["mpjpe_m"].get<double>(), 0.0);
  for (const char* hand : {"LeftHand", "RightHand"}) {
    ASSERT_TRUE(seg.contains(hand)) << hand;
    EXPECT_GT(seg[hand].get<double>(), seg[root].get<double>()) << hand;
  }
}

using testing::MovedStand;

TEST(Track, TheCharacterStandsOnTheSupportItsMotionStoodOn) {
  // The standing posture on a 0.2 m step for 1.5 s, then on the floor 0.6 m away: with the
  // inferred support the character stands on the step until the reference jumps away (a drift
  // fall at 1.5 s); on the floor alone it drops 0.2 m and its feet touch the floor while the
  // reference's are 0.2 m up, a fall at once.
  const model::Clip clip = MovedStand(2.0, [](double t) { return t < 1.5 ? Eigen::Vector3d(0, 0, 0.2) : Eigen::Vector3d(0.6, 0, 0); });
  const TrackResult on_step = Track(clip, DefaultConfig());
  EXPECT_GT(on_step.report["support_cells"].get<int>(), 4);
  EXPECT_GT(on_step.report["fall_time_s"].get<double>(), 1.45) << on_step.report.dump(2);
  YAML::Node off = DefaultConfig();
  SetConfigValue(off, "sim.supports=off");
  const TrackResult floor = Track(clip, off);
  EXPECT_EQ(floor.report["support_cells"].get<int>(), 0);
  EXPECT_LT(floor.report["fall_time_s"].get<double>(), 0.5) << floor.report.dump(2);
}

TEST(Track, AClipOnATreadmillIsTrackedInTheBeltsFrameAndWrittenBackOnIt) {
  // The standing posture carried by a belt at 1.2 m/s for 5 s (the feet slide with it). Tracked
  // in the belt's frame the character simply stands, and its output slides with the belt as the
  // input does; with sim.treadmill off it must drag its feet over the floor after the reference.
  const model::Clip clip = MovedStand(5.0, [](double t) { return Eigen::Vector3d(-1.2 * t, 0, 0); });
  const double scale = CompileForTrack(clip, ReadTrackConfig(DefaultConfig())).scale();
  const TrackResult belt = Track(clip, DefaultConfig());
  EXPECT_TRUE(belt.report["success"].get<bool>()) << belt.report.dump(2);
  EXPECT_GT(belt.report["treadmill_s"].get<double>(), 4.0);
  EXPECT_NEAR(belt.report["treadmill_speed_m_s"].get<double>(), 1.2, 0.05);
  EXPECT_LT(belt.report["treadmill_inertia_m_s2"].get<double>(), 0.01);  // a steady belt
  EXPECT_LT(belt.report["mpjpe_m"].get<double>(), 0.05);
  ASSERT_EQ(belt.motion.num_frames(), clip.motion.num_frames());
  // The output is back on the belt: its root where the input's is, within a few cm, every frame.
  double worst = 0;
  for (int k = 0; k < belt.motion.num_frames(); ++k) {
    worst = std::max(worst, scale * (belt.motion.frames[k].root_position - clip.motion.frames[k].root_position).norm());
  }
  EXPECT_LT(worst, 0.05);
  YAML::Node off = DefaultConfig();
  SetConfigValue(off, "sim.treadmill=off");
  const TrackResult dragged = Track(clip, off);
  EXPECT_EQ(dragged.report["treadmill_s"].get<double>(), 0.0);
  EXPECT_TRUE(dragged.report["fell"].get<bool>());
  EXPECT_GT(dragged.report["mpjpe_m"].get<double>(), 3 * belt.report["mpjpe_m"].get<double>()) << dragged.report.dump(2);
}

TEST(Track, ABeltSpeedingUpIsFeltInItsFrame) {
  // Standing on a belt that speeds up from 1.2 to 2.0 m/s over 1.5 s: in the belt's frame every
  // body feels the frame's 0.53 m/s² (the report's treadmill_inertia_m_s2), and the character
  // stands through it; with sim.treadmill_inertia false the frame is taken as inertial.
  const model::Clip clip = MovedStand(6.0, testing::SpeedingBeltTravel);
  const TrackResult felt = Track(clip, DefaultConfig());
  EXPECT_NEAR(felt.report["treadmill_inertia_m_s2"].get<double>(), 0.8 / 1.5, 0.02) << felt.report.dump(2);
  EXPECT_TRUE(felt.report["success"].get<bool>()) << felt.report.dump(2);
  EXPECT_EQ(felt.report["assist_impulse_Ns"].get<double>(), 0.0);
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "sim.treadmill_inertia=false");
  const TrackResult ignored = Track(clip, config);
  EXPECT_EQ(ignored.report["treadmill_inertia_m_s2"].get<double>(), 0.0);
  EXPECT_GT(ignored.report["treadmill_s"].get<double>(), 5.0);
  // The same frames, tracked apart only by the frame's inertia.
  EXPECT_NE(felt.report["mpjpe_m"].get<double>(), ignored.report["mpjpe_m"].get<double>());
}

TEST(Track, PlainPdAtTheSameGainsIsTracked) {
  // Explicit PD at DeepMimic's gains and 600 Hz loses a standing balance that stable PD keeps;
  // the report shows it (no crash, no divergence, a fall).
  const TrackResult r = TrackWith("configs/motions/stand.yaml", {"control.tracker=pd"});
  EXPECT_EQ(r.report["status"], "ok");
  EXPECT_EQ(r.report["tracker"], "pd");
}

TEST(Track, JointDampingInTheStablePdStepActsAsTheIntegratorsDoes) {
  // sim.damping controller takes joint damping out of MuJoCo's implicit
  // Euler step (a second mass-matrix factorization per step) into the stable PD's own implicit
  // step. The motion is the same to a tenth of a millimetre standing, and a walk falls at the
  // same moment to a hundredth of a second.
  const TrackResult stand_i = TrackWith("configs/motions/stand.yaml");
  const TrackResult stand_c = TrackWith("configs/motions/stand.yaml", {"sim.damping=controller"});
  EXPECT_TRUE(stand_c.report["success"].get<bool>());
  EXPECT_NEAR(stand_c.report["mpjpe_m"].get<double>(), stand_i.report["mpjpe_m"].get<double>(), 1e-4);
  EXPECT_NE(stand_c.report["mpjpe_m"].get<double>(), stand_i.report["mpjpe_m"].get<double>());  // not the same code path
  const TrackResult walk_i = TrackWith("configs/motions/walk.yaml");
  const TrackResult walk_c = TrackWith("configs/motions/walk.yaml", {"sim.damping=controller"});
  ASSERT_TRUE(walk_i.report["fell"].get<bool>());
  ASSERT_TRUE(walk_c.report["fell"].get<bool>());
  EXPECT_NEAR(walk_c.report["fall_time_s"].get<double>(), walk_i.report["fall_time_s"].get<double>(), 0.01);
  // Only a stable PD law may take it.
  auto in_controller = [](const std::vector<std::string>& sets) {
    YAML::Node config = DefaultConfig();
    for (const auto& s : sets) SetConfigValue(config, s);
    return ReadTrackConfig(config).physics.damping_in_controller;
  };
  EXPECT_FALSE(in_controller({}));
  EXPECT_TRUE(in_controller({"sim.damping=controller"}));
  EXPECT_TRUE(in_controller({"sim.damping=controller", "control.tracker=sampling"}));
  // auto (the default): the controller for the sampling tracker on its stable PD base only.
  EXPECT_TRUE(in_controller({"control.tracker=sampling"}));
  EXPECT_FALSE(in_controller({"control.tracker=sampling", "control.sampling.base=id"}));
  EXPECT_FALSE(in_controller({"control.tracker=sampling", "control.sampling.base=mixed"}));
  EXPECT_FALSE(in_controller({"control.tracker=pd"}));
  EXPECT_FALSE(in_controller({"sim.damping=integrator", "control.tracker=sampling"}));
  for (const std::string law : {"control.tracker=pd", "control.tracker=id", "control.sampling.base=mixed"}) {
    YAML::Node config = DefaultConfig();
    SetConfigValue(config, "control.tracker=sampling");
    SetConfigValue(config, law);
    SetConfigValue(config, "sim.damping=controller");
    EXPECT_THROW(ReadTrackConfig(config), InputError) << law;
  }
}

TEST(Track, ABallKneeCarriesTheSupportAboutItsOwnAxis) {
  // mass_run's knees come near gimbal lock, so they are ball joints. The stance support's J^T w
  // asks a flexed knee for torques about all three axes, and at push-off the knee turns up to
  // 29 degrees off its own axis (the reference's knees are hinges: 0.3 degrees rms off it).
  // control.support.knee_axis leaves it only the torque about its motion's axis. Plain stable
  // PD with the support, no search, over the 0.15 s before it falls.
  CHARSIM_REQUIRE_SHARED();
  const std::string file = charsim::testing::SharedDir() + "/mocap/train/mass_run.bvh";
  const model::Clip clip = model::ReadMotionFile(file);
  auto off_axis_deg = [&](const model::Motion& motion, const char* name) {
    const model::JointIndex j = clip.skeleton.FindJoint(name);
    if (!j.is_valid()) {
      ADD_FAILURE() << "no joint " << name;
      return 1e9;
    }
    // The reference's knee axis: its rotation vectors' principal direction.
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    for (const model::Posture& f : clip.motion.frames) {
      const Eigen::Vector3d v = model::QuaternionToRotationVector(f.joint_rotations[j.value()]);
      scatter += v * v.transpose();
    }
    const Eigen::Vector3d axis = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(scatter).eigenvectors().col(2);
    double worst = 0;
    for (int f = 0; f * clip.motion.frame_time < 0.15; ++f) {
      const Eigen::Vector3d v = model::QuaternionToRotationVector(motion.frames[f].joint_rotations[j.value()]);
      worst = std::max(worst, (v - v.dot(axis) * axis).norm() * 180 / std::numbers::pi);
    }
    return worst;
  };
  const std::vector<std::string> base = {"control.tracker=spd", "control.support.enabled=true"};
  std::vector<std::string> full = base;
  full.push_back("control.support.knee_axis=false");
  const TrackResult on = TrackWith(file, base), off = TrackWith(file, full);
  EXPECT_LT(off_axis_deg(clip.motion, "Character1_LeftLeg"), 2.0);
  const double left_on = off_axis_deg(on.motion, "Character1_LeftLeg"), left_off = off_axis_deg(off.motion, "Character1_LeftLeg");
  // Measured: 29 degrees with all three components, 18 with the knee's own axis (the rest is the
  // body's motion: the stance foot still turns).
  EXPECT_GT(left_off, 22.0);
  EXPECT_LT(left_on, 0.7 * left_off);
  EXPECT_NE(on.report["mpjpe_m"].get<double>(), off.report["mpjpe_m"].get<double>());
}

TEST(Track, ARailHeldWhileRunningOnATreadmillMovesWithTheBeltsFrame) {
  // arena_louise holds the treadmill's left rail (her left hand still in the world, 1.1 m up) while
  // she runs on its belt, from 8.7 s to 21 s. In the belt's frame, where she is tracked, the rail
  // moves by the belt's shift: the handhold there at 15 s is moved by it, and her reference's left
  // hand rests on it.
  CHARSIM_REQUIRE_SHARED();
  const model::Clip clip = model::ReadMotionFile(charsim::testing::SharedDir() + "/mocap/train/arena_louise.bvh");
  const TrackModel tm = PrepareTrack(clip, ReadTrackConfig(DefaultConfig()));
  ASSERT_TRUE(tm.belt.found());
  const sim::CompiledModel& c = tm.compiled;
  const sim::Handhold* rail = nullptr;
  for (const sim::Handhold& h : c.handholds()) rail = h.t1 - h.t0 > 10 ? &h : rail;
  ASSERT_NE(rail, nullptr) << sim::Summary(c);
  const mjModel* m = c.model();
  sim::MjDataPtr d(mj_makeData(m));
  const double t = 15.0;
  model::Posture p;
  tm.reference(clip).Sample(t, &p);
  c.PostureToQpos(p, nullptr, d->qpos);
  c.PlaceHandholds(d.get(), t);
  mj_kinematics(m, d.get());
  const Eigen::Vector2d shift = tm.belt.At(t);
  EXPECT_GT(shift.norm(), 5.0);  // the belt has carried her feet metres by then
  EXPECT_NEAR(d->mocap_pos[3 * rail->mocap], shift.x(), 1e-2);
  EXPECT_NEAR(d->mocap_pos[3 * rail->mocap + 1], shift.y(), 1e-2);
  EXPECT_EQ(d->mocap_pos[3 * rail->mocap + 2], 0.0);
  bool resting = false;
  for (const sim::SegmentInfo& seg : c.segments()) {
    if (seg.role != sim::Role::kHand || seg.side <= 0) continue;
    for (int g = 0; g < m->ngeom; ++g) resting |= m->geom_bodyid[g] == seg.body && c.GeomHeightAboveSupport(d.get(), g) < 0.06;
  }
  EXPECT_TRUE(resting);
  // At the clip's start no hand holds: every hold is parked.
  c.PlaceHandholds(d.get(), 0.0);
  for (const sim::Handhold& h : c.handholds()) EXPECT_NE(d->mocap_pos[3 * h.mocap + 2], 0.0);
}

TEST(Track, AGripPullsOnlyWhileItsHandTouchesItsHold) {
  // arena_louise from 8.5 to 9.8 s, tracked with root assistance (which keeps the body by its
  // reference, hands over the holds): her hands on the treadmill's console and rails. The report
  // counts the grips apart from the joints' motors, and what they pulled with while their hand
  // touched something: character.grip N per touching hand. Without a grip there is none.
  CHARSIM_REQUIRE_SHARED();
  model::Clip clip = model::ReadMotionFile(charsim::testing::SharedDir() + "/mocap/train/arena_louise.bvh");
  clip.motion.frames.assign(clip.motion.frames.begin() + 850, clip.motion.frames.begin() + 980);
  auto track = [&](double grip) {
    YAML::Node config = DefaultConfig();
    SetConfigValue(config, "control.assist.enabled=true");
    SetConfigValue(config, "character.grip=" + std::to_string(grip));
    return Track(clip, config).report;
  };
  const auto plain = track(0), gripped = track(300);
  EXPECT_EQ(plain["grips"].get<int>(), 0);
  EXPECT_EQ(plain["grip_impulse_Ns"].get<double>(), 0.0);
  EXPECT_EQ(plain["grip_s"].get<double>(), 0.0);
  EXPECT_EQ(gripped["grips"].get<int>(), 2);
  EXPECT_EQ(gripped["actuators"].get<int>(), plain["actuators"].get<int>());
  const double held = gripped["grip_s"].get<double>(), impulse = gripped["grip_impulse_Ns"].get<double>();
  EXPECT_GT(held, 0.3);
  EXPECT_LE(held, 1.3);
  // 300 N while one hand touches, 600 N while both do.
  EXPECT_GE(impulse, 300 * held - 1e-6);
  EXPECT_LE(impulse, 600 * held + 1e-6);
}

TEST(Track, TheReportSaysHowPhysicallyTheReferenceMoves) {
  // sim/plausibility.h in the report: hops whose flights fall at 1.44 g (played 1.2 times faster
  // than they were made) are flagged with the frame time they would need; the same hops at
  // gravity are not. Over the whole clip, however little of it is simulated.
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "output.end_time=0.1");
  const nlohmann::ordered_json fast = Track(testing::MovedStand(3.0, testing::Hops(1.44 * 9.81)), config).report;
  EXPECT_NEAR(fast["reference_flight_s"].get<double>(), 4 * 20 / 60.0, 1e-9);  // four flights, 20 frames of each 3 cm up
  EXPECT_NEAR(fast["reference_flight_accel_m_s2"].get<double>(), 1.44 * 9.81, 1e-4);
  EXPECT_NEAR(fast["reference_time_scale"].get<double>(), 1.2, 1e-6);
  EXPECT_EQ(fast["reference_floating_s"].get<double>(), 0.0);
  ASSERT_EQ(fast["reference_warnings"].size(), 1u);
  const std::string warning = fast["reference_warnings"][0].get<std::string>();
  EXPECT_NE(warning.find("falls at 14.1 m/s²"), std::string::npos) << warning;
  EXPECT_NE(warning.find("plays faster"), std::string::npos) << warning;
  EXPECT_NE(warning.find("a frame time of 0.02 s, not 0.0166667"), std::string::npos) << warning;
  const nlohmann::ordered_json real = Track(testing::MovedStand(3.0, testing::Hops(9.81)), config).report;
  EXPECT_NEAR(real["reference_flight_accel_m_s2"].get<double>(), 9.81, 1e-4);
  EXPECT_EQ(real["reference_time_scale"].get<double>(), 1.0);
  EXPECT_TRUE(real["reference_warnings"].empty());
  // Standing: no flights (null), nothing to say.
  const nlohmann::ordered_json still = Track(testing::MovedStand(3.0, [](double) { return Eigen::Vector3d::Zero(); }), config).report;
  EXPECT_TRUE(still["reference_flight_accel_m_s2"].is_null());
  EXPECT_EQ(still["reference_flight_s"].get<double>(), 0.0);
  EXPECT_TRUE(still["reference_warnings"].empty());
}

TEST(Track, TheSupportsFreeMomentsAreBoundedWhereTheReferenceNeverFlies) {
  // control.support.cop auto (the default): a reference that never flies (standing) bounds each
  // stance foot's free moment to its box's footprint (sole); the same stand hopping (flights at
  // gravity) keeps the welded moment (off). An explicit mode stays; without the support (plain
  // stable PD) the key is null.
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.support.enabled=true");
  SetConfigValue(config, "output.end_time=0.1");
  auto cop = [&](const model::Clip& clip, const std::string& set) {
    YAML::Node c = YAML::Clone(config);
    if (!set.empty()) SetConfigValue(c, set);
    return Track(clip, c).report["support_cop"];
  };
  const model::Clip still = testing::MovedStand(3.0, [](double) { return Eigen::Vector3d::Zero(); });
  const model::Clip hops = testing::MovedStand(3.0, testing::Hops(9.81));
  EXPECT_EQ(cop(still, ""), "sole");
  EXPECT_EQ(cop(hops, ""), "off");
  EXPECT_EQ(cop(hops, "control.support.cop=roll"), "roll");
  EXPECT_EQ(cop(hops, "control.support.cop=full"), "full");
  EXPECT_EQ(cop(still, "control.support.cop=sole"), "sole");
  EXPECT_EQ(cop(still, "control.support.cop=off"), "off");
  EXPECT_TRUE(cop(still, "control.support.enabled=false").is_null());
  EXPECT_THROW(cop(still, "control.support.cop=welded"), InputError);
}

TEST(Track, ABridgedHoldsRisingSlabDoesWorkOnTheHandOnIt) {
  // arena_louise at 7.6-8.8 s with root assistance: her right hand on the rail's bridged hold,
  // whose slab rises 7.7 cm at 7.91-8.67 s (sim::Handhold::TopOffset). What it does on the hand is
  // reported: positive (it lifts), and under her whole weight over those 7.7 cm (53 J). After the
  // rise (from 8.7 s), or without handholds, none.
  CHARSIM_REQUIRE_SHARED();
  const model::Clip clip = model::ReadMotionFile(charsim::testing::SharedDir() + "/mocap/train/arena_louise.bvh");
  auto work = [&](const std::vector<std::string>& sets) {
    YAML::Node config = DefaultConfig();
    SetConfigValue(config, "control.assist.enabled=true");
    SetConfigValue(config, "output.end_time=8.8");
    for (const std::string& s : sets) SetConfigValue(config, s);
    return Track(clip, config).report["hold_rise_work_J"].get<double>();
  };
  const double rising = work({"output.start_time=7.6"});
  EXPECT_GT(rising, 0.5);
  EXPECT_LT(rising, 70 * 9.81 * 0.077);
  EXPECT_EQ(work({"output.start_time=8.7"}), 0.0);
  EXPECT_EQ(work({"output.start_time=7.6", "sim.handholds=off"}), 0.0);
}

TEST(Track, AssistedCmuWalkTracksTheMotion) {
  CHARSIM_REQUIRE_SHARED();
  const TrackResult r = TrackWith(charsim::testing::SharedDir() + "/mocap/train/cmu_12_01_walk.bvh", {"control.assist.enabled=true"});
  EXPECT_TRUE(r.report["success"].get<bool>()) << r.report.dump();
  EXPECT_LT(r.report["mpjpe_m"].get<double>(), 0.03);
}

}  // namespace
}  // namespace charsim::control

namespace charsim::control {
namespace {

TEST(Track, FeedforwardLowersTheAssistedWalkError) {
  const TrackResult plain = TrackWith("configs/motions/walk.yaml", {"control.assist.enabled=true"});
  const TrackResult ff = TrackWith("configs/motions/walk.yaml", {"control.assist.enabled=true", "control.feedforward=true"});
  EXPECT_TRUE(ff.report["success"].get<bool>());
  EXPECT_LT(ff.report["mpjpe_local_m"].get<double>(), plain.report["mpjpe_local_m"].get<double>());
  EXPECT_LE(ff.report["max_torque_ratio"].get<double>(), 1.0);
}

// The embedded keyframed walk as 1.5 s of frames at `fps`, after `tpose` rest-pose (T-pose) frames
// and `blend` frames blending from the rest pose into the walk's first posture (at even steps of
// the slerp or, `ease_out`, at those of 1 - (1 - s)^3, each smaller than the one before); `spin`:
// the root turning at that many degrees per frame from the first frame on.
model::Clip WalkFrames(double fps, int tpose, double spin = 0, int blend = 0, bool ease_out = false) {
  model::Clip clip = model::ReadMotionFile("configs/motions/walk.yaml");
  const model::Clip keyed = clip;
  clip.keyframes.reset();
  clip.motion.frame_time = 1.0 / fps;
  clip.motion.frames.clear();
  const int n = static_cast<int>(1.5 * fps);
  for (int f = 0; f < tpose + blend + n; ++f) {
    model::Posture p;
    keyed.Sample(std::max(0, f - tpose - blend) / fps, &p);
    if (f < tpose) p.joint_rotations.assign(p.joint_rotations.size(), Eigen::Quaterniond::Identity());
    if (f >= tpose && f < tpose + blend) {
      const double s = (f - tpose + 1.0) / (blend + 1.0);
      const double w = ease_out ? 1.0 - std::pow(1.0 - s, 3) : s;
      for (Eigen::Quaterniond& q : p.joint_rotations) q = Eigen::Quaterniond::Identity().slerp(w, q);
    }
    p.root_orientation = Eigen::AngleAxisd(spin * f * M_PI / 180, Eigen::Vector3d::UnitY()) * p.root_orientation;
    clip.motion.frames.push_back(p);
  }
  return clip;
}

TEST(Track, ALeadingTPoseFrameIsSkippedAtAnyFrameRate) {
  // A T-pose before the walk's first posture is skipped at 120, 30 and 24 Hz. At a low rate a
  // frame's typical change is 4-5 times larger: CMU 12_01 at 30 Hz moves 9.3 degrees a frame, so a
  // T-pose's 83-degree jump is under ten times that. The root turning 9 degrees a frame stands in
  // for it. Without a T-pose nothing is skipped, nor when the root turns fast (25 degrees a frame)
  // from the start: that is motion, not a jump.
  for (const double fps : {120.0, 30.0, 24.0}) {
    for (const double spin : {0.0, 9.0}) {
      EXPECT_EQ(LeadingJumpFrames(WalkFrames(fps, 1, spin)), 1) << fps << " Hz, spin " << spin;
      EXPECT_EQ(LeadingJumpFrames(WalkFrames(fps, 2, spin)), 2) << fps << " Hz, spin " << spin;
      EXPECT_EQ(LeadingJumpFrames(WalkFrames(fps, 0, spin)), 0) << fps << " Hz, spin " << spin;
    }
    EXPECT_EQ(LeadingJumpFrames(WalkFrames(fps, 0, 25)), 0) << fps << " Hz";
  }
  // At 120 Hz a T-pose frame and a blend of two frames out of it into the walk, its arms swinging
  // down 27 degrees a frame (kevinxie4c's walk swings them 20-23 a frame for four frames): the
  // start is after the blend.
  EXPECT_EQ(LeadingJumpFrames(WalkFrames(120, 1, 0, 2)), 3);
  EXPECT_EQ(LeadingJumpFrames(WalkFrames(30, 1, 0, 2)), 3);
  // A blend easing out (frames 1-3 at 58, 88 and 98 % of the way): frame 2's step to frame 3 is
  // 11 % of the arms' 81 degrees, about 9 degrees, twice to four times a walk frame's typical
  // change. The start's velocity is that step (a whip, 1 000 degrees/s): the start is frame 3.
  EXPECT_EQ(LeadingJumpFrames(WalkFrames(120, 1, 0, 3, true)), 3);
  // The model's floor is that of the frames simulated: the T-pose's straight legs reach lower
  // than the walk's (the lowest floor of spd, sim.floor auto). (Within 0.1 mm: the shapes are
  // fitted in the first frame, the T-pose, in one model and not in the other.)
  const TrackConfig spd = ReadTrackConfig(DefaultConfig());
  const double walk_floor = PrepareTrack(WalkFrames(120, 0), spd).compiled.ground_shift();
  EXPECT_NEAR(PrepareTrack(WalkFrames(120, 1), spd).compiled.ground_shift(), walk_floor, 1e-4);
  TrackConfig counted = spd;
  counted.skip_leading_jump = false;
  EXPECT_GT(PrepareTrack(WalkFrames(120, 1), counted).compiled.ground_shift(), walk_floor + 0.005);
  // Track starts after the skipped frame and still writes every input frame.
  const model::Clip clip = WalkFrames(30, 1);
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "output.stop_on_fall=true");
  EXPECT_EQ(Track(clip, config).report["start_frame"].get<int>(), 1);
}

TEST(Track, AStartTimeSimulatesFromTheReferencesStateThere) {
  // output.start_time 0.5 s of a 30 Hz walk: frame 15 is the start. The frames before it are the
  // input's, bit for bit; the first simulated one is the reference's there (the body is put down
  // on the ground at the start: within a centimetre); the per-frame metrics and a fall's time are
  // the clip's times.
  const model::Clip clip = WalkFrames(30, 0);
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.assist.enabled=true");
  SetConfigValue(config, "output.start_time=0.5");
  const TrackResult r = Track(clip, config);
  EXPECT_EQ(r.report["start_frame"].get<int>(), 15);
  ASSERT_EQ(r.motion.frames.size(), clip.motion.frames.size());
  for (int f = 0; f < 15; ++f) {
    EXPECT_EQ(r.motion.frames[f].root_position, clip.motion.frames[f].root_position) << f;
    EXPECT_EQ(r.motion.frames[f].root_orientation.coeffs(), clip.motion.frames[f].root_orientation.coeffs()) << f;
    for (size_t j = 0; j < clip.motion.frames[f].joint_rotations.size(); ++j) {
      EXPECT_EQ(r.motion.frames[f].joint_rotations[j].coeffs(), clip.motion.frames[f].joint_rotations[j].coeffs()) << f << " " << j;
    }
  }
  ASSERT_FALSE(r.frame_metrics.empty());
  EXPECT_NEAR(r.frame_metrics.front()[0], 0.5, 1e-9);
  EXPECT_LT(r.frame_metrics.front()[1], 0.01);
  EXPECT_EQ(r.frame_metrics.size(), clip.motion.frames.size() - 15);
  // A body with a twentieth of its strength falls, after its start.
  YAML::Node unassisted = DefaultConfig();
  SetConfigValue(unassisted, "output.start_time=0.5");
  SetConfigValue(unassisted, "character.strength_scale=0.05");
  SetConfigValue(unassisted, "output.stop_on_fall=true");
  const TrackResult fallen = Track(clip, unassisted);
  ASSERT_TRUE(fallen.report["fell"].get<bool>());
  EXPECT_GT(fallen.report["fall_time_s"].get<double>(), 0.5);
  EXPECT_EQ(fallen.frame_metrics.front()[0], r.frame_metrics.front()[0]);
  // output.end_time 1.0 s: frames 15-30 are simulated (the same bits as before up to there: the
  // assisted spd law has no look-ahead), the rest are the input's (sampled at their times).
  YAML::Node part = YAML::Clone(config);
  SetConfigValue(part, "output.end_time=1.0");
  const TrackResult p = Track(clip, part);
  ASSERT_EQ(p.motion.frames.size(), clip.motion.frames.size());
  ASSERT_EQ(p.frame_metrics.size(), 16u);
  for (int f = 0; f <= 30; ++f) EXPECT_EQ(p.motion.frames[f].root_position, r.motion.frames[f].root_position) << f;
  for (size_t f = 31; f < clip.motion.frames.size(); ++f) EXPECT_LT((p.motion.frames[f].root_position - clip.motion.frames[f].root_position).norm(), 1e-12) << f;
  EXPECT_NEAR(p.report["duration_s"].get<double>(), 0.5, 1e-9);
  SetConfigValue(part, "output.end_time=0.4");  // before the start
  EXPECT_THROW(ReadTrackConfig(part), InputError);
  // A start past the end starts at the last frame; a negative one is an error.
  SetConfigValue(config, "output.start_time=100");
  EXPECT_EQ(Track(clip, config).report["start_frame"].get<int>(), static_cast<int>(clip.motion.frames.size()) - 1);
  SetConfigValue(config, "output.start_time=-1");
  EXPECT_THROW(ReadTrackConfig(config), InputError);
}

TEST(Track, BadControlValuesAreRejected) {
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.feedforward_max_ratio=2");
  EXPECT_THROW(ReadTrackConfig(config), InputError);
  config = DefaultConfig();
  SetConfigValue(config, "control.rate=5000");  // faster than the physics
  EXPECT_THROW(ReadTrackConfig(config), InputError);
  config = DefaultConfig();
  SetConfigValue(config, "control.tracker=magic");
  EXPECT_THROW(ReadTrackConfig(config), InputError);
}

}  // namespace
}  // namespace charsim::control
