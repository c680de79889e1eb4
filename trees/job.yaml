format: tree/1
doc: >
  The multi-station alignment job (paper section 4): search the start poses with the global camera
  once, then align every station of the task table in turn. A station that fails is recorded and the
  job goes on with the next one (see station.yaml to make a failure stop the job instead).
params:
  transit: {type: str, default: joint, doc: "moves to known poses: joint (movej, the path checked) or linear"}
  view_back_mm: {type: float, default: 800.0, doc: "cover search: how far behind the start camera a planned view may stand"}
root:
  sequence: job
  memory: true
  children:
    - selector: search_once
      memory: true
      children:
        - check_blackboard: start_poses_known      # a resumed job keeps the start poses it found
          ports: {key: start_poses}
        - search_start_poses: search
          params: {strategy: "{search_strategy}", transit: "{transit}", view_back_mm: "{view_back_mm}"}
    - for_each: stations
      as: station
      subtree: station.yaml
      params: {code: "{station.code}", transit: "{transit}"}
