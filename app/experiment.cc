#include "app/experiment.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "control/tracker.h"
#include "model/bvh.h"
#include "model/config.h"
#include "model/embedded.h"
#include "model/error.h"
#include "model/file_util.h"
#include "model/keyframe_io.h"
#include "model/yaml_util.h"
#include "sim/character.h"

namespace charsim::app {
namespace {

namespace fs = std::filesystem;

// Keys of a report that vary from run to run of the same inputs (timings); results tables leave
// them out so that shards and re-runs compare row for row.
const std::set<std::string> kTimingKeys = {"wall_s", "realtime_factor", "compile_s", "loop_s", "physics_s"};

std::string Scalar(const YAML::Node& n) {
  if (n.IsScalar()) return n.Scalar();
  YAML::Emitter e;
  e << YAML::Flow << n;
  return e.c_str();
}

// Expands a glob (only in the file-name part: * and ?) relative to `base_dir`, sorted.
std::vector<std::string> ExpandMotion(const std::string& pattern, const fs::path& base_dir, const std::string& file, int line) {
  fs::path p = fs::path(pattern).is_absolute() ? fs::path(pattern) : base_dir / pattern;
  p = p.lexically_normal();
  const std::string name = p.filename().string();
  if (name.find_first_of("*?") == std::string::npos) {
    std::error_code ec;  // (the throwing overload fails on names the OS rejects, e.g. too long)
    const bool on_disk = fs::exists(p, ec);
    if (!on_disk && !FindEmbedded(pattern)) throw InputError(file, line, "motion '" + pattern + "' does not exist");
    return {on_disk ? p.string() : pattern};
  }
  std::vector<std::string> out;
  std::error_code ec;
  if (fs::is_directory(p.parent_path(), ec)) {
    for (fs::directory_iterator it(p.parent_path(), ec), end; !ec && it != end; it.increment(ec)) {
      std::error_code type_ec;
      if (it->is_regular_file(type_ec) && sim::GlobMatch(name, it->path().filename().string())) out.push_back(it->path().string());
    }
  }
  std::sort(out.begin(), out.end());
  if (out.empty()) throw InputError(file, line, "motion pattern '" + pattern + "' matches no file");
  return out;
}

std::string Sanitize(const std::string& s) {
  std::string out;
  for (char c : s) out += (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_' || c == '=') ? c : '_';
  return out;
}

void WriteYamlFile(const std::string& path, const YAML::Node& node) {
  WriteFileAtomically(path, [&](std::ostream& out) { out << DumpConfig(node); });
}

// Flattens a report into a results row: scalars only, no timings, no config.
nlohmann::ordered_json Row(const ExperimentRun& run, const nlohmann::ordered_json& report) {
  nlohmann::ordered_json row;
  row["run_index"] = run.index;
  row["run_id"] = run.id;
  row["motion"] = run.motion;
  for (const auto& [k, v] : run.point) row[k] = v;
  row["seed"] = run.seed;
  for (const auto& [k, v] : report.items()) {
    if (kTimingKeys.count(k) || k == "config" || v.is_object() || v.is_array() || k == "input" || k == "output") continue;
    row[k] = v;
  }
  // Run from the results folder, this re-runs the row alone (the same with every shard's folder).
  row["command"] = fmt::format("charsim track {} --config {}/config.yaml -o {}/out.bvh --report {}/report.json", run.motion, run.id, run.id, run.id);
  return row;
}

std::string CsvField(const nlohmann::ordered_json& v) {
  if (v.is_null()) return "";
  if (v.is_string()) {
    const std::string s = v.get<std::string>();
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
  }
  return v.dump();
}

void WriteTables(const std::string& dir, const std::vector<nlohmann::ordered_json>& rows) {
  std::vector<std::string> columns;
  for (const auto& r : rows) {
    for (const auto& [k, v] : r.items()) {
      if (std::find(columns.begin(), columns.end(), k) == columns.end()) columns.push_back(k);
    }
  }
  WriteFileAtomically(dir + "/results.jsonl", [&](std::ostream& out) {
    for (const auto& r : rows) out << r.dump() << "\n";
  });
  WriteFileAtomically(dir + "/results.csv", [&](std::ostream& out) {
    for (size_t c = 0; c < columns.size(); ++c) out << (c ? "," : "") << columns[c];
    out << "\n";
    for (const auto& r : rows) {
      for (size_t c = 0; c < columns.size(); ++c) out << (c ? "," : "") << (r.contains(columns[c]) ? CsvField(r[columns[c]]) : "");
      out << "\n";
    }
  });
}

void PrintSummary(const std::vector<nlohmann::ordered_json>& rows, const std::vector<std::string>& swept) {
  // Group by grid point (swept values), mean success and mpjpe over motions and seeds.
  std::map<std::string, std::tuple<int, int, double>> groups;  // key -> (runs, successes, mpjpe sum)
  std::vector<std::string> order;
  for (const auto& r : rows) {
    std::string key;
    for (const auto& k : swept) key += (key.empty() ? "" : " ") + k + "=" + (r.contains(k) ? r[k].get<std::string>() : "");
    if (key.empty()) key = "(base)";
    if (!groups.count(key)) order.push_back(key);
    auto& [n, ok, sum] = groups[key];
    ++n;
    ok += r.value("success", false) ? 1 : 0;
    sum += r.value("mpjpe_m", 0.0);
  }
  std::cout << fmt::format("{:<60} {:>5} {:>8} {:>10}\n", "grid point", "runs", "success", "mpjpe_m");
  std::string best;
  double best_rate = -1, best_mpjpe = 1e300;
  for (const auto& key : order) {
    const auto& [n, ok, sum] = groups[key];
    const double rate = static_cast<double>(ok) / n, mpjpe = sum / n;
    std::cout << fmt::format("{:<60} {:>5} {:>7.0f}% {:>10.4f}\n", key, n, 100 * rate, mpjpe);
    if (rate > best_rate || (rate == best_rate && mpjpe < best_mpjpe)) {
      best_rate = rate;
      best_mpjpe = mpjpe;
      best = key;
    }
  }
  if (!order.empty()) std::cout << fmt::format("best: {} (success {:.0f}%, mpjpe {:.4f} m)\n", best, 100 * best_rate, best_mpjpe);
}

}  // namespace

Experiment LoadExperiment(const std::string& path) { return ParseExperiment(ReadTextFile(path), path); }

Experiment ParseExperiment(const std::string& text, const std::string& path) {
  const YAML::Node root = ParseYaml(text, path);
  CheckKeys(root, {"motions", "base", "sweep", "zip", "seeds", "output", "description"}, path, "the experiment");
  const fs::path base_dir = fs::path(path).parent_path();
  Experiment e;
  e.source = path;
  e.output = root["output"] ? ReadString(root["output"], path, "output") : "experiment_out";
  if (fs::path(e.output).is_relative()) e.output = (base_dir / e.output).lexically_normal().string();

  // Base config.
  YAML::Node base = DefaultConfig();
  if (const YAML::Node b = root["base"]) {
    CheckKeys(b, {"config", "set"}, path, "base");
    if (b["config"]) {
      std::string file = ReadString(b["config"], path, "base.config");
      if (fs::path(file).is_relative()) file = (base_dir / file).lexically_normal().string();
      MergeConfig(base, ParseYaml(ReadTextFile(file), file), file, "");
    }
    if (b["set"]) {
      if (!b["set"].IsMap()) throw InputError(path, LineOf(b["set"]), "expected a map of key.path: value for base.set");
      for (const auto& kv : b["set"]) {
        try {
          SetConfigValue(base, kv.first.Scalar() + "=" + Scalar(kv.second));
        } catch (const InputError& err) {
          throw InputError(path, LineOf(kv.first), "base.set: " + err.message());
        }
      }
    }
  }

  // Grid (sweep) and paired (zip) axes; every value is tried on the base config now.
  std::vector<std::pair<std::string, std::vector<std::string>>> grid;
  std::vector<std::pair<std::string, std::vector<std::string>>> paired;
  auto read_axes = [&](const char* section, std::vector<std::pair<std::string, std::vector<std::string>>>* axes) {
    const YAML::Node n = root[section];
    if (!n) return;
    if (!n.IsMap()) throw InputError(path, LineOf(n), std::string("expected a map of key.path: [values] for ") + section);
    for (const auto& kv : n) {
      const std::string key = kv.first.Scalar();
      if (!kv.second.IsSequence() || kv.second.size() == 0) {
        throw InputError(path, LineOf(kv.second), fmt::format("expected a non-empty list of values for {}.{}", section, key));
      }
      std::vector<std::string> values;
      for (const auto& v : kv.second) {
        const std::string text = Scalar(v);
        YAML::Node probe = YAML::Clone(base);
        try {
          SetConfigValue(probe, key + "=" + text);
        } catch (const InputError& err) {
          throw InputError(path, LineOf(v), std::string(section) + ": " + err.message());
        }
        values.push_back(text);
      }
      axes->push_back({key, values});
      e.swept_keys.push_back(key);
    }
  };
  read_axes("sweep", &grid);
  read_axes("zip", &paired);
  for (const auto& a : paired) {
    if (a.second.size() != paired.front().second.size()) {
      throw InputError(path, LineOf(root["zip"]), fmt::format("expected zip lists of equal length, got {} and {}", paired.front().second.size(), a.second.size()));
    }
  }
  // Seeds.
  std::vector<int> seeds = {ReadInt(base["seed"], "config", "seed")};
  if (root["seeds"]) {
    seeds.clear();
    if (!root["seeds"].IsSequence() || root["seeds"].size() == 0) throw InputError(path, LineOf(root["seeds"]), "expected a non-empty list of seeds");
    for (const auto& s : root["seeds"]) {
      const int seed = ReadInt(s, path, "seeds");
      if (seed < 0) throw InputError(path, LineOf(s), "expected non-negative seeds");
      seeds.push_back(seed);
    }
  }
  // Motions.
  if (!root["motions"] || !root["motions"].IsSequence() || root["motions"].size() == 0) {
    throw InputError(path, LineOf(root), "expected a non-empty list 'motions'");
  }
  std::vector<std::string> motions;
  for (const auto& m : root["motions"]) {
    for (const auto& f : ExpandMotion(ReadString(m, path, "motions"), base_dir, path, LineOf(m))) motions.push_back(f);
  }

  // Points: the grid's cartesian product, times the zip's rows.
  std::vector<std::vector<std::pair<std::string, std::string>>> points = {{}};
  for (const auto& [key, values] : grid) {
    std::vector<std::vector<std::pair<std::string, std::string>>> next;
    for (const auto& p : points) {
      for (const auto& v : values) {
        auto q = p;
        q.push_back({key, v});
        next.push_back(q);
      }
    }
    points = next;
  }
  if (!paired.empty()) {
    std::vector<std::vector<std::pair<std::string, std::string>>> next;
    for (const auto& p : points) {
      for (size_t i = 0; i < paired.front().second.size(); ++i) {
        auto q = p;
        for (const auto& [key, values] : paired) q.push_back({key, values[i]});
        next.push_back(q);
      }
    }
    points = next;
  }
  std::set<std::string> ids;
  for (const std::string& motion : motions) {
    const std::string stem = Sanitize(fs::path(motion).stem().string());
    for (const auto& point : points) {
      for (int seed : seeds) {
        ExperimentRun run;
        run.index = static_cast<int>(e.runs.size());
        run.motion = motion;
        run.point = point;
        run.seed = seed;
        run.id = stem;
        for (const auto& [k, v] : point) run.id += "__" + Sanitize(k + "=" + v);
        run.id += "__seed" + std::to_string(seed);
        if (!ids.insert(run.id).second) run.id += "__" + std::to_string(run.index);  // same stem in two folders
        run.config = YAML::Clone(base);
        for (const auto& [k, v] : point) SetConfigValue(run.config, k + "=" + v);
        SetConfigValue(run.config, "seed=" + std::to_string(seed));
        e.runs.push_back(std::move(run));
      }
    }
  }
  return e;
}

int RunExperiment(const Experiment& experiment, const ExperimentOptions& options) {
  const std::string dir = options.out.empty() ? experiment.output : options.out;
  fs::create_directories(dir);
  std::vector<const ExperimentRun*> mine;
  for (const auto& r : experiment.runs) {
    if (r.index % options.shards == options.shard) mine.push_back(&r);
  }
  const int jobs = options.jobs > 0 ? options.jobs : std::max(1u, std::thread::hardware_concurrency());
  std::vector<nlohmann::ordered_json> rows(mine.size());
  std::vector<std::string> errors(mine.size());
  std::atomic<size_t> next{0};
  std::atomic<int> skipped{0}, done{0};
  std::mutex print_mutex;
  auto worker = [&]() {
    for (size_t k = next++; k < mine.size(); k = next++) {
      const ExperimentRun& run = *mine[k];
      const std::string run_dir = dir + "/" + run.id;
      const std::string hash = ConfigHash(run.config);
      try {
        fs::create_directories(run_dir);
        const std::string report_path = run_dir + "/report.json";
        std::error_code ec;
        if (options.resume && fs::exists(report_path, ec)) {
          std::ifstream in(report_path);
          const nlohmann::ordered_json old = nlohmann::ordered_json::parse(in, nullptr, false);
          if (!old.is_discarded() && old.value("config_hash", "") == hash) {
            rows[k] = Row(run, old);
            ++skipped;
            continue;
          }
        }
        model::BvhReadOptions read_options;
        read_options.translation_scale = sim::ReadCharacterConfig(run.config["character"], run.id).translation_scale;
        const model::Clip clip = model::ReadMotionFile(run.motion, read_options);
        // Runs at once share the cores: each sampling search gets cores / jobs threads.
        control::TrackHooks hooks;
        hooks.threads = std::max(1, static_cast<int>(std::thread::hardware_concurrency()) / jobs);
        const control::TrackResult result = control::Track(clip, run.config, hooks);
        model::BvhWriteOptions wo;
        wo.translation_scale = clip.units.translation_scale;
        if (!clip.raw_channels.empty()) {
          wo.hint_channels = &clip.raw_channels;
          wo.hint_frame_time = clip.motion.frame_time;
        }
        WriteYamlFile(run_dir + "/config.yaml", run.config);
        if (result.report["status"] != "diverged") model::WriteBvhFile(run_dir + "/out.bvh", clip.skeleton, clip.layout, result.motion, wo);
        // The report last: its presence marks a finished run for --resume.
        WriteFileAtomically(report_path, [&](std::ostream& out) { out << result.report.dump(2) << "\n"; });
        rows[k] = Row(run, result.report);
        const int n = ++done;
        if (!options.quiet) {
          const std::lock_guard<std::mutex> lock(print_mutex);
          std::cerr << fmt::format("[{}/{}] {}: success {} mpjpe {:.4f} m\n", n, mine.size(), run.id, result.report["success"].get<bool>(),
                                   result.report["mpjpe_m"].get<double>());
        }
      } catch (const std::exception& ex) {
        errors[k] = ex.what();
      }
    }
  };
  std::vector<std::thread> threads;
  for (int t = 0; t < std::min<int>(jobs, static_cast<int>(mine.size())); ++t) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  int failed = 0;
  std::vector<nlohmann::ordered_json> ok_rows;
  for (size_t k = 0; k < mine.size(); ++k) {
    if (!errors[k].empty()) {
      std::cerr << "charsim: error: run " << mine[k]->id << ": " << errors[k] << "\n";
      ++failed;
    } else {
      ok_rows.push_back(rows[k]);
    }
  }
  WriteTables(dir, ok_rows);
  if (!options.quiet) {
    std::cout << fmt::format("experiment {}: {} runs in this shard ({} of {} total), {} run, {} resumed, {} failed; results in {}/results.csv\n",
                             experiment.source, mine.size(), mine.size(), experiment.runs.size(), done.load(), skipped.load(), failed, dir);
    PrintSummary(ok_rows, experiment.swept_keys);
  }
  return failed > 0 ? 1 : 0;
}

int MergeExperiments(const std::vector<std::string>& dirs, const std::string& out) {
  std::map<int, nlohmann::ordered_json> rows;
  std::vector<std::string> swept;
  for (const std::string& d : dirs) {
    const std::string path = d + "/results.jsonl";
    std::ifstream in(path);
    if (!in) throw InputError(path, 0, "cannot open (not an experiment output folder?)");
    std::string line;
    int n = 0;
    while (std::getline(in, line)) {
      ++n;
      if (line.empty()) continue;
      const nlohmann::ordered_json row = nlohmann::ordered_json::parse(line, nullptr, false);
      if (row.is_discarded() || !row.contains("run_index")) throw InputError(path, n, "expected a results row");
      const int index = row["run_index"].get<int>();
      if (rows.count(index) && rows[index] != row) throw InputError(path, n, fmt::format("run {} differs from the same run in another folder", index));
      rows[index] = row;
    }
  }
  fs::create_directories(out);
  std::vector<nlohmann::ordered_json> ordered;
  for (auto& [i, r] : rows) ordered.push_back(r);
  WriteTables(out, ordered);
  std::cout << fmt::format("merged {} runs from {} folders into {}/results.csv\n", ordered.size(), dirs.size(), out);
  return 0;
}

}  // namespace charsim::app
