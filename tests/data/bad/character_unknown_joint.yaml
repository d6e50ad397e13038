joints:
  LeftKnee: {dof: hinge}
