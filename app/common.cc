#include "app/common.h"

#include <iostream>

#include "model/bvh.h"
#include "model/config.h"
#include "model/error.h"
#include "model/file_util.h"
#include "model/keyframe_io.h"
#include "model/yaml_util.h"

namespace charsim::app {

int Guard(const std::function<int()>& body) {
  try {
    return body();
  } catch (const InputError& e) {
    std::cerr << "charsim: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "charsim: failed: " << e.what() << "\n";
    return 1;
  }
}

model::Clip LoadClip(const std::string& path, const std::string& unit, const std::string& up,
                     std::optional<double> translation_scale) {
  model::BvhReadOptions options;
  options.unit = unit;
  options.translation_scale = translation_scale;
  if (!up.empty()) {
    if (up != "x" && up != "y" && up != "z") throw InputError("up", 0, "expected x, y or z, got '" + up + "'");
    options.up_axis = up[0] - 'x';
  }
  model::Clip clip = model::ReadMotionFile(path, options);
  for (const std::string& w : clip.warnings) std::cerr << "charsim: warning: " << w << "\n";
  return clip;
}

void AddConfigOptions(CLI::App* cmd, ConfigArgs* args) {
  cmd->add_option("--config", args->config_file, "Config YAML overlaid on configs/defaults.yaml");
  cmd->add_option("--character", args->character_file, "Character YAML (keys of `character:` in defaults.yaml)");
  cmd->add_option("--set", args->sets, "Override one key: key.path=value (repeatable)");
}

YAML::Node BuildConfig(const ConfigArgs& args, const ConfigValidator& validate) {
  YAML::Node config = DefaultConfig();
  if (!args.config_file.empty()) {
    MergeConfig(config, ParseYaml(ReadTextFile(args.config_file), args.config_file), args.config_file, "");
    if (validate) validate(config, args.config_file);
  }
  if (!args.character_file.empty()) {
    MergeConfig(config["character"], ParseYaml(ReadTextFile(args.character_file), args.character_file),
                args.character_file, "character");
    if (validate) validate(config, args.character_file);
  }
  for (const std::string& s : args.sets) SetConfigValue(config, s);
  // --set values may depend on each other (a timestep and a control rate): checked together.
  if (validate && !args.sets.empty()) validate(config, "--set");
  return config;
}

std::string CharacterSource(const ConfigArgs& args) {
  if (!args.character_file.empty()) return args.character_file;
  if (!args.config_file.empty()) return args.config_file;
  return "config";
}

}  // namespace charsim::app
