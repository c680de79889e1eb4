# The simulated cell for calibrating the rig: no stations, two fixed dot boards. At the start pose
# (the flange looking along base +x, image down = base -z) the local camera sees the local board
# 300 mm ahead and the global camera the global board 1.5 m ahead, turned 12 deg to the image left
# so the local board does not hide it. Positions in mm in the robot base frame.
format: scene/1
# The cell's error sources (skills/sim/error_model.py, each with its published default): realistic
# (all on) or ideal (all off), then per-source switches or overrides, e.g. `tool_sag: false`.
error_model: {profile: realistic}
seed: 5
start_pose:
  position_mm: [600, 0, 700]
  look_at_mm: [1600, 0, 700]
calibration_boards:
  local_board: local
  global_board: global
  local_distance_mm: 300
  global_distance_mm: 1500
  global_aim_deg: [-12, 0]
