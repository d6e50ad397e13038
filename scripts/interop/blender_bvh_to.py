# Run: blender -b --factory-startup --python blender_bvh_to.py -- IN.bvh|IN.glb OUT.fbx|OUT.dae
# Imports IN.bvh with Blender's BVH importer (1 file unit = 1 Blender unit, Y up), or IN.glb (a
# skinned mesh too) with its glTF importer, and exports the armature, any mesh and the animation
# with Blender's own FBX or Collada exporter. Makes the committed tests/data/interop files (see
# tests/data/interop/README.md).
import bpy, sys, builtins
import numpy
if not hasattr(numpy, 'bool') or numpy.bool is not bool:
    numpy.bool = bool  # Debian's Blender 3.4 glTF add-on on numpy 1.24
# Debian's Blender 3.4 on Python 3.11: the BVH add-on opens files with mode 'rU'.
_open = builtins.open
builtins.open = lambda f, mode='r', *a, **k: _open(f, mode.replace('U', ''), *a, **k)
argv = sys.argv[sys.argv.index('--') + 1:]
src, dst = argv[0], argv[1]
for o in list(bpy.data.objects):
    bpy.data.objects.remove(o, do_unlink=True)
if src.endswith('.glb'):
    bpy.context.scene.render.fps = int(argv[2]) if len(argv) > 2 else 30
    bpy.ops.import_scene.gltf(filepath=src)
else:
    bpy.ops.import_anim.bvh(filepath=src, global_scale=1.0, use_fps_scale=False, update_scene_fps=True,
                            frame_start=1, rotate_mode='NATIVE', axis_forward='-Z', axis_up='Y',
                            update_scene_duration=True)
arm = [o for o in bpy.context.scene.objects if o.type == 'ARMATURE'][0]
f0, f1 = (int(round(v)) for v in arm.animation_data.action.frame_range)
bpy.context.scene.frame_start, bpy.context.scene.frame_end = f0, f1
if dst.endswith('.fbx'):
    bpy.ops.export_scene.fbx(filepath=dst, object_types={'ARMATURE', 'MESH'}, add_leaf_bones=False, bake_anim=True,
                             bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False, bake_anim_simplify_factor=0.0,
                             axis_forward='-Z', axis_up='Y')
else:
    bpy.ops.wm.collada_export(filepath=dst, include_animations=True, sampling_rate=1, keep_keyframes=False)
print('charsim-interop: wrote', dst)
