// Files compiled into the binary (configs/, sample motions), so that the CLI and most tests need
// nothing outside the executable.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace charsim {

// One embedded file: its path relative to the source root ("configs/defaults.yaml") and bytes.
struct EmbeddedFile {
  std::string_view path;
  std::string_view data;
};

// Every embedded file, in the order CMake listed them. Defined in a generated source.
const std::vector<EmbeddedFile>& EmbeddedFiles();

// The bytes of the embedded file at `path` (exact match, or a match on the path's tail after a
// '/', so "motions/walk.yaml" finds "configs/motions/walk.yaml"), or nullopt.
std::optional<std::string_view> FindEmbedded(std::string_view path);

}  // namespace charsim
