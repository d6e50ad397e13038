# Every train clip of ../shared/mocap (when present), with and without root assistance, paired with
# feedforward on and off (zip): 11 clips x 2 rows.
#   charsim experiment configs/experiments/mocap_assist.yaml --jobs 2
motions: ["../../../shared/mocap/train/*.bvh"]
zip:
  control.assist.enabled: [true, true]
  control.feedforward: [false, true]
output: ../../out/experiments/mocap_assist
