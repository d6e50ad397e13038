#include "viewer/scene.h"

#include <algorithm>
#include <cmath>

namespace charsim::viewer {

bool IsCameraName(const std::string& name) { return name == "follow" || name == "front" || name == "top" || name == "fixed"; }

Scene::Scene(const sim::CompiledModel& compiled, int offscreen_width, int offscreen_height) {
  model_ = mj_copyModel(nullptr, compiled.model());
  model_->vis.global.offwidth = offscreen_width;
  model_->vis.global.offheight = offscreen_height;
  model_->vis.quality.shadowsize = 2048;
  for (int k = 0; k < 3; ++k) {
    model_->vis.headlight.ambient[k] = 0.35f;
    model_->vis.headlight.diffuse[k] = 0.55f;
  }
  const int ground = mj_name2id(model_, mjOBJ_GEOM, "ground");
  for (int g = 0; g < model_->ngeom; ++g) {
    const float* c = g == ground ? kGroundColour : kBodyColour;
    std::copy(c, c + 4, model_->geom_rgba + 4 * g);
    model_->geom_matid[g] = -1;
  }
  sim_ = mj_makeData(model_);
  ghost_ = mj_makeData(model_);
  mjv_defaultScene(&scene_);
  mjv_makeScene(model_, &scene_, 4 * model_->ngeom + 1000);
  mjv_defaultCamera(&camera_);
  mjv_defaultOption(&option_);
  // The simulated root's body: the child of the world that carries the free joint.
  for (int b = 1; b < model_->nbody; ++b) {
    if (model_->body_parentid[b] == 0 && model_->body_jntnum[b] > 0) {
      root_body_ = b;
      break;
    }
  }
  for (int b = 1; b < model_->nbody; ++b) body_mass_ += sim::IsWorldBody(model_, b) ? 0.0 : model_->body_mass[b];
  body_actuators_.resize(model_->nbody);
  for (int a = 0; a < model_->nu; ++a) {
    if (model_->actuator_trntype[a] != mjTRN_JOINT) continue;
    const int jnt = model_->actuator_trnid[2 * a];
    body_actuators_[model_->jnt_bodyid[jnt]].push_back(a);
  }
}

Scene::~Scene() {
  mjv_freeScene(&scene_);
  mj_deleteData(ghost_);
  mj_deleteData(sim_);
  mj_deleteModel(model_);
}

void Scene::SetCamera(const std::string& name, Playback& playback) {
  mjv_defaultCamera(&camera_);
  camera_.distance = 3.2;
  camera_.elevation = -12;
  camera_.type = mjCAMERA_FREE;
  tracking_ = name == "follow" || name == "front" || name == "top";
  if (tracking_) {
    camera_.azimuth = name == "front" ? 0 : 90;
    if (name == "top") {
      camera_.elevation = -80;
      camera_.distance = 6.0;
    }
    return;
  }
  // fixed: a still camera looking at the middle of the root's path, far enough to see all of it.
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = -lo;
  std::vector<SimFrame::Contact> c;
  std::vector<float> r;
  const int n = 50;
  for (int k = 0; k <= n; ++k) {
    playback.Pose(playback.duration() * k / n, sim_, ghost_, &c, &r);
    const Eigen::Vector3d p(ghost_->xpos + 3 * root_body_);
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Eigen::Vector3d mid = 0.5 * (lo + hi);
  for (int k = 0; k < 3; ++k) camera_.lookat[k] = mid[k];
  camera_.azimuth = 90;
  camera_.distance = std::max(4.0, 1.2 * (hi - lo).head<2>().norm() + 2.0);
}

FrameInfo Scene::Update(Playback& playback, double t, const ViewOptions& view) {
  FrameInfo info = playback.Pose(t, sim_, ghost_, &contacts_, &torque_ratio_);
  // Following: the camera keeps its angles and distance and looks at the simulated root.
  if (tracking_ && view.follow) {
    for (int k = 0; k < 3; ++k) camera_.lookat[k] = sim_->xpos[3 * root_body_ + k];
  }
  mjv_updateScene(model_, sim_, &option_, nullptr, &camera_, mjCAT_ALL, &scene_);
  // With the skin shown, the simulated body's own geoms leave the scene (the ground stays).
  if (view.skin) {
    int kept = 0;
    for (int i = 0; i < scene_.ngeom; ++i) {
      const mjvGeom& g = scene_.geoms[i];
      if (g.objtype == mjOBJ_GEOM && model_->geom_bodyid[g.objid] > 0) continue;
      scene_.geoms[kept++] = g;
    }
    scene_.ngeom = kept;
  }
  const int nsolid = scene_.ngeom;
  // Torque heat map: green (idle) through yellow to red (at strength) on each body's own joints.
  if (view.heat && !torque_ratio_.empty()) {
    for (int i = 0; i < nsolid; ++i) {
      mjvGeom& g = scene_.geoms[i];
      if (g.objtype != mjOBJ_GEOM) continue;
      const int body = model_->geom_bodyid[g.objid];
      if (body <= 0) continue;
      float r = 0;
      for (int a : body_actuators_[body]) r = std::max(r, torque_ratio_[a]);
      g.rgba[0] = std::min(1.0f, 2.0f * r);
      g.rgba[1] = std::min(1.0f, 2.0f * (1.0f - r));
      g.rgba[2] = 0.1f;
    }
  }
  // The ghost: the reference's bodies, translucent, no contacts or mass (a second mjData posed by
  // kinematics only).
  if (view.ghost && info.has_sim) {
    mjv_addGeoms(model_, ghost_, &option_, nullptr, mjCAT_DYNAMIC, &scene_);
    for (int i = nsolid; i < scene_.ngeom; ++i) {
      std::copy(kGhostColour, kGhostColour + 4, scene_.geoms[i].rgba);
      scene_.geoms[i].transparent = 1;
      scene_.geoms[i].segid = -1;
    }
  }
  if (view.contacts) {
    const double weight = 9.81 * std::max(1.0, body_mass_);
    for (const SimFrame::Contact& c : contacts_) {
      if (scene_.ngeom >= scene_.maxgeom - 1) break;
      const mjtNum size[3] = {0.025, 0.025, 0.025};
      const mjtNum pos[3] = {c.pos.x(), c.pos.y(), c.pos.z()};
      const float red[4] = {0.9f, 0.1f, 0.1f, 1.0f};
      mjv_initGeom(&scene_.geoms[scene_.ngeom], mjGEOM_SPHERE, size, pos, nullptr, red);
      scene_.geoms[scene_.ngeom].category = mjCAT_DECOR;
      ++scene_.ngeom;
      if (c.force.norm() > 1e-6) {
        // Arrow length: 1 m per body weight.
        const Eigen::Vector3d tip = c.pos.cast<double>() + c.force.cast<double>() / weight;
        const float yellow[4] = {1.0f, 0.85f, 0.1f, 1.0f};
        mjvGeom& g = scene_.geoms[scene_.ngeom];
        mjv_initGeom(&g, mjGEOM_ARROW, size, pos, nullptr, yellow);
        mjv_makeConnector(&g, mjGEOM_ARROW, 0.015, pos[0], pos[1], pos[2], tip.x(), tip.y(), tip.z());
        g.category = mjCAT_DECOR;
        ++scene_.ngeom;
      }
    }
  }
  return info;
}

}  // namespace charsim::viewer

#include <fmt/format.h>

namespace charsim::viewer {

void OverlayText(const FrameInfo& info, double speed, std::string* labels, std::string* values) {
  *labels = "Time\nFrame\nSpeed";
  *values = fmt::format("{:.3f} s\n{} / {}\n{:g}x", info.time, info.frame, info.num_frames, speed);
  if (!info.has_sim) return;
  *labels += "\nError\nFell\nSaturated";
  if (!info.sim_ready) {
    *values += "\n(simulating...)\n\n";
  } else {
    *values += fmt::format("\n{:.3f} m", info.error_m);
    *values += info.fall_time >= 0 ? fmt::format("\nyes, at {:.2f} s", info.fall_time) : std::string("\nno");
    *values += info.saturated >= 0 ? fmt::format("\n{} actuators", info.saturated) : std::string("\nunknown (file)");
  }
}

}  // namespace charsim::viewer
