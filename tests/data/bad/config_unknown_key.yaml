control:
  kp_scal: 2
