# Teach line 4's task table: `run-tree docs/examples/line4/teach_line4.yaml` writes line4.tasktable.yaml here.
format: task/1
name: teach_line4
tree: ../../../trees/teach.yaml
calibration: ../../../tasks/rig.calibration.yaml
cell: {kind: sim, scene: line4.scene.yaml, seed: 20221213}
safety:
  workspace_mm: {min: [-1400, -1400, -300], max: [1400, 1400, 1600]}
  max_step_mm: 100
  max_step_deg: 10
  max_speed_mm_s: 100
  max_acc_mm_s2: 500
parameters:
  targets: ["020812", "010812", "031012", "040507"]
  frames: 5
  output: line4.tasktable.yaml
