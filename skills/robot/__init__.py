"""Robot skill library: UR kinematics, motion maths, arm backends (simulated, ur-rtde)."""
