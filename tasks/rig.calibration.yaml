# Rig calibration: intrinsics of both cameras, the two-camera extrinsic G2P and the hand-eye F2P.
# Lengths mm, angles deg, pixels px; A2B maps frame-A coordinates to frame B. See skills/vision/calibration_file.py.
format: rig-calibration/1
date: 'simulator truth'
seed: 20221213
cameras:
  global:
    image_size: [2448, 2048]
    K:
      - [1753.623188405797,               0.0, 1217.2]
      - [              0.0, 1753.623188405797, 1028.3]
      - [              0.0,               0.0,    1.0]
    distortion: [-0.08, 0.011, 0.0004, -0.0003, 0.0]  # k1, k2, p1, p2, k3
    reprojection_rms_px: 0.0
  local:
    image_size: [2448, 2048]
    K:
      - [2354.0,    0.0, 1259.3]
      - [   0.0, 2354.0, 1063.6]
      - [   0.0,    0.0,    1.0]
    distortion: [-0.04, 0.006, -0.0002, 0.0003, 0.0]  # k1, k2, p1, p2, k3
    reprojection_rms_px: 0.0
G2P:  # global camera to local camera (AX = ZB, refined by reprojection)
  matrix:
    - [   0.9995903369589618,  0.006159985705478839,  0.02795018487198102, -160.69630020310638]
    - [-0.006437732890575522,    0.9999306839209838, 0.009858141231668635,  1.3391292806001454]
    - [-0.027887521465688243, -0.010034038540000702,   0.9995607056187628,    9.96676369661354]
    - [                  0.0,                   0.0,                  0.0,                 1.0]
  std_rotation_deg: [0.0, 0.0, 0.0]
  std_translation_mm: [0.0, 0.0, 0.0]
  reprojection_rms_px: 0.0
F2P:  # flange to local camera (hand-eye AX = XB, refined by reprojection)
  matrix:
    - [    0.9999882265885488, 0.002956646199824742, 0.0038477171853609302,  -75.64997913790012]
    - [ -0.002977421016408993,   0.9999809614950659,  0.005404776729419136, 0.24880453609874786]
    - [-0.0038316639180003727, -0.00541616937077179,    0.9999779914882961,  -59.98158511358379]
    - [                   0.0,                  0.0,                   0.0,                 1.0]
  std_rotation_deg: [0.0, 0.0, 0.0]
  std_translation_mm: [0.0, 0.0, 0.0]
  reprojection_rms_px: 0.0
notes: 'TEMPORARY: written from the simulator''s truth by skills/sim/truth_calibration.py, not calibrated'
