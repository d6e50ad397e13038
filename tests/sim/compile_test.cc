// Compiling skeletons to MuJoCo: our kinematics against MuJoCo's, config values in the model,
// posture <-> qpos round trips, a standing smoke test, malformed character configs.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <map>
#include <numbers>
#include <random>
#include <regex>
#include <set>
#include <sstream>

#include "model/bvh.h"
#include "model/config.h"
#include "model/error.h"
#include "model/keyframe_io.h"
#include "model/kinematics.h"
#include "model/yaml_util.h"
#include "sim/belt.h"
#include "sim/compile.h"
#include "sim/samples.h"
#include "tests/sim_test_support.h"
#include "tests/test_support.h"

namespace charsim::sim {
namespace {

using charsim::testing::NearVector;
using charsim::testing::SameRotation;
using charsim::testing::MovedStand;

CharacterConfig DefaultCharacter(const std::string& overlay = "") {
  YAML::Node config = DefaultConfig();
  if (!overlay.empty()) MergeConfig(config["character"], ParseYaml(overlay, "test.yaml"), "test.yaml", "character");
  return ReadCharacterConfig(config["character"], "test.yaml");
}

PhysicsOptions DefaultPhysics() { return ReadPhysicsOptions(DefaultConfig()["sim"]); }

// A clip read from BVH text.
model::Clip ClipFromText(const std::string& bvh, const std::string& name) {
  std::istringstream in(bvh);
  return model::ReadBvh(in, name);
}

// `clip` compiled as frame data with the default character and physics.
CompiledModel CompileFrames(const model::Clip& clip) {
  return Compile(clip.skeleton, clip.units, ForClip(DefaultCharacter(), false), DefaultPhysics(), &clip.motion);
}

// Checks that MuJoCo's body frames after mj_kinematics equal our forward kinematics (mapped to
// the world) for `posture`, to `tol` metres, and that qpos -> posture -> qpos is stable.
void ExpectSameKinematics(const CompiledModel& c, const model::Posture& posture_in, double tol) {
  // Simulated bones are rigid: translation channels below the simulated root are not simulated,
  // so compare against the posture with rest offsets there, and with each welded joint at the
  // rotation it is welded at.
  model::Posture posture = posture_in;
  for (int j = 0; j < c.skeleton().num_joints(); ++j) {
    if (j + 1 == c.sim_root() || c.segments()[j + 1].body < 0) continue;
    if (!posture.joint_translations.empty()) posture.joint_translations[j] = c.skeleton().joints()[j].parent_attachment;
    if (c.joints()[j].type == DofType::kFixed) posture.joint_rotations[j] = c.joints()[j].welded;
  }
  const mjModel* m = c.model();
  MjDataPtr d(mj_makeData(m));
  c.PostureToQpos(posture, nullptr, d->qpos);
  mj_kinematics(m, d.get());
  model::SkeletonPose pose;
  model::ForwardKinematics(c.skeleton(), posture, &pose);
  const Eigen::Quaterniond q_WF(c.R_WF());
  for (int s = 0; s < c.skeleton().num_segments(); ++s) {
    const int b = c.segments()[s].body;
    if (b < 0) continue;
    // Hinge joints drop rotation components; compare only fully mapped chains.
    bool chain_exact = true;
    for (int a = s; a != c.sim_root() && a > 0; a = c.skeleton().parent_of(model::SegmentIndex(a)).value()) {
      chain_exact &= c.joints()[a - 1].type != DofType::kHinge;
    }
    if (!chain_exact) continue;
    EXPECT_TRUE(NearVector(Eigen::Vector3d(d->xpos + 3 * b), c.ToWorld(pose.segment_positions[s]), tol)) << c.skeleton().segments()[s].name;
    const Eigen::Quaterniond xq(d->xquat[4 * b], d->xquat[4 * b + 1], d->xquat[4 * b + 2], d->xquat[4 * b + 3]);
    EXPECT_TRUE(SameRotation(xq, q_WF * pose.segment_orientations[s] * q_WF.conjugate(), 1e-9)) << c.skeleton().segments()[s].name;
  }
}

TEST(Compile, DefaultHumanMatchesOurKinematicsForRandomPostures) {
  const model::Clip clip = model::ReadMotionFile("configs/motions/walk.yaml");
  // All 3-DoF joints as hinge3 or ball: every body frame is exact.
  for (const char* dof : {"hinge3", "ball"}) {
    const CharacterConfig ch = DefaultCharacter(std::string("joints: {'*': {dof: ") + dof + "}}");
    const CompiledModel c = Compile(clip.skeleton, clip.units, ch, DefaultPhysics(), &clip.motion);
    std::mt19937_64 rng(7);
    for (int i = 0; i < 20; ++i) ExpectSameKinematics(c, charsim::testing::RandomPosture(clip.skeleton, rng, 0.5), 1e-9);
  }
}

TEST(Compile, EveryTrainClipCompilesAndMatchesOurKinematics) {
  CHARSIM_REQUIRE_SHARED();
  for (const std::string& path : charsim::testing::TrainClips()) {
    SCOPED_TRACE(path);
    const model::Clip clip = model::ReadBvhFile(path);
    const CompiledModel c = Compile(clip.skeleton, clip.units, DefaultCharacter(), DefaultPhysics(), &clip.motion);
    EXPECT_NEAR(c.total_mass(), 70.0, 1e-6);
    EXPECT_GT(c.num_actuators(), 10);
    std::mt19937_64 rng(11);
    for (int i = 0; i < 5; ++i) ExpectSameKinematics(c, charsim::testing::RandomPosture(clip.skeleton, rng, 0.6), 1e-9);
    // The clip's own frames too.
    for (int f = 0; f < clip.motion.num_frames(); f += std::max(1, clip.motion.num_frames() / 5)) {
      ExpectSameKinematics(c, clip.motion.frames[f], 1e-9);
    }
  }
}

TEST(Compile, PostureQposRoundTripIsExactForRepresentableRotations) {
  const model::Clip clip = model::ReadMotionFile("configs/motions/squat.yaml");
  const CompiledModel c = Compile(clip.skeleton, clip.units, DefaultCharacter("joints: {'Left*': {dof: ball}}"), DefaultPhysics(), &clip.motion);
  std::mt19937_64 rng(3);
  std::vector<double> qpos(c.model()->nq), qpos2(c.model()->nq);
  for (int i = 0; i < 50; ++i) {
    const model::Posture p = charsim::testing::RandomPosture(clip.skeleton, rng, 1.2);
    c.PostureToQpos(p, nullptr, qpos.data());
    model::Posture back;
    c.QposToPosture(qpos.data(), p, &back);
    EXPECT_TRUE(NearVector(back.root_position, p.root_position, 1e-9));
    EXPECT_TRUE(SameRotation(back.root_orientation, p.root_orientation, 1e-9));
    for (int j = 0; j < clip.skeleton.num_joints(); ++j) {
      if (c.joints()[j].type == DofType::kFixed) continue;
      EXPECT_TRUE(SameRotation(back.joint_rotations[j], p.joint_rotations[j], 1e-9)) << clip.skeleton.joints()[j].name;
    }
    c.PostureToQpos(back, qpos.data(), qpos2.data());
    for (size_t k = 0; k < qpos.size(); ++k) EXPECT_NEAR(qpos[k] * (k >= 3 && k < 7 ? 1 : 1), qpos2[k], 1e-9) << k;
  }
}

TEST(Compile, ABallJointKnowsTheAxisItsMotionTurnsAbout) {
  // The squat turns its hips about one axis and swings its arms about several: as ball joints,
  // the hip's main axis is that axis with nothing off it, the arm's motion is far off any axis.
  // (control.support.knee_axis uses this for knees made balls.)
  const model::Clip clip = model::ReadMotionFile("configs/motions/squat.yaml");
  const CompiledModel c = Compile(clip.skeleton, clip.units, DefaultCharacter("joints: {'Left*': {dof: ball}}"), DefaultPhysics(), &clip.motion);
  const int hip = clip.skeleton.FindJoint("LeftUpLeg").value(), arm = clip.skeleton.FindJoint("LeftArm").value();
  ASSERT_GE(hip, 0);
  ASSERT_GE(arm, 0);
  ASSERT_EQ(c.joints()[hip].type, DofType::kBall);
  Eigen::Vector3d deepest = Eigen::Vector3d::Zero();
  for (const model::Posture& f : clip.motion.frames) {
    const Eigen::Vector3d v = model::QuaternionToRotationVector(f.joint_rotations[hip]);
    if (v.norm() > deepest.norm()) deepest = v;
  }
  ASSERT_GT(deepest.norm(), 0.5);
  EXPECT_NEAR(c.joints()[hip].axis_file.dot(deepest.normalized()), 1.0, 1e-6);  // signed: most motion at positive angles
  EXPECT_LT(c.joints()[hip].off_axis_rms, 1e-3);
  EXPECT_GT(c.joints()[arm].off_axis_rms, 10 * std::numbers::pi / 180);
  EXPECT_NE(Summary(c).find("off 0.0"), std::string::npos);
}

TEST(Compile, LimitsStrengthAndMassFollowTheConfig) {
  const model::Clip clip = model::ReadMotionFile("configs/motions/stand.yaml");
  const CharacterConfig ch = DefaultCharacter(R"(
mass: 80
strength_scale: 2
joints:
  LeftUpLeg: {limits: [[-10, 20], [-30, 40], [-50, 60]], strength: [11, 22, 33]}
  RightForeArm: {dof: fixed}
)");
  const CompiledModel c = Compile(clip.skeleton, clip.units, ch, DefaultPhysics(), &clip.motion);
  const mjModel* m = c.model();
  EXPECT_NEAR(c.total_mass(), 80.0, 1e-6);
  double body_mass = 0;
  for (int b = 1; b < m->nbody; ++b) body_mass += m->body_mass[b];
  EXPECT_NEAR(body_mass, 80.0, 1e-6);
  const int j = clip.skeleton.FindJoint("LeftUpLeg").value();
  const JointDofs& d = c.joints()[j];
  ASSERT_EQ(d.type, DofType::kHinge3);
  const double lo[3] = {-10, -30, -50}, hi[3] = {20, 40, 60}, st[3] = {22, 44, 66};
  for (int k = 0; k < 3; ++k) {
    const int jid = m->dof_jntid[d.dof_adr + k];
    EXPECT_NEAR(m->jnt_range[2 * jid], lo[k] * M_PI / 180, 1e-9);
    EXPECT_NEAR(m->jnt_range[2 * jid + 1], hi[k] * M_PI / 180, 1e-9);
    EXPECT_EQ(m->jnt_limited[jid], 1);
    const int a = d.actuator_adr + k;
    EXPECT_NEAR(m->actuator_ctrlrange[2 * a + 1], st[k], 1e-9);  // strength x strength_scale
    EXPECT_NEAR(m->actuator_ctrlrange[2 * a], -st[k], 1e-9);
    EXPECT_EQ(m->actuator_ctrllimited[a], 1);
    EXPECT_EQ(m->actuator_gear[6 * a], 1.0);
  }
  EXPECT_EQ(c.joints()[clip.skeleton.FindJoint("RightForeArm").value()].type, DofType::kFixed);
  // The skeleton's own strength (knee 233 N·m) is scaled by strength_scale only.
  const JointDofs& knee = c.joints()[clip.skeleton.FindJoint("LeftLeg").value()];
  EXPECT_EQ(knee.type, DofType::kHinge);
  EXPECT_NEAR(m->actuator_ctrlrange[2 * knee.actuator_adr + 1], 466, 1e-9);
}

TEST(Compile, ARoleTheSkeletonLacksHasItsMassInTheSegmentsNextToIt) {
  // The stand's skeleton has every role. Read with its Spine as a second chest and its Neck as a
  // second head, it has no spine or neck: their shares of the body go to the chest and the head,
  // and every other segment weighs what it weighs with them. (Before the thirty-seventh session a lacking role's
  // share went to every segment alike: a trunk without a spine had heavier legs and arms.)
  const model::Clip clip = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel all = Compile(clip.skeleton, clip.units, DefaultCharacter(), DefaultPhysics(), &clip.motion);
  const CompiledModel lacking = Compile(clip.skeleton, clip.units,
                                        DefaultCharacter("joints: {Spine: {role: chest}, Neck: {role: head}}"),
                                        DefaultPhysics(), &clip.motion);
  auto mass = [&](const CompiledModel& c, const char* name) { return c.segments()[clip.skeleton.FindSegment(name).value()].mass; };
  const std::pair<const char*, const char*> merged[] = {{"Spine", "Chest"}, {"Neck", "Head"}};
  std::set<std::string> in_merged;
  for (const auto& [a, b] : merged) {
    EXPECT_NEAR(mass(lacking, a) + mass(lacking, b), mass(all, a) + mass(all, b), 1e-9) << a << " + " << b;
    in_merged.insert(a);
    in_merged.insert(b);
  }
  for (const model::Segment& seg : clip.skeleton.segments()) {
    if (!in_merged.contains(seg.name)) {
      EXPECT_NEAR(mass(lacking, seg.name.c_str()), mass(all, seg.name.c_str()), 1e-9) << seg.name;
    }
  }
  EXPECT_NEAR(lacking.total_mass(), all.total_mass(), 1e-9);
  EXPECT_EQ(lacking.segments()[clip.skeleton.FindSegment("Spine").value()].role, Role::kChest);
}

TEST(Compile, RolesFromCommonNamingConventions) {
  struct Case {
    const char* name;
    Role role;
    int side;
  } cases[] = {
      {"Hips", Role::kPelvis, 0}, {"LHipJoint", Role::kPelvis, 1}, {"LeftUpLeg", Role::kThigh, 1}, {"RightLeg", Role::kShin, -1},
      {"LeftFoot", Role::kFoot, 1}, {"RightToeBase", Role::kToe, -1}, {"LowerBack", Role::kSpine, 0}, {"Spine1", Role::kChest, 0},
      {"Neck1", Role::kNeck, 0}, {"Head", Role::kHead, 0}, {"LeftShoulder", Role::kClavicle, 1}, {"RightArm", Role::kUpperArm, -1},
      {"LeftForeArm", Role::kForearm, 1}, {"RightHand", Role::kHand, -1}, {"LThumb", Role::kFinger, 1}, {"mixamorig:LeftHandIndex1", Role::kFinger, 1},
      {"mixamorig:RightUpLeg", Role::kThigh, -1}, {"UpperArm_L", Role::kUpperArm, 1}, {"LowerLeg_R", Role::kShin, -1}, {"Toes_L", Role::kToe, 1},
      {"Character1_LeftUpLeg", Role::kThigh, 1}, {"LeftHip", Role::kThigh, 1}, {"RightKnee", Role::kShin, -1}, {"lhip", Role::kThigh, 1},
      {"rknee", Role::kShin, -1}, {"lefttoebase", Role::kToe, 1}, {"Chest2", Role::kChest, 0}, {"l_elbow", Role::kForearm, 1},
      // 3ds Max Biped: the side is a word of its own inside the name.
      {"Bip01_L_Thigh", Role::kThigh, 1}, {"Bip01_R_Calf", Role::kShin, -1}, {"Bip01_L_UpperArm", Role::kUpperArm, 1},
      {"Bip01_R_Forearm", Role::kForearm, -1}, {"Bip01_L_Clavicle", Role::kClavicle, 1}, {"Bip01_R_Foot", Role::kFoot, -1},
      {"Bip01_L_Toe0", Role::kToe, 1}, {"bip001-r-hand", Role::kHand, -1}, {"Bip01_Spine1", Role::kChest, 0}, {"Bip01_Pelvis", Role::kPelvis, 0},
      // CMU's ASF bones, as amc-to-BVH converters name them (the thirty-seventh session's unseen
      // run: "lfemur" had no side, so both thighs shared one side's mass fraction).
      {"lhipjoint", Role::kPelvis, 1}, {"lfemur", Role::kThigh, 1}, {"rtibia", Role::kShin, -1}, {"lfoot", Role::kFoot, 1},
      {"rtoes", Role::kToe, -1}, {"lowerback", Role::kSpine, 0}, {"upperback", Role::kChest, 0}, {"thorax", Role::kChest, 0},
      {"lowerneck", Role::kNeck, 0}, {"rclavicle", Role::kClavicle, -1}, {"lhumerus", Role::kUpperArm, 1}, {"rradius", Role::kForearm, -1},
      {"lwrist", Role::kHand, 1}, {"rhand", Role::kHand, -1}, {"lfingers", Role::kFinger, 1}, {"rthumb", Role::kFinger, -1},
      {"radius", Role::kForearm, 0}, {"ring", Role::kFinger, 0},
  };
  for (const Case& k : cases) {
    const auto g = RoleFromName(k.name);
    ASSERT_TRUE(g.has_value()) << k.name;
    EXPECT_EQ(g->role, k.role) << k.name << " got " << RoleName(g->role);
    EXPECT_EQ(g->side, k.side) << k.name;
  }
  EXPECT_FALSE(RoleFromName("joint_Root").has_value());
}

TEST(Compile, AShoulderBelowACollarIsTheUpperArm) {
  // Joint names (3ds Max's CMU export): Collar -> Shoulder -> Elbow -> Wrist on the left; segment
  // names (Mixamo's) on the right: Shoulder -> Arm -> ForeArm -> Hand.
  const std::string bvh = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 95 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftHip
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -90 0
    }
  }
  JOINT Chest
  {
    OFFSET 0 20 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftCollar
    {
      OFFSET 5 25 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftShoulder
      {
        OFFSET 15 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT LeftElbow
        {
          OFFSET 30 0 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          JOINT LeftWrist
          {
            OFFSET 28 0 0
            CHANNELS 3 Zrotation Xrotation Yrotation
            End Site
            {
              OFFSET 10 0 0
            }
          }
        }
      }
    }
    JOINT RightShoulder
    {
      OFFSET -5 25 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT RightArm
      {
        OFFSET -15 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT RightForeArm
        {
          OFFSET -30 0 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          JOINT RightHand
          {
            OFFSET -28 0 0
            CHANNELS 3 Zrotation Xrotation Yrotation
            End Site
            {
              OFFSET -10 0 0
            }
          }
        }
      }
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.1
0 95 0 0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0
)";
  const model::Clip clip = ClipFromText(bvh, "arms.bvh");
  const CompiledModel c = Compile(clip.skeleton, clip.units, ForClip(DefaultCharacter(), true), DefaultPhysics(), &clip.motion);
  auto role = [&](const char* name) { return c.segments()[clip.skeleton.FindJoint(name).value() + 1].role; };
  EXPECT_EQ(role("LeftCollar"), Role::kClavicle);
  EXPECT_EQ(role("LeftShoulder"), Role::kUpperArm);
  EXPECT_EQ(role("LeftElbow"), Role::kForearm);
  EXPECT_EQ(role("LeftWrist"), Role::kHand);
  EXPECT_EQ(role("RightShoulder"), Role::kClavicle);
  EXPECT_EQ(role("RightArm"), Role::kUpperArm);
  EXPECT_EQ(role("RightForeArm"), Role::kForearm);
  // Both upper arms carry the upper arm's mass fraction (de Leva 2.71 %), alike.
  EXPECT_NEAR(c.segments()[clip.skeleton.FindJoint("LeftShoulder").value() + 1].mass,
              c.segments()[clip.skeleton.FindJoint("RightArm").value() + 1].mass, 1e-9);
}

TEST(Compile, SmplsJointNamesAreTheNextPartDownTheLimb) {
  // SMPL's joint names (AMASS's BVH exports): L_Ankle -> L_Foot is foot -> toe, L_Wrist -> L_Hand
  // hand -> finger, L_Collar -> L_Shoulder clavicle -> upper arm, and Spine1 -> Spine2 -> Spine3
  // spine, chest, chest. By their words alone there were two feet and two hands per side (the hand
  // split between them: 0.25 kg each), and no spine, whose 16 % of the mass went to the others.
  // Unreal's trunk, spine_01 -> spine_02 -> spine_03, all spine by its words, is the same.
  std::string yaml = "name: smpl\nunit: m\nup: y\nsegments:\n  - {name: Pelvis, offset: [0, 0.93, 0]}\n";
  const char* rows[][3] = {
      {"L_Hip", "Pelvis", "0.07, -0.09, 0"},     {"L_Knee", "L_Hip", "0.03, -0.38, 0"},      {"L_Ankle", "L_Knee", "-0.01, -0.40, -0.04"},
      {"L_Foot", "L_Ankle", "0.03, -0.05, 0.12"}, {"R_Hip", "Pelvis", "-0.07, -0.09, 0"},     {"R_Knee", "R_Hip", "-0.03, -0.38, 0"},
      {"R_Ankle", "R_Knee", "0.01, -0.40, -0.04"}, {"R_Foot", "R_Ankle", "-0.03, -0.05, 0.12"}, {"Spine1", "Pelvis", "0, 0.11, -0.02"},
      {"Spine2", "Spine1", "0, 0.13, 0"},         {"Spine3", "Spine2", "0, 0.05, 0.02"},      {"Neck", "Spine3", "0, 0.22, -0.03"},
      {"Head", "Neck", "0, 0.07, 0.05"},          {"L_Collar", "Spine3", "0.07, 0.11, -0.01"}, {"L_Shoulder", "L_Collar", "0.12, 0.04, -0.01"},
      {"L_Elbow", "L_Shoulder", "0.26, -0.01, -0.02"}, {"L_Wrist", "L_Elbow", "0.25, 0.01, 0"}, {"L_Hand", "L_Wrist", "0.08, -0.01, -0.01"},
      {"R_Collar", "Spine3", "-0.07, 0.11, -0.01"}, {"R_Shoulder", "R_Collar", "-0.12, 0.04, -0.01"},
      {"R_Elbow", "R_Shoulder", "-0.26, -0.01, -0.02"}, {"R_Wrist", "R_Elbow", "-0.25, 0.01, 0"}, {"R_Hand", "R_Wrist", "-0.08, -0.01, -0.01"}};
  const std::map<std::string, std::string> ends = {{"L_Foot", "0, 0, 0.05"}, {"R_Foot", "0, 0, 0.05"}, {"Head", "0, 0.18, 0"},
                                                   {"L_Hand", "0.1, 0, 0"},  {"R_Hand", "-0.1, 0, 0"}};
  for (const auto& r : rows) {
    yaml += fmt::format("  - {{name: {}, parent: {}, offset: [{}]{}}}\n", r[0], r[1], r[2], ends.count(r[0]) ? ", end_site: [" + ends.at(r[0]) + "]" : "");
  }
  testing::TempDir dir;
  for (const char* trunk : {"Spine", "spine_0"}) {
    std::string text = yaml;
    for (const char* n : {"1", "2", "3"}) text = std::regex_replace(text, std::regex(std::string("Spine") + n), std::string(trunk) + n);
    testing::WriteText(dir.file("smpl.yaml"), text);
    const model::Clip clip = model::ReadSkeletonYaml(dir.file("smpl.yaml"));
    const CompiledModel c = Compile(clip.skeleton, clip.units, DefaultCharacter(), DefaultPhysics(), nullptr);
    auto seg = [&](const char* name) { return c.segments()[clip.skeleton.FindJoint(name).value() + 1]; };
    const std::pair<const char*, Role> expected[] = {
        {"L_Hip", Role::kThigh},       {"L_Knee", Role::kShin},         {"L_Ankle", Role::kFoot},   {"L_Foot", Role::kToe},
        {"Neck", Role::kNeck},
        {"L_Collar", Role::kClavicle}, {"L_Shoulder", Role::kUpperArm}, {"L_Elbow", Role::kForearm}, {"L_Wrist", Role::kHand},
        {"L_Hand", Role::kFinger},     {"R_Foot", Role::kToe},          {"R_Hand", Role::kFinger}};
    for (const auto& [name, role] : expected) EXPECT_EQ(seg(name).role, role) << name;
    const std::string spine[3] = {std::string(trunk) + "1", std::string(trunk) + "2", std::string(trunk) + "3"};
    EXPECT_EQ(seg(spine[0].c_str()).role, Role::kSpine) << spine[0];
    EXPECT_EQ(seg(spine[1].c_str()).role, Role::kChest) << spine[1];
    EXPECT_EQ(seg(spine[2].c_str()).role, Role::kChest) << spine[2];
    // The masses follow de Leva: a hand 0.61 %, a thigh 14.2 %, the spine 16.3 % of 70 kg (within the
    // normalisation of roles whose fractions do not sum to 1).
    EXPECT_NEAR(seg("L_Wrist").mass, 0.0061 * 70, 0.03);
    EXPECT_NEAR(seg("R_Wrist").mass, seg("L_Wrist").mass, 1e-12);
    EXPECT_NEAR(seg("L_Hip").mass, 0.1416 * 70, 0.3);
    EXPECT_NEAR(seg(spine[0].c_str()).mass, 0.1633 * 70, 0.5);
  }
}

TEST(Compile, RestPoseHeldByPdComesToRestUpright) {
  const model::Clip clip = model::ReadMotionFile("configs/motions/stand.yaml");
  const CompiledModel c = Compile(clip.skeleton, clip.units, DefaultCharacter(), DefaultPhysics(), &clip.motion);
  const mjModel* m = c.model();
  MjDataPtr d(mj_makeData(m));
  model::Posture rest = clip.motion.frames.front();
  c.PostureToQpos(rest, nullptr, d->qpos);
  std::vector<double> target(d->qpos, d->qpos + m->nq);
  d->qpos[2] += 0.02;  // dropped from 2 cm
  // A plain PD on every actuated hinge (no root force), 2 s; gains follow each joint's strength
  // so that explicit PD stays stable on light segments.
  for (int step = 0; step < 1200; ++step) {
    for (size_t j = 0; j < c.joints().size(); ++j) {
      const JointDofs& jd = c.joints()[j];
      if (jd.type != DofType::kHinge3 && jd.type != DofType::kHinge) continue;
      for (int k = 0; k < jd.count; ++k) {
        const double e = target[jd.qpos_adr + k] - d->qpos[jd.qpos_adr + k];
        const double kp = 8.0 * jd.strength[k], kd = 0.04 * jd.strength[k];
        d->ctrl[jd.actuator_adr + k] = std::clamp(kp * e - kd * d->qvel[jd.dof_adr + k], -jd.strength[k], jd.strength[k]);
      }
    }
    mj_step(m, d.get());
  }
  // Upright: root height within 5 cm of the start, trunk axis within 10 degrees of vertical, at rest.
  EXPECT_NEAR(d->qpos[2], target[2], 0.05);
  const Eigen::Quaterniond q(d->qpos[3], d->qpos[4], d->qpos[5], d->qpos[6]);
  const Eigen::Quaterniond q0(target[3], target[4], target[5], target[6]);
  EXPECT_LT(model::AngleBetween(q, q0), 10 * M_PI / 180);
  double speed = 0;
  for (int k = 0; k < m->nv; ++k) speed = std::max(speed, std::abs(d->qvel[k]));
  EXPECT_LT(speed, 0.2);
}

// A ground frame `ground` (6 channels) over one 6-channel child `child` at `child_offset` with a
// two-segment leg at `leg_offset` below it, and these frames (18 values each, one per line).
std::string GroundFrameBvh(const std::string& child, const std::string& child_offset, const std::string& leg_offset, const std::string& frames) {
  return "HIERARCHY\nROOT ground\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
         "  JOINT " + child + "\n  {\n    OFFSET " + child_offset + "\n    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
         "    JOINT LeftUpLeg\n    {\n      OFFSET " + leg_offset + "\n      CHANNELS 3 Zrotation Xrotation Yrotation\n"
         "      JOINT LeftLeg\n      {\n        OFFSET 0 -45 0\n        CHANNELS 3 Zrotation Xrotation Yrotation\n"
         "        End Site\n        {\n          OFFSET 0 -45 0\n        }\n      }\n    }\n  }\n}\n"
         "MOTION\nFrames: 3\nFrame Time: 0.1\n" + frames;
}

// Compiles `clip` (a GroundFrameBvh) and expects its ground frame left out of the simulation
// (the body rooted at its child, the frame no body) with the same kinematics in every frame, and
// the child's translation in frame 2 back from its state, the frame above it taken from frame
// `reference`. Returns that posture.
model::Posture ExpectGroundFrameLeftOut(const model::Clip& clip, int reference) {
  const CompiledModel c = Compile(clip.skeleton, clip.units, DefaultCharacter(), DefaultPhysics(), &clip.motion);
  EXPECT_EQ(c.sim_root(), 1);
  EXPECT_EQ(c.segments()[0].body, -1);
  for (const auto& f : clip.motion.frames) ExpectSameKinematics(c, f, 1e-9);
  std::vector<double> qpos(c.model()->nq);
  c.PostureToQpos(clip.motion.frames[2], nullptr, qpos.data());
  model::Posture back;
  c.QposToPosture(qpos.data(), clip.motion.frames[reference], &back);
  EXPECT_TRUE(NearVector(back.joint_translations[0], clip.motion.frames[2].joint_translations[0], 1e-9));
  return back;
}

TEST(Compile, StaticFileRootIsNotSimulated) {
  // A ground frame that never moves, with a moving child carrying 6 channels (Bandai-style).
  const std::string bvh = GroundFrameBvh("Hips", "0 90 0", "10 0 0",
                                          "0 0 0 0 0 0 0 90 0 0 0 0 0 0 0 0 10 0\n"
                                          "0 0 0 0 0 0 5 90 0 0 0 10 0 0 0 0 20 0\n"
                                          "0 0 0 0 0 0 10 90 0 0 0 20 0 0 0 0 30 0\n");
  ExpectGroundFrameLeftOut(ClipFromText(bvh, "static_root.bvh"), 0);
}

TEST(Compile, AMovingGroundFrameRootIsNotSimulatedEither) {
  // The Bandai runs: the ground frame carries the path (here 10 units a frame along z) and the
  // hips, 90 units above it, bounce and sway in it. Until the forty-seventh session the frame was
  // simulated as the body's root, a 5.9 kg capsule from the ground to the hips.
  const std::string bvh = GroundFrameBvh("Hips", "0 90 0", "10 0 0",
                                          "0 0 0 0 0 0 0 90 0 0 0 0 0 0 0 0 10 0\n"
                                          "0 0 10 0 0 5 1 93 0 0 0 10 0 0 0 0 20 0\n"
                                          "0 0 20 0 0 10 2 88 0 0 0 20 0 0 0 0 30 0\n");
  // Back to a posture: the frame above the body from the reference frame, the hips' own
  // translation and rotation from the state.
  const model::Clip clip = ClipFromText(bvh, "moving_root.bvh");
  const model::Posture back = ExpectGroundFrameLeftOut(clip, 2);
  EXPECT_LT(model::AngleBetween(back.joint_rotations[0], clip.motion.frames[2].joint_rotations[0]), 1e-9);
  // A moving pelvis whose one child (translated too) is 5 units up is the body's root itself.
  const std::string pelvis = GroundFrameBvh("Spine", "0 5 0", "10 -5 0",
                                             "0 90 0 0 0 0 0 5 0 0 0 0 0 0 0 0 10 0\n"
                                             "0 90 10 0 0 5 1 6 0 0 0 10 0 0 0 0 20 0\n"
                                             "0 90 20 0 0 10 2 4 0 0 0 20 0 0 0 0 30 0\n");
  const model::Clip p = ClipFromText(pelvis, "moving_pelvis.bvh");
  const CompiledModel cp = Compile(p.skeleton, p.units, DefaultCharacter(), DefaultPhysics(), &p.motion);
  EXPECT_EQ(cp.sim_root(), 0);
}

TEST(Compile, JointsTheCaptureNeverRotatesAreRigidForFrameData) {
  // LHipJoint never rotates (a helper bone, as CMU's); LeftUpLeg rotates by 0.00001 degrees only
  // in the last frame (below file precision: still); LeftLeg moves.
  const std::string bvh = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LHipJoint
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftUpLeg
    {
      OFFSET 0 -5 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftLeg
      {
        OFFSET 0 -40 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 -45 0
        }
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.1
0 90 0 0 0 0 0 0 0 0 0 0 0 10 0
1 90 0 0 5 0 0 0 0 0 0 0 0 20 0
2 90 0 0 10 0 0 0 0 0 0.00001 0 0 30 0
)";
  const model::Clip clip = ClipFromText(bvh, "still.bvh");
  // auto: rigid for frame data.
  const CompiledModel c = CompileFrames(clip);
  EXPECT_EQ(c.joints()[0].type, DofType::kFixed);
  EXPECT_TRUE(c.joints()[0].still);
  EXPECT_EQ(c.joints()[1].type, DofType::kFixed);
  EXPECT_NE(c.joints()[2].type, DofType::kFixed);
  EXPECT_EQ(c.model()->nv, 6 + 3);
  EXPECT_NE(Summary(c).find("fixed~"), std::string::npos);
  for (const auto& f : clip.motion.frames) ExpectSameKinematics(c, f, 1e-6);
  // The same joints are actuated when asked, for keyframed clips under auto, and when a
  // character override names their DoF type.
  for (const CharacterConfig& ch : {ForClip(DefaultCharacter("still_joints: actuated"), false), ForClip(DefaultCharacter(), true),
                                    ForClip(DefaultCharacter("joints: {'L*': {dof: hinge3}}"), false)}) {
    const CompiledModel a = Compile(clip.skeleton, clip.units, ch, DefaultPhysics(), &clip.motion);
    EXPECT_EQ(a.model()->nv, 6 + 9);
    EXPECT_FALSE(a.joints()[0].still);
  }
}

// A welded joint (a finger: fixed by its role) holds the motion's mean rotation, in MuJoCo and in
// the postures read back, not the rest pose: a capture's curled fingers stay curled.
TEST(Compile, AWeldedJointHoldsTheMotionsMeanRotation) {
  const std::string bvh = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT RightArm
  {
    OFFSET -20 40 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT RightHand
    {
      OFFSET -50 0 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT RightHandIndex1
      {
        OFFSET -8 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET -6 0 0
        }
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.1
0 90 0 0 0 0 10 0 0 0 0 0 50 0 0
1 90 0 0 5 0 20 0 0 5 0 0 60 0 0
2 90 0 0 10 0 30 0 0 10 0 0 70 0 0
)";
  const model::Clip clip = ClipFromText(bvh, "welded.bvh");
  const CompiledModel c = CompileFrames(clip);
  const int finger = 2;
  ASSERT_EQ(c.segments()[finger + 1].role, Role::kFinger);
  ASSERT_EQ(c.joints()[finger].type, DofType::kFixed);
  EXPECT_FALSE(c.joints()[finger].still);
  // The mean of 50, 60 and 70 degrees about one axis is 60 degrees about it.
  const Eigen::Quaterniond sixty(Eigen::AngleAxisd(60.0 * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()));
  EXPECT_TRUE(SameRotation(c.joints()[finger].welded, sixty, 1e-12));
  MjDataPtr d(mj_makeData(c.model()));
  for (const model::Posture& f : clip.motion.frames) {
    // MuJoCo's finger body is where our kinematics puts it with the finger at the welded 60 degrees.
    ExpectSameKinematics(c, f, 1e-9);
    c.PostureToQpos(f, nullptr, d->qpos);
    model::Posture back;
    c.QposToPosture(d->qpos, f, &back);
    EXPECT_TRUE(SameRotation(back.joint_rotations[finger], sixty, 1e-12));
    EXPECT_TRUE(SameRotation(back.joint_rotations[1], f.joint_rotations[1], 1e-9));
  }
  EXPECT_TRUE(std::regex_search(c.mjcf(), std::regex("<body name=\"RightHandIndex1\" pos=\"[^\"]*\" quat=\"")));
}

// character.motion_limits narrows each role-default limit to the motion's own range plus the
// margin (the range always holds the rest rotation); a joint override's limits stay as given.
TEST(Compile, MotionLimitsAreTheMotionsRangePlusTheMargin) {
  const std::string bvh = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 10 -5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -40 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftFoot
      {
        OFFSET 0 -45 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 0 15
        }
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.1
0 90 0 0 0 0  -10 20 0  0 10 0  5 -5 8
0 90 0 0 0 0    5 40 0  0 30 0  2 -20 3
0 90 0 0 0 0    0 -8 0  0 60 0  4 10 1
)";
  const model::Clip clip = ClipFromText(bvh, "limits.bvh");
  const int hip = clip.skeleton.FindJoint("LeftUpLeg").value(), foot = clip.skeleton.FindJoint("LeftFoot").value();
  auto range_deg = [](const CompiledModel& c, int j, int k) {
    const int jid = c.model()->dof_jntid[c.joints()[j].dof_adr + k];
    return std::array<double, 2>{c.model()->jnt_range[2 * jid] * 180 / M_PI, c.model()->jnt_range[2 * jid + 1] * 180 / M_PI};
  };
  const CompiledModel wide = CompileFrames(clip);
  const CompiledModel near = Compile(clip.skeleton, clip.units, ForClip(DefaultCharacter("motion_limits: 20"), false), DefaultPhysics(), &clip.motion);
  ASSERT_EQ(near.joints()[hip].type, DofType::kHinge3);
  ASSERT_EQ(near.joints()[foot].type, DofType::kHinge3);
  // Z X Y per joint: the motion's [min, max] with 0 in it.
  const double hip_seen[3][2] = {{-10, 5}, {-8, 40}, {0, 0}}, foot_seen[3][2] = {{0, 5}, {-20, 10}, {0, 8}};
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(range_deg(wide, hip, k)[0], -150, 1e-9);  // the thigh role's limits
    EXPECT_NEAR(range_deg(wide, hip, k)[1], 150, 1e-9);
    EXPECT_NEAR(range_deg(wide, foot, k)[0], -90, 1e-9);
    EXPECT_NEAR(range_deg(near, hip, k)[0], hip_seen[k][0] - 20, 1e-9) << k;
    EXPECT_NEAR(range_deg(near, hip, k)[1], hip_seen[k][1] + 20, 1e-9) << k;
    EXPECT_NEAR(range_deg(near, foot, k)[0], foot_seen[k][0] - 20, 1e-9) << k;
    EXPECT_NEAR(range_deg(near, foot, k)[1], foot_seen[k][1] + 20, 1e-9) << k;
  }
  // Never wider than the role's limits; an override's limits as given.
  const CompiledModel capped = Compile(clip.skeleton, clip.units, ForClip(DefaultCharacter("motion_limits: 120"), false), DefaultPhysics(), &clip.motion);
  EXPECT_NEAR(range_deg(capped, foot, 1)[0], -90, 1e-9);
  EXPECT_NEAR(range_deg(capped, foot, 1)[1], 90, 1e-9);
  const CompiledModel given = Compile(clip.skeleton, clip.units, ForClip(DefaultCharacter("{motion_limits: 20, joints: {LeftFoot: {limits: [[-70, 75]]}}}"), false),
                                      DefaultPhysics(), &clip.motion);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(range_deg(given, foot, k)[0], -70, 1e-9);
    EXPECT_NEAR(range_deg(given, foot, k)[1], 75, 1e-9);
  }
  for (const auto& f : clip.motion.frames) ExpectSameKinematics(near, f, 1e-6);
  EXPECT_THROW(DefaultCharacter("motion_limits: -5"), InputError);
}

// MotionBuilder-style helper bones (*_RIGMESH): leaves with their end site at their joint, one far
// out along the arm, one rotated by the motion; and a hand whose end site is a 1.6 m placeholder.
TEST(Compile, HelperBonesAndPlaceholderEndSitesAreNotBodyParts) {
  const std::string bvh = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 95 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -45 0
      }
    }
  }
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftArm
    {
      OFFSET 15 40 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftForeArm
      {
        OFFSET 30 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT LeftHand
        {
          OFFSET 28 0 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          {
            OFFSET 160 0 0
          }
        }
      }
      JOINT L_Humerus_RIGMESH
      {
        OFFSET -100 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 0 0
        }
      }
    }
    JOINT Spine_RIGMESH
    {
      OFFSET 0 5 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 0 0
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.1
0 95 0 0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  5 0 0  0 0 0  0 0 0  0 0 0
0 95 0 0 0 0  5 0 0  10 0 0  2 0 0  0 5 0  10 0 0  5 0 0  0 0 0  20 10 0
0 95 0 0 0 0  10 0 0  20 0 0  4 0 0  0 10 0  15 0 0  10 0 0  0 0 0  40 20 0
)";
  const model::Clip clip = ClipFromText(bvh, "helpers.bvh");
  const CompiledModel c = CompileFrames(clip);
  const mjModel* m = c.model();
  const model::Skeleton& sk = clip.skeleton;
  auto segment = [&](const char* name) { return sk.FindJoint(name).value() + 1; };
  for (const char* helper : {"L_Humerus_RIGMESH", "Spine_RIGMESH"}) {
    const int s = segment(helper);
    const JointDofs& d = c.joints()[s - 1];
    EXPECT_TRUE(d.point) << helper;
    EXPECT_EQ(d.type, DofType::kFixed) << helper;  // Spine_RIGMESH rotates in the motion, and still has no DoF
    EXPECT_EQ(m->body_geomnum[c.segments()[s].body], 0) << helper;
    EXPECT_EQ(c.segments()[s].mass, 0.0) << helper;
  }
  EXPECT_NEAR(c.total_mass(), 70.0, 1e-6);
  // The upper arm spans its forearm (30 units along +x), not the mean with the helper 100 back.
  const int arm = c.segments()[segment("LeftArm")].body;
  ASSERT_EQ(m->body_geomnum[arm], 1);
  const int g = m->body_geomadr[arm];
  EXPECT_EQ(m->geom_type[g], mjGEOM_CAPSULE);
  EXPECT_NEAR(m->geom_pos[3 * g], 0.15, 1e-6);  // capsule centre halfway to the elbow (0.30 m), along x
  // The hand is a sphere at the wrist, not 0.8 m out towards its placeholder end site.
  const int hand = c.segments()[segment("LeftHand")].body;
  ASSERT_EQ(m->body_geomnum[hand], 1);
  EXPECT_LT(Eigen::Vector3d(m->geom_pos + 3 * m->body_geomadr[hand]).norm(), 1e-9);
  EXPECT_GT(c.segments()[segment("LeftHand")].mass, 0.3);
  // Written back, a point keeps the reference's rotation (it moves nothing); every other
  // joint round-trips.
  for (const model::Posture& f : clip.motion.frames) {
    std::vector<double> qpos(m->nq);
    c.PostureToQpos(f, nullptr, qpos.data());
    model::Posture back;
    c.QposToPosture(qpos.data(), f, &back);
    for (int j = 0; j < sk.num_joints(); ++j) EXPECT_TRUE(SameRotation(back.joint_rotations[j], f.joint_rotations[j], 1e-9)) << sk.joints()[j].name;
    ExpectSameKinematics(c, f, 1e-9);
  }
}

TEST(Compile, AFaceRigAndShortSideBranchesAreNotLimbs) {
  // The embedded human with a face rig on its head (a jaw with a lip, two eyes) and a buttock bone
  // on its hips, none named as a body part (MakeHuman's game rig has 120 such bones). They were
  // guessed as arms by their place along their branch: rgbd_02_03's face weighed 8.8 kg, and its
  // right hand shared the hand's mass with eye bones. Now they are points (welded,
  // no geometry, no mass), and every other segment has the role, mass and geometry it has without
  // them. With every segment unnamed (roles from geometry alone) the same holds: a head's short
  // branches do not make it the place where the arms leave.
  const std::string human = testing::ReadText(testing::SourceDir() + "/configs/skeletons/human.yaml");
  const std::string extra = R"(
  - {name: jaw, parent: Head, offset: [0, 0.03, 0.05], end_site: [0, -0.02, 0.06]}
  - {name: lip.l, parent: jaw, offset: [0.02, 0, 0.06], end_site: [0.01, 0, 0]}
  - {name: eye.l, parent: Head, offset: [0.03, 0.09, 0.08], end_site: [0, 0, 0.02]}
  - {name: eye.r, parent: Head, offset: [-0.03, 0.09, 0.08], end_site: [0, 0, 0.02]}
  - {name: buttock.l, parent: Hips, offset: [0.08, -0.03, -0.08], end_site: [0, -0.06, -0.02]}
)";
  // Every segment renamed s0, s1, ... (names and parents alike).
  auto unnamed = [](const std::string& text) {
    std::map<std::string, std::string> ids;
    const std::regex key(R"(((?:name|parent): )([A-Za-z.]+))");
    std::string out;
    std::istringstream in(text);
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("  - {", 0) == 0) {
        std::string renamed;
        auto it = std::sregex_iterator(line.begin(), line.end(), key);
        size_t at = 0;
        for (; it != std::sregex_iterator(); ++it) {
          const std::string name = (*it)[2];
          if (!ids.count(name)) ids[name] = "s" + std::to_string(ids.size());
          renamed += line.substr(at, it->position() - at) + std::string((*it)[1]) + ids[name];
          at = it->position() + it->length();
        }
        line = renamed + line.substr(at);
      }
      out += line + "\n";
    }
    return out;
  };
  testing::TempDir dir;
  for (const bool names : {true, false}) {
    testing::WriteText(dir.file("base.yaml"), names ? human : unnamed(human));
    testing::WriteText(dir.file("face.yaml"), names ? human + extra : unnamed(human + extra));
    const model::Clip base = model::ReadSkeletonYaml(dir.file("base.yaml")), face = model::ReadSkeletonYaml(dir.file("face.yaml"));
    const CompiledModel b = Compile(base.skeleton, base.units, DefaultCharacter(), DefaultPhysics(), nullptr);
    const CompiledModel f = Compile(face.skeleton, face.units, DefaultCharacter(), DefaultPhysics(), nullptr);
    const int n = base.skeleton.num_segments();
    ASSERT_EQ(face.skeleton.num_segments(), n + 5);
    for (int s = 0; s < n; ++s) {
      const std::string what = base.skeleton.segments()[s].name + (names ? "" : " (unnamed)");
      EXPECT_EQ(f.segments()[s].role, b.segments()[s].role) << what;
      EXPECT_EQ(f.segments()[s].mass, b.segments()[s].mass) << what;
      const int bb = b.segments()[s].body, fb = f.segments()[s].body;
      ASSERT_EQ(f.model()->body_geomnum[fb], b.model()->body_geomnum[bb]) << what;
      for (int g = 0; g < b.model()->body_geomnum[bb]; ++g) {
        const int gb = b.model()->body_geomadr[bb] + g, gf = f.model()->body_geomadr[fb] + g;
        EXPECT_EQ(f.model()->geom_type[gf], b.model()->geom_type[gb]) << what;
        for (int k = 0; k < 3; ++k) EXPECT_NEAR(f.model()->geom_pos[3 * gf + k], b.model()->geom_pos[3 * gb + k], 1e-12) << what;
        EXPECT_NEAR(f.model()->geom_size[3 * gf], b.model()->geom_size[3 * gb], 1e-12) << what;
      }
    }
    for (int s = n; s < n + 5; ++s) {
      const std::string what = face.skeleton.segments()[s].name;
      EXPECT_TRUE(f.joints()[s - 1].point) << what;
      EXPECT_EQ(f.segments()[s].mass, 0.0) << what;
      EXPECT_EQ(f.model()->body_geomnum[f.segments()[s].body], 0) << what;
    }
    EXPECT_NEAR(f.total_mass(), 70.0, 1e-9);
    EXPECT_EQ(f.model()->nu, b.model()->nu);
  }
}

TEST(Compile, MalformedCharacterConfigsAreReported) {
  const model::Clip clip = model::ReadMotionFile("configs/motions/stand.yaml");
  auto error_of = [&](const std::string& overlay) -> std::string {
    try {
      const CharacterConfig ch = DefaultCharacter(overlay);
      (void)Compile(clip.skeleton, clip.units, ch, DefaultPhysics(), &clip.motion);
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_EQ(error_of("mass: -3"), "test.yaml:1: expected a positive character.mass, got -3");
  EXPECT_EQ(error_of("masss: 70"), "test.yaml:1: unknown key 'character.masss' (did you mean 'character.mass'?)");
  EXPECT_EQ(error_of("roles: {thig: {strength: 10}}"), "test.yaml:1: unknown key 'character.roles.thig' (did you mean 'character.roles.thigh'?)");
  EXPECT_EQ(error_of("roles: {thigh: {strength: 0}}"), "test.yaml:1: expected a positive character.roles.thigh.strength, got 0");
  EXPECT_EQ(error_of("joints: {LeftKnee: {dof: hinge}}"), "test.yaml:1: character.joints: 'LeftKnee' names no joint of this skeleton (did you mean 'LeftLeg'?)");
  EXPECT_EQ(error_of("joints: {LeftLeg: {limits: [[30, 10]]}}"), "test.yaml:1: expected lower <= upper limit, got [30, 10]");
  EXPECT_EQ(error_of("joints: {LeftLeg: {dof: hings}}"), "test.yaml:1: expected dof hinge3, ball, hinge or fixed, got 'hings'");
  EXPECT_EQ(error_of("mass: heavy"), "test.yaml:1: expected a number for 'character.mass', got 'heavy'");
}

// The standing posture for `seconds` at 60 Hz, moved by `world_offset(t)` (metres, world axes).
// `skeleton` rebuilt from its nodes, each first passed to `edit` with its segment index.
model::Skeleton EditedSkeleton(const model::Skeleton& skeleton, const std::function<void(int, model::RawSkeleton::Node*)>& edit) {
  model::RawSkeleton raw;
  for (int s = 0; s < skeleton.num_segments(); ++s) {
    model::RawSkeleton::Node n;
    n.name = skeleton.segments()[s].name;
    n.parent = skeleton.parent_of(model::SegmentIndex(s)).value();
    n.offset = s == 0 ? skeleton.root_offset() : skeleton.joints()[s - 1].parent_attachment;
    if (s > 0) {
      const model::Joint& j = skeleton.joints()[s - 1];
      n.dof = j.dof;
      n.axis = j.axis;
      n.euler_order = j.euler_order;
    }
    n.end_sites = skeleton.segments()[s].end_sites;
    edit(s, &n);
    raw.nodes.push_back(n);
  }
  return model::Skeleton::Build(raw);
}

TEST(Compile, SupportsGoWhereTheMotionStandsStillAboveTheFloor) {
  // 1 s on the floor, then 1 s standing 0.2 m higher and 0.6 m further (on a step): a support
  // under the feet there, its top at the feet's lowest point; none under the floor part.
  const model::Clip clip = MovedStand(2.0, [](double t) { return t < 1.0 ? Eigen::Vector3d::Zero() : Eigen::Vector3d(0.6, 0, 0.2); });
  const CompiledModel c = Compile(clip.skeleton, clip.units, DefaultCharacter(), DefaultPhysics(), &clip.motion);
  ASSERT_GT(c.num_support_cells(), 4);
  // One flat step: its cells merge into a few boxes (one per foot and the margin between).
  EXPECT_LE(c.num_support_boxes(), c.num_support_cells() / 4);
  EXPECT_GE(c.num_support_boxes(), 1);
  const mjModel* m = c.model();
  MjDataPtr d(mj_makeData(m));
  c.PostureToQpos(clip.motion.frames.back(), nullptr, d->qpos);
  mj_kinematics(m, d.get());
  int feet = 0;
  for (int g = 0; g < m->ngeom; ++g) {
    const int b = m->geom_bodyid[g];
    bool foot = false;
    for (const SegmentInfo& seg : c.segments()) foot = foot || (seg.body == b && b > 0 && seg.role == Role::kFoot);
    if (!foot) continue;
    ++feet;
    // On the step the feet stand on the support (as they stood on the floor before).
    const double on_floor = GeomLowestPoint(m, d.get(), g);
    EXPECT_NEAR(on_floor, 0.2, 0.01);
    EXPECT_NEAR(c.GeomHeightAboveSupport(d.get(), g), on_floor - 0.2, 0.01);
    EXPECT_NEAR(c.SupportHeight(d->geom_xpos[3 * g], d->geom_xpos[3 * g + 1]), on_floor, 1e-9);
    EXPECT_EQ(c.SupportHeight(d->geom_xpos[3 * g] - 0.6, d->geom_xpos[3 * g + 1]), 0.0);
    // The support reaches 10 cm (two cells, give or take one) beyond the foot's footprint.
    if (m->geom_type[g] == mjGEOM_BOX) {
      const double* xm = d->geom_xmat + 9 * g;
      const double* sz = m->geom_size + 3 * g;
      const double ey = std::abs(xm[3]) * sz[0] + std::abs(xm[4]) * sz[1] + std::abs(xm[5]) * sz[2];
      double reach = 0;
      while (c.SupportHeight(d->geom_xpos[3 * g], d->geom_xpos[3 * g + 1] + ey + reach + 0.005) > 0 && reach < 1) reach += 0.005;
      EXPECT_GE(reach, 0.10 - kSupportCell) << g;
      EXPECT_LE(reach, 0.10 + kSupportCell) << g;
    }
  }
  EXPECT_EQ(feet, 2);
  // The boxes are in the MJCF text (what `charsim compile` writes).
  EXPECT_NE(c.mjcf().find("support_"), std::string::npos);
  // sim.supports off: the floor only.
  PhysicsOptions off = DefaultPhysics();
  off.supports = false;
  EXPECT_EQ(Compile(clip.skeleton, clip.units, DefaultCharacter(), off, &clip.motion).num_support_cells(), 0);
}

TEST(Compile, ContactsResistTwistingAsConfigured) {
  // character.torsional_friction: every contact geom (the ground, the bodies, a support) gets
  // condim 4 and the coefficient, so a stance foot the body turns over holds its heading; 0 gives
  // condim 3, MuJoCo's contacts without twist.
  const model::Clip clip = MovedStand(2.0, [](double t) { return t < 1.0 ? Eigen::Vector3d::Zero() : Eigen::Vector3d(0.6, 0, 0.2); });
  for (const double twist : {0.02, 0.035, 0.0}) {
    const CompiledModel c =
        Compile(clip.skeleton, clip.units, DefaultCharacter(fmt::format("torsional_friction: {}", twist)), DefaultPhysics(), &clip.motion);
    const mjModel* m = c.model();
    ASSERT_GE(c.num_support_boxes(), 1);
    int ground = 0, supports = 0, bodies = 0;
    for (int g = 0; g < m->ngeom; ++g) {
      const char* name = mj_id2name(m, mjOBJ_GEOM, g);
      const std::string n = name ? name : "";
      EXPECT_EQ(m->geom_condim[g], twist > 0 ? 4 : 3) << n;
      EXPECT_DOUBLE_EQ(m->geom_friction[3 * g], 1.0) << n;
      if (twist > 0) {
        EXPECT_DOUBLE_EQ(m->geom_friction[3 * g + 1], twist) << n;
      }
      ground += n == "ground";
      supports += n.rfind("support_", 0) == 0;
      bodies += m->geom_bodyid[g] > 0;
    }
    EXPECT_EQ(ground, 1);
    EXPECT_EQ(supports, c.num_support_boxes());
    EXPECT_GT(bodies, 10);
  }
  EXPECT_THROW(DefaultCharacter("torsional_friction: -0.01"), InputError);
}

TEST(Compile, TheFrictionConeIsAnOption) {
  // sim.cone: MuJoCo's pyramidal cone by default, elliptic where asked; anything else is an error.
  const model::Clip clip = MovedStand(1.0, [](double) { return Eigen::Vector3d::Zero(); });
  EXPECT_EQ(Compile(clip.skeleton, clip.units, DefaultCharacter(), DefaultPhysics(), &clip.motion).model()->opt.cone, mjCONE_PYRAMIDAL);
  YAML::Node sim = YAML::Clone(DefaultConfig()["sim"]);
  sim["cone"] = "elliptic";
  const PhysicsOptions elliptic = ReadPhysicsOptions(sim, "config", true);
  EXPECT_EQ(Compile(clip.skeleton, clip.units, DefaultCharacter(), elliptic, &clip.motion).model()->opt.cone, mjCONE_ELLIPTIC);
  sim["cone"] = "round";
  EXPECT_THROW(ReadPhysicsOptions(sim, "config", true), InputError);
}

TEST(Compile, NoSupportsUnderJumpsOrTheFloor) {
  // A vertical jump of 0.4 m flight (apex 0.2 m up): the apex is not still, so no support. Nor
  // under a motion that stays on the floor.
  const model::Clip jump = MovedStand(2.0, [](double t) {
    const double u = t - 0.8;  // in the air for 0.8 s < t < 1.2 s
    return Eigen::Vector3d(0, 0, u > 0 && u < 0.4 ? 0.5 * 9.81 * u * (0.4 - u) : 0.0);
  });
  EXPECT_EQ(Compile(jump.skeleton, jump.units, DefaultCharacter(), DefaultPhysics(), &jump.motion).num_support_cells(), 0);
  const model::Clip still = MovedStand(1.0, [](double) { return Eigen::Vector3d::Zero(); });
  EXPECT_EQ(Compile(still.skeleton, still.units, DefaultCharacter(), DefaultPhysics(), &still.motion).num_support_cells(), 0);
}

TEST(Compile, FloorFromStancesIsTheFeetsUsualHeight) {
  // 100 standing frames: 3 with a foot sunk 4 cm, 60 at 4 cm +- 5 mm, 37 on a platform at 0.2 m.
  std::vector<double> h;
  for (int i = 0; i < 3; ++i) h.push_back(0.0);
  for (int i = 0; i < 60; ++i) h.push_back(0.04 + 0.005 * std::sin(i));
  for (int i = 0; i < 37; ++i) h.push_back(0.2);
  EXPECT_NEAR(FloorFromStances(h, 100), 0.04, 0.001);
  // Standing in fewer than a tenth of the frames: no floor from them.
  EXPECT_TRUE(std::isnan(FloorFromStances(h, 1001)));
  EXPECT_TRUE(std::isnan(FloorFromStances({}, 10)));
}

TEST(Compile, TheFloorIsWhereTheFeetStand) {
  // Feet hovering 4 cm above the clip's lowest point while they stand (a capture's floor
  // calibration), but for 50 ms where the body sinks to it, then 0.8 s on a 0.2 m step. sim.floor
  // stance: the feet stand on the floor (z = 0) and the step is 0.2 m above it; lowest: they
  // hover 4 cm above it.
  const model::Clip clip = MovedStand(2.0, [](double t) {
    if (t >= 1.2) return Eigen::Vector3d(0.6, 0, 0.24);
    return Eigen::Vector3d(0, 0, t > 0.5 && t < 0.55 ? 0.0 : 0.04);
  });
  auto foot_low = [&](const CompiledModel& c, const model::Posture& p) {
    MjDataPtr d(mj_makeData(c.model()));
    c.PostureToQpos(p, nullptr, d->qpos);
    mj_kinematics(c.model(), d.get());
    double low = INFINITY;
    for (int g = 0; g < c.model()->ngeom; ++g) {
      for (const SegmentInfo& seg : c.segments()) {
        if (seg.body == c.model()->geom_bodyid[g] && seg.body > 0 && seg.role == Role::kFoot) low = std::min(low, GeomLowestPoint(c.model(), d.get(), g));
      }
    }
    return low;
  };
  // sim.floor auto: stance for the sampling tracker, lowest for the others.
  EXPECT_TRUE(ReadPhysicsOptions(DefaultConfig()["sim"], "config", true).floor_at_stance);
  EXPECT_FALSE(ReadPhysicsOptions(DefaultConfig()["sim"], "config", false).floor_at_stance);
  PhysicsOptions at_stance = DefaultPhysics();
  at_stance.floor_at_stance = true;
  const CompiledModel stance = Compile(clip.skeleton, clip.units, DefaultCharacter(), at_stance, &clip.motion);
  EXPECT_NEAR(foot_low(stance, clip.motion.frames[30]), 0.0, 1e-3);
  EXPECT_NEAR(foot_low(stance, clip.motion.frames.back()), 0.2, 1e-3);
  ASSERT_GT(stance.num_support_cells(), 0);
  MjDataPtr d(mj_makeData(stance.model()));
  stance.PostureToQpos(clip.motion.frames.back(), nullptr, d->qpos);
  mj_kinematics(stance.model(), d.get());
  EXPECT_NEAR(stance.SupportHeight(d->qpos[0], d->qpos[1]), 0.2, 0.01);
  PhysicsOptions lowest = DefaultPhysics();
  lowest.floor_at_stance = false;
  const CompiledModel low = Compile(clip.skeleton, clip.units, DefaultCharacter(), lowest, &clip.motion);
  EXPECT_NEAR(foot_low(low, clip.motion.frames[30]), 0.04, 1e-3);
}


TEST(Compile, TheFloorIsWhereARunnersFeetStand) {
  // A run's rhythm: 0.15 s stances hovering 4 cm above the clip's lowest point (a toe dips to it
  // for one frame at each push-off), 0.4 s flights. Stances shorter than kStillWindow's +-0.1 s:
  // shorter windows find them, and the floor is where they stand, as for a walk.
  auto height = [](double t) {
    const double u = std::fmod(t, 0.55);
    if (u < 0.15) return std::abs(u - 0.14) < 0.009 ? 0.0 : 0.04;
    const double f = u - 0.15;
    return 0.04 + 0.5 * 9.81 * f * (0.4 - f);
  };
  const model::Clip clip = MovedStand(2.2, [&](double t) { return Eigen::Vector3d(0, 0, height(t)); });
  PhysicsOptions at_stance = DefaultPhysics();
  at_stance.floor_at_stance = true;
  const CompiledModel stance = Compile(clip.skeleton, clip.units, DefaultCharacter(), at_stance, &clip.motion);
  PhysicsOptions lowest = DefaultPhysics();
  lowest.floor_at_stance = false;
  const CompiledModel low = Compile(clip.skeleton, clip.units, DefaultCharacter(), lowest, &clip.motion);
  EXPECT_NEAR(stance.ground_shift(), low.ground_shift() - 0.04, 2e-3);
  EXPECT_EQ(stance.num_support_cells(), 0);  // the flights' apexes are no platform
}

TEST(Compile, FramesTheTrackerSkipsDoNotSetTheLowestFloor) {
  // A stand whose first three frames sink 8 cm (a blend out of a rest frame, which the tracker
  // skips): counted, they put the lowest floor 8 cm under the standing feet; skipped, the floor
  // is under the feet as without them.
  const model::Clip clip = MovedStand(1.5, [](double t) { return t < 2.5 / 60 ? Eigen::Vector3d(0, 0, -0.08) : Eigen::Vector3d::Zero(); });
  model::Clip rest = clip;
  rest.motion.frames.erase(rest.motion.frames.begin(), rest.motion.frames.begin() + 3);
  PhysicsOptions lowest = DefaultPhysics();
  lowest.floor_at_stance = false;
  const CompiledModel without = Compile(rest.skeleton, rest.units, DefaultCharacter(), lowest, &rest.motion);
  const CompiledModel counted = Compile(clip.skeleton, clip.units, DefaultCharacter(), lowest, &clip.motion);
  lowest.skipped_frames = 3;
  const CompiledModel skipped = Compile(clip.skeleton, clip.units, DefaultCharacter(), lowest, &clip.motion);
  EXPECT_NEAR(counted.ground_shift(), without.ground_shift() + 0.08, 1e-9);
  EXPECT_EQ(skipped.ground_shift(), without.ground_shift());
  // The floor at the stance is measured from the lowest point of every frame, as before: the
  // same bits with or without skipped frames.
  PhysicsOptions at_stance = DefaultPhysics();
  at_stance.floor_at_stance = true;
  const double stance_floor = Compile(clip.skeleton, clip.units, DefaultCharacter(), at_stance, &clip.motion).ground_shift();
  at_stance.skipped_frames = 3;
  EXPECT_EQ(Compile(clip.skeleton, clip.units, DefaultCharacter(), at_stance, &clip.motion).ground_shift(), stance_floor);
}

TEST(Compile, ABeltUnderEveryFrameIsWhereTheStanceFloorIsMeasured) {
  // An in-place loop on a belt at 1.2 m/s, taken off it: every frame is on the belt. The feet
  // stand 4 cm above the floor but for a 0.1 s dip of 6 cm (a toe digging in). Frames on a moving
  // belt do not count for the stance floor (a treadmill's deck may be raised), which here would
  // leave none, and the floor would be the dip's bottom; a belt under every frame is the floor.
  const model::Clip stand = model::ReadMotionFile("configs/motions/stand.yaml");
  PhysicsOptions at_stance = DefaultPhysics();
  at_stance.floor_at_stance = true;
  const CompiledModel c = Compile(stand.skeleton, stand.units, DefaultCharacter(), at_stance, &stand.motion);
  const model::Clip on_belt = MovedStand(1.5, [](double t) { return Eigen::Vector3d(-1.2 * t, 0, t > 0.7 && t < 0.8 ? -0.02 : 0.04); });
  const Belt belt = InferBelt(c, on_belt.motion);
  ASSERT_TRUE(belt.found());
  ASSERT_TRUE(std::all_of(belt.moving.begin(), belt.moving.end(), [](char m) { return m != 0; }));
  model::Clip off = on_belt;
  ShiftRoots(c, belt, +1, &off.motion);
  const CompiledModel with = Compile(off.skeleton, off.units, DefaultCharacter(), at_stance, &off.motion, &belt.moving);
  const CompiledModel without = Compile(off.skeleton, off.units, DefaultCharacter(), at_stance, &off.motion);
  PhysicsOptions lowest = DefaultPhysics();
  lowest.floor_at_stance = false;
  const CompiledModel dips = Compile(off.skeleton, off.units, DefaultCharacter(), lowest, &off.motion);
  EXPECT_NEAR(without.ground_shift(), dips.ground_shift() - 0.06, 1e-3);
  EXPECT_EQ(with.ground_shift(), without.ground_shift());
  // A belt that stops for a frame leaves that frame to measure on: too few standing frames, the
  // lowest point is the floor.
  std::vector<char> all_but_one = belt.moving;
  all_but_one[45] = 0;
  EXPECT_EQ(Compile(off.skeleton, off.units, DefaultCharacter(), at_stance, &off.motion, &all_but_one).ground_shift(), dips.ground_shift());
}

// The lowest point of each foot's colliding geoms at `p`, by side (left first).
std::pair<double, double> FeetLows(const CompiledModel& c, const model::Posture& p) {
  MjDataPtr d(mj_makeData(c.model()));
  c.PostureToQpos(p, nullptr, d->qpos);
  mj_kinematics(c.model(), d.get());
  double low[2] = {INFINITY, INFINITY};
  for (int g = 0; g < c.model()->ngeom; ++g) {
    for (const SegmentInfo& seg : c.segments()) {
      if (seg.body == c.model()->geom_bodyid[g] && seg.body > 0 && seg.role == Role::kFoot && c.model()->geom_contype[g]) {
        low[seg.side > 0 ? 0 : 1] = std::min(low[seg.side > 0 ? 0 : 1], GeomLowestPoint(c.model(), d.get(), g));
      }
    }
  }
  return {low[0], low[1]};
}

// The half sizes of each foot's box, by side (left first).
std::pair<Eigen::Vector3d, Eigen::Vector3d> FootBoxes(const CompiledModel& c) {
  Eigen::Vector3d half[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  for (int g = 0; g < c.model()->ngeom; ++g) {
    for (const SegmentInfo& seg : c.segments()) {
      if (seg.body == c.model()->geom_bodyid[g] && seg.body > 0 && seg.role == Role::kFoot && c.model()->geom_type[g] == mjGEOM_BOX) {
        half[seg.side > 0 ? 0 : 1] = Eigen::Map<const Eigen::Vector3d>(c.model()->geom_size + 3 * g);
      }
    }
  }
  return {half[0], half[1]};
}

TEST(Compile, AToeTipThatRepeatsItsJointsOffsetIsNotTheFootsEnd) {
  // Blender writes a leaf bone's end site as the bone's own offset again: a foot that ends
  // Foot -> ToeBase -> Toe_End, with Toe_End's end site another 7 cm on past the toe tip. The foot's
  // box ends at the toe tip, as for the same rig whose end site sits at the tip; a real end site
  // 3 cm on (not a repeat) still lengthens it.
  auto rig = [](const std::string& end_site) {
    return ClipFromText(R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 95 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 10 -5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -42 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftFoot
      {
        OFFSET 0 -40 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT LeftToeBase
        {
          OFFSET 0 -8 12
          CHANNELS 3 Zrotation Xrotation Yrotation
          JOINT LeftToe_End
          {
            OFFSET 0 0 7
            CHANNELS 3 Zrotation Xrotation Yrotation
            End Site
            {
              OFFSET )" + end_site + R"(
            }
          }
        }
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.1
0 95 0 0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0
0 95 0 0 0 0  0 0 0  0 0 0  0 0 0  0 0 0  0 0 0
)",
                        "toes.bvh");
  };
  const Eigen::Vector3d repeated = FootBoxes(CompileFrames(rig("0 0 7"))).first, at_tip = FootBoxes(CompileFrames(rig("0 0 0"))).first,
                        beyond = FootBoxes(CompileFrames(rig("0 0 3"))).first;
  ASSERT_GT(at_tip.norm(), 0.0);
  EXPECT_EQ(repeated, at_tip);
  // The box's length goes with the ankle's distance to the tip along the floor: 19 cm, 22 cm.
  EXPECT_NEAR(beyond.maxCoeff() / at_tip.maxCoeff(), 22.0 / 19.0, 1e-3);
}

TEST(Compile, AFootIsBoxedInAPoseItStandsStillIn) {
  // Standing for 2 s, but for 3 frames (50 ms) the body drops 10 cm with the left foot pitched
  // 40 degrees toe down (a landing's toe dipping through the floor): the lowest ankle and toe
  // over all frames, but never still. Both feet are boxed flat from the standing frames, alike,
  // and both soles stand on the floor.
  model::Clip clip = MovedStand(2.0, [](double t) { return Eigen::Vector3d(0, 0, t > 1.0 && t < 1.04 ? -0.1 : 0.0); });
  const model::JointIndex ankle = clip.skeleton.FindJoint("LeftFoot");
  ASSERT_TRUE(ankle.is_valid());
  for (int k = 60; k < 63; ++k) clip.motion.frames[k].joint_rotations[ankle.value()] = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitX()));
  PhysicsOptions at_stance = DefaultPhysics();
  at_stance.floor_at_stance = true;
  const CompiledModel c = Compile(clip.skeleton, clip.units, DefaultCharacter(), at_stance, &clip.motion);
  const auto [left, right] = FootBoxes(c);
  EXPECT_TRUE(NearVector(left, right, 1e-6)) << left.transpose() << " / " << right.transpose();
  const auto [left_low, right_low] = FeetLows(c, clip.motion.frames[30]);
  EXPECT_NEAR(left_low, 0.0, 1e-3);
  EXPECT_NEAR(right_low, 0.0, 1e-3);
  for (const SegmentInfo& seg : c.segments()) EXPECT_EQ(seg.sole_drop, 0.0);
}

TEST(Compile, AFootThatHoversWhereItStandsGetsItsSoleLowered) {
  // The right shin 4 cm short: standing, the right sole hovers 4 cm above the left (a marker set
  // one foot higher). sim.soles auto: its sole is lowered 4 cm to the floor, the left one is
  // kept; off: it hovers.
  const model::Clip stand = MovedStand(2.0, [](double) { return Eigen::Vector3d::Zero(); });
  const model::Skeleton skeleton = EditedSkeleton(stand.skeleton, [](int, model::RawSkeleton::Node* n) {
    if (n->name == "RightFoot") n->offset.y() += 0.04;
  });
  PhysicsOptions fit = DefaultPhysics();
  fit.floor_at_stance = true;
  fit.fit_soles = true;
  const CompiledModel c = Compile(skeleton, stand.units, DefaultCharacter(), fit, &stand.motion);
  const auto [left_low, right_low] = FeetLows(c, stand.motion.frames[30]);
  EXPECT_NEAR(left_low, 0.0, 1e-3);
  EXPECT_NEAR(right_low, 0.0, 1e-3);
  for (const SegmentInfo& seg : c.segments()) {
    if (seg.role == Role::kFoot) {
      EXPECT_NEAR(seg.sole_drop, seg.side < 0 ? 0.04 : 0.0, 1e-3) << seg.side;
    }
  }
  EXPECT_NE(Summary(c).find("sole of RightFoot lowered 0.0400 m"), std::string::npos) << Summary(c);
  PhysicsOptions keep = fit;
  keep.fit_soles = false;
  const CompiledModel k = Compile(skeleton, stand.units, DefaultCharacter(), keep, &stand.motion);
  const auto [kept_left, kept_right] = FeetLows(k, stand.motion.frames[30]);
  EXPECT_NEAR(kept_left, 0.0, 1e-3);
  EXPECT_NEAR(kept_right, 0.04, 1e-3);
  // Leaning 5.4 degrees to the left about the left sole, the centre of mass over the left foot:
  // the pose balances on it, the right foot is held up, and no sole is lowered.
  model::Motion leaning = stand.motion;
  const Eigen::Vector3d pivot(0.09, 0.0, 0.0);  // under the left ankle (file axes: x left, y up)
  const Eigen::Quaterniond lean(Eigen::AngleAxisd(-std::atan(0.09 / 0.95), Eigen::Vector3d::UnitZ()));
  for (model::Posture& p : leaning.frames) {
    p.root_position = pivot + lean * (p.root_position - pivot);
    p.root_orientation = lean * p.root_orientation;
  }
  const CompiledModel leant = Compile(skeleton, stand.units, DefaultCharacter(), fit, &leaning);
  for (const SegmentInfo& seg : leant.segments()) EXPECT_EQ(seg.sole_drop, 0.0) << seg.side;
  // sim.soles is read with the floor: auto fits them with the floor at the stance, off never.
  EXPECT_TRUE(ReadPhysicsOptions(DefaultConfig()["sim"], "config", true).fit_soles);
  EXPECT_FALSE(ReadPhysicsOptions(DefaultConfig()["sim"], "config", false).fit_soles);
  YAML::Node off = YAML::Clone(DefaultConfig()["sim"]);
  off["soles"] = "off";
  EXPECT_FALSE(ReadPhysicsOptions(off, "config", true).fit_soles);
  off["soles"] = "yes";
  EXPECT_THROW(ReadPhysicsOptions(off, "config", true), InputError);
}

// How far a box geom reaches along the world direction `dir` from `origin`: [nearest, farthest]
// of its corners, after kinematics in `d`.
std::pair<double, double> BoxReach(const mjModel* m, const mjData* d, int g, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) {
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(d->geom_xmat + 9 * g);
  const Eigen::Map<const Eigen::Vector3d> centre(d->geom_xpos + 3 * g), half(m->geom_size + 3 * g);
  double lo = INFINITY, hi = -INFINITY;
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d corner(k & 1 ? half.x() : -half.x(), k & 2 ? half.y() : -half.y(), k & 4 ? half.z() : -half.z());
    const double along = (centre + R * corner - origin).dot(dir);
    lo = std::min(lo, along);
    hi = std::max(hi, along);
  }
  return {lo, hi};
}

TEST(Compile, AnActuatedToeIsABoxOfItsOwnWhereTheFootsBoxEnds) {
  // The stand's toe joints are 13 cm ahead of its ankles and their tips 6 cm beyond. Welded (the
  // default), a toe has no contacts and the foot's box runs to the tip. Given a hinge, the foot's
  // box ends at the toe joint, and the toe is a colliding box from there to the tip, as wide as
  // the foot and on the same sole.
  // (The stand's skeleton gives its toes no DoF; here they have three, as in a BVH file.)
  model::Clip stand = MovedStand(2.0, [](double) { return Eigen::Vector3d::Zero(); });
  stand.skeleton = EditedSkeleton(stand.skeleton, [](int, model::RawSkeleton::Node* n) {
    if (n->name.find("ToeBase") != std::string::npos) n->dof = 3;
  });
  const model::JointIndex toe_joint = stand.skeleton.FindJoint("LeftToeBase");
  ASSERT_TRUE(toe_joint.is_valid());
  const int foot = stand.skeleton.joint(toe_joint).parent.value(), toe = stand.skeleton.joint(toe_joint).child.value();
  for (const bool hinge : {false, true}) {
    SCOPED_TRACE(hinge ? "hinged toe" : "welded toe");
    const CompiledModel c = Compile(stand.skeleton, stand.units, DefaultCharacter(hinge ? "joints: {'*ToeBase': {dof: hinge}}" : ""), DefaultPhysics(), &stand.motion);
    EXPECT_EQ(c.joints()[toe_joint.value()].count, hinge ? 1 : 0);
    const mjModel* m = c.model();
    MjDataPtr d(mj_makeData(m));
    c.PostureToQpos(stand.motion.frames[30], nullptr, d->qpos);
    mj_kinematics(m, d.get());
    model::SkeletonPose pose;
    model::ForwardKinematics(stand.skeleton, stand.motion.frames[30], &pose);
    const Eigen::Vector3d ankle = c.ToWorld(pose.segment_positions[foot]), joint = c.ToWorld(pose.segment_positions[toe]);
    size_t first_end = 0;  // end sites are numbered in segment order
    for (int s = 0; s < toe; ++s) first_end += stand.skeleton.segments()[s].end_sites.size();
    const Eigen::Vector3d tip = c.ToWorld(pose.end_site_positions[first_end]);
    Eigen::Vector3d forward = tip - ankle;
    forward.z() = 0;
    forward.normalize();
    const double to_joint = (joint - ankle).dot(forward), to_tip = (tip - ankle).dot(forward);
    ASSERT_GT(to_tip - to_joint, 0.05);
    int foot_box = -1, toe_geom = -1;
    for (int g = 0; g < m->ngeom; ++g) {
      if (m->geom_bodyid[g] == c.segments()[foot].body) foot_box = g;
      if (m->geom_bodyid[g] == c.segments()[toe].body) toe_geom = g;
    }
    ASSERT_GE(foot_box, 0);
    ASSERT_GE(toe_geom, 0);
    ASSERT_EQ(m->geom_type[foot_box], mjGEOM_BOX);
    EXPECT_NEAR(GeomLowestPoint(m, d.get(), foot_box), 0.0, 1e-3);
    EXPECT_NEAR(BoxReach(m, d.get(), foot_box, ankle, forward).second, hinge ? to_joint : to_tip, 1e-3);
    EXPECT_EQ(m->geom_contype[toe_geom] != 0, hinge);
    if (!hinge) continue;
    ASSERT_EQ(m->geom_type[toe_geom], mjGEOM_BOX);
    const auto [from, to] = BoxReach(m, d.get(), toe_geom, ankle, forward);
    EXPECT_NEAR(from, to_joint, 1e-3);
    EXPECT_NEAR(to, to_tip, 1e-3);
    EXPECT_NEAR(GeomLowestPoint(m, d.get(), toe_geom), 0.0, 1e-3);
    EXPECT_DOUBLE_EQ(m->geom_size[3 * toe_geom + 1], m->geom_size[3 * foot_box + 1]);
  }
}

}  // namespace
}  // namespace charsim::sim

namespace charsim::sim {
namespace {

// The default human with every name replaced by "bN": roles and sides come from geometry alone
// and must equal the name-based ones.
TEST(Compile, UnknownNamesFallBackToGeometry) {
  const model::Clip named = model::ReadMotionFile("configs/motions/walk.yaml");
  const model::Skeleton anonymous = EditedSkeleton(named.skeleton, [](int s, model::RawSkeleton::Node* n) {
    n->name = fmt::format("b{}", s);  // ("b" + std::to_string(s) trips GCC 12's false -Wrestrict)
  });
  const CharacterConfig ch = DefaultCharacter();
  const CompiledModel a = Compile(named.skeleton, named.units, ch, DefaultPhysics(), &named.motion);
  const CompiledModel b = Compile(anonymous, named.units, ch, DefaultPhysics(), &named.motion);
  for (int s = 0; s < named.skeleton.num_segments(); ++s) {
    EXPECT_EQ(RoleName(b.segments()[s].role), std::string(RoleName(a.segments()[s].role))) << named.skeleton.segments()[s].name;
    EXPECT_EQ(b.segments()[s].side, a.segments()[s].side) << named.skeleton.segments()[s].name;
  }
}

TEST(Compile, DampingInTheControllerLeavesTheModelUndamped) {
  const model::Clip clip = model::ReadMotionFile("configs/motions/walk.yaml");
  PhysicsOptions physics = DefaultPhysics();
  ASSERT_FALSE(physics.damping_in_controller);  // the default: the integrator
  const CompiledModel integrated = Compile(clip.skeleton, clip.units, DefaultCharacter(), physics, &clip.motion);
  EXPECT_TRUE(integrated.controller_damping().empty());
  physics.damping_in_controller = true;
  const CompiledModel moved = Compile(clip.skeleton, clip.units, DefaultCharacter(), physics, &clip.motion);
  const mjModel* m = moved.model();
  ASSERT_EQ(static_cast<int>(moved.controller_damping().size()), m->nv);
  ASSERT_EQ(m->nv, integrated.model()->nv);
  int damped = 0;
  for (int dof = 0; dof < m->nv; ++dof) {
    EXPECT_EQ(m->dof_damping[dof], 0.0);
    EXPECT_EQ(moved.controller_damping()[dof], integrated.model()->dof_damping[dof]);
    damped += integrated.model()->dof_damping[dof] > 0 ? 1 : 0;
  }
  EXPECT_EQ(damped, m->nv - 6);  // every joint DoF, not the free root
  EXPECT_EQ(moved.mjcf(), integrated.mjcf());  // the written MJCF keeps its damping
}

// Two seconds at 100 Hz of a hand (geom 0) and a foot (geom 1) sampled: the hand's centre at
// hand(t) with its lowest point 4 cm under it, the foot on the floor, the centre of mass at com(t).
MotionSamples HandSamples(const std::function<Eigen::Vector3d(double)>& hand, const std::function<Eigen::Vector2d(double)>& com) {
  MotionSamples ms;
  ms.colliding = {0, 1};
  ms.foot = {false, true};
  ms.hand = {true, false};
  ms.body = {1, 2};
  ms.frame_dt = 0.01;
  for (int i = 0; i < 200; ++i) {
    const double t = i * ms.frame_dt;
    const Eigen::Vector3d h = hand(t);
    ms.frames.push_back({GeomSample{h.z() - 0.04, h.x(), h.y(), 0.04, 0.04, h.z()}, GeomSample{0.0, 0.0, 0.0, 0.1, 0.05, 0.03}});
    ms.com.push_back(com(t));
    ms.body_low.push_back(0.0);
  }
  return ms;
}

TEST(Compile, AHandThatStaysPutWhileTheBodyMovesOnItIsAHandhold) {
  // From 0.5 to 1.5 s the hand rests at (0.3, 0, 1.04) m, with 1 cm of jitter, while the centre of
  // mass moves 10 cm (0.1 m/s): a slab under the hand, its top at the hand's lowest point (0.99 m: the
  // jitter's lowest). Before and after the hand moves at 0.5 m/s.
  auto resting = [](double t) {
    const double jitter = 0.01 * std::sin(40 * t);
    const double s = t < 0.5 ? t - 0.5 : t > 1.5 ? t - 1.5 : 0.0;
    return Eigen::Vector3d(0.3 + 0.5 * s, 0.0, 1.04 + jitter);
  };
  auto sways = [](double t) { return Eigen::Vector2d(0.1 * t, 0.0); };
  const auto found = InferHandholds(HandSamples(resting, sways));
  ASSERT_EQ(found.size(), 1u);
  // There while the hand stays within 5 cm of where its run began (from 0.4 s, 5 cm before it
  // rests, to 1.5 s, when it leaves), and 0.1 s either side.
  EXPECT_NEAR(found[0].t0, 0.3, 0.015);
  EXPECT_NEAR(found[0].t1, 1.6, 0.015);
  const auto& holds = found[0].cells;
  // The hand covers x 0.26-0.34 and y -0.04-0.04 m while it rests: cells 5-6 by -1-0, and the
  // cells it covers as it leaves (within 5 cm of where it rested).
  for (const int64_t ix : {5, 6}) {
    for (const int64_t iy : {-1, 0}) {
      const auto it = holds.find(SupportKey(ix, iy));
      ASSERT_NE(it, holds.end()) << ix << " " << iy;
      EXPECT_NEAR(it->second, 0.99, 1e-3);
    }
  }
  for (const auto& [key, top] : holds) {
    EXPECT_NEAR(top, 0.99, 1e-3);
    EXPECT_LE(std::abs(SupportCellOfKey(key).second), 1);
  }
  // The body still (a hand held still in the air, or hanging at the side): no hold.
  EXPECT_TRUE(InferHandholds(HandSamples(resting, [](double) { return Eigen::Vector2d::Zero(); })).empty());
  // Near the floor (0.2 m): the floor carries it.
  EXPECT_TRUE(InferHandholds(HandSamples([&](double t) { return Eigen::Vector3d(resting(t) - Eigen::Vector3d(0, 0, 0.84)); }, sways)).empty());
  // Held for 0.4 s only.
  EXPECT_TRUE(InferHandholds(HandSamples([](double t) { return Eigen::Vector3d(t < 0.6 || t > 1.0 ? t : 0.6, 0.0, 1.0); }, sways)).empty());
  // Drifting at 0.2 m/s: never within 5 cm for 0.5 s.
  EXPECT_TRUE(InferHandholds(HandSamples([](double t) { return Eigen::Vector3d(0.2 * t, 0.0, 1.0); }, sways)).empty());
  // A geom passing through where the slab would be, at 1.2 s while it is there (the foot's sample
  // moved there): that cell has no hold, the others keep theirs.
  MotionSamples crossed = HandSamples(resting, sways);
  crossed.frames[120][1] = GeomSample{0.98, 0.27, -0.02, 0.01, 0.01, 1.0};
  const auto kept = InferHandholds(crossed);
  ASSERT_EQ(kept.size(), 1u);
  EXPECT_EQ(kept[0].cells.count(SupportKey(5, -1)), 0u);
  EXPECT_EQ(kept[0].cells.count(SupportKey(6, 0)), 1u);
  EXPECT_EQ(kept[0].cells.size() + 1, holds.size());
  // ... at 1.9 s, after it is gone: the hold keeps every cell (the slab is there only in its time).
  MotionSamples later = HandSamples(resting, sways);
  later.frames[190][1] = GeomSample{0.98, 0.27, -0.02, 0.01, 0.01, 1.0};
  ASSERT_EQ(InferHandholds(later).size(), 1u);
  EXPECT_EQ(InferHandholds(later)[0].cells.size(), holds.size());
  // The holding hand itself dipping 2 cm as it lets go (from 1.52 s, in the 0.1 s after the hold,
  // still over cell 6): it rules out no cell of its own hold (the hold's hand is pushed up a
  // little there).
  const MotionSamples letting_go = HandSamples(
      [&](double t) {
        Eigen::Vector3d p = resting(t);
        if (t > 1.52) p.z() -= 0.02;
        return p;
      },
      sways);
  ASSERT_EQ(InferHandholds(letting_go).size(), 1u);
  EXPECT_EQ(InferHandholds(letting_go)[0].cells.size(), holds.size());
  EXPECT_EQ(InferHandholds(letting_go)[0].body, 1);  // HandSamples' hand geom's body
  // sim.handholds: auto by default, off, nothing else.
  EXPECT_TRUE(ReadPhysicsOptions(DefaultConfig()["sim"], "config", true).handholds);
  YAML::Node off = YAML::Clone(DefaultConfig()["sim"]);
  off["handholds"] = "off";
  EXPECT_FALSE(ReadPhysicsOptions(off, "config", true).handholds);
  off["handholds"] = "yes";
  EXPECT_THROW(ReadPhysicsOptions(off, "config", true), InputError);
}

TEST(Compile, AHandThatTakesHoldAgainWhereItHeldHeldOnInBetween) {
  // The hand rests at (0.3, 0, 1.00) m until 0.6 s, goes 8 cm aside and 8 cm up by 0.9 s, comes
  // back by 1.2 s and rests there at 1.08 m, the body moving on at 0.15 m/s. Two holds, their cells
  // overlapping: the first to 0.71 s (its hand 3 cm up; there to 0.81 s), the second from 1.02 s
  // (the first frame within 5 cm of where it rests; there from 0.92 s). The hand held on in
  // between: the second is there from 0.81 s, its top going from the first's (0.96 m) at 0.81 s
  // to its own (1.04 m) at 0.92 s.
  auto regrips = [](double x_rest) {
    return [x_rest](double t) {
      if (t < 0.6) return Eigen::Vector3d(0.3, 0.0, 1.0);
      if (t < 0.9) return Eigen::Vector3d(0.3 + 0.08 * (t - 0.6) / 0.3, 0.0, 1.0 + 0.08 * (t - 0.6) / 0.3);
      if (t < 1.2) return Eigen::Vector3d(0.38 + (x_rest - 0.38) * (t - 0.9) / 0.3, 0.0, 1.08);
      return Eigen::Vector3d(x_rest, 0.0, 1.08);
    };
  };
  auto moves = [](double t) { return Eigen::Vector2d(0.15 * t, 0.0); };
  const auto found = InferHandholds(HandSamples(regrips(0.3), moves));
  ASSERT_EQ(found.size(), 2u);
  EXPECT_NEAR(found[0].t1, 0.81, 0.015);
  EXPECT_EQ(found[0].rise, 0.0);
  EXPECT_NEAR(found[1].t0, found[0].t1, 1e-12);
  EXPECT_NEAR(found[1].rise_end, 0.92, 0.015);
  EXPECT_NEAR(found[0].cells.begin()->second, 0.96, 1e-9);
  EXPECT_NEAR(found[1].cells.begin()->second, 1.04, 1e-9);
  EXPECT_NEAR(found[1].rise, -0.08, 1e-9);
  EXPECT_NEAR(found[1].TopOffset(found[1].t0), -0.08, 1e-9);
  EXPECT_NEAR(found[1].TopOffset(0.5 * (found[1].t0 + found[1].rise_end)), -0.04, 1e-9);
  EXPECT_EQ(found[1].TopOffset(1.0), 0.0);
  // Coming to rest 30 cm further on (x 0.6 m, cells apart from the first's): a new hold, not
  // bridged, there from 0.1 s before its run.
  const auto moved = InferHandholds(HandSamples(regrips(0.6), moves));
  ASSERT_EQ(moved.size(), 2u);
  EXPECT_EQ(moved[1].rise, 0.0);
  EXPECT_GT(moved[1].t0, found[0].t1 + 0.2);
  EXPECT_EQ(moved[1].TopOffset(moved[1].t0), 0.0);
}

TEST(Compile, LouiseLeansOnTheTreadmillsConsoleWithHerHands) {
  // arena_louise steps up onto a treadmill at 8.0-8.8 s with her left hand on its console, 1.1 m
  // up, her centre of mass ahead of the foot she stands on: a handhold under that hand, which
  // rests on it (within 6 cm), while it is 1 m above the floor. No other shared clip has one.
  CHARSIM_REQUIRE_SHARED();
  std::vector<std::string> clips = charsim::testing::TrainClips();
  for (const std::string& e : charsim::testing::EdgeClips()) clips.push_back(e);
  int with = 0;
  for (const std::string& path : clips) {
    SCOPED_TRACE(path);
    model::Clip clip;
    try {
      clip = model::ReadMotionFile(path);
    } catch (const InputError&) {
      continue;  // the malformed edge files
    }
    if (clip.motion.frames.empty()) continue;
    const CompiledModel c = Compile(clip.skeleton, clip.units, DefaultCharacter(), DefaultPhysics(), &clip.motion);
    if (path.find("louise") == std::string::npos) {
      EXPECT_EQ(c.num_handhold_boxes(), 0);
      continue;
    }
    ++with;
    ASSERT_GE(c.num_handhold_boxes(), 1);
    EXPECT_NE(c.mjcf().find("<body name=\"handhold0\" mocap=\"true\""), std::string::npos);
    EXPECT_NE(Summary(c).find("handholds "), std::string::npos);
    const mjModel* m = c.model();
    MjDataPtr d(mj_makeData(m));
    c.PostureToQpos(clip.motion.frames[850], nullptr, d->qpos);
    // At 8.5 s a hold is there, under the left hand; at 3 s, where no hand holds, none is.
    for (const double t : {8.5, 3.0}) {
      SCOPED_TRACE(t);
      c.PlaceHandholds(d.get(), t);
      mj_kinematics(m, d.get());
      int there = 0;
      for (const Handhold& h : c.handholds()) there += d->mocap_pos[3 * h.mocap + 2] > -1.0 ? 1 : 0;
      EXPECT_EQ(there > 0, t > 5);
      bool resting = false;
      for (const SegmentInfo& seg : c.segments()) {
        if (seg.role != Role::kHand || seg.side <= 0) continue;
        for (int g = 0; g < m->ngeom; ++g) {
          if (m->geom_bodyid[g] != seg.body) continue;
          EXPECT_GT(GeomLowestPoint(m, d.get(), g), 0.9);
          resting |= c.GeomHeightAboveSupport(d.get(), g) < 0.06;
        }
      }
      EXPECT_EQ(resting, t > 5);
    }
    // At 9.5 s, both feet up, she holds herself on the treadmill's two rails: a hold under each
    // hand (the right one was lost while its own hand, letting go at 9.79 s, ruled its cells out).
    int rails = 0;
    for (const Handhold& h : c.handholds()) rails += h.t0 <= 9.5 && h.t1 >= 9.5 ? 1 : 0;
    EXPECT_EQ(rails, 2);
    // At 8.3 s, stepping up onto the deck, her right hand is on the rail it rested on at 0.96 m
    // until 7.91 s and holds at 1.04 m from 8.67 s: that hold is there from 7.91 s, its top 4-7 cm
    // under its own at 8.3 s. Her left hand's holds (elsewhere) are not bridged.
    int bridged = 0;
    for (const Handhold& h : c.handholds()) {
      if (h.rise == 0) continue;
      ++bridged;
      EXPECT_NEAR(h.t0, 7.91, 0.01);
      EXPECT_NEAR(h.rise_end, 8.67, 0.01);
      EXPECT_NEAR(h.rise, -0.077, 0.005);
      EXPECT_LT(h.TopOffset(8.3), -0.035);
      EXPECT_GT(h.TopOffset(8.3), -0.045);
      EXPECT_EQ(h.TopOffset(8.7), 0.0);
    }
    EXPECT_EQ(bridged, 1);
    // The handholds' bodies are scenery, not the character's: parked 100 m down (at 3 s), they
    // are not its lowest point.
    int mocap_bodies = 0;
    for (int b = 0; b < m->nbody; ++b) mocap_bodies += m->body_mocapid[b] >= 0 && IsWorldBody(m, b) ? 1 : 0;
    EXPECT_EQ(mocap_bodies, static_cast<int>(c.handholds().size()));
    EXPECT_GT(LowestContactPoint(m, d.get()), -0.1);
    // sim.handholds off: none.
    PhysicsOptions off = DefaultPhysics();
    off.handholds = false;
    EXPECT_EQ(Compile(clip.skeleton, clip.units, DefaultCharacter(), off, &clip.motion).num_handhold_boxes(), 0);
  }
  EXPECT_EQ(with, 1);
}

TEST(Compile, AGripHoldsAHandOnItsHandholdWhileTheHoldIsThere) {
  // character.grip: each hand that holds a handhold gets an adhesion actuator after the joints'
  // motors, on while one of its holds is there. louise's left hand rests on the treadmill's
  // console at 8.5 s; with gravity off, a 60 N sideways pull on that hand, touching its slab,
  // pulls the body away without a grip (nothing presses the hand on) and not with a 300 N grip
  // (friction 1: the hold may take up to 300 N sideways).
  CHARSIM_REQUIRE_SHARED();
  const std::string path = charsim::testing::SharedDir() + "/mocap/train/arena_louise.bvh";
  const model::Clip clip = model::ReadMotionFile(path);
  const CompiledModel plain = Compile(clip.skeleton, clip.units, DefaultCharacter(), DefaultPhysics(), &clip.motion);
  const CompiledModel gripped = Compile(clip.skeleton, clip.units, DefaultCharacter("grip: 300"), DefaultPhysics(), &clip.motion);
  EXPECT_EQ(plain.num_joint_actuators(), plain.model()->nu);
  EXPECT_EQ(gripped.num_joint_actuators(), plain.num_joint_actuators());
  for (size_t j = 0; j < plain.joints().size(); ++j) EXPECT_EQ(gripped.joints()[j].actuator_adr, plain.joints()[j].actuator_adr);
  const mjModel* m = gripped.model();
  // One grip per hand that holds something (both of hers), each on its hand's body.
  ASSERT_EQ(m->nu - gripped.num_joint_actuators(), 2);
  for (int a = gripped.num_joint_actuators(); a < m->nu; ++a) {
    EXPECT_EQ(m->actuator_trntype[a], mjTRN_BODY);
    EXPECT_EQ(m->actuator_gainprm[mjNGAIN * a], 300.0);
  }
  for (const Handhold& h : gripped.handholds()) {
    ASSERT_GE(h.grip, gripped.num_joint_actuators());
    EXPECT_EQ(m->actuator_trnid[2 * h.grip], h.body);
  }
  // The left hand's body and its hold there at 8.5 s.
  const Handhold* console = nullptr;
  for (const Handhold& h : gripped.handholds()) {
    for (const SegmentInfo& seg : gripped.segments()) {
      if (seg.body == h.body && seg.side > 0 && h.t0 <= 8.5 && h.t1 >= 8.5) console = &h;
    }
  }
  ASSERT_NE(console, nullptr);
  // A 60 N sideways pull on the hand for 0.5 s, with gravity off and every contact but the hand's
  // on its slab off (the feet, lowered with it, would hold it too): how far the body's centre of
  // mass moves along it, and the time the hand stays on the slab.
  struct Pulled {
    double moved = 0, touching = 0;
  };
  const int root = gripped.segments()[gripped.sim_root()].body;
  auto pull = [&](bool grip) {
    mjModel* weightless = mj_copyModel(nullptr, m);
    weightless->opt.gravity[2] = 0;
    for (int g = 0; g < m->ngeom; ++g) {
      const bool hand = m->geom_bodyid[g] == console->body, slab = m->body_mocapid[m->geom_bodyid[g]] >= 0;
      if (!hand && !slab) weightless->geom_contype[g] = weightless->geom_conaffinity[g] = 0;
    }
    MjDataPtr d(mj_makeData(weightless));
    gripped.PostureToQpos(clip.motion.frames[850], nullptr, d->qpos);
    gripped.PlaceHandholds(d.get(), 8.5);
    EXPECT_EQ(d->ctrl[console->grip], 1.0);
    if (!grip) d->ctrl[console->grip] = 0;
    mj_kinematics(weightless, d.get());
    // Lowered onto the slab: the hand's lowest geom 1 mm into it.
    double height = INFINITY;
    for (int g = 0; g < m->ngeom; ++g) {
      if (m->geom_bodyid[g] == console->body && IsBodyGeom(m, g)) height = std::min(height, gripped.GeomHeightAboveSupport(d.get(), g));
    }
    EXPECT_LT(height, 0.06);
    d->qpos[2] -= height + 0.001;
    mj_forward(weightless, d.get());
    const double y0 = d->subtree_com[3 * root + 1];
    Pulled p;
    while (d->time < 0.5 - 0.5 * m->opt.timestep) {
      d->xfrc_applied[6 * console->body + 1] = 60.0;
      mj_step(weightless, d.get());
      for (int c = 0; c < d->ncon; ++c) {
        const mjContact& con = d->contact[c];
        if (m->geom_bodyid[con.geom1] == console->body || m->geom_bodyid[con.geom2] == console->body) {
          p.touching += m->opt.timestep;
          break;
        }
      }
    }
    mj_forward(weightless, d.get());
    p.moved = d->subtree_com[3 * root + 1] - y0;
    mj_deleteModel(weightless);
    return p;
  };
  // Nothing holds the hand: the pull lifts it off at once and moves the body as a whole,
  // 60 N x (0.5 s)² / 2 / 70 kg.
  const Pulled loose = pull(false), held = pull(true);
  EXPECT_NEAR(loose.moved, 60.0 * 0.25 / 2 / gripped.total_mass(), 0.005);
  EXPECT_LT(loose.touching, 0.05);
  // Gripped: the hand stays on the slab, whose friction takes the pull (the body moves 8 mm, as
  // the limp wrist lets the hand roll and MuJoCo's soft friction creeps).
  EXPECT_NEAR(held.touching, 0.5, 0.01);
  EXPECT_LT(held.moved, 0.1 * loose.moved);
  // At 3 s no hold is there: every grip off.
  MjDataPtr d(mj_makeData(m));
  gripped.PlaceHandholds(d.get(), 3.0);
  for (int a = gripped.num_joint_actuators(); a < m->nu; ++a) EXPECT_EQ(d->ctrl[a], 0.0);
  EXPECT_THROW(DefaultCharacter("grip: -1"), InputError);
}

}  // namespace
}  // namespace charsim::sim
