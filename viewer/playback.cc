#include "viewer/playback.h"

#include <algorithm>
#include <cmath>

#include "model/error.h"

namespace charsim::viewer {

Playback::Playback(model::Clip reference, const control::TrackConfig& config)
    : reference_(std::move(reference)),
      config_(config),
      compiled_(control::CompileForTrack(reference_, config_)),
      scan_sim_(mj_makeData(compiled_.model())),
      scan_ghost_(mj_makeData(compiled_.model())) {}

void Playback::ReferenceQpos(double t, std::vector<double>* q) {
  model::Posture p;
  reference_.Sample(t, &p);
  q->resize(compiled_.model()->nq);
  compiled_.PostureToQpos(p, ref_hint_.empty() ? nullptr : ref_hint_.data(), q->data());
  ref_hint_ = *q;
}

void Playback::LoadSimMotion(const model::Clip& sim) {
  const model::Skeleton& a = reference_.skeleton;
  const model::Skeleton& b = sim.skeleton;
  bool same = a.num_segments() == b.num_segments();
  for (int s = 0; same && s < a.num_segments(); ++s) same = a.segment(model::SegmentIndex(s)).name == b.segment(model::SegmentIndex(s)).name;
  if (!same) throw InputError(sim.source, 0, "its hierarchy differs from the reference " + reference_.source + " (expected a result of charsim track on it)");
  if (sim.motion.frames.empty()) throw InputError(sim.source, 0, "expected a motion with frames, got none");
  std::lock_guard<std::mutex> lock(mutex_);
  const mjModel* m = compiled_.model();
  std::vector<double> hint;
  for (int i = 0; i < sim.motion.num_frames(); ++i) {
    SimFrame f;
    f.time = i * sim.motion.frame_time;
    f.qpos.resize(m->nq);
    compiled_.PostureToQpos(sim.motion.frames[i], hint.empty() ? nullptr : hint.data(), f.qpos.data());
    hint = f.qpos;
    // Contacts from the pose alone (points, no forces).
    mjData* d = scan_sim_.get();
    std::copy(f.qpos.begin(), f.qpos.end(), d->qpos);
    mj_fwdPosition(m, d);
    const int ground = mj_name2id(m, mjOBJ_GEOM, "ground");
    for (int c = 0; c < d->ncon; ++c) {
      if (d->contact[c].geom1 != ground && d->contact[c].geom2 != ground) continue;
      SimFrame::Contact k;
      k.pos = Eigen::Vector3d(d->contact[c].pos).cast<float>();
      f.contacts.push_back(k);
    }
    const double prev = fall_scan_.empty() ? -1 : fall_scan_.back();
    fall_scan_.push_back(prev >= 0 ? prev : (FrameFalls(f, scan_sim_.get(), scan_ghost_.get()) ? f.time : -1));
    frames_.push_back(std::move(f));
  }
  has_sim_ = true;
  finished_ = true;
}

SimFrame Playback::Capture(double t, const mjModel* m, const mjData* d) {
  SimFrame f;
  f.time = t;
  f.qpos.assign(d->qpos, d->qpos + m->nq);
  f.torque_ratio.resize(m->nu);
  for (int a = 0; a < m->nu; ++a) {
    const double s = std::max(std::abs(m->actuator_ctrlrange[2 * a]), std::abs(m->actuator_ctrlrange[2 * a + 1]));
    f.torque_ratio[a] = s > 0 ? static_cast<float>(std::min(1.0, std::abs(d->actuator_force[a]) / s)) : 0.0f;
  }
  const int ground = mj_name2id(m, mjOBJ_GEOM, "ground");
  for (int c = 0; c < d->ncon; ++c) {
    const mjContact& con = d->contact[c];
    if (con.geom1 != ground && con.geom2 != ground) continue;
    mjtNum local[6];
    mj_contactForce(m, d, c, local);
    Eigen::Vector3d w = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k) w += local[k] * Eigen::Vector3d(con.frame + 3 * k);
    if (w.z() < 0) w = -w;  // the force the ground exerts on the body points up
    SimFrame::Contact k;
    k.pos = Eigen::Vector3d(con.pos).cast<float>();
    k.force = w.cast<float>();
    f.contacts.push_back(k);
  }
  f.forces_known = true;
  return f;
}

bool Playback::FrameFalls(const SimFrame& f, mjData* sim, mjData* ghost) const {
  const mjModel* m = compiled_.model();
  std::copy(f.qpos.begin(), f.qpos.end(), sim->qpos);
  compiled_.PlaceHandholds(sim, f.time);
  mj_kinematics(m, sim);
  model::Posture p;
  reference_.Sample(f.time, &p);
  compiled_.PostureToQpos(p, nullptr, ghost->qpos);
  compiled_.PlaceHandholds(ghost, f.time);
  mj_kinematics(m, ghost);
  const Eigen::Vector3d root(sim->qpos), ref_root(ghost->qpos);
  if ((root - ref_root).norm() > config_.fall_root_drift) return true;
  // Geoms touching the ground (or a support) in the simulated frame that the reference holds
  // high above the floor or the support under it.
  for (int g = 0; g < m->ngeom; ++g) {
    if (sim::IsWorldBody(m, m->geom_bodyid[g])) continue;
    if (compiled_.GeomHeightAboveSupport(sim, g) <= 0.005 && compiled_.GeomHeightAboveSupport(ghost, g) > config_.fall_contact_height) return true;
  }
  return false;
}

void Playback::AddFrame(SimFrame frame) {
  std::lock_guard<std::mutex> lock(mutex_);
  const double prev = fall_scan_.empty() ? -1 : fall_scan_.back();
  fall_scan_.push_back(prev >= 0 ? prev : (FrameFalls(frame, scan_sim_.get(), scan_ghost_.get()) ? frame.time : -1));
  frames_.push_back(std::move(frame));
  has_sim_ = true;
}

void Playback::Finish(const std::string& error) {
  std::lock_guard<std::mutex> lock(mutex_);
  finished_ = true;
  error_ = error;
  has_sim_ = true;
}

bool Playback::finished() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return finished_;
}

std::string Playback::error() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return error_;
}

bool Playback::has_sim() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return has_sim_;
}

double Playback::sim_end() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return frames_.empty() ? 0.0 : frames_.back().time;
}

FrameInfo Playback::Pose(double t, mjData* sim, mjData* ghost, std::vector<SimFrame::Contact>* contacts,
                         std::vector<float>* torque_ratio) {
  const mjModel* m = compiled_.model();
  FrameInfo info;
  info.time = t;
  info.num_frames = reference_.motion.num_frames();
  info.frame = std::clamp(static_cast<int>(std::lround(t / frame_time())), 0, std::max(0, info.num_frames - 1));
  std::vector<double> q;
  ReferenceQpos(t, &q);
  std::copy(q.begin(), q.end(), ghost->qpos);
  compiled_.PlaceHandholds(ghost, t);
  compiled_.PlaceHandholds(sim, t);
  mj_kinematics(m, ghost);
  mj_comPos(m, ghost);
  contacts->clear();
  torque_ratio->clear();
  std::lock_guard<std::mutex> lock(mutex_);
  info.has_sim = has_sim_;
  // The last frame at or before t (frames are in time order).
  auto it = std::upper_bound(frames_.begin(), frames_.end(), t + 1e-9, [](double x, const SimFrame& f) { return x < f.time; });
  const bool ready = it != frames_.begin() && (finished_ || t <= frames_.back().time + 1e-9);
  if (!has_sim_ || !ready) {
    std::copy(q.begin(), q.end(), sim->qpos);
    mj_kinematics(m, sim);
    mj_comPos(m, sim);
    return info;
  }
  const size_t i = static_cast<size_t>(it - frames_.begin()) - 1;
  const SimFrame& f = frames_[i];
  info.sim_ready = true;
  std::copy(f.qpos.begin(), f.qpos.end(), sim->qpos);
  mj_kinematics(m, sim);
  mj_comPos(m, sim);
  *contacts = f.contacts;
  *torque_ratio = f.torque_ratio;
  info.torques_known = !f.torque_ratio.empty();
  if (info.torques_known) {
    info.saturated = 0;
    for (float r : f.torque_ratio) info.saturated += r >= 0.999f ? 1 : 0;
  }
  info.fall_time = fall_scan_[i];
  double e = 0;
  int bodies = 0;
  for (int b = 1; b < m->nbody; ++b) {
    if (sim::IsWorldBody(m, b)) continue;  // a handhold
    e += (Eigen::Vector3d(sim->xpos + 3 * b) - Eigen::Vector3d(ghost->xpos + 3 * b)).norm();
    ++bodies;
  }
  info.error_m = bodies > 0 ? e / bodies : 0.0;
  return info;
}

}  // namespace charsim::viewer
