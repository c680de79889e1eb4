format: tree/1
doc: >
  Teach the task table (paper Table 1): for every target, hold it pre-aligned on the tool, measure it
  with the local camera, then write the table. With teach_mountings > 1 each target is seated on the
  tool that many times and measured at each; its entry is the mean, and the spread goes to the log and
  the table's notes (on a real cell the operator remounts the target by hand at each prompt).
params:
  teach_mountings: {type: int, default: 4, doc: "times each target is seated on the tool and measured (1-20); the entry is their mean (4: bench/alignment.py, README)"}
root:
  sequence: teach
  memory: true
  children:
    - for_each: targets
      as: target
      subtree: teach_target.yaml
      params: {code: "{target.code}", frames: "{frames}", mountings: "{teach_mountings}"}
    - write_task_table: write
      params: {output: "{output}"}
