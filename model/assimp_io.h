// Motions from FBX, Collada (.dae) and other formats Assimp reads (Debian's libassimp): the
// animated node hierarchy becomes the skeleton, its first animation the frames.
#pragma once

#include <string>

#include <optional>

#include "model/clip.h"
#include "model/skin.h"

namespace charsim::model {

// True when charsim was built with Assimp.
bool HaveAssimp();

// Reads the first animation of a scene: the skeleton is every node on the paths from the lowest
// common ancestor of the animated nodes to them (3-DoF joints, ZXY; segment frames world-aligned
// in the rest pose, offsets from the rest global positions), frames are sampled evenly over the
// animation at its densest channel's key count. Units and up axis are detected as for BVH.
// Throws InputError (no animation, unreadable file, Assimp absent).
Clip ReadAssimpFile(const std::string& path);

// The first mesh with bones of the file as a SkinModel of `skeleton` (the one ReadAssimpFile made
// of the same file; bones matched by name): vertices in the scene's world frame at the rest pose,
// weights from the bones (at most four per vertex kept, renormalised), the rest pose as the bind
// pose. nullopt when the file has no skinned mesh.
std::optional<SkinModel> ReadAssimpSkin(const std::string& path, const Skeleton& skeleton);

}  // namespace charsim::model
