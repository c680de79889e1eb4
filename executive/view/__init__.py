"""Looking at a run after the fact: the self-contained HTML run report (``html``, with ``plots``,
``frames`` re-rendered from the journal on the simulated cell, and the page template) and the MCAP
export for Foxglove and friends (``mcap``, ``foxglove_schemas``), both read from a journal
(``run_data``).

May import: ``executive.trees``, ``executive.journal``, ``executive.run`` (to re-render a simulated run's
frames), ``skills`` (the pictures are drawn in ``skills.vision.snapshots``).
"""
