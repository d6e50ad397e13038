// charsim view | render
#include <fmt/format.h>

#include <atomic>
#include <iostream>
#include <thread>

#include "app/commands.h"
#include "app/common.h"
#include "control/tracker.h"
#include "model/error.h"
#include "viewer/playback.h"
#include "viewer/render.h"
#include "viewer/window.h"

// Mesa's drivers (llvmpipe, GLX) keep small allocations until exit and are unloaded before
// LeakSanitizer runs, so their stacks cannot even be named in a suppression. In sanitized builds
// the allocations of the rendering commands' own thread are therefore not leak-checked (the rest
// of the suite still is); see `make test-sanitize`.
#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/lsan_interface.h>
#define CHARSIM_LSAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#include <sanitizer/lsan_interface.h>
#define CHARSIM_LSAN 1
#endif
#endif

namespace charsim::app {
namespace {

struct GlLeakCheckPause {
#ifdef CHARSIM_LSAN
  GlLeakCheckPause() { __lsan_disable(); }
  ~GlLeakCheckPause() { __lsan_enable(); }
#endif
};

struct SourceOptions {
  std::string input, sim;
  bool track = false;
  ConfigArgs config;
};

void AddSourceOptions(CLI::App* c, SourceOptions* s) {
  c->add_option("IN", s->input, "The reference motion: BVH or keyframe YAML")->required();
  auto* sim = c->add_option("--sim", s->sim, "A result of charsim track on IN, drawn solid against IN as a ghost");
  auto* track = c->add_flag("--track", s->track, "Run the tracker on IN (with the config) and show what it does");
  sim->excludes(track);
  AddConfigOptions(c, &s->config);
}

struct Source {
  YAML::Node config;
  std::unique_ptr<viewer::Playback> playback;
};

Source LoadSource(const SourceOptions& o) {
  Source s;
  s.config = BuildConfig(o.config, [](const YAML::Node& c, const std::string& src) { (void)control::ReadTrackConfig(c, src); });
  const control::TrackConfig tc = control::ReadTrackConfig(s.config);
  model::Clip clip = LoadClip(o.input, tc.character.unit, tc.character.up, tc.character.translation_scale);
  if (clip.motion.frames.empty()) throw InputError(clip.source, 0, "expected a motion with frames, got none");
  s.playback = std::make_unique<viewer::Playback>(std::move(clip), tc);
  if (!o.sim.empty()) s.playback->LoadSimMotion(LoadClip(o.sim, tc.character.unit, tc.character.up));
  return s;
}

// Stops a live tracker from its frame observer.
struct Cancelled {};

struct RenderArgs {
  SourceOptions source;
  viewer::RenderOptions options;
  std::string frames;
  bool no_ghost = false, no_overlay = false;
};

int RunRender(RenderArgs& a) {
  [[maybe_unused]] const GlLeakCheckPause pause;
  if (!a.frames.empty()) viewer::ParseFrameRange(a.frames, &a.options);
  a.options.view.ghost = !a.no_ghost;
  a.options.overlay = !a.no_overlay;
  Source s = LoadSource(a.source);
  viewer::Playback& pb = *s.playback;
  if (a.source.track) {
    control::TrackHooks hooks;
    hooks.character_source = CharacterSource(a.source.config);
    hooks.on_frame = [&](double t, const mjModel* m, const mjData* d) { pb.AddFrame(viewer::Playback::Capture(t, m, d)); };
    const control::TrackResult r = control::Track(pb.reference(), s.config, hooks);
    pb.Finish(r.report["status"] == "diverged" ? "diverged" : "");
  }
  const viewer::RenderStats st = viewer::Render(pb, a.options);
  std::cout << fmt::format("charsim render: {} frames of {}x{} in {:.2f} s ({:.1f} frames/s) with {}; wrote {}{}{}\n", st.frames,
                           a.options.width, a.options.height, st.wall_s, st.wall_s > 0 ? st.frames / st.wall_s : 0.0, st.context,
                           a.options.out_dir.empty() ? "" : a.options.out_dir + "/frame_*.png",
                           a.options.out_dir.empty() || a.options.video.empty() ? "" : " and ", a.options.video);
  return 0;
}

struct ViewArgs {
  SourceOptions source;
  viewer::WindowOptions options;
};

int RunView(ViewArgs& a) {
  [[maybe_unused]] const GlLeakCheckPause pause;
  if (!viewer::IsCameraName(a.options.camera)) throw InputError("--camera", 0, "unknown camera '" + a.options.camera + "': expected follow, front, top or fixed");
  Source s = LoadSource(a.source);
  viewer::Playback& pb = *s.playback;
  std::atomic<bool> stop{false};
  std::thread worker;
  if (a.source.track) {
    const std::string character_source = CharacterSource(a.source.config);
    worker = std::thread([&pb, &s, &stop, character_source] {
      try {
        control::TrackHooks hooks;
        hooks.character_source = character_source;
        hooks.on_frame = [&](double t, const mjModel* m, const mjData* d) {
          if (stop.load()) throw Cancelled{};
          pb.AddFrame(viewer::Playback::Capture(t, m, d));
        };
        const control::TrackResult r = control::Track(pb.reference(), s.config, hooks);
        pb.Finish(r.report["status"] == "diverged" ? "the simulation diverged" : "");
      } catch (const Cancelled&) {
        pb.Finish("stopped");
      } catch (const std::exception& e) {
        pb.Finish(e.what());
      }
    });
  }
  try {
    viewer::RunWindow(pb, a.options);
  } catch (...) {
    stop = true;
    if (worker.joinable()) worker.join();
    throw;
  }
  stop = true;
  if (worker.joinable()) worker.join();
  return 0;
}

}  // namespace

void AddViewCommands(CLI::App& app, int* exit_code) {
  auto va = std::make_shared<ViewArgs>();
  CLI::App* v = app.add_subcommand("view", std::string("Show a motion, and its simulation beside it, in a window.\nKeys:\n") + viewer::kKeyHelp);
  AddSourceOptions(v, &va->source);
  v->add_option("--camera", va->options.camera, "follow, front, top or fixed")->capture_default_str();
  v->add_option("--width", va->options.width, "Window width")->capture_default_str()->check(CLI::Range(64, 8192));
  v->add_option("--height", va->options.height, "Window height")->capture_default_str()->check(CLI::Range(64, 8192));
  v->add_flag("--skin", va->options.view.skin, "Start with the skin shown (key S)");
  v->add_option("--quit-after", va->options.quit_after, "Close after this many seconds (scripts, smoke tests)")->check(CLI::NonNegativeNumber);
  v->add_option("--screenshot", va->options.screenshot, "Write the last frame shown as a PNG on close");
  v->callback([va, exit_code] { *exit_code = Guard([&] { return RunView(*va); }); });

  auto ra = std::make_shared<RenderArgs>();
  CLI::App* r = app.add_subcommand("render", "Draw the viewer's scene headless (EGL) to PNG frames and/or a video");
  AddSourceOptions(r, &ra->source);
  r->add_option("--out", ra->options.out_dir, "Folder for frame_000000.png, ...");
  r->add_option("--video", ra->options.video, "Video file written by ffmpeg (e.g. out.mp4)");
  r->add_option("--frames", ra->frames, "Output frames A:B (half-open, at --fps), A: or A");
  r->add_option("--width", ra->options.width, "Image width")->capture_default_str();
  r->add_option("--height", ra->options.height, "Image height")->capture_default_str();
  r->add_option("--fps", ra->options.fps, "Output frames per second of clip time")->capture_default_str();
  r->add_option("--camera", ra->options.camera, "follow, front, top or fixed")->capture_default_str();
  r->add_flag("--no-ghost", ra->no_ghost, "Do not draw the reference ghost");
  r->add_flag("--contacts", ra->options.view.contacts, "Draw contact points and forces");
  r->add_flag("--heat", ra->options.view.heat, "Colour bodies by torque / strength (with --track)");
  r->add_flag("--no-overlay", ra->no_overlay, "No text overlay");
  r->add_flag("--skin", ra->options.view.skin, "Draw the one-skin body mesh instead of the capsules");
  r->callback([ra, exit_code] { *exit_code = Guard([&] { return RunRender(*ra); }); });
}

}  // namespace charsim::app
