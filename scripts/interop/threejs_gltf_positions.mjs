// node threejs_gltf_positions.mjs IN.glb OUT.csv — loads IN.glb with three.js's GLTFLoader (needs
// `npm install three` where it runs), plays its first animation with an AnimationMixer and writes
// every skin bone's world position per animation sample (glTF axes, metres) as CSV
// frame,joint,x,y,z. Used by the Interop tests.
import fs from 'node:fs';
import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
const [src, dst] = process.argv.slice(2);
const data = fs.readFileSync(src);
const buffer = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
new GLTFLoader().parse(buffer, '', (gltf) => {
  let skinned = null;
  gltf.scene.traverse((o) => { if (o.isSkinnedMesh && !skinned) skinned = o; });
  if (!skinned) { console.error('no skinned mesh'); process.exit(1); }
  const clip = gltf.animations[0];
  const mixer = new THREE.AnimationMixer(gltf.scene);
  const action = mixer.clipAction(clip);
  action.setLoop(THREE.LoopOnce);  // at exactly the clip's duration LoopRepeat would wrap to 0
  action.clampWhenFinished = true;
  action.play();
  const times = clip.tracks[0].times;
  const out = ['frame,joint,x,y,z'];
  const v = new THREE.Vector3();
  for (let f = 0; f < times.length; ++f) {
    mixer.setTime(times[f]);
    gltf.scene.updateMatrixWorld(true);
    for (const b of skinned.skeleton.bones) {
      b.getWorldPosition(v);
      out.push(`${f},${b.name},${v.x.toFixed(6)},${v.y.toFixed(6)},${v.z.toFixed(6)}`);
    }
  }
  fs.writeFileSync(dst, out.join('\n') + '\n');
  console.error(`charsim-interop: ${skinned.skeleton.bones.length} bones, ${times.length} samples, ` +
                `${skinned.geometry.attributes.position.count} vertices`);
}, (err) => { console.error(String(err)); process.exit(1); });
