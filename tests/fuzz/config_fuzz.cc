// libFuzzer target: a config file, a character file and an experiment-style --set, merged into the
// defaults and read as a track config. Bad input must end in InputError.
#include <cstddef>
#include <cstdint>
#include <string>

#include "control/tracker.h"
#include "model/config.h"
#include "model/error.h"
#include "model/yaml_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  for (int mode = 0; mode < 3; ++mode) {
    try {
      YAML::Node config = charsim::DefaultConfig();
      if (mode == 0) charsim::MergeConfig(config, charsim::ParseYaml(text, "c.yaml"), "c.yaml", "");
      if (mode == 1) charsim::MergeConfig(config["character"], charsim::ParseYaml(text, "ch.yaml"), "ch.yaml", "character");
      if (mode == 2) charsim::SetConfigValue(config, text);
      (void)charsim::control::ReadTrackConfig(config, "fuzz");
    } catch (const charsim::InputError&) {
    }
  }
  return 0;
}
