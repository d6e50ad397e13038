// Helpers shared by the subcommands.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <optional>
#include <string>
#include <vector>
#include <yaml-cpp/yaml.h>

#include "model/clip.h"

namespace charsim::app {

// Runs `body`, turning InputError into "charsim: error: file:line: message" and exit code 2, and
// any other exception into exit code 1.
int Guard(const std::function<int()>& body);

// Reads a motion file (BVH or keyframe YAML; embedded paths allowed) with optional unit and up
// overrides ("" = detect) and the root translation's scale (nullopt = fit where confident). Prints
// the reader's warnings to stderr.
model::Clip LoadClip(const std::string& path, const std::string& unit, const std::string& up,
                     std::optional<double> translation_scale = std::nullopt);

// The options that build an effective config.
struct ConfigArgs {
  std::string config_file;
  std::string character_file;
  std::vector<std::string> sets;
};
void AddConfigOptions(CLI::App* cmd, ConfigArgs* args);
// defaults.yaml, then --config FILE, then --character FILE (under `character`), then each --set.
// `validate` (may be null) is called after each stage with the tree and the stage's name, so that
// a bad value is reported against the file or --set that brought it.
using ConfigValidator = std::function<void(const YAML::Node&, const std::string&)>;
YAML::Node BuildConfig(const ConfigArgs& args, const ConfigValidator& validate = nullptr);
// The file that last set character values (--character, else --config), for error messages.
std::string CharacterSource(const ConfigArgs& args);

}  // namespace charsim::app
