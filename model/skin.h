// The one-skin model: one mesh for the whole body, deformed by the skeleton through per-vertex
// weights over segments and the inverse of each segment's bind (rest) transform: linear blend
// skinning. Also a generator for a body surface when no artist's mesh exists.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <vector>

#include "model/kinematics.h"
#include "model/posture.h"
#include "model/skeleton.h"

namespace charsim::model {

struct SkinMesh {
  std::vector<Eigen::Vector3f> positions;  // skeleton units and axes
  std::vector<Eigen::Vector3f> normals;    // unit
  std::vector<std::array<uint32_t, 3>> triangles;  // counter-clockwise seen from outside
};

// At most four segments per vertex; weights are non-negative and sum to 1 (unused slots: 0).
struct VertexWeights {
  std::array<uint16_t, 4> segment{0, 0, 0, 0};
  std::array<float, 4> weight{1, 0, 0, 0};
};

class SkinModel {
 public:
  // `mesh` is in the bind posture `bind` of `skeleton`. Throws InputError when sizes disagree,
  // a segment index is out of range or a vertex's weights do not sum to 1.
  SkinModel(const Skeleton& skeleton, SkinMesh mesh, std::vector<VertexWeights> weights, const Posture& bind);
  // With each segment's inverse bind transform given (mesh space to the segment's frame; affine,
  // e.g. from a file whose bind pose is not the skeleton's rest pose). bind_posture() is then the
  // rest posture, for reference only.
  SkinModel(const Skeleton& skeleton, SkinMesh mesh, std::vector<VertexWeights> weights, std::vector<Eigen::Affine3d> inverse_bind);

  const Skeleton& skeleton() const { return *skeleton_; }
  const SkinMesh& bind_mesh() const { return mesh_; }
  const std::vector<VertexWeights>& weights() const { return weights_; }
  const Posture& bind_posture() const { return bind_; }
  // Inverse of each segment's world transform in the bind posture.
  const std::vector<Eigen::Affine3d>& inverse_bind() const { return inverse_bind_; }

  // Linear blend skinning of `pose` (ForwardKinematics of a posture) into `out`. Allocates only
  // when `out`'s sizes change, so reusing `out` makes the call allocation-free.
  void Skin(const SkeletonPose& pose, SkinMesh* out) const;

 private:
  void Check() const;
  const Skeleton* skeleton_;
  SkinMesh mesh_;
  std::vector<VertexWeights> weights_;
  Posture bind_;
  std::vector<Eigen::Affine3d> inverse_bind_;
  bool explicit_bind_ = false;  // inverse_bind_ given, not from bind_
  SkeletonPose bind_pose_;
  mutable std::vector<Eigen::Matrix<double, 3, 4>> skinning_;  // per segment, per call
  mutable std::vector<char> unchanged_;                        // per segment, per call
};

// A capsule carried by a segment, in that segment's frame (skeleton units).
struct Capsule {
  int segment = 0;
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();
  double radius = 0;
};

// One capsule per bone (a segment to each child joint and end site), radius `radius_fraction` of
// the skeleton's size in the bind posture, times 0.7 + 1.6 sqrt(share of segments at and below
// the bone's segment) (the trunk thicker than the limbs), at most 0.45 of the bone's length.
std::vector<Capsule> BoneCapsules(const Skeleton& skeleton, const Posture& bind, double radius_fraction = 0.035);

// A smooth closed surface around `capsules` in the bind posture (an implicit smooth union of the
// capsules, meshed by marching tetrahedra on a grid of `cells` along the body's longest side),
// weighted to the segments by distance to their capsules, falling off smoothly across joints.
SkinModel GenerateSkin(const Skeleton& skeleton, const Posture& bind, const std::vector<Capsule>& capsules, int cells = 64);

}  // namespace charsim::model
