#include "viewer/render.h"

#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>

#include "model/error.h"
#include "viewer/image.h"
#include "viewer/offscreen.h"
#include "viewer/skin_draw.h"

namespace charsim::viewer {
namespace {

bool ParseInt(const std::string& s, int* out) {
  if (s.empty() || s.size() > 9 || s.find_first_not_of("0123456789") != std::string::npos) return false;
  *out = std::stoi(s);
  return true;
}

bool OnPath(const std::string& program) {
  const char* path = std::getenv("PATH");
  if (!path) return false;
  std::string p(path);
  size_t start = 0;
  while (start <= p.size()) {
    const size_t end = std::min(p.find(':', start), p.size());
    std::error_code ec;
    if (std::filesystem::exists(std::filesystem::path(p.substr(start, end - start)) / program, ec)) return true;
    start = end + 1;
  }
  return false;
}

}  // namespace

void ParseFrameRange(const std::string& text, RenderOptions* o) {
  const size_t colon = text.find(':');
  int a = 0, b = -1;
  const bool ok = colon == std::string::npos ? ParseInt(text, &a) && (b = a + 1, true)
                                             : ParseInt(text.substr(0, colon), &a) &&
                                                   (colon + 1 == text.size() || ParseInt(text.substr(colon + 1), &b));
  if (!ok || (b >= 0 && b <= a)) throw InputError("--frames", 0, "expected A:B with 0 <= A < B (or A: or A), got '" + text + "'");
  o->first = a;
  o->last = b;
}

RenderStats Render(Playback& playback, const RenderOptions& o) {
  if (o.out_dir.empty() && o.video.empty()) throw InputError("render", 0, "expected --out DIR and/or --video FILE");
  if (o.width < 16 || o.height < 16 || o.width > 8192 || o.height > 8192) throw InputError("--width/--height", 0, "expected 16..8192 pixels");
  if (!(o.fps > 0 && o.fps <= 1000)) throw InputError("--fps", 0, "expected a frame rate in (0, 1000]");
  if (!IsCameraName(o.camera)) throw InputError("--camera", 0, "unknown camera '" + o.camera + "': expected follow, front, top or fixed");
  if (!o.video.empty() && !OnPath("ffmpeg")) throw InputError(o.video, 0, "--video needs ffmpeg (Debian package ffmpeg); use --out DIR for PNG frames");
  const int total = static_cast<int>(std::floor(playback.duration() * o.fps + 1e-9)) + 1;
  const int first = std::min(o.first, total);
  const int last = o.last < 0 ? total : std::min(o.last, total);
  if (first >= last) throw InputError("--frames", 0, fmt::format("the range is empty: the clip has {} frames at {:g} fps", total, o.fps));
  if (!o.out_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.out_dir, ec);
    if (ec) throw InputError(o.out_dir, 0, "cannot create the folder: " + ec.message());
  }

  const auto start = std::chrono::steady_clock::now();
  RenderStats stats;
  OffscreenContext gl;
  stats.context = gl.description();
  Scene scene(playback.compiled(), o.width, o.height);
  scene.SetCamera(o.camera, playback);
  mjrContext con;
  mjr_defaultContext(&con);
  mjr_makeContext(scene.model(), &con, mjFONTSCALE_100);
  mjr_setBuffer(mjFB_OFFSCREEN, &con);
  if (con.currentBuffer != mjFB_OFFSCREEN) {
    mjr_freeContext(&con);
    throw std::runtime_error("headless OpenGL: MuJoCo's offscreen buffer is not available");
  }
  const mjrRect viewport = {0, 0, o.width, o.height};
  std::unique_ptr<SkinOverlay> skin;
  if (o.view.skin) skin = std::make_unique<SkinOverlay>(playback);

  FILE* ffmpeg = nullptr;
  std::string video_tmp;
  if (!o.video.empty()) {
    const std::filesystem::path v(o.video);
    video_tmp = (v.parent_path() / (".tmp." + std::to_string(getpid()) + "." + v.filename().string())).string();
    const std::string cmd = fmt::format(
        "ffmpeg -loglevel error -y -f rawvideo -pix_fmt rgb24 -s {}x{} -r {:g} -i - -pix_fmt yuv420p -vf vflip '{}'", o.width,
        o.height, o.fps, video_tmp);
    ffmpeg = popen(cmd.c_str(), "w");
    if (!ffmpeg) throw std::runtime_error("cannot start ffmpeg");
  }
  Image image;
  image.width = o.width;
  image.height = o.height;
  std::vector<uint8_t> raw(3 * static_cast<size_t>(o.width) * o.height);
  std::string labels, values;
  try {
    for (int k = first; k < last; ++k) {
      const double t = k / o.fps;
      const FrameInfo info = scene.Update(playback, t, o.view);
      mjr_render(viewport, scene.scene(), &con);
      if (skin) {
        skin->Update(playback, scene.sim_data(), t);
        skin->Draw(scene.scene(), viewport);
      }
      if (o.overlay) {
        OverlayText(info, 1.0, &labels, &values);
        mjr_overlay(mjFONT_NORMAL, mjGRID_TOPLEFT, viewport, labels.c_str(), values.c_str(), &con);
      }
      mjr_readPixels(raw.data(), nullptr, viewport, &con);  // bottom row first
      if (ffmpeg && std::fwrite(raw.data(), 1, raw.size(), ffmpeg) != raw.size()) throw std::runtime_error("ffmpeg stopped reading frames");
      if (!o.out_dir.empty()) {
        image.rgb.resize(raw.size());
        const size_t row = 3 * static_cast<size_t>(o.width);
        for (int y = 0; y < o.height; ++y) std::copy_n(raw.data() + (o.height - 1 - y) * row, row, image.rgb.data() + y * row);
        WritePng((std::filesystem::path(o.out_dir) / fmt::format("frame_{:06d}.png", k)).string(), image);
      }
      ++stats.frames;
    }
  } catch (...) {
    mjr_freeContext(&con);
    if (ffmpeg) {
      pclose(ffmpeg);
      std::filesystem::remove(video_tmp);
    }
    throw;
  }
  mjr_freeContext(&con);
  if (ffmpeg) {
    const int rc = pclose(ffmpeg);
    if (rc != 0) {
      std::filesystem::remove(video_tmp);
      throw std::runtime_error(fmt::format("ffmpeg failed (status {}) writing {}", rc, o.video));
    }
    std::filesystem::rename(video_tmp, o.video);
  }
  stats.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

}  // namespace charsim::viewer
