#include "viewer/skin_draw.h"

#include <GL/gl.h>

#include <Eigen/Geometry>

#include "model/keyframe_io.h"
#include "viewer/scene.h"

namespace charsim::viewer {

namespace {

// The file's own skinned mesh when the reference carries one (.glb, .fbx, ...), else a generated body.
model::SkinModel MakeSkin(const Playback& playback) {
  const model::Skeleton& sk = playback.compiled().skeleton();
  if (auto skin = model::ReadSkinFile(playback.reference().source, sk)) return std::move(*skin);
  const model::Posture bind = model::Posture::Rest(sk.num_joints());
  return model::GenerateSkin(sk, bind, model::BoneCapsules(sk, bind), 48);
}

}  // namespace

SkinOverlay::SkinOverlay(const Playback& playback) : skin_(MakeSkin(playback)) {}

void SkinOverlay::Update(const Playback& playback, const mjData* sim, double t) {
  const sim::CompiledModel& c = playback.compiled();
  playback.reference().Sample(t, &reference_);
  c.QposToPosture(sim->qpos, reference_, &posture_);
  model::ForwardKinematics(c.skeleton(), posture_, &pose_);
  skin_.Skin(pose_, &skinned_);
  const size_t n = skinned_.positions.size();
  world_.positions.resize(n);
  world_.normals.resize(n);
  world_.triangles = skinned_.triangles;
  for (size_t v = 0; v < n; ++v) {
    world_.positions[v] = c.ToWorld(skinned_.positions[v].cast<double>()).cast<float>();
    world_.normals[v] = (c.R_WF() * skinned_.normals[v].cast<double>()).cast<float>();
  }
}

void SkinOverlay::Draw(const mjvScene* scene, const mjrRect& viewport) const {
  if (viewport.width <= 0 || viewport.height <= 0) return;
  const mjvGLCamera& cam = scene->camera[0];
  const double aspect = static_cast<double>(viewport.width) / viewport.height;
  const double half_width = 0.5 * aspect * (cam.frustum_top - cam.frustum_bottom);
  glViewport(viewport.left, viewport.bottom, viewport.width, viewport.height);
  glMatrixMode(GL_PROJECTION);
  glPushMatrix();
  glLoadIdentity();
  glFrustum(cam.frustum_center - half_width, cam.frustum_center + half_width, cam.frustum_bottom, cam.frustum_top, cam.frustum_near,
            cam.frustum_far);
  // The camera frame: forward, up, and right = forward x up, as a look-at matrix.
  const Eigen::Vector3d f = Eigen::Vector3d(cam.forward[0], cam.forward[1], cam.forward[2]).normalized();
  const Eigen::Vector3d u0(cam.up[0], cam.up[1], cam.up[2]);
  const Eigen::Vector3d r = f.cross(u0).normalized();
  const Eigen::Vector3d u = r.cross(f);
  const Eigen::Vector3d p(cam.pos[0], cam.pos[1], cam.pos[2]);
  const double view[16] = {r.x(), u.x(), -f.x(), 0, r.y(), u.y(), -f.y(), 0, r.z(), u.z(), -f.z(), 0, -r.dot(p), -u.dot(p), f.dot(p), 1};
  glMatrixMode(GL_MODELVIEW);
  glPushMatrix();
  glLoadMatrixd(view);
  glPushAttrib(GL_ALL_ATTRIB_BITS);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LEQUAL);
  glDisable(GL_TEXTURE_2D);
  glDisable(GL_BLEND);
  glEnable(GL_LIGHTING);
  glEnable(GL_LIGHT0);
  glEnable(GL_NORMALIZE);
  glEnable(GL_COLOR_MATERIAL);
  glColorMaterial(GL_FRONT_AND_BACK, GL_AMBIENT_AND_DIFFUSE);
  // A head light: in eye coordinates at the camera.
  const float light_pos[4] = {0, 0, 0, 1}, ambient[4] = {0.35f, 0.35f, 0.35f, 1}, diffuse[4] = {0.7f, 0.7f, 0.7f, 1};
  glPushMatrix();
  glLoadIdentity();
  glLightfv(GL_LIGHT0, GL_POSITION, light_pos);
  glPopMatrix();
  glLightfv(GL_LIGHT0, GL_AMBIENT, ambient);
  glLightfv(GL_LIGHT0, GL_DIFFUSE, diffuse);
  glColor4f(kBodyColour[0], kBodyColour[1], kBodyColour[2], 1.0f);
  glBegin(GL_TRIANGLES);
  for (const auto& t : world_.triangles) {
    for (uint32_t v : t) {
      glNormal3fv(world_.normals[v].data());
      glVertex3fv(world_.positions[v].data());
    }
  }
  glEnd();
  glPopAttrib();
  glMatrixMode(GL_MODELVIEW);
  glPopMatrix();
  glMatrixMode(GL_PROJECTION);
  glPopMatrix();
  glMatrixMode(GL_MODELVIEW);
}

}  // namespace charsim::viewer
