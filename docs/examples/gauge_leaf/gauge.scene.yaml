# The simulated cell of the gauge example: one station (the gauge needs no camera, but a simulated
# cell has an arm, cameras and a scene). Positions in mm in the robot base frame.
format: scene/1
error_model: {profile: ideal}
seed: 1
start_pose:
  position_mm: [300, 0, 800]
  look_at_mm: [1200, 0, 400]
stations:
  - code: "020812"
    hole: {position_mm: [1230, -520, 420], facing: [-1.0, 0.55, 0.2], diameter_mm: 10.04}
    target: {offset_mm: [62, -20], spin_deg: 25, tilt_deg: 3}
