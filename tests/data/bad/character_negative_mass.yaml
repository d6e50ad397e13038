mass: -70
