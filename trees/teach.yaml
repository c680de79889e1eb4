format: tree/1
doc: >
  Teach the task table (paper Table 1): for every target, hold it pre-aligned on the tool, measure it
  with the local camera, then write the table.
root:
  sequence: teach
  memory: true
  children:
    - for_each: targets
      as: target
      subtree: teach_target.yaml
      params: {code: "{target.code}", frames: "{frames}"}
    - write_task_table: write
      params: {output: "{output}"}
