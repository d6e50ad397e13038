# A weaker, lighter character: 55 kg at 70 % strength, knees and elbows as single hinges.
mass: 55
strength_scale: 0.7
roles:
  shin: {dof: hinge}
  forearm: {dof: hinge}
