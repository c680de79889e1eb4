# The same job with no leaves: key: read_gauge comes from the installed package's entry point.
format: task/1
name: measure_depth_installed
tree: measure.tree.yaml
cell: {kind: sim, scene: gauge.scene.yaml, seed: 7}
safety:
  workspace_mm: {min: [-1400, -1400, -200], max: [1400, 1400, 1600]}
  max_step_mm: 600
  max_step_deg: 60
  max_speed_mm_s: 250
  max_acc_mm_s2: 1000
