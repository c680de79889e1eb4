"""keywords_taken: newer keywords reach only the backend methods that know them."""

from __future__ import annotations

import functools

from skills.signatures import keywords_taken


def test_only_the_keywords_a_method_takes_are_passed():
    def old(camera, code, dots_mm=None, M2C_expected=None):
        return camera

    def new(camera, code, dots_mm=None, M2C_expected=None, taught_px=None, M2C_taught=None):
        return camera

    def anything(camera, *args, **kwargs):
        return camera

    assert keywords_taken(old, taught_px=1, M2C_taught=2) == {}
    assert keywords_taken(new, taught_px=1, M2C_taught=2) == {"taught_px": 1, "M2C_taught": 2}
    assert keywords_taken(anything, taught_px=1) == {"taught_px": 1}
    assert keywords_taken(functools.wraps(old)(lambda *a, **k: old(*a, **k)), taught_px=1) == {}  # read through __wrapped__
    assert keywords_taken(len, taught_px=1) == {}  # a builtin whose signature cannot be read: nothing new
