joints:
  LeftLeg: {limits: [[90, 10]]}
