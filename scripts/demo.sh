#!/usr/bin/env bash
# `make demo`: the main job on the embedded default motion (the keyframed 5 s walk), unassisted,
# then the same with root assistance; writes BVH files and reports into out/ and prints a summary.
set -euo pipefail
build="${1:-build}"
mkdir -p out
"$build/charsim" track -o out/walk_sim.bvh --report out/walk_report.json --frames-csv out/walk_frames.csv
"$build/charsim" track --set control.assist.enabled=true -o out/walk_assisted.bvh --report out/walk_assisted_report.json
"$build/charsim" track configs/motions/squat.yaml -o out/squat_sim.bvh --report out/squat_report.json
echo "demo: outputs in out/ (open the .bvh files in Blender next to out/walk_reference.bvh)"
"$build/charsim" convert configs/motions/walk.yaml out/walk_reference.bvh 2>/dev/null
