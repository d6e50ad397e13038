# An example experiment: two keyframed motions x 2 gain scales x 2 strength scales, one seed.
#   charsim experiment configs/experiments/gains.yaml --jobs 2
description: stable-PD gains and strength on the embedded stand and wave
motions: [../motions/stand.yaml, ../motions/wave.yaml]
base:
  set: {output.stop_on_fall: true}
sweep:
  control.kp_scale: [0.5, 1.0]
  character.strength_scale: [0.8, 1.0]
seeds: [0]
output: ../../out/experiments/gains
