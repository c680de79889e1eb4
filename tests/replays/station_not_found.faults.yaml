format: faults/1
doc: Neither camera ever shows target 010812; the start-pose search sweeps every view and comes back,
  that station fails cleanly (not found) and the job completes the others, as trees/station.yaml says.
faults:
  - when: {tick: 1}
    global_camera: {hide_code: "010812"}
  - when: {tick: 1}
    local_camera: {hide_code: "010812"}
