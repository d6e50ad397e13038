# Run: blender -b --factory-startup --python blender_gltf_positions.py -- IN.glb OUT.csv FPS
# Imports IN.glb with Blender's own glTF importer at FPS frames per second and writes every
# bone's head (world position) per animation frame, in glTF's axes (Y up) and metres, as CSV
# frame,joint,x,y,z. Used by the Interop tests.
import bpy, sys
# Debian's Blender 3.4 glTF add-on uses numpy.bool, which Debian 12's numpy 1.24 removed.
import numpy
if not hasattr(numpy, 'bool') or numpy.bool is not bool:
    numpy.bool = bool
argv = sys.argv[sys.argv.index('--') + 1:]
src, dst, fps = argv[0], argv[1], int(argv[2])
for o in list(bpy.data.objects):
    bpy.data.objects.remove(o, do_unlink=True)
scene = bpy.context.scene
scene.render.fps = fps
scene.render.fps_base = 1.0
bpy.ops.import_scene.gltf(filepath=src)
arm = [o for o in scene.objects if o.type == 'ARMATURE'][0]
act = arm.animation_data.action
f0, f1 = (int(round(v)) for v in act.frame_range)
meshes = [o for o in scene.objects if o.type == 'MESH']
with open(dst, 'w') as out:
    out.write('frame,joint,x,y,z\n')
    for f in range(f0, f1 + 1):
        scene.frame_set(f)
        for pb in arm.pose.bones:
            p = arm.matrix_world @ pb.head
            # Blender Z-up (x, y, z) is glTF (x, z, -y)
            out.write(f'{f - f0},{pb.name},{p.x:.6f},{p.z:.6f},{-p.y:.6f}\n')
print(f'charsim-interop: {len(arm.pose.bones)} bones, frames {f0}..{f1}, {len(meshes)} meshes, '
      f'{sum(len(m.data.vertices) for m in meshes)} vertices')
