// Motions from FBX, Collada (.dae) and other formats Assimp reads (Debian's libassimp): the
// animated node hierarchy becomes the skeleton, its first animation the frames.
#pragma once

#include <string>

#include "model/clip.h"

namespace charsim::model {

// True when charsim was built with Assimp.
bool HaveAssimp();

// Reads the first animation of a scene: the skeleton is every node on the paths from the lowest
// common ancestor of the animated nodes to them (3-DoF joints, ZXY; segment frames world-aligned
// in the rest pose, offsets from the rest global positions), frames are sampled evenly over the
// animation at its densest channel's key count. Units and up axis are detected as for BVH.
// Throws InputError (no animation, unreadable file, Assimp absent).
Clip ReadAssimpFile(const std::string& path);

}  // namespace charsim::model
