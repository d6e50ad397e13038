// BVH (Biovision Hierarchy) import and export.
//
// Reading accepts what the wild produces: 0 to 6 channels per joint in any order (position
// channels on any joint replace that joint's OFFSET, as Blender reads them), End Sites, tabs, CRLF
// or mixed line endings, blank lines, keywords in any case, scientific notation, `Frames: 0`, no
// MOTION section, and files of any length (read line by line). Malformed input throws InputError
// "file:line: expected X, got Y".
#pragma once

#include <istream>
#include <optional>
#include <ostream>
#include <string>

#include "model/clip.h"

namespace charsim::model {

struct BvhReadOptions {
  // Length unit to assume ("m", "cm", "mm", "inch", "cmu"); empty: detect from standing height.
  std::string unit;
  // Up axis to assume (0 = X, 1 = Y, 2 = Z); nullopt: detect.
  std::optional<int> up_axis;
  // Factor for the root's translation channels (1: as written); nullopt: FitTranslationScale's,
  // where it is confident (a warning says so), else 1.
  std::optional<double> translation_scale;
  // Refuse hierarchies with more joints than this before allocating for them.
  int max_joints = 10000;
  // Refuse nesting deeper than this.
  int max_depth = 1000;
};

// Reads a BVH file. Throws InputError on malformed input or when the file cannot be opened.
Clip ReadBvhFile(const std::string& path, const BvhReadOptions& options = {});

// Reads BVH text from a stream; `source` names it in errors. `size_hint` (bytes, 0 if unknown)
// bounds how many frames are reserved up front.
Clip ReadBvh(std::istream& in, const std::string& source, const BvhReadOptions& options = {},
             size_t size_hint = 0);

struct BvhWriteOptions {
  // Optional raw channel values to imitate (frame-major, same layout, degrees), sampled at
  // `hint_frame_time`: each written Euler triple is the equivalent one nearest to the hint at the
  // same time, so a file's own angle branches and wraps are reproduced. Without hints, each
  // triple is the one nearest to the previous frame's (continuous curves).
  const std::vector<double>* hint_channels = nullptr;
  double hint_frame_time = 0.0;
  // Significant digits for channel values.
  int precision = 10;
  // The reader's Units::translation_scale: root positions are written divided by it, in the
  // file's own translation units (so that an output replaces its input wherever that was used).
  double translation_scale = 1.0;
};

// Writes `motion` on `skeleton` with `layout` (e.g. the input file's own hierarchy, names,
// offsets, channel order and rotation orders). Rotations go out in degrees; positions in the
// skeleton's units.
void WriteBvh(std::ostream& out, const Skeleton& skeleton, const BvhLayout& layout,
              const Motion& motion, const BvhWriteOptions& options = {});

// WriteBvh to `path` through a temporary file and rename (see WriteFileAtomically).
void WriteBvhFile(const std::string& path, const Skeleton& skeleton, const BvhLayout& layout,
                  const Motion& motion, const BvhWriteOptions& options = {});

// Converts one frame of raw channel values (layout order, degrees, file units) into a posture.
// `values` has layout.num_channels() entries.
void ChannelsToPosture(const Skeleton& skeleton, const BvhLayout& layout, const double* values,
                       Posture* out);

// Converts a posture into one frame of channel values. `hint` (may be null) holds the values to
// stay nearest to, as in BvhWriteOptions.
void PostureToChannels(const Skeleton& skeleton, const BvhLayout& layout, const Posture& posture,
                       const double* hint, double* values);

}  // namespace charsim::model
