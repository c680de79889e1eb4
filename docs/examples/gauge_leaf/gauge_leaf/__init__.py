"""An example leaf package for run-tree: ``read_gauge`` reads a dial gauge and writes its value to the
blackboard (see docs/how-to/write-a-leaf.md in the station-align repository)."""
