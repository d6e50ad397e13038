#!/usr/bin/env bash
# Regenerates docs/tracked_walk.png, the README's picture: CMU 12_01 (a walk, ../shared/mocap)
# tracked with root assistance, drawn by `charsim render` at 2.5 s with the reference as a ghost.
set -euo pipefail
cd "$(dirname "$0")/.."
clip=../shared/mocap/train/cmu_12_01_walk.bvh
[ -f "$clip" ] || { echo "readme_picture: $clip is absent" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
build/charsim render "$clip" --track --set control.assist.enabled=true --fps 30 --frames 75:76 \
  --width 640 --height 360 --camera follow --contacts --out "$tmp"
mkdir -p docs
mv "$tmp/frame_000075.png" docs/tracked_walk.png
echo "wrote docs/tracked_walk.png"
