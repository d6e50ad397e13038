sim:
  timestep: fast
