"""The simulated cell: world of stations, camera rig and renderer (ground truth stays in here)."""
