format: tree/1
doc: One station; every key is under station/{code}/ so stations do not share state.
params:
  code: {type: str, doc: the station's target code}
  attempts: {type: int, default: 3, doc: fine-servo attempts with a retreat in between}
  servo_timeout_s: {type: float, default: 30.0, unit: s}
root:
  sequence: "station[{code}]"
  memory: true
  children:
    - selector: skip_if_aligned
      memory: false
      children:
        - check_blackboard: aligned
          ports: {key: "station/{code}/aligned"}
          params: {equals: true}
        - sequence: align
          memory: true
          children:
            - check_blackboard: has_start_pose
              ports: {key: start_poses}
            - move_to_start_pose: to_start
              params: {code: "{code}"}
              ports: {waypoints: "station/{code}/waypoints"}
            - wait: settle
              params: {seconds: 0.2}
            - one_shot: coarse_once
              child:
                global_coarse_move: coarse
                ports: {waypoints: "station/{code}/waypoints"}
            - retry: fine_with_retreat
              n: "{attempts}"
              child:
                selector: servo_or_retreat
                children:
                  - timeout: servo_time
                    seconds: "{servo_timeout_s}"
                    child:
                      local_fine_servo: fine_servo
                      params: {theta_deg: "{theta_deg}", L_mm: "{L_mm}"}
                      ports:
                        waypoints: "station/{code}/waypoints"
                        aligned: "station/{code}/aligned"
                  - sequence: recover
                    children:
                      - retreat_to_waypoint: retreat
                        ports: {waypoints: "station/{code}/waypoints"}
                      - failure: try_again
    - force_success: leave_anyway
      child:
        next_station: leave
