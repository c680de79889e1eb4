"""Skill libraries for far/near-sight multi-station alignment, usable without the executive.

Lengths are millimetres and angles radians inside the library; transforms are 4x4 float64 arrays
named ``A2B`` (they map coordinates in frame A to frame B).
"""
