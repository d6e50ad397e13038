motions: [../../../configs/motions/stand.yaml]
sweep:
  control.kpscale: [1, 2]
