"""Journals: the file a run writes tick by tick (``format``), recording a tree into it (``recording``),
re-executing a tree against it (``replay``) and comparing recorded with replayed values
(``tolerance``).

``from executive.journal import read_journal, Journal`` keeps working: the package re-exports the
file format's names.

May import: ``executive.trees``, ``executive.faults``, ``skills``.
"""

from executive.journal.format import *  # noqa: F401,F403
from executive.journal.format import __all__  # noqa: F401
