"""Comparing journal values: floats within a tolerance, everything else exactly; where they differ."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from executive.journal import encode
from executive.journal.tolerance import DEFAULT, Tolerance, first_difference, values_match


@dataclass(frozen=True)
class Measured:
    lateral_mm: float
    centre_px: tuple
    insertable: bool


class TestTolerance:
    def test_last_bit_differences_match(self):
        """Two floats one ulp apart match under the default tolerance and not under bit-exact."""
        a = 103.00616882658787
        b = math.nextafter(a, 0.0)
        assert DEFAULT.floats_match(a, b)
        assert not Tolerance.exact().floats_match(a, b)

    def test_relative_and_absolute_bounds(self):
        """|a - b| <= abs + rel * max(|a|, |b|), no more."""
        tolerance = Tolerance(rel=1e-6, abs=1e-3)
        assert tolerance.floats_match(1000.0, 1000.0 + 1e-3 + 1e-3 * 0.999)
        assert not tolerance.floats_match(1000.0, 1000.0 + 1e-3 + 1e-3 * 1.01)
        assert tolerance.floats_match(0.0, 0.999e-3)
        assert not tolerance.floats_match(0.0, 1.01e-3)

    def test_nan_and_infinity(self):
        """NaN matches only NaN; an infinity only the same infinity, whatever the tolerance."""
        wide = Tolerance(rel=1.0, abs=1e300)
        assert wide.floats_match(math.nan, math.nan)
        assert not wide.floats_match(math.nan, 1.0)
        assert wide.floats_match(math.inf, math.inf)
        assert not wide.floats_match(math.inf, -math.inf)
        assert not wide.floats_match(math.inf, 1e308)

    @pytest.mark.parametrize("rel, abs_", [(-1e-9, 0.0), (0.0, math.nan), (math.inf, 0.0), ("1e-9", 0.0)])
    def test_bad_tolerances_are_refused(self, rel, abs_):
        """A negative, NaN, infinite or non-numeric tolerance says which and what it got."""
        with pytest.raises(ValueError, match="tolerance"):
            Tolerance(rel, abs_)


class TestFirstDifference:
    def test_names_the_element_of_an_array(self):
        """A pose matrix that differs in one element: the element index and both values in full."""
        pose = np.eye(4)
        pose[1, 3] = 103.00616882658787
        other = pose.copy()
        other[1, 3] += 1e-3
        found = first_difference(encode([pose, 150.0]), encode([other, 150.0]), DEFAULT, "args")
        assert found is not None
        assert found.where == "args[0][1][3]"
        assert found.recorded == 103.00616882658787 and found.replayed == other[1, 3]
        assert found.distance == pytest.approx(1e-3)
        text = found.describe(DEFAULT)
        assert "103.00616882658787" in text and repr(float(other[1, 3])) in text and "apart by 0.001" in text

    def test_names_the_field_of_a_dataclass(self):
        """Dataclass fields are named by field."""
        a = Measured(lateral_mm=0.05, centre_px=(10.0, 20.0), insertable=True)
        assert first_difference(encode(a), encode(Measured(0.05, (10.0, 20.0), False))).where == ".insertable"
        assert first_difference(encode(a), encode(Measured(0.05, (10.0, 20.5), True))).where == ".centre_px[1]"

    @pytest.mark.parametrize("a, b, where", [
        (1, 1.0, ""),                      # type: an int is not a float
        ([1.0, 2.0], [1.0], " (length)"),  # structure
        ({"x": 1.0}, {"y": 1.0}, " (fields)"),
        ("020812", "020813", ""),          # strings exactly
        (3, 4, ""),                        # integers exactly
        (True, False, ""),
    ])
    def test_everything_but_floats_compares_exactly(self, a, b, where):
        """Strings, integers, booleans, types and structure differ whatever the tolerance."""
        found = first_difference(encode(a), encode(b), Tolerance(rel=1.0, abs=1e9))
        assert found is not None and found.where == where

    def test_array_dtype_and_shape_compare_exactly(self):
        """An array of another dtype is a difference even when its values are equal."""
        found = first_difference(encode(np.zeros(3)), encode(np.zeros(3, dtype=np.float32)))
        assert found is not None and found.where == " (dtype)"

    @given(st.lists(st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6), min_size=1, max_size=8),
           st.integers(min_value=0, max_value=7), st.floats(min_value=-0.9, max_value=0.9))
    def test_a_perturbation_inside_the_tolerance_matches_and_outside_does_not(self, values, index, fraction):
        """Moving one element by a fraction of its allowance matches; by more than the allowance does not."""
        index %= len(values)
        tolerance = Tolerance(rel=1e-6, abs=1e-6)
        allowance = tolerance.abs + tolerance.rel * abs(values[index])
        inside = list(values)
        inside[index] += fraction * allowance * 0.5
        assert values_match(encode(values), encode(inside), tolerance)
        outside = list(values)
        outside[index] += 3.0 * allowance
        found = first_difference(encode(values), encode(outside), tolerance)
        assert found is not None and found.where == f"[{index}]"
