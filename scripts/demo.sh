#!/usr/bin/env bash
# `make demo`: the main job, `charsim track` on the embedded default motion (the keyframed 5 s
# walk) with the sampling tracker (no external force), writing out/walk_sim.bvh,
# out/walk_report.json and out/walk_frames.csv, and printing its one-paragraph summary.
set -euo pipefail
build="${1:-build}"
mkdir -p out
"$build/charsim" track --set control.tracker=sampling \
  -o out/walk_sim.bvh --report out/walk_report.json --frames-csv out/walk_frames.csv
