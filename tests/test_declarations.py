"""Declared parameters: types, finite numbers, ranges (what run-tree --skills shows)."""

from __future__ import annotations

import pytest

from executive.trees.declarations import Param
from executive.run.preflight import robot_address_problem


class TestRanges:
    THETA = Param("theta_deg", float, 0.1, "deg", above=0.0, maximum=10.0)

    @pytest.mark.parametrize("value", [0, 0.0, -1, 10.5, float("nan"), float("inf"), 10**400, "0.1", True, None])
    def test_out_of_range_or_not_a_finite_number(self, value):
        expected, _ = self.THETA.check(value)
        assert expected == "number (deg) in (0, 10]"

    @pytest.mark.parametrize("value", [1e-9, 0.1, 10, 10.0])
    def test_in_range(self, value):
        assert self.THETA.check(value) == (None, float(value))

    @pytest.mark.parametrize(("param", "text"), [
        (Param("n", int, 1, minimum=1, maximum=1000), "integer in [1, 1000]"),
        (Param("s", float, 0.0, "s", minimum=0.0), "number (s) >= 0"),
        (Param("x", float, 0.0, above=0.0), "number > 0"),
        (Param("y", float, 0.0, maximum=5.5), "number <= 5.5"),
        (Param("seed", int, 0, minimum=0, maximum=2**63 - 1), "integer in [0, 9223372036854775807]"),
    ])
    def test_expected_text_states_the_range(self, param, text):
        assert param.expected() == text

    def test_an_integer_parameter_refuses_a_float(self):
        assert Param("n", int, 1, minimum=1).check(2.0)[0] == "integer >= 1"


class TestRobotAddress:
    @pytest.mark.parametrize("uri", ["ur://10.0.0.2", "ur://robot.cell-3.local", "ur://[::1]", "ur://127.0.0.2/"])
    def test_good(self, uri):
        assert robot_address_problem(uri) is None

    @pytest.mark.parametrize("uri", ["ur://bad host", "ur://", "http://10.0.0.2", "ur://10.0.0.2:30004", "ur://-x",
                                     "ur://a..b", "ur://" + "a" * 300, "10.0.0.2", None, 7])
    def test_bad(self, uri):
        assert robot_address_problem(uri)

