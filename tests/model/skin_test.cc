// The one-skin model and glTF: exact rest skinning, rigid single-segment vertices, a closed
// generated surface, and glTF round trips through our own importer.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <random>

#ifdef CHARSIM_TEST_ASSIMP
#include <assimp/Exporter.hpp>
#include <assimp/Importer.hpp>
#include <assimp/scene.h>
#endif

#include "model/error.h"
#include "model/assimp_io.h"
#include "model/gltf.h"
#include "model/keyframe_io.h"
#include "model/kinematics.h"
#include "model/skin.h"
#include "tests/test_support.h"

namespace charsim::model {
namespace {

SkinModel WalkSkin(const Clip& clip, int cells = 48) {
  const Posture bind = Posture::Rest(clip.skeleton.num_joints());
  return GenerateSkin(clip.skeleton, bind, BoneCapsules(clip.skeleton, bind), cells);
}

TEST(Skin, RestPostureReproducesTheRestMeshExactly) {
  const Clip clip = ReadMotionFile("configs/motions/walk.yaml");
  const SkinModel skin = WalkSkin(clip);
  SkeletonPose pose;
  ForwardKinematics(clip.skeleton, skin.bind_posture(), &pose);
  SkinMesh out;
  skin.Skin(pose, &out);
  ASSERT_EQ(out.positions.size(), skin.bind_mesh().positions.size());
  for (size_t v = 0; v < out.positions.size(); ++v) {
    ASSERT_EQ(out.positions[v], skin.bind_mesh().positions[v]) << v;
    ASSERT_LT((out.normals[v] - skin.bind_mesh().normals[v]).norm(), 1e-6f) << v;
  }
  EXPECT_EQ(out.triangles, skin.bind_mesh().triangles);
}

TEST(Skin, AVertexWeightedToOneSegmentMovesRigidlyWithIt) {
  const Clip clip = ReadMotionFile("configs/motions/walk.yaml");
  const Skeleton& sk = clip.skeleton;
  const Posture bind = Posture::Rest(sk.num_joints());
  SkeletonPose bind_pose, pose;
  ForwardKinematics(sk, bind, &bind_pose);
  // One vertex per segment, fully on that segment, 5 cm off its origin.
  SkinMesh mesh;
  std::vector<VertexWeights> weights;
  for (int s = 0; s < sk.num_segments(); ++s) {
    mesh.positions.push_back((bind_pose.segment_positions[s] + Eigen::Vector3d(0.05, 0.02, -0.03)).cast<float>());
    mesh.normals.push_back(Eigen::Vector3f::UnitX());
    VertexWeights w;
    w.segment = {static_cast<uint16_t>(s), 0, 0, 0};
    weights.push_back(w);
  }
  const SkinModel skin(sk, mesh, weights, bind);
  std::mt19937_64 rng(3);
  SkinMesh out;
  for (int trial = 0; trial < 20; ++trial) {
    const Posture p = charsim::testing::RandomPosture(sk, rng, 1.5);
    ForwardKinematics(sk, p, &pose);
    skin.Skin(pose, &out);
    for (int s = 0; s < sk.num_segments(); ++s) {
      const Eigen::Vector3d local = bind_pose.segment_orientations[s].conjugate() * (mesh.positions[s].cast<double>() - bind_pose.segment_positions[s]);
      const Eigen::Vector3d expected = pose.segment_positions[s] + pose.segment_orientations[s] * local;
      EXPECT_LT((out.positions[s].cast<double>() - expected).norm(), 1e-5 * (1 + expected.norm())) << s;
      EXPECT_LT((out.normals[s].cast<double>() - pose.segment_orientations[s] * (bind_pose.segment_orientations[s].conjugate() * Eigen::Vector3d::UnitX())).norm(), 1e-5);
    }
  }
}

TEST(Skin, TheGeneratedSurfaceIsClosedOrientedAndWeighted) {
  const Clip clip = ReadMotionFile("configs/motions/walk.yaml");
  const SkinModel skin = WalkSkin(clip);
  const SkinMesh& m = skin.bind_mesh();
  ASSERT_GT(m.triangles.size(), 1000u);
  // Closed: every edge is shared by exactly two triangles, once in each direction.
  std::map<std::pair<uint32_t, uint32_t>, int> directed;
  for (const auto& t : m.triangles) {
    for (int k = 0; k < 3; ++k) ++directed[{t[k], t[(k + 1) % 3]}];
  }
  for (const auto& [e, n] : directed) {
    ASSERT_EQ(n, 1) << "edge used twice in one direction";
    ASSERT_EQ(directed.count({e.second, e.first}), 1u) << "open edge " << e.first << "-" << e.second;
  }
  // Outward: the mesh encloses positive volume (divergence theorem).
  double volume = 0;
  for (const auto& t : m.triangles) volume += m.positions[t[0]].cast<double>().dot(m.positions[t[1]].cast<double>().cross(m.positions[t[2]].cast<double>())) / 6;
  EXPECT_GT(volume, 0.02);  // m³: a 1.66 m body of thin capsules
  EXPECT_LT(volume, 0.2);
  for (const VertexWeights& w : skin.weights()) {
    float sum = 0;
    for (float x : w.weight) {
      EXPECT_GE(x, 0.0f);
      sum += x;
    }
    EXPECT_NEAR(sum, 1.0f, 1e-6f);
  }
  // Weights fall off across joints: some vertices blend two segments.
  int blended = 0;
  for (const VertexWeights& w : skin.weights()) blended += w.weight[1] > 0.2f ? 1 : 0;
  EXPECT_GT(blended, 100);
}

TEST(Gltf, RoundTripThroughOurImporterReproducesJointPositions) {
  std::vector<std::string> clips = {"configs/motions/walk.yaml"};
  for (const std::string& c : charsim::testing::TrainClips()) {
    if (c.find("cmu_12_01") != std::string::npos || c.find("fair1") != std::string::npos) clips.push_back(c);  // cm-like units, Y up; inches, Z up
  }
  charsim::testing::TempDir dir;
  for (const std::string& path : clips) {
    SCOPED_TRACE(path);
    const Clip clip = ReadMotionFile(path);
    const SkinModel skin = WalkSkin(clip, 24);
    WriteGlb(dir.file("a.glb"), skin, clip.motion, clip.units);
    const Clip back = ReadGlb(dir.file("a.glb"));
    ASSERT_EQ(back.skeleton.num_segments(), clip.skeleton.num_segments());
    ASSERT_EQ(back.motion.num_frames(), clip.motion.num_frames());
    EXPECT_NEAR(back.motion.frame_time, clip.motion.frame_time, 1e-6);
    // Positions in glTF's frame: metres, Y up.
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    if (clip.units.up_axis == 2) R = Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
    SkeletonPose a, b;
    double worst = 0;
    for (int f = 0; f < clip.motion.num_frames(); f += 7) {
      ForwardKinematics(clip.skeleton, clip.motion.frames[f], &a);
      ForwardKinematics(back.skeleton, back.motion.frames[f], &b);
      for (int s = 0; s < clip.skeleton.num_segments(); ++s) {
        ASSERT_EQ(back.skeleton.segment(SegmentIndex(s)).name, clip.skeleton.segment(SegmentIndex(s)).name);
        worst = std::max(worst, (clip.units.metres_per_unit * (R * a.segment_positions[s]) - b.segment_positions[s]).norm());
      }
    }
    EXPECT_LT(worst, 1e-4);  // float32 in the file, metres
  }
}

TEST(Gltf, TheSkinnedMeshReadsBackAndSkinsLikeTheOriginal) {
  const Clip clip = ReadMotionFile("configs/motions/walk.yaml");  // metres, Y up: glTF's own frame
  const SkinModel skin = WalkSkin(clip, 24);
  charsim::testing::TempDir dir;
  WriteGlb(dir.file("a.glb"), skin, clip.motion, clip.units);
  const Clip back = ReadGlb(dir.file("a.glb"));
  const std::optional<SkinModel> read = ReadGlbSkin(dir.file("a.glb"), back.skeleton);
  ASSERT_TRUE(read.has_value());
  ASSERT_EQ(read->bind_mesh().positions.size(), skin.bind_mesh().positions.size());
  EXPECT_EQ(read->bind_mesh().positions, skin.bind_mesh().positions);
  EXPECT_EQ(read->bind_mesh().triangles, skin.bind_mesh().triangles);
  for (size_t v = 0; v < skin.weights().size(); ++v) {
    for (int k = 0; k < 4; ++k) {
      if (skin.weights()[v].weight[k] == 0) continue;
      ASSERT_EQ(back.skeleton.segment(SegmentIndex(read->weights()[v].segment[k])).name,
                clip.skeleton.segment(SegmentIndex(skin.weights()[v].segment[k])).name);
      ASSERT_NEAR(read->weights()[v].weight[k], skin.weights()[v].weight[k], 1e-6f);
    }
  }
  // Skinned at a frame, the two meshes agree.
  SkeletonPose a, b;
  SkinMesh ma, mb;
  ForwardKinematics(clip.skeleton, clip.motion.frames[40], &a);
  ForwardKinematics(back.skeleton, back.motion.frames[40], &b);
  skin.Skin(a, &ma);
  read->Skin(b, &mb);
  double worst = 0;
  for (size_t v = 0; v < ma.positions.size(); ++v) worst = std::max(worst, static_cast<double>((ma.positions[v] - mb.positions[v]).norm()));
  EXPECT_LT(worst, 1e-4);
}

TEST(Gltf, MalformedFilesAreClearErrors) {
  charsim::testing::TempDir dir;
  charsim::testing::WriteText(dir.file("text.glb"), "not a glb at all");
  EXPECT_THROW(ReadGlb(dir.file("text.glb")), InputError);
  const Clip clip = ReadMotionFile("configs/motions/walk.yaml");
  WriteGlb(dir.file("ok.glb"), WalkSkin(clip, 16), clip.motion, clip.units);
  const std::string ok = charsim::testing::ReadText(dir.file("ok.glb"));
  charsim::testing::WriteText(dir.file("cut.glb"), ok.substr(0, ok.size() / 2));
  try {
    ReadGlb(dir.file("cut.glb"));
    FAIL() << "a truncated glb was read";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cut.glb"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadGlb(dir.file("missing.glb")), InputError);
}

}  // namespace
}  // namespace charsim::model

namespace charsim::model {
namespace {

// The largest distance (m) between every segment of `ref` and the segment of the same name in
// `got` (scaled by its units), over all frames; `compared` counts the pairs.
double WorstJointDistanceByName(const Clip& ref, const Clip& got, int* compared = nullptr) {
  SkeletonPose a, b;
  double worst = 0;
  int n = 0;
  for (int f = 0; f < ref.motion.num_frames(); ++f) {
    ForwardKinematics(ref.skeleton, ref.motion.frames[f], &a);
    ForwardKinematics(got.skeleton, got.motion.frames[f], &b);
    for (int s = 0; s < ref.skeleton.num_segments(); ++s) {
      const SegmentIndex t = got.skeleton.FindSegment(ref.skeleton.segment(SegmentIndex(s)).name);
      EXPECT_TRUE(t.is_valid()) << ref.skeleton.segment(SegmentIndex(s)).name;
      if (!t.is_valid()) return INFINITY;
      worst = std::max(worst, (a.segment_positions[s] - got.units.metres_per_unit * b.segment_positions[t.value()]).norm());
      ++n;
    }
  }
  if (compared) *compared = n;
  return worst;
}

TEST(Assimp, FbxFromBlenderImportsWithTheBvhsJointPositions) {
  if (!HaveAssimp()) GTEST_SKIP() << "built without Assimp (libassimp-dev): skipping the FBX import";
  const std::string dir = charsim::testing::SourceDir() + "/tests/data/interop/";
  const Clip bvh = ReadMotionFile(dir + "walk_short.bvh");
  const Clip fbx = ReadMotionFile(dir + "walk_short.fbx");
  ASSERT_EQ(fbx.motion.num_frames(), bvh.motion.num_frames());
  EXPECT_NEAR(fbx.motion.frame_time, bvh.motion.frame_time, 1e-6);
  EXPECT_EQ(fbx.units.name, "cm");  // Blender's FBX is in centimetres; the BVH in metres
  int compared = 0;
  const double worst = WorstJointDistanceByName(bvh, fbx, &compared);
  EXPECT_EQ(compared, 11 * 21);
  EXPECT_LT(worst, 1e-5);  // metres
}

TEST(Assimp, AnFbxsOwnSkinnedMeshSkinsLikeTheGlbItCameFrom) {
  if (!HaveAssimp()) GTEST_SKIP() << "built without Assimp (libassimp-dev): skipping the FBX skin";
  const std::string dir = charsim::testing::SourceDir() + "/tests/data/interop/";
  // walk_short.bvh -> charsim export (24 cells) -> Blender glTF import -> Blender FBX export.
  const Clip bvh = ReadMotionFile(dir + "walk_short.bvh");
  const Posture bind = Posture::Rest(bvh.skeleton.num_joints());
  const SkinModel ours = GenerateSkin(bvh.skeleton, bind, BoneCapsules(bvh.skeleton, bind), 24);
  const Clip fbx = ReadMotionFile(dir + "walk_short_skinned.fbx");
  const std::optional<SkinModel> theirs = ReadAssimpSkin(dir + "walk_short_skinned.fbx", fbx.skeleton);
  ASSERT_TRUE(theirs.has_value());
  EXPECT_GT(theirs->bind_mesh().triangles.size(), ours.bind_mesh().triangles.size() / 2);
  // Skinned at each frame, the two bodies occupy the same place: every vertex of theirs lies on
  // our surface (within a centimetre), in metres.
  SkeletonPose a, b;
  SkinMesh ma, mb;
  const double s = fbx.units.metres_per_unit;
  for (int f : {0, 5, 10}) {
    ForwardKinematics(bvh.skeleton, bvh.motion.frames[f], &a);
    ForwardKinematics(fbx.skeleton, fbx.motion.frames[f], &b);
    ours.Skin(a, &ma);
    theirs->Skin(b, &mb);
    double worst = 0;
    for (size_t v = 0; v < mb.positions.size(); v += 7) {
      const Eigen::Vector3d p = s * mb.positions[v].cast<double>();
      double best = INFINITY;
      for (const auto& q : ma.positions) best = std::min(best, (p - q.cast<double>()).norm());
      worst = std::max(worst, best);
    }
    EXPECT_LT(worst, 0.01) << "frame " << f;
  }
}

#ifdef CHARSIM_TEST_ASSIMP
// Collada: the FBX written out as .dae by Assimp's own exporter reads back with the same joints
// (Blender 3.4's Collada export dropped unkeyed bones, so it is not used). Assimp's exporter
// writes key times in FBX ticks as seconds, so only positions per frame are compared.
TEST(Assimp, ColladaImportsWithTheSameJointPositions) {
  const std::string dir = charsim::testing::SourceDir() + "/tests/data/interop/";
  charsim::testing::TempDir tmp;
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(dir + "walk_short.fbx", 0);
  ASSERT_NE(scene, nullptr);
  Assimp::Exporter exporter;
  ASSERT_EQ(exporter.Export(scene, "collada", tmp.file("walk.dae")), AI_SUCCESS) << exporter.GetErrorString();
  const Clip bvh = ReadMotionFile(dir + "walk_short.bvh");
  const Clip dae = ReadMotionFile(tmp.file("walk.dae"));
  ASSERT_EQ(dae.motion.num_frames(), bvh.motion.num_frames());
  const double worst = WorstJointDistanceByName(bvh, dae);
  EXPECT_LT(worst, 1e-5);
}
#endif

TEST(Assimp, FilesWithoutAnimationOrUnreadableAreClearErrors) {
  charsim::testing::TempDir dir;
  charsim::testing::WriteText(dir.file("bad.fbx"), "; not an FBX file\n");
  EXPECT_THROW(ReadMotionFile(dir.file("bad.fbx")), InputError);
  EXPECT_THROW(ReadMotionFile(dir.file("missing.dae")), InputError);
}

}  // namespace
}  // namespace charsim::model
