# Issue 5's two long train clips with the sampling tracker (no external force), seed 0: CMU 01_01
# (23 s of jumps and turns, about half an hour on one thread) and louise (30 s: a one-legged
# stand, a walk onto a treadmill's deck and 20 s of running on its belt, about 45 min), each with
# one search: both have flight in them, and the default flight_restarts (5 whole searches) would
# take five times as long.
#   charsim experiment configs/experiments/sampling_targets_long.yaml --jobs 2
description: the sampling tracker on the long train clips, seed 0
motions:
  - ../../../shared/mocap/train/cmu_01_01_jumps_turn.bvh
  - ../../../shared/mocap/train/arena_louise.bvh
base:
  set: {control.tracker: sampling, control.sampling.flight_restarts: 1}
seeds: [0]
output: ../../out/experiments/sampling_targets_long
