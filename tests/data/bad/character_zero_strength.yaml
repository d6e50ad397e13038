roles:
  thigh: {strength: 0}
