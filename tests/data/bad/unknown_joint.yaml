skeleton: ../../../configs/skeletons/human.yaml
keys:
  - {time: 0, joints: {LeftKnee: 30}}
