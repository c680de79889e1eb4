"""Vision skill library: coded targets, camera models, detection, decoding, pose, calibration maths."""
