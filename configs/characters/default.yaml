# The default character: what `character:` in configs/defaults.yaml already says, written out as an
# example of a character file (`charsim track --character FILE`). A character file holds the keys
# of `character:` in defaults.yaml; any of them may be left out.
mass: 70              # kg
height_scale: 1.0
strength_scale: 1.0
friction: 1.0
roles:
  shin: {dof: hinge3}
joints: {}
