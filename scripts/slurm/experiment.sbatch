#!/usr/bin/env bash
# Spread a charsim experiment over a Slurm array: one shard per array task, then merge.
#
#   sbatch --array=0-15 scripts/slurm/experiment.sbatch configs/experiments/mocap_assist.yaml out/exp
#   # when all tasks are done:
#   build/charsim experiment merge out/exp/shard-* --out out/exp
#
# Each task runs shard $SLURM_ARRAY_TASK_ID of $SLURM_ARRAY_TASK_COUNT into OUT/shard-<id>, with as
# many parallel runs as the task has CPUs; --resume makes a re-submitted array skip finished runs.
#SBATCH --job-name=charsim-experiment
#SBATCH --cpus-per-task=2
#SBATCH --time=02:00:00
#SBATCH --output=charsim-%A_%a.log
set -euo pipefail
experiment="${1:?usage: sbatch --array=0-(N-1) experiment.sbatch EXPERIMENT.yaml OUT_DIR}"
out="${2:?usage: sbatch --array=0-(N-1) experiment.sbatch EXPERIMENT.yaml OUT_DIR}"
charsim="${CHARSIM:-build/charsim}"
id="${SLURM_ARRAY_TASK_ID:?not in a Slurm array task}"
count="${SLURM_ARRAY_TASK_COUNT:?not in a Slurm array task}"
"$charsim" experiment "$experiment" --shard "$id/$count" --jobs "${SLURM_CPUS_PER_TASK:-1}" \
  --out "$out/shard-$id" --resume
