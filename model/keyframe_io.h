// Skeleton YAML and keyframe YAML readers, and a reader for any supported motion file.
//
// Skeleton YAML (configs/skeletons/human.yaml is the reference):
//   unit: m            # m, cm, mm, inch, cmu
//   up: y              # x, y or z
//   root_rotation_order: ZXY
//   segments:          # depth-first: a parent before its children; the first is the root
//     - {name: Hips, offset: [0, 0.95, 0]}
//     - name: LeftLeg
//       parent: LeftUpLeg
//       offset: [0, -0.42, 0]        # from the parent, in the parent's frame, `unit`s
//       dof: 1                       # 0, 1 or 3 (default 3)
//       axis: [1, 0, 0]              # hinge axis (dof 1)
//       rotation_order: ZXY          # Euler order of keys and BVH channels (dof 3)
//       limits: [[0, 150]]           # degrees, one [lower, upper] per DoF
//       strength: [150]              # N·m, one per DoF
//       end_site: [0, -0.1, 0]       # optional
//
// Keyframe YAML:
//   skeleton: ../skeletons/human.yaml   # relative to this file; a skeleton YAML or a BVH
//   fps: 30                             # frame rate of the sampled frames
//   root_interpolation: catmull_rom     # or linear
//   keys:
//     - time: 0.0                       # seconds, increasing
//       root_position: [0, 0.95, 0]     # skeleton units; omitted: previous key's (first: rest)
//       root_rotation: [0, 0, 0]        # degrees in root_rotation_order
//       joints: {LeftUpLeg: [-20, 0, 0], LeftLeg: 35}   # degrees; dof-1 joints take one angle
// A joint a key does not name holds its previous key's rotation (the first key: rest).
#pragma once

#include <optional>
#include <string>

#include "model/bvh.h"
#include "model/clip.h"
#include "model/skin.h"

namespace charsim::model {

// Reads a skeleton YAML into a clip with no frames (skeleton, units, default layout).
Clip ReadSkeletonYaml(const std::string& path);

// Reads a keyframe YAML (see above). The clip's `keyframes` hold the keys, `motion` the keys sampled
// at `fps`, `layout` the skeleton's (a BVH skeleton's own layout). Throws InputError naming file,
// line and key.
Clip ReadKeyframes(const std::string& path);
// As ReadKeyframes, from YAML text; `path` names it in errors and resolves the skeleton path.
Clip ParseKeyframes(const std::string& text, const std::string& path);

// Reads a BVH (.bvh), keyframe YAML (.yaml, .yml), glTF binary (.glb) or, through Assimp, an FBX,
// Collada or glTF (.fbx, .dae, .gltf) file, by extension. Embedded files
// ("configs/motions/walk.yaml") are found when no file of that name exists on disk.
Clip ReadMotionFile(const std::string& path, const BvhReadOptions& bvh_options = {});

// The skinned mesh a motion file carries (.glb: ReadGlbSkin; .fbx, .dae, .gltf: ReadAssimpSkin)
// as a SkinModel of `skeleton` (the skeleton ReadMotionFile made of the same file); nullopt for
// other formats and files without one.
std::optional<SkinModel> ReadSkinFile(const std::string& path, const Skeleton& skeleton);

}  // namespace charsim::model
