// libFuzzer target: keyframe YAML on the embedded default skeleton.
#include <cstddef>
#include <cstdint>
#include <string>

#include "model/error.h"
#include "model/keyframe_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    (void)charsim::model::ParseKeyframes(text, "configs/motions/fuzz.yaml");
  } catch (const charsim::InputError&) {
  }
  return 0;
}
