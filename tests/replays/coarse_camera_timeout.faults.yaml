format: faults/1
doc: The global camera gives no frame twice as the second station's coarse move captures; the
  capture is retried and the station aligns.
faults:
  - when: {running: "*/station[010812]/*/coarse"}
    global_camera: {timeout: 2}
