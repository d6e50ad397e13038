// charsim compile | track
#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <iostream>

#include "app/commands.h"
#include "app/common.h"
#include "app/experiment.h"
#include "control/tracker.h"
#include "model/bvh.h"
#include "model/config.h"
#include "model/error.h"
#include "model/file_util.h"
#include "sim/compile.h"

namespace charsim::app {
namespace {

constexpr const char* kDefaultMotion = "configs/motions/walk.yaml";

struct CompileOptions {
  std::string input, output;
  bool summary = false;
  ConfigArgs config;
};

// Checks the config after each stage of BuildConfig, naming that stage's file in errors.
void ValidateTrackConfig(const YAML::Node& config, const std::string& source) {
  try {
    (void)control::ReadTrackConfig(config, source);
  } catch (const InputError& e) {
    if (source.rfind("--set", 0) != 0) throw;
    throw InputError(e.file(), 0, e.message());  // a one-line --set value has no line worth naming
  }
}

int RunCompile(const CompileOptions& o) {
  const YAML::Node config = BuildConfig(o.config, ValidateTrackConfig);
  control::TrackConfig tc = control::ReadTrackConfig(config);
  tc.character.source = CharacterSource(o.config);
  const model::Clip clip = LoadClip(o.input, tc.character.unit, tc.character.up, tc.character.translation_scale);
  // The model track simulates (for a clip on a treadmill: in the belt's frame, see sim/belt.h).
  const control::TrackModel prepared = control::PrepareTrack(clip, tc);
  const sim::CompiledModel& compiled = prepared.compiled;
  if (!o.output.empty()) {
    if (SameFile(o.input, o.output)) throw InputError(o.output, 0, "refusing to overwrite the input file");
    WriteFileAtomically(o.output, [&](std::ostream& out) { out << compiled.mjcf(); });
  }
  if (o.summary || o.output.empty()) {
    std::cout << sim::Summary(compiled);
    if (prepared.belt.found()) {
      std::cout << fmt::format("treadmill: the belt moves for {:.2f} s at {:.2f} m/s on average; the model is compiled for the clip in the belt's frame\n",
                               prepared.belt.moving_s, prepared.belt.speed_m_s);
    }
  }
  return 0;
}

struct TrackOptions {
  std::string input;
  std::string output = "out.bvh";
  std::string report = "report.json";
  std::string frames_csv;
  int threads = 0;
  bool quiet = false;
  bool stop_on_fall = false;
  bool keep_partial = false;
  ConfigArgs config;
};

int RunTrack(const TrackOptions& o) {
  const std::string input = o.input.empty() ? kDefaultMotion : o.input;
  YAML::Node config = BuildConfig(o.config, ValidateTrackConfig);
  if (o.stop_on_fall) config["output"]["stop_on_fall"] = true;
  const control::TrackConfig tc = control::ReadTrackConfig(config);
  const model::Clip clip = LoadClip(input, tc.character.unit, tc.character.up, tc.character.translation_scale);
  for (const std::string& out : {o.output, o.report, o.frames_csv}) {
    if (!out.empty() && SameFile(input, out)) throw InputError(out, 0, "refusing to overwrite the input file");
  }
  const bool show_progress = !o.quiet && isatty(fileno(stderr));
  const auto start = std::chrono::steady_clock::now();
  control::Progress progress = [&](double t, double total) {
    if (!show_progress) return;
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (wall < 1.0 && t < total) return;
    std::cerr << fmt::format("\rtracking {:6.2f}/{:.2f} s  ({:.2f}x real time)", t, total, wall > 0 ? t / wall : 0.0) << (t >= total ? "\n" : "") << std::flush;
  };
  control::TrackHooks hooks;
  hooks.progress = progress;
  hooks.status = [&](const std::string& line) {
    if (show_progress) std::cerr << "\r" << line << "    " << std::flush;
  };
  hooks.character_source = CharacterSource(o.config);
  hooks.threads = o.threads;
  control::TrackResult result = control::Track(clip, config, hooks);
  if (show_progress && tc.tracker == control::TrackerKind::kSampling) std::cerr << "\n";
  model::BvhWriteOptions wo;
  wo.translation_scale = clip.units.translation_scale;
  if (!clip.raw_channels.empty()) {
    wo.hint_channels = &clip.raw_channels;
    wo.hint_frame_time = clip.motion.frame_time;
  }
  const bool diverged = result.report["status"] == "diverged";
  const bool write_bvh = !diverged || (o.keep_partial && result.motion.num_frames() > 0);
  if (write_bvh) model::WriteBvhFile(o.output, clip.skeleton, clip.layout, result.motion, wo);
  result.report["output"] = write_bvh ? nlohmann::ordered_json(o.output) : nlohmann::ordered_json(nullptr);
  WriteFileAtomically(o.report, [&](std::ostream& out) { out << result.report.dump(2) << "\n"; });
  if (!o.frames_csv.empty()) {
    WriteFileAtomically(o.frames_csv, [&](std::ostream& out) {
      out << "frame,time_s,mpjpe_m,mpjpe_local_m,root_error_m,contacts,fallen\n";
      for (size_t f = 0; f < result.frame_metrics.size(); ++f) {
        const auto& v = result.frame_metrics[f];
        out << fmt::format("{},{:.6f},{:.6f},{:.6f},{:.6f},{},{}\n", f, v[0], v[1], v[2], v[3], static_cast<int>(v[4]), static_cast<int>(v[5]));
      }
    });
  }
  const auto& r = result.report;
  for (const auto& w : r["reference_warnings"]) std::cerr << "charsim: warning: " << input << ": " << w.get<std::string>() << "\n";
  if (!o.quiet) {
    std::cout << fmt::format(
        "charsim track: {} ({:.2f} s, {} frames) with {} at {} kg. {}{} mpjpe {:.3f} m (local {:.3f} m), root error {:.3f} m, "
        "max torque ratio {:.2f}, assist impulse {:.1f} N·s, foot skate {:.3f} m/s. {} steps in {:.2f} s wall ({:.2f}x real time). "
        "Wrote {} and {}.\n",
        input, r["duration_s"].get<double>(), r["frames"].get<int>(), r["tracker"].get<std::string>(), tc.character.mass,
        diverged ? fmt::format("The simulation DIVERGED at {:.3f} s{}.", r["diverged_time_s"].get<double>(),
                               write_bvh ? "; the frames before it were written (--keep-partial)" : "; no BVH was written")
        : r["success"].get<bool>() ? std::string("Tracked the whole clip without a fall;") : std::string(""),
        r["fell"].get<bool>() ? fmt::format("Fell at {:.2f} s;", r["fall_time_s"].get<double>()) : "", r["mpjpe_m"].get<double>(),
        r["mpjpe_local_m"].get<double>(), r["root_pos_error_m"].get<double>(), r["max_torque_ratio"].get<double>(),
        r["assist_impulse_Ns"].get<double>(), r["foot_skate_m"].get<double>(), r["sim_steps"].get<long>(), r["wall_s"].get<double>(),
        r["realtime_factor"].get<double>(), write_bvh ? o.output : std::string("no BVH"), o.report);
  }
  return diverged ? 1 : 0;
}

}  // namespace

void AddSimCommands(CLI::App& app, int* exit_code) {
  auto comp = std::make_shared<CompileOptions>();
  CLI::App* c = app.add_subcommand("compile", "Compile a motion file's skeleton into a MuJoCo MJCF model");
  c->add_option("IN", comp->input, "BVH or keyframe YAML")->required();
  c->add_option("-o,--output", comp->output, "MJCF file to write");
  c->add_flag("--summary", comp->summary, "Print segments, roles, masses, DoF, limits and strength");
  AddConfigOptions(c, &comp->config);
  c->callback([comp, exit_code] { *exit_code = Guard([&] { return RunCompile(*comp); }); });

  auto tr = std::make_shared<TrackOptions>();
  c = app.add_subcommand("track", "Track a motion with PD control in MuJoCo; write the simulated BVH and a report");
  c->add_option("IN", tr->input, std::string("BVH or keyframe YAML (default: the embedded ") + kDefaultMotion + ")");
  c->add_option("-o,--output", tr->output, "Simulated BVH to write")->capture_default_str();
  c->add_option("--report", tr->report, "report.json to write")->capture_default_str();
  c->add_option("--frames-csv", tr->frames_csv, "Per-frame metrics CSV to write");
  c->add_option("--threads", tr->threads, "Worker threads of the sampling tracker (default: all cores; results never depend on it)");
  c->add_flag("--quiet", tr->quiet, "No summary and no progress");
  c->add_flag("--stop-on-fall", tr->stop_on_fall, "End the run at the first fall");
  c->add_flag("--keep-partial", tr->keep_partial, "If the simulation diverges, still write the frames before it");
  AddConfigOptions(c, &tr->config);
  c->callback([tr, exit_code] { *exit_code = Guard([&] { return RunTrack(*tr); }); });

  struct ExperimentArgs {
    std::string file, shard, out;
    ExperimentOptions options;
    std::vector<std::string> merge_dirs;
    std::string merge_out;
  };
  auto ex = std::make_shared<ExperimentArgs>();
  CLI::App* e = app.add_subcommand("experiment", "Run an experiment file: motions x sweep x seeds, in parallel, sharded, resumable");
  e->add_option("FILE", ex->file, "Experiment YAML (see configs/experiments/)");
  e->add_option("--jobs", ex->options.jobs, "Runs at once (default: the machine's cores)")->check(CLI::NonNegativeNumber);
  e->add_option("--shard", ex->shard, "Run only slice I of N (I/N, 0-based), e.g. for a Slurm array");
  e->add_option("--out", ex->options.out, "Output folder (default: the experiment's `output`)");
  e->add_flag("--resume", ex->options.resume, "Skip runs whose report exists with the same config hash");
  e->add_flag("--quiet", ex->options.quiet, "No progress and no summary");
  CLI::App* merge = e->add_subcommand("merge", "Join the results of shard folders");
  merge->add_option("DIRS", ex->merge_dirs, "Shard output folders")->required();
  merge->add_option("--out", ex->merge_out, "Folder for the merged results.csv and results.jsonl")->required();
  merge->callback([ex, exit_code] { *exit_code = Guard([&] { return MergeExperiments(ex->merge_dirs, ex->merge_out); }); });
  e->callback([merge, ex, exit_code] {
    if (merge->parsed()) return;
    *exit_code = Guard([&] {
      if (ex->file.empty()) throw InputError("experiment", 0, "expected an experiment file (or `merge DIR...`)");
      if (!ex->shard.empty()) {
        const size_t slash = ex->shard.find('/');
        int i = -1, n = 0;
        try {
          if (slash != std::string::npos) {
            i = std::stoi(ex->shard.substr(0, slash));
            n = std::stoi(ex->shard.substr(slash + 1));
          }
        } catch (const std::exception&) {
        }
        if (n < 1 || i < 0 || i >= n) throw InputError("--shard", 0, "expected I/N with 0 <= I < N, got '" + ex->shard + "'");
        ex->options.shard = i;
        ex->options.shards = n;
      }
      return RunExperiment(LoadExperiment(ex->file), ex->options);
    });
  });
}

}  // namespace charsim::app
