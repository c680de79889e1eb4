# Line 4: line 3's simulated cell with a fourth station (tutorial step 2, docs/tutorial/2-add-a-station.md).
# Everything above the last station is line 3's scene (tasks/line3.scene.yaml), unchanged.
format: scene/1
# The cell's error sources (skills/sim/error_model.py, each with its published default): realistic
# (all on) or ideal (all off), then per-source switches or overrides, e.g. `tool_sag: false`.
error_model: {profile: realistic}
seed: 11
start_pose:
  position_mm: [300, 0, 800]
  look_at_mm: [1200, 0, 400]
stations:
  - code: "020812"
    hole: {position_mm: [1230, -520, 420], facing: [-1.0, 0.55, 0.2], diameter_mm: 10.04}
    target: {offset_mm: [62, -20], spin_deg: 25, tilt_deg: 3}
    decoys: [{code: "030912", offset_mm: [-260, 140], spin_deg: 40}]
    blobs: 6
    plate: {grey: 30, texture_grey: 1.0}
    surface: {grey: 85, size_mm: [900, 700], texture_grey: 3, texture_mm: 8}
  - code: "010812"
    hole: {position_mm: [1120, 270, 60], facing: [-0.5, -0.1, 1.0], diameter_mm: 10.20}
    target: {offset_mm: [62, -20], spin_deg: -10, tilt_deg: 2}
    decoys: [{code: "061015", offset_mm: [200, -180], spin_deg: -70}]
    blobs: 6
    plate: {grey: 35, texture_grey: 1.0}
    surface: {grey: 70, size_mm: [800, 800], texture_grey: 3, texture_mm: 8, step_grey: 45, step_x_mm: 260}
  - code: "031012"
    hole: {position_mm: [950, 960, 560], facing: [-0.6, -1.0, 0.1], diameter_mm: 10.98}
    target: {offset_mm: [62, -20], spin_deg: 5, tilt_deg: 4}
    blobs: 6
    plate: {grey: 40, texture_grey: 1.0}
    surface: {grey: 100, size_mm: [700, 700], texture_grey: 4, texture_mm: 8}
  # The new station: a hole in a wall above station 020812, facing the robot.
  - code: "040507"
    hole: {position_mm: [1250, 0, 900], facing: [-1.0, 0.0, 0.1], diameter_mm: 10.10}
    target: {offset_mm: [62, -20], spin_deg: 15, tilt_deg: 2}
    blobs: 4
    plate: {grey: 35, texture_grey: 1.0}
    surface: {grey: 90, size_mm: [400, 300], texture_grey: 3, texture_mm: 8}
