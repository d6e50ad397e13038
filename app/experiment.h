// Config-driven experiments: an experiment file expands to runs (motion x grid point x seed), each
// an ordinary track job with its own folder; runs go in parallel, in deterministic shards, and can
// resume; results are tables with one row per run.
#pragma once

#include <yaml-cpp/yaml.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace charsim::app {

// One run of an experiment.
struct ExperimentRun {
  int index = 0;               // position in the full expansion (stable across shards)
  std::string id;              // readable and stable: "<motion>__<key>=<value>...__seed<k>"
  std::string motion;          // path as resolved from the experiment file
  std::vector<std::pair<std::string, std::string>> point;  // swept key -> value (YAML text)
  int seed = 0;
  YAML::Node config;           // the effective config of this run
};

// A parsed and checked experiment file.
struct Experiment {
  std::string source;
  std::string output;          // default output folder (relative paths: to the experiment file)
  std::vector<std::string> swept_keys;
  std::vector<ExperimentRun> runs;
};

// Reads `path`: keys `motions` (files or globs, relative to the file), `base` (`config`: a file;
// `set`: {key.path: value}), `sweep` ({key.path: [values]}, a grid), `zip` ({key.path: [values]},
// equal lengths, paired), `seeds` (list), `output` (folder). Every key, and every swept value
// against the config schema, is checked before anything runs; throws InputError naming the key path.
Experiment LoadExperiment(const std::string& path);
// As LoadExperiment, from YAML text; `path` names it in errors and anchors relative paths.
Experiment ParseExperiment(const std::string& text, const std::string& path);

struct ExperimentOptions {
  int jobs = 0;        // runs at once; 0: the machine's cores
  int shard = 0;       // run only the runs with index % shards == shard
  int shards = 1;
  bool resume = false; // skip runs whose report.json exists with the same config hash
  std::string out;     // output folder; "" = the experiment's `output`
  bool quiet = false;
};

// Runs (a shard of) the experiment; writes DIR/<run-id>/{out.bvh,report.json,config.yaml},
// DIR/results.csv and DIR/results.jsonl, and prints a summary. Returns the exit code.
int RunExperiment(const Experiment& experiment, const ExperimentOptions& options);

// Joins the results.jsonl of shard folders into `out`/results.{csv,jsonl}, ordered by run index;
// a run present twice must be identical. Returns the exit code.
int MergeExperiments(const std::vector<std::string>& dirs, const std::string& out);

}  // namespace charsim::app
