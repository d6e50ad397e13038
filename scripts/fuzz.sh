#!/usr/bin/env bash
# `make fuzz FUZZ_SECONDS=N` builds the libFuzzer targets (tests/fuzz: BVH, keyframe, config, experiment) with
# clang (ASan + UBSan) in the sanitized build, then calls this script with N and that build's
# folder: it runs each target for N seconds on a fresh corpus seeded with ../shared/mocap (edge
# files and the first 20 kB of each train clip, when present), tests/data/bad and the project's
# configs. A crash, a leak, a sanitizer report or an input (at most 64 kB) slower than 2 s fails
# the run. Further arguments name the targets to run (make fuzz passes FUZZ_TARGETS; CI: bvh
# keyframe); none: every target.
set -euo pipefail
seconds="${1:-60}"
build="${2:?usage: fuzz.sh SECONDS BUILD_DIR [TARGET...] (make fuzz passes the first two)}"
shift 2
only=("$@")
corpus="$build/corpus"
rm -rf "$corpus"
mkdir -p "$corpus"/bvh "$corpus"/keyframe "$corpus"/config "$corpus"/experiment
for f in ../shared/mocap/edge/*.bvh; do [ -f "$f" ] && cp "$f" "$corpus/bvh/"; done
for f in ../shared/mocap/train/*.bvh; do [ -f "$f" ] && head -c 20000 "$f" > "$corpus/bvh/head_$(basename "$f")"; done
cp tests/data/bad/*.bvh "$corpus/bvh/"
cp configs/motions/*.yaml tests/data/bad/*.yaml "$corpus/keyframe/"
cp configs/*.yaml configs/characters/*.yaml configs/experiments/*.yaml tests/data/bad/*.yaml "$corpus/config/"
cp configs/experiments/*.yaml tests/data/bad/experiment_*.yaml "$corpus/experiment/"
# The targets are the ones tests/fuzz/CMakeLists.txt builds; each needs its seed corpus above.
[ -f "$build/fuzz/targets.txt" ] || { echo "fuzz: $build/fuzz/targets.txt is missing (run make fuzz)" >&2; exit 1; }
if [ ${#only[@]} -eq 0 ]; then
  mapfile -t only < <(grep -v '^$' "$build/fuzz/targets.txt")
else
  for t in "${only[@]}"; do
    grep -qx "$t" "$build/fuzz/targets.txt" || { echo "fuzz: no target '$t' (see tests/fuzz/CMakeLists.txt)" >&2; exit 1; }
  done
fi
for target in "${only[@]}"; do
  [ -x "$build/fuzz/${target}_fuzz" ] || { echo "fuzz: $build/fuzz/${target}_fuzz is not built (run make fuzz)" >&2; exit 1; }
  [ -d "$corpus/$target" ] || { echo "fuzz: no seed corpus for the target $target (add one to scripts/fuzz.sh)" >&2; exit 1; }
  echo "fuzz: $target for ${seconds} s"
  "$build/fuzz/${target}_fuzz" -max_total_time="$seconds" -timeout=2 -rss_limit_mb=4096 -max_len=65536 \
    -print_final_stats=1 "$corpus/$target" 2>&1 | grep -E "stat::number_of_executed_units|ERROR|SUMMARY" || true
  # libFuzzer writes crash-*/leak-*/timeout-*/oom-* files for its findings.
  if [ -n "$(find . -maxdepth 1 \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' -o -name 'oom-*' \) -print -quit)" ]; then
    echo "fuzz: $target found a failing input:" crash-* leak-* timeout-* oom-* >&2
    exit 1
  fi
done
echo "fuzz: no findings"
