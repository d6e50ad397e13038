#include "viewer/window.h"

#include <GLFW/glfw3.h>
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <stdexcept>

#include "viewer/image.h"
#include "viewer/skin_draw.h"

namespace charsim::viewer {

const char* const kKeyHelp =
    "space   pause / play\n"
    "left    one frame back (paused)\n"
    "right   one frame on (paused)\n"
    "+ / -   playback speed x2 / /2\n"
    "R       restart\n"
    "G       ghost (reference) on/off\n"
    "C       contact points and forces\n"
    "T       colour joints by torque / strength\n"
    "L       loop on/off\n"
    "F       camera follows the pelvis on/off\n"
    "S       the skin (one-skin body mesh) instead of the capsules\n"
    "H       this help\n"
    "mouse   left: orbit, right: pan, scroll / middle: zoom\n"
    "Esc     close";

namespace {

struct State {
  Playback* playback = nullptr;
  Scene* scene = nullptr;
  WindowOptions options;
  double t = 0;
  bool paused = false, help = false;
  bool button_left = false, button_right = false, button_middle = false;
  double last_x = 0, last_y = 0;
};

State* Get(GLFWwindow* w) { return static_cast<State*>(glfwGetWindowUserPointer(w)); }

void OnKey(GLFWwindow* w, int key, int, int action, int mods) {
  if (action == GLFW_RELEASE) return;
  State& s = *Get(w);
  const double ft = s.playback->frame_time();
  switch (key) {
    case GLFW_KEY_ESCAPE: glfwSetWindowShouldClose(w, GLFW_TRUE); break;
    case GLFW_KEY_SPACE: s.paused = !s.paused; break;
    case GLFW_KEY_RIGHT: s.paused = true; s.t = std::min(s.playback->duration(), s.t + ft); break;
    case GLFW_KEY_LEFT: s.paused = true; s.t = std::max(0.0, s.t - ft); break;
    case GLFW_KEY_KP_ADD: s.options.speed = std::min(16.0, s.options.speed * 2); break;
    case GLFW_KEY_EQUAL: if (mods & GLFW_MOD_SHIFT) s.options.speed = std::min(16.0, s.options.speed * 2); break;
    case GLFW_KEY_MINUS:
    case GLFW_KEY_KP_SUBTRACT: s.options.speed = std::max(1.0 / 16, s.options.speed / 2); break;
    case GLFW_KEY_R: s.t = 0; break;
    case GLFW_KEY_G: s.options.view.ghost = !s.options.view.ghost; break;
    case GLFW_KEY_C: s.options.view.contacts = !s.options.view.contacts; break;
    case GLFW_KEY_T: s.options.view.heat = !s.options.view.heat; break;
    case GLFW_KEY_L: s.options.loop = !s.options.loop; break;
    case GLFW_KEY_F: s.options.view.follow = !s.options.view.follow; break;
    case GLFW_KEY_H: s.help = !s.help; break;
    case GLFW_KEY_S: s.options.view.skin = !s.options.view.skin; break;
    default: break;
  }
}

void OnButton(GLFWwindow* w, int, int, int) {
  State& s = *Get(w);
  s.button_left = glfwGetMouseButton(w, GLFW_MOUSE_BUTTON_LEFT) == GLFW_PRESS;
  s.button_right = glfwGetMouseButton(w, GLFW_MOUSE_BUTTON_RIGHT) == GLFW_PRESS;
  s.button_middle = glfwGetMouseButton(w, GLFW_MOUSE_BUTTON_MIDDLE) == GLFW_PRESS;
  glfwGetCursorPos(w, &s.last_x, &s.last_y);
}

void OnMove(GLFWwindow* w, double x, double y) {
  State& s = *Get(w);
  if (!s.button_left && !s.button_right && !s.button_middle) return;
  const double dx = x - s.last_x, dy = y - s.last_y;
  s.last_x = x;
  s.last_y = y;
  int width = 1, height = 1;
  glfwGetWindowSize(w, &width, &height);  // mouse moves are in window (not framebuffer) units
  const bool shift = glfwGetKey(w, GLFW_KEY_LEFT_SHIFT) == GLFW_PRESS || glfwGetKey(w, GLFW_KEY_RIGHT_SHIFT) == GLFW_PRESS;
  int action = mjMOUSE_ZOOM;
  if (s.button_right) action = shift ? mjMOUSE_MOVE_H : mjMOUSE_MOVE_V;
  else if (s.button_left) action = shift ? mjMOUSE_ROTATE_H : mjMOUSE_ROTATE_V;
  mjv_moveCamera(s.scene->model(), action, dx / height, dy / height, s.scene->scene(), s.scene->camera());
}

void OnScroll(GLFWwindow* w, double, double dy) {
  State& s = *Get(w);
  mjv_moveCamera(s.scene->model(), mjMOUSE_ZOOM, 0, -0.05 * dy, s.scene->scene(), s.scene->camera());
}

}  // namespace

void RunWindow(Playback& playback, const WindowOptions& options) {
  const char* display = std::getenv("DISPLAY");
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  if ((!display || !*display) && (!wayland || !*wayland)) {
    throw std::runtime_error("charsim view needs a display (DISPLAY is not set); for headless output use "
                             "`charsim render IN --out DIR`");
  }
  if (!glfwInit()) {
    const char* what = nullptr;
    glfwGetError(&what);
    throw std::runtime_error(fmt::format("cannot open a window ({}); for headless output use `charsim render IN --out DIR`",
                                         what ? what : "glfwInit failed"));
  }
  glfwWindowHint(GLFW_SAMPLES, 4);
  glfwWindowHint(GLFW_SCALE_TO_MONITOR, GLFW_TRUE);
  GLFWwindow* window = glfwCreateWindow(options.width, options.height, "charsim view", nullptr, nullptr);
  if (!window) {
    glfwTerminate();
    throw std::runtime_error("cannot create an OpenGL window; for headless output use `charsim render IN --out DIR`");
  }
  glfwMakeContextCurrent(window);
  glfwSwapInterval(1);
  Scene scene(playback.compiled());
  scene.SetCamera(options.camera, playback);
  mjrContext con;
  mjr_defaultContext(&con);
  mjr_makeContext(scene.model(), &con, mjFONTSCALE_150);
  State s;
  s.playback = &playback;
  s.scene = &scene;
  s.options = options;
  glfwSetWindowUserPointer(window, &s);
  glfwSetKeyCallback(window, OnKey);
  glfwSetMouseButtonCallback(window, OnButton);
  glfwSetCursorPosCallback(window, OnMove);
  glfwSetScrollCallback(window, OnScroll);
  const auto opened = std::chrono::steady_clock::now();
  auto last = opened;
  std::unique_ptr<SkinOverlay> skin;
  Image shot;
  std::string labels, values;
  while (!glfwWindowShouldClose(window)) {
    const auto now = std::chrono::steady_clock::now();
    const double wall_dt = std::chrono::duration<double>(now - last).count();
    last = now;
    if (!s.paused) {
      s.t += wall_dt * s.options.speed;
      // A live run lags: wait for the tracker rather than run ahead of it.
      if (playback.has_sim() && !playback.finished()) s.t = std::min(s.t, playback.sim_end());
      if (s.t > playback.duration()) s.t = s.options.loop ? 0.0 : playback.duration();
    }
    const FrameInfo info = scene.Update(playback, s.t, s.options.view);
    mjrRect viewport = {0, 0, 0, 0};
    glfwGetFramebufferSize(window, &viewport.width, &viewport.height);  // HiDPI: pixels, not window units
    mjr_render(viewport, scene.scene(), &con);
    if (s.options.view.skin) {
      if (!skin) skin = std::make_unique<SkinOverlay>(playback);
      skin->Update(playback, scene.sim_data(), s.t);
      skin->Draw(scene.scene(), viewport);
    }
    OverlayText(info, s.options.speed, &labels, &values);
    if (s.paused) labels += "\n(paused)";
    if (!playback.error().empty()) {
      values += '\n';  // (not "\n" + error: GCC 12 warns of a false -Wrestrict overlap there)
      values += playback.error();
    }
    mjr_overlay(mjFONT_NORMAL, mjGRID_TOPLEFT, viewport, labels.c_str(), values.c_str(), &con);
    if (s.help) mjr_overlay(mjFONT_NORMAL, mjGRID_TOPRIGHT, viewport, kKeyHelp, nullptr, &con);
    else mjr_overlay(mjFONT_NORMAL, mjGRID_BOTTOMRIGHT, viewport, "H: help", nullptr, &con);
    if (!options.screenshot.empty()) {
      shot.width = viewport.width;
      shot.height = viewport.height;
      std::vector<uint8_t> raw(3 * static_cast<size_t>(viewport.width) * viewport.height);
      mjr_readPixels(raw.data(), nullptr, viewport, &con);
      shot.rgb.resize(raw.size());
      const size_t row = 3 * static_cast<size_t>(viewport.width);
      for (int y = 0; y < viewport.height; ++y) std::copy_n(raw.data() + (viewport.height - 1 - y) * row, row, shot.rgb.data() + y * row);
    }
    glfwSwapBuffers(window);
    glfwPollEvents();
    if (options.quit_after > 0 && std::chrono::duration<double>(std::chrono::steady_clock::now() - opened).count() >= options.quit_after) {
      glfwSetWindowShouldClose(window, GLFW_TRUE);
    }
  }
  if (!options.screenshot.empty() && shot.width > 0) WritePng(options.screenshot, shot);
  mjr_freeContext(&con);
  glfwDestroyWindow(window);
  glfwTerminate();
}

}  // namespace charsim::viewer
