// libFuzzer target: experiment files (expansion only; no run starts). Motions must resolve inside
// the project (configs/motions/...), so globs and paths are harmless.
#include <cstddef>
#include <cstdint>
#include <string>

#include "app/experiment.h"
#include "model/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const charsim::app::Experiment e = charsim::app::ParseExperiment(text, "configs/experiments/fuzz.yaml");
    (void)e.runs.size();
  } catch (const charsim::InputError&) {
  }
  return 0;
}
