// The one-skin model drawn over MuJoCo's scene: the generated body mesh, skinned to the simulated
// posture each frame and drawn with OpenGL into the buffer mjr_render just drew into (its depth
// buffer included), with the scene's camera. Needs a current GL context for Draw only.
#pragma once

#include <mujoco/mujoco.h>

#include "model/skin.h"
#include "viewer/playback.h"

namespace charsim::viewer {

class SkinOverlay {
 public:
  explicit SkinOverlay(const Playback& playback);
  // Skins the mesh to the simulated body in `sim` (qpos) at reference time t; world coordinates.
  void Update(const Playback& playback, const mjData* sim, double t);
  // Draws the current mesh with the scene's camera into `viewport`.
  void Draw(const mjvScene* scene, const mjrRect& viewport) const;
  const model::SkinMesh& mesh() const { return world_; }

 private:
  model::SkinModel skin_;
  model::Posture posture_, reference_;
  model::SkeletonPose pose_;
  model::SkinMesh skinned_, world_;
};

}  // namespace charsim::viewer
