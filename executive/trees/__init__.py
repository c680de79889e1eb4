"""Task and tree files and what they become: node kinds, checked trees, ticking.

Holds the task file (``task``), the tree file format (``loader``, ``substitute``),
problems with file:line:column (``problems``), declared parameters and ports (``declarations``), the leaf
base class (``leaf``), built-in composites, decorators and leaves (``builtin``, ``clock_decorators``),
the registry of leaf kinds (``registry``), building a task's checked tree (``prepare``), showing it
(``display``) and ticking it on a clock (``runner``).

May import: ``skills`` (the YAML source helpers, clocks), py_trees. No other room of the executive.
"""
