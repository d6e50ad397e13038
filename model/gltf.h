// glTF 2.0 binary (.glb): a skeleton as a skin, a skinned mesh and a motion as an animation, and
// back. glTF is metres and Y up: file units and axes are converted on the way out and the
// imported clip is in metres, Y up.
#pragma once

#include <optional>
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

// The skinned mesh of a .glb (its first skin's first mesh primitive: POSITION, NORMAL, JOINTS_0,
// WEIGHTS_0, indices) as a SkinModel of `skeleton` (the skeleton ReadGlb made of the same file:
// joints are matched by name). The bind posture comes from the inverse bind matrices, whose
// rotations must be the identity (world-aligned rest frames, as WriteGlb writes them). nullopt
// when the file has no skinned mesh; throws InputError when it is malformed.
std::optional<SkinModel> ReadGlbSkin(const std::string& path, const Skeleton& skeleton);

}  // namespace charsim::model
