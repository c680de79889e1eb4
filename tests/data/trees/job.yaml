format: tree/1
doc: A test job like line3's; search once, then one station subtree per task-table station.
root:
  sequence: job
  memory: true
  children:
    - one_shot: search_once
      child:
        search_start_poses: search
    - for_each: stations
      as: station
      subtree: station.yaml
      params: {code: "{station.code}"}
    - success: done
