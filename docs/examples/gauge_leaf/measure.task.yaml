# Read the gauge once on the simulated cell: run-tree docs/examples/gauge_leaf/measure.task.yaml
format: task/1
name: measure_depth
tree: measure.tree.yaml
leaves: [gauge_leaf.leaves]   # the module of read_gauge: installed, or beside this file
cell: {kind: sim, scene: gauge.scene.yaml, seed: 7}
safety:
  workspace_mm: {min: [-1400, -1400, -200], max: [1400, 1400, 1600]}
  max_step_mm: 600
  max_step_deg: 60
  max_speed_mm_s: 250
  max_acc_mm_s2: 1000
