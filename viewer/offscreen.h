// A headless OpenGL context for MuJoCo's renderer: EGL on Mesa's surfaceless platform (software
// llvmpipe when there is no GPU), so it works on a server with no display and no X server.
#pragma once

#include <memory>
#include <string>

namespace charsim::viewer {

class OffscreenContext {
 public:
  // Creates and makes current a desktop-OpenGL context. Throws std::runtime_error with EGL's
  // error when no context can be made.
  OffscreenContext();
  ~OffscreenContext();
  OffscreenContext(const OffscreenContext&) = delete;
  OffscreenContext& operator=(const OffscreenContext&) = delete;
  // "EGL 1.5 (Mesa Project), llvmpipe ..." for reports.
  const std::string& description() const { return description_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string description_;
};

}  // namespace charsim::viewer
