// RGB images and PNG files (libpng).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace charsim::viewer {

struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // row-major, top row first, 3 bytes per pixel
  const uint8_t* at(int x, int y) const { return rgb.data() + 3 * (static_cast<size_t>(y) * width + x); }
};

// Writes `image` as an 8-bit RGB PNG, through a temporary name and a rename.
void WritePng(const std::string& path, const Image& image);
// Reads an 8-bit RGB or RGBA PNG (alpha dropped). Throws InputError on a bad file.
Image ReadPng(const std::string& path);

}  // namespace charsim::viewer
