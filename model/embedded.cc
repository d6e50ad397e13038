#include "model/embedded.h"

namespace charsim {

std::optional<std::string_view> FindEmbedded(std::string_view path) {
  for (const EmbeddedFile& f : EmbeddedFiles()) {
    if (f.path == path) return f.data;
  }
  for (const EmbeddedFile& f : EmbeddedFiles()) {
    if (f.path.size() > path.size() && f.path.ends_with(path) &&
        f.path[f.path.size() - path.size() - 1] == '/') {
      return f.data;
    }
  }
  return std::nullopt;
}

}  // namespace charsim
