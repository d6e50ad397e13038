// `charsim render`: the viewer's scene drawn offscreen to PNG frames or a video, with no display.
#pragma once

#include <string>

#include "viewer/playback.h"
#include "viewer/scene.h"

namespace charsim::viewer {

struct RenderOptions {
  std::string out_dir;     // PNG frames DIR/frame_000000.png, ...; empty: none
  std::string video;       // a video file through ffmpeg; empty: none
  int width = 640, height = 360;
  double fps = 30;         // output frames per second of clip time
  int first = 0, last = -1;  // output frames [first, last); last -1: to the end
  std::string camera = "follow";
  ViewOptions view;
  bool overlay = true;
};

struct RenderStats {
  int frames = 0;
  double wall_s = 0;
  std::string context;  // the OpenGL context used
};

// Parses "A:B", "A:" or "A" into options.first/last. Throws InputError.
void ParseFrameRange(const std::string& text, RenderOptions* options);

// Renders. Throws InputError for bad options, std::runtime_error when no GL context can be made
// or ffmpeg fails.
RenderStats Render(Playback& playback, const RenderOptions& options);

}  // namespace charsim::viewer
