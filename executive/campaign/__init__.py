"""Campaigns: many seeded ``run-tree`` runs on Dask distributed (``runner``; a LocalCluster by default,
a scheduler's address for a cluster), the randomized fault campaign (``faults``), the invariants
checked on every run's journal (``invariants``) and the fork server the run processes start from
(``forkserver``: it runs ``python -m executive.cli`` children, and imports that module by name only to
warm up).

``from executive.campaign import Campaign, Variation, run_campaign`` and ``python -m executive.campaign``
are the public API; the code is in ``runner``.

May import: ``executive.trees``, ``executive.faults``, ``executive.journal``, ``executive.run``; ``skills``.
"""

from executive.campaign.runner import *  # noqa: F401,F403
from executive.campaign.runner import __all__  # noqa: F401
