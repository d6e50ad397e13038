#!/usr/bin/env bash
# `make bench`: Google Benchmark numbers for the README (BVH parse, FK, tracking overhead, the
# sampling tracker's speed on walks), then a
# timed CLI run of the assisted CMU walk when ../shared is present.
set -euo pipefail
build="${1:-build}"
"$build/charsim_bench" --benchmark_repetitions=3 --benchmark_report_aggregates_only=true --benchmark_filter='Parse|Forward'
"$build/charsim_bench" --benchmark_filter='Overhead'
"$build/charsim_bench" --benchmark_filter='Sampling'
clip=../shared/mocap/train/cmu_12_01_walk.bvh
if [ -f "$clip" ]; then
  tmp=$(mktemp -d)
  "$build/charsim" track "$clip" --set control.assist.enabled=true -o "$tmp/out.bvh" --report "$tmp/r.json" --quiet
  python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print('cmu_12_01_walk assisted: realtime_factor %.2f (loop %.3f s, physics %.3f s, compile %.3f s)' % (r['realtime_factor'], r['loop_s'], r['physics_s'], r['compile_s']))" "$tmp/r.json" 2>/dev/null || true
  rm -rf "$tmp"
fi
