// What the viewer shows at a time t: the reference posture (the ghost) and the simulated body,
// from a result file, from a tracker running live, or the reference alone. No OpenGL here.
#pragma once

#include <mujoco/mujoco.h>

#include <Eigen/Core>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "control/tracker.h"
#include "model/clip.h"
#include "sim/compile.h"

namespace charsim::viewer {

// One recorded frame of the simulated body.
struct SimFrame {
  double time = 0;               // s, on the reference's clock
  std::vector<double> qpos;      // nq
  std::vector<float> torque_ratio;  // nu: |actuator force| / strength; empty when unknown (a file)
  struct Contact {
    Eigen::Vector3f pos = Eigen::Vector3f::Zero();    // world, m
    Eigen::Vector3f force = Eigen::Vector3f::Zero();  // world, N, on the body; zero when unknown
  };
  std::vector<Contact> contacts;
  bool forces_known = false;
};

// Facts about the displayed frame, for the overlay.
struct FrameInfo {
  double time = 0;
  int frame = 0;              // reference frame index
  int num_frames = 0;
  bool has_sim = false;       // a simulated body is shown
  bool sim_ready = false;     // the simulated frame for this time exists (live runs lag)
  double error_m = 0;         // mean body-origin distance, simulated vs reference
  double fall_time = -1;      // s, first fall up to this time; -1: none
  int saturated = -1;         // actuators at their strength limit; -1: unknown
  bool torques_known = false;
};

class Playback {
 public:
  // `reference` alone plays kinematically; add sim frames with LoadSimMotion or AddFrame.
  Playback(model::Clip reference, const control::TrackConfig& config);

  const sim::CompiledModel& compiled() const { return compiled_; }
  const model::Clip& reference() const { return reference_; }
  const control::TrackConfig& config() const { return config_; }
  double duration() const { return reference_.duration(); }
  double frame_time() const { return reference_.motion.frame_time; }

  // A result file on the reference's hierarchy (charsim track's BVH). Throws InputError when its
  // hierarchy differs from the reference's.
  void LoadSimMotion(const model::Clip& sim);
  // Appends a frame from a tracker (thread-safe; frames arrive in time order).
  void AddFrame(SimFrame frame);
  // A frame from the tracker's own state (what control::Track's observer sees).
  static SimFrame Capture(double t, const mjModel* m, const mjData* d);
  // The tracker ended (thread-safe); `error` is empty unless it failed.
  void Finish(const std::string& error = "");
  bool finished() const;
  std::string error() const;
  bool has_sim() const;
  // The latest simulated time available (thread-safe).
  double sim_end() const;

  // Puts the reference at time t into `ghost` and the simulated body into `sim` (both get
  // mj_kinematics); without a simulated body `sim` gets the reference. Contacts of the shown
  // frame go to `contacts`, torque ratios to `torque_ratio` (empty when unknown).
  FrameInfo Pose(double t, mjData* sim, mjData* ghost, std::vector<SimFrame::Contact>* contacts,
                 std::vector<float>* torque_ratio);

 private:
  // Fall test as the tracker's: root drift from the reference, or a body touching the ground
  // that the reference holds above fall.contact_height.
  bool FrameFalls(const SimFrame& f, mjData* sim, mjData* ghost) const;
  void ReferenceQpos(double t, std::vector<double>* q);

  model::Clip reference_;
  control::TrackConfig config_;
  sim::CompiledModel compiled_;
  mutable std::mutex mutex_;
  std::vector<SimFrame> frames_;
  std::vector<double> fall_scan_;  // per frame: first fall time up to it (-1 none)
  bool has_sim_ = false, finished_ = false;
  std::string error_;
  std::vector<double> ref_hint_;
  sim::MjDataPtr scan_sim_, scan_ghost_;
};

}  // namespace charsim::viewer
