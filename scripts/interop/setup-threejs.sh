#!/usr/bin/env bash
# Installs three.js and the Khronos glTF validator from the npm registry into build/interop (not
# part of the build; needs node, npm and the network) so that Interop.ThreejsReadsOurGlb... and
# Interop.KhronosValidatorAcceptsOurGlb run instead of skipping.
set -euo pipefail
cd "$(dirname "$0")/../.."
mkdir -p build/interop
cp scripts/interop/threejs_gltf_positions.mjs scripts/interop/validate_gltf.mjs build/interop/
cd build/interop
[ -f package.json ] || echo '{"private": true, "type": "module"}' > package.json
npm install --no-audit --no-fund three@0.160.0 gltf-validator@2.0.0-dev.3.10 >/dev/null
echo "three.js $(node -e 'console.log(require("three/package.json").version)' 2>/dev/null || echo installed) in build/interop"
