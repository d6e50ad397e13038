# charsim's default human: 21 segments, Y-up, metres, facing +Z, left side at +X.
# 1-DoF knees and elbows, 3-DoF elsewhere; limits in degrees per DoF (in rotation_order for 3-DoF
# joints); strength in N·m per DoF for a 70 kg body (DeepMimic's 45 kg values scaled by 70/45).
# Sign conventions: hip flexion (thigh forward) is negative X, knee flexion positive X, ankle
# dorsiflexion negative X, trunk forward lean positive X, arm down from the T-pose is -Z (left)
# and +Z (right), elbow flexion positive about the hinge axis.
name: human
unit: m
up: y
root_rotation_order: ZXY
segments:
  - {name: Hips, offset: [0, 0.95, 0]}
  - {name: Spine, parent: Hips, offset: [0, 0.10, 0], rotation_order: ZXY,
     limits: [[-30, 30], [-30, 50], [-30, 30]], strength: [310, 310, 310]}
  - {name: Chest, parent: Spine, offset: [0, 0.15, 0], rotation_order: ZXY,
     limits: [[-30, 30], [-30, 50], [-30, 30]], strength: [310, 310, 310]}
  - {name: Neck, parent: Chest, offset: [0, 0.22, 0], rotation_order: ZXY,
     limits: [[-40, 40], [-40, 60], [-70, 70]], strength: [78, 78, 78]}
  - {name: Head, parent: Neck, offset: [0, 0.08, 0], rotation_order: ZXY,
     limits: [[-30, 30], [-30, 30], [-30, 30]], strength: [50, 50, 50], end_site: [0, 0.18, 0]}
  - {name: LeftShoulder, parent: Chest, offset: [0.03, 0.17, 0], rotation_order: ZXY,
     limits: [[-20, 20], [-15, 15], [-20, 20]], strength: [156, 156, 156]}
  - {name: LeftArm, parent: LeftShoulder, offset: [0.15, 0, 0], rotation_order: ZXY,
     limits: [[-100, 90], [-90, 90], [-110, 90]], strength: [156, 156, 156]}
  - {name: LeftForeArm, parent: LeftArm, offset: [0.28, 0, 0], dof: 1, axis: [0, -1, 0],
     limits: [[0, 150]], strength: [93]}
  - {name: LeftHand, parent: LeftForeArm, offset: [0.26, 0, 0], rotation_order: ZXY,
     limits: [[-70, 70], [-40, 40], [-40, 40]], strength: [30, 30, 30], end_site: [0.17, 0, 0]}
  - {name: RightShoulder, parent: Chest, offset: [-0.03, 0.17, 0], rotation_order: ZXY,
     limits: [[-20, 20], [-15, 15], [-20, 20]], strength: [156, 156, 156]}
  - {name: RightArm, parent: RightShoulder, offset: [-0.15, 0, 0], rotation_order: ZXY,
     limits: [[-90, 100], [-90, 90], [-90, 110]], strength: [156, 156, 156]}
  - {name: RightForeArm, parent: RightArm, offset: [-0.28, 0, 0], dof: 1, axis: [0, 1, 0],
     limits: [[0, 150]], strength: [93]}
  - {name: RightHand, parent: RightForeArm, offset: [-0.26, 0, 0], rotation_order: ZXY,
     limits: [[-70, 70], [-40, 40], [-40, 40]], strength: [30, 30, 30], end_site: [-0.17, 0, 0]}
  - {name: LeftUpLeg, parent: Hips, offset: [0.09, -0.05, 0], rotation_order: ZXY,
     limits: [[-40, 60], [-130, 40], [-50, 50]], strength: [310, 310, 310]}
  - {name: LeftLeg, parent: LeftUpLeg, offset: [0, -0.42, 0], dof: 1, axis: [1, 0, 0],
     limits: [[0, 150]], strength: [233]}
  - {name: LeftFoot, parent: LeftLeg, offset: [0, -0.40, 0], rotation_order: ZXY,
     limits: [[-30, 30], [-50, 40], [-30, 30]], strength: [140, 140, 140]}
  - {name: LeftToeBase, parent: LeftFoot, offset: [0, -0.05, 0.13], dof: 0, end_site: [0, 0, 0.06]}
  - {name: RightUpLeg, parent: Hips, offset: [-0.09, -0.05, 0], rotation_order: ZXY,
     limits: [[-60, 40], [-130, 40], [-50, 50]], strength: [310, 310, 310]}
  - {name: RightLeg, parent: RightUpLeg, offset: [0, -0.42, 0], dof: 1, axis: [1, 0, 0],
     limits: [[0, 150]], strength: [233]}
  - {name: RightFoot, parent: RightLeg, offset: [0, -0.40, 0], rotation_order: ZXY,
     limits: [[-30, 30], [-50, 40], [-30, 30]], strength: [140, 140, 140]}
  - {name: RightToeBase, parent: RightFoot, offset: [0, -0.05, 0.13], dof: 0, end_site: [0, 0, 0.06]}
