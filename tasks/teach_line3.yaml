# Teach line 3's task table: `run-tree tasks/teach_line3.yaml` writes tasks/line3.tasktable.yaml.
format: task/1
name: teach_line3
tree: ../trees/teach.yaml
calibration: rig.calibration.yaml
cell: {kind: sim, scene: line3.scene.yaml, seed: 20221213}
safety:
  workspace_mm: {min: [-1400, -1400, -300], max: [1400, 1400, 1600]}
  max_step_mm: 100
  max_step_deg: 10
  max_speed_mm_s: 100
  max_acc_mm_s2: 500
parameters:
  targets: ["020812", "010812", "031012"]
  frames: 5
  output: line3.tasktable.yaml
