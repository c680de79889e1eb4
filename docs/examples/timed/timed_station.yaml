format: tree/1
doc: >
  One station of trees/station.yaml with a time limit (tutorial step 3): when the station takes longer
  than station_seconds on the job's clock, its motion is cancelled and the station fails, which stops
  the line.
params:
  code: {type: str, doc: the station's target code (a task-table entry)}
  transit: {type: str, default: joint, doc: "moves to known poses: joint or linear"}
  station_seconds: {type: float, default: 60.0, unit: s, doc: the longest a station may take}
root:
  timeout: "timed[{code}]"
  seconds: "{station_seconds}"
  child:
    subtree: ../../../trees/station.yaml
    params: {code: "{code}", transit: "{transit}"}
