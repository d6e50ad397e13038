// node validate_gltf.mjs IN.glb — the Khronos glTF validator (npm gltf-validator) on IN.glb;
// prints the counts of errors, warnings, infos and hints and the first messages, as JSON.
import fs from 'node:fs';
import validator from 'gltf-validator';
const data = new Uint8Array(fs.readFileSync(process.argv[2]));
const report = await validator.validateBytes(data);
const i = report.issues;
console.log(JSON.stringify({errors: i.numErrors, warnings: i.numWarnings, infos: i.numInfos, hints: i.numHints,
  messages: i.messages.slice(0, 10).map((m) => `${m.severity} ${m.code} ${m.pointer || ''} ${m.message}`)}));
