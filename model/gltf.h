// glTF 2.0 binary (.glb): a skeleton as a skin, a skinned mesh and a motion as an animation, and
// back. glTF is metres and Y up: file units and axes are converted on the way out and the
// imported clip is in metres, Y up.
#pragma once

#include <string>

#include "model/clip.h"
#include "model/skin.h"

namespace charsim::model {

// Writes `motion` of `skin.skeleton()` with its mesh (in the skin's bind posture) to `path`
// through a temporary name and a rename. `units` are the skeleton's (scale and up axis).
void WriteGlb(const std::string& path, const SkinModel& skin, const Motion& motion, const Units& units);

// Reads the first skin and animation of a .glb: the skin's joints become the skeleton (3-DoF
// joints, ZXY), node rest translations the offsets, the animation's samples the frames (at the
// rotation samplers' own times, which must be evenly spaced). Throws InputError.
Clip ReadGlb(const std::string& path);

}  // namespace charsim::model
