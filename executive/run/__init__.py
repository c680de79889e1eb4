"""Running a job: the backends (simulated cell or a real robot and cameras), checks before anything
moves (``preflight``), the run itself and resume (``job``, with ``record_job``), what a person sees on
the console and the log file (``console``, ``report``), and the replay of a job's journal file
(``replay``). The ``run-tree`` command line is ``executive.cli``, above every room.

May import: ``executive.trees``, ``executive.leaves``, ``executive.faults``, ``executive.journal``;
``skills``.
"""
