// The abstract MuJoCo scene (mjv_) of the simulated body, its translucent reference ghost, contact
// markers and the torque heat map. No OpenGL context is needed to build it.
#pragma once

#include <mujoco/mujoco.h>

#include <string>
#include <vector>

#include "sim/compile.h"
#include "viewer/playback.h"

namespace charsim::viewer {

// What is drawn; the keys of `charsim view` toggle these.
struct ViewOptions {
  bool ghost = true;        // G: the reference as a translucent copy
  bool contacts = false;    // C: contact points and forces
  bool heat = false;        // T: colour bodies by torque / strength
  bool follow = true;       // camera tracks the pelvis
  bool skin = false;        // S: the one-skin body mesh instead of the capsules
};

// Colours (RGBA) used by the scene; tests look for them.
inline constexpr float kBodyColour[4] = {0.85f, 0.55f, 0.30f, 1.0f};
inline constexpr float kGhostColour[4] = {0.25f, 0.50f, 1.00f, 0.30f};
inline constexpr float kGroundColour[4] = {0.55f, 0.55f, 0.55f, 1.0f};

// Named camera set-ups: follow (side view tracking the pelvis), front (tracking, from the
// front), top, fixed (a still camera framing the whole clip).
bool IsCameraName(const std::string& name);

class Scene {
 public:
  // Keeps its own copy of the compiled mjModel (display colours, offscreen size).
  Scene(const sim::CompiledModel& compiled, int offscreen_width = 1280, int offscreen_height = 720);
  ~Scene();
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;

  const mjModel* model() const { return model_; }
  mjvScene* scene() { return &scene_; }
  mjvCamera* camera() { return &camera_; }
  mjvOption* option() { return &option_; }
  mjData* sim_data() { return sim_; }
  mjData* ghost_data() { return ghost_; }

  // Camera by name (see IsCameraName); `fixed` frames the root's path over `playback`'s clip.
  void SetCamera(const std::string& name, Playback& playback);
  // Builds the scene for time t of `playback`.
  FrameInfo Update(Playback& playback, double t, const ViewOptions& view);

 private:
  mjModel* model_ = nullptr;
  mjData* sim_ = nullptr;
  mjData* ghost_ = nullptr;
  mjvScene scene_;
  mjvCamera camera_;
  mjvOption option_;
  int root_body_ = 1;
  double body_mass_ = 0;  // kg, for the contact force arrows' scale
  bool tracking_ = false;  // a follow/front/top camera: lookat follows the simulated root
  std::vector<std::vector<int>> body_actuators_;
  std::vector<SimFrame::Contact> contacts_;
  std::vector<float> torque_ratio_;
};

}  // namespace charsim::viewer

namespace charsim::viewer {

// The overlay's two columns (labels, values) for a frame: time, frame, speed, error against the
// ghost, the fall, torque saturation.
void OverlayText(const FrameInfo& info, double speed, std::string* labels, std::string* values);

}  // namespace charsim::viewer
