// libFuzzer target: the BVH reader and, for what it accepts, the writer. Bad input must end in
// InputError; anything else (a crash, a sanitizer report, another exception) is a finding.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "model/bvh.h"
#include "model/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    std::istringstream in(text);
    const charsim::model::Clip clip = charsim::model::ReadBvh(in, "fuzz.bvh", {}, size);
    std::ostringstream out;
    charsim::model::BvhWriteOptions wo;
    wo.hint_channels = &clip.raw_channels;
    wo.hint_frame_time = clip.motion.frame_time;
    charsim::model::WriteBvh(out, clip.skeleton, clip.layout, clip.motion, wo);
  } catch (const charsim::InputError&) {
  }
  return 0;
}
