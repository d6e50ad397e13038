# Issue 5's targets, as a batch: the sampling tracker (no external force) on the six short train
# clips that walk, run or jump, seeds 0-2 (18 runs; from ../shared/mocap/train). With --jobs 2
# each run gets one search thread (the bits do not depend on it); expect 1.5-2 h on this 2-core
# VM (from the twenty-fifth session's runs). results.csv has one row per run (success, mpjpe_m,
# backtracks, ...); the summary gives the mean over all 18. The two long clips are in
# sampling_targets_long.yaml.
#   charsim experiment configs/experiments/sampling_targets.yaml --jobs 2
description: the sampling tracker on the short walking, running and jumping train clips, seeds 0-2
motions:
  - ../../../shared/mocap/train/cmu_12_01_walk.bvh
  - ../../../shared/mocap/train/sfu_0005_walking001.bvh
  - ../../../shared/mocap/train/mass_run.bvh
  - ../../../shared/mocap/train/animdraw_fair1_jumping.bvh
  - ../../../shared/mocap/train/cmu_131_03_hop_3dsmax.bvh
  - ../../../shared/mocap/train/milad_6ch_xyz.bvh
base:
  set: {control.tracker: sampling}
seeds: [0, 1, 2]
output: ../../out/experiments/sampling_targets
