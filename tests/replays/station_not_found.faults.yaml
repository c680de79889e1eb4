format: faults/1
doc: From the second station on, the global camera never shows target 010812; that station fails
  cleanly (its attempts find nothing) and the job completes the others, as trees/station.yaml says.
faults:
  - when: {running: "job/station[010812]"}
    global_camera: {hide_code: "010812"}
