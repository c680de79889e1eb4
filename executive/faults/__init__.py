"""Fault injection: plans of faults (camera timeouts, lost or second targets, protective stops, dropped
streams...) fired at a tick or when a node runs, from Python or a ``faults/1`` YAML file.

``from executive.faults import FaultPlan, camera_loses_target, when_running`` is the public API;
the code is in ``injection``.

May import: ``executive.trees``, ``skills``.
"""

from executive.faults.injection import *  # noqa: F401,F403
from executive.faults.injection import __all__  # noqa: F401
