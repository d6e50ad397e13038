skeleton: ../../../configs/skeletons/human.yaml
keys:
  - {time: 1.0}
  - {time: 0.5}
