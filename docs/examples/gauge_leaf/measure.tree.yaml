format: tree/1
doc: Read the dial gauge on the fixture, then check that the reading is on the blackboard.
root:
  sequence: measure
  children:
    - read_gauge: depth
      params: {timeout_s: 1.0, minimum_mm: 2.0, maximum_mm: 3.0, simulated_mm: 2.5}
      ports: {value: "fixture/depth_mm"}
    - check_blackboard: recorded
      ports: {key: "fixture/depth_mm"}
