// A clip: everything read from one motion file (skeleton, motion, channel layout, units).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "model/motion.h"
#include "model/skeleton.h"

namespace charsim::model {

// Length unit and up axis of a file's data. Lengths inside charsim's model/ stay in file units;
// sim/ converts with `metres_per_unit` and `up_axis` at its boundary.
struct Units {
  // Metres per file length unit (0.01 for centimetres).
  double metres_per_unit = 0.01;
  // Up axis of the file: 0 = X, 1 = Y (BVH's usual), 2 = Z.
  int up_axis = 1;
  // "m", "cm", "mm", "inch" or "cmu" (CMU ASF units, 1/0.45 inch), or "custom".
  std::string name = "cm";
  // True when `metres_per_unit` and `up_axis` were guessed from the data, false when given.
  bool detected = true;
  // Standing height used for the guess: extent along the up axis of the first posture, file units.
  double height = 0.0;
  // The factor the root's translation channels were multiplied by to agree with the skeleton's
  // offsets (1: as written; see FitTranslationScale).
  double translation_scale = 1.0;
};

// Names a unit ("m", "cm", "mm", "inch", "cmu") as metres per unit; nullopt when unknown.
std::optional<double> MetresPerUnit(const std::string& name);

// Guesses units from a posture's standing height: the up axis is Y or Z, whichever the posture
// extends further along; the unit is the one in which the height is a plausible human height.
Units DetectUnits(const Skeleton& skeleton, const Posture& posture);

// How well a scale of the root's translation agrees with the skeleton's offsets. A file whose root
// translation is in other units than its OFFSETs (re-exported with a scale on the bones only) has
// feet that slide through every stance: the root moves k times too little for the legs. The fit
// finds the k under which the most frames have a still foot.
struct TranslationScaleFit {
  double scale = 1.0;
  // Fraction of frame steps in which some foot point moves slower than 0.1 body heights per
  // second, with the translation as written and scaled by `scale`.
  double still_as_written = 0.0;
  double still_scaled = 0.0;
  // True when `scale` is far from 1 (outside [0.5, 2]) and makes at least twice as many frames
  // still, and 10 % of all frames more: then the file's own scale is the likelier mistake.
  bool confident = false;
};

// Fits the root translation's scale over `motion` (its foot points: the points in the first frame's
// lowest 12 % of its height along `up_axis`), searching 1/1000 to 1000. Needs 30 frames or more and a
// root that moves; otherwise returns scale 1, not confident.
TranslationScaleFit FitTranslationScale(const Skeleton& skeleton, const Motion& motion, int up_axis);

// Multiplies every frame's root position by `scale` (about the origin).
void ScaleRootTranslation(double scale, Motion* motion);

// One BVH channel.
enum class ChannelType { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };

// Axis (0, 1, 2) of a channel, and whether it is a rotation.
inline int ChannelAxis(ChannelType c) { return static_cast<int>(c) % 3; }
inline bool IsRotation(ChannelType c) { return static_cast<int>(c) >= 3; }
// "Xposition", "Zrotation", ...
const char* ChannelName(ChannelType c);

// The channels of every segment, as a BVH file lists them (segment order of the Skeleton).
struct BvhLayout {
  std::vector<std::vector<ChannelType>> channels;
  // Total channel count (values per frame).
  int num_channels() const;
};

// A layout for a skeleton that came without one: root with 3 positions and 3 rotations, every
// other joint with 3 rotations in its Euler order (none for dof-0 joints).
BvhLayout DefaultLayout(const Skeleton& skeleton, EulerOrder root_order = EulerOrder::kZXY);

// Everything read from a motion file.
struct Clip {
  // Path the clip was read from (for messages and reports).
  std::string source;
  Skeleton skeleton;
  // Frames at a fixed interval (keyframe clips: sampled at `frame_time`).
  Motion motion;
  // The keys, for clips read from a keyframe file; sampling these is exact at any time.
  std::optional<KeyframeMotion> keyframes;
  // Channel layout to write the clip (the file's own for BVH input).
  BvhLayout layout;
  Units units;
  // The file's raw channel values, frame-major (num_frames x layout.num_channels()), in degrees and
  // file units as written; empty for keyframe clips. Used as hints to reproduce the file's own
  // angle branches on export.
  std::vector<double> raw_channels;
  // Non-fatal remarks made while reading ("declares 3069 frames but has 3070 rows").
  std::vector<std::string> warnings;

  // Posture at time `t` seconds: from the keys when present, else blended between frames.
  void Sample(double t, Posture* out) const;
  // Duration in seconds.
  double duration() const { return keyframes ? keyframes->duration() : motion.duration(); }
};

}  // namespace charsim::model
