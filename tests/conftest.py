"""Shared fixtures: every test starts with an empty py_trees blackboard and default structlog."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
import structlog
from hypothesis import settings


@pytest.fixture(autouse=True)
def _clean_globals():
    """Clear py_trees' global blackboard and structlog's configuration around every test."""
    py_trees.blackboard.Blackboard.enable_activity_stream(maximum_size=0)
    py_trees.blackboard.Blackboard.disable_activity_stream()
    py_trees.blackboard.Blackboard.clear()
    structlog.reset_defaults()
    yield
    py_trees.blackboard.Blackboard.clear()
    structlog.reset_defaults()


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator: same seed, same test."""
    return np.random.default_rng(20221213)


# Hypothesis keeps no example database (it would write .hypothesis/ into the project): every run
# draws afresh, and a failure prints its example.
settings.register_profile("project", database=None)
settings.load_profile("project")
