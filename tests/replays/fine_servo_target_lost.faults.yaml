format: faults/1
doc: The local camera loses the target as the first station's fine servo starts; the servo gives up
  after two frames, the station retreats to a waypoint and the next attempt aligns.
faults:
  - when: {running: "*/station[020812]/*/fine_servo"}
    local_camera: {lose_target: 2}
