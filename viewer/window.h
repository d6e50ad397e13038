// `charsim view`: an interactive GLFW window on the viewer's scene.
#pragma once

#include <string>

#include "viewer/playback.h"
#include "viewer/scene.h"

namespace charsim::viewer {

struct WindowOptions {
  int width = 1280, height = 720;
  std::string camera = "follow";
  ViewOptions view;
  bool loop = true;
  double speed = 1.0;
  double quit_after = 0;    // s of wall time, then close (0: run until closed); for scripts
  std::string screenshot;   // PNG of the last frame shown, written on close
};

// The key help shown by H (and by `charsim view --help`).
extern const char* const kKeyHelp;

// Opens a window and plays `playback` until the window is closed. Throws std::runtime_error with a
// hint towards `charsim render` when there is no display.
void RunWindow(Playback& playback, const WindowOptions& options);

}  // namespace charsim::viewer
