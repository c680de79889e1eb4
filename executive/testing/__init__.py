"""The test API: :class:`Harness` ticks a tree or a task one tick at a time on a clock the test
controls, with fakes, stand-ins or the simulated cell, and injects faults; toy leaves and a toy tree
for tests of the executive itself.

``from executive.testing import Harness`` is the public API; the code is in ``harness``.

May import: every other room; ``skills``.
"""

from executive.testing.harness import *  # noqa: F401,F403
from executive.testing.harness import __all__  # noqa: F401
