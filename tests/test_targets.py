"""The coded-target candidate table: the paper's code, 455 codes, no confusion under symmetry or snap error."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from skills.vision import targets


class TestCandidateTable:
    def test_paper_ids(self):
        """Ids 06, 10 and 15 sit where the paper's Table 1 target 061015 has its code dots."""
        assert targets.CANDIDATES_MM[6] == (0.0, 31.0)
        assert targets.CANDIDATES_MM[10] == (15.5, 36.5)
        assert targets.CANDIDATES_MM[15] == (36.5, 0.0)

    def test_at_least_455_codes(self):
        """Fifteen candidates give C(15, 3) = 455 distinct codes."""
        codes = targets.all_codes()
        assert len(codes) >= 455
        assert len(set(codes)) == len(codes)
        assert "061015" in codes and "020812" in codes and "010812" in codes and "031012" in codes

    def test_spacing(self):
        """Candidates are at least the spacing apart, from each other and from every frame dot."""
        points = list(targets.CANDIDATES_MM.values()) + list(targets.FRAME_DOTS_MM.values())
        for p, q in itertools.combinations(points, 2):
            assert np.hypot(p[0] - q[0], p[1] - q[1]) >= targets.CANDIDATE_SPACING_MM - 1e-9, (p, q)

    def test_mirror_images_are_not_candidates(self):
        """Mirrors across the O-C-D diagonal are far from all candidates, but for the paper's pair 06/15."""
        close = set()
        for i, (x, y) in targets.CANDIDATES_MM.items():
            for j, q in targets.CANDIDATES_MM.items():
                if np.hypot(y - q[0], x - q[1]) < targets.CANDIDATE_SPACING_MM:
                    close.add((i, j))
        assert close == {(6, 15), (15, 6)}

    def test_no_candidate_near_the_diagonal(self):
        """No code dot can pose as a frame dot on the O-C-D line."""
        for x, y in targets.CANDIDATES_MM.values():
            assert abs(x - y) / np.sqrt(2) >= 4.0


class TestExhaustiveSymmetryCheck:
    """Every code snaps to itself under any snap error below half the spacing, and its mirror snaps to nothing."""

    DIRECTIONS = [np.array([np.cos(a), np.sin(a)]) for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)]

    @pytest.mark.parametrize("code", targets.all_codes())
    def test_code(self, code):
        code_xy = targets.nominal_dots(code)[5:, :2]
        assert targets.snap_code_dots(code_xy) == code
        error = 0.999 * targets.SNAP_RADIUS_MM
        for directions in itertools.product(range(len(self.DIRECTIONS)), repeat=1):
            offset = self.DIRECTIONS[directions[0]] * error
            for k in range(3):
                moved = code_xy.copy()
                moved[k] += offset
                assert targets.snap_code_dots(moved) == code
                mirrored = moved[:, ::-1]
                assert targets.snap_code_dots(mirrored) is None
            # all three dots off at once, in rotated directions
            moved = code_xy + np.stack([self.DIRECTIONS[(directions[0] + 3 * k) % 8] * error for k in range(3)])
            assert targets.snap_code_dots(moved) == code
            assert targets.snap_code_dots(moved[:, ::-1]) is None


class TestCodedTarget:
    def test_parse_errors(self):
        """Malformed codes say what was expected and what came."""
        with pytest.raises(ValueError, match="six digits"):
            targets.parse_code("6105")
        with pytest.raises(ValueError, match=r"id 16 out of range: expected three candidate ids 01-15"):
            targets.parse_code("061016")
        with pytest.raises(ValueError, match="increasing order"):
            targets.parse_code("100615")

    def test_nominal_dots_order(self):
        """Dots come in Table 1 order: O, C, D, B, A, then code dots by id."""
        dots = targets.nominal_dots("061015")
        np.testing.assert_allclose(dots[:, :2], [(0, 0), (15.5, 15.5), (36.5, 36.5), (0, 15.5), (15.5, 0), (0, 31), (15.5, 36.5), (36.5, 0)])

    def test_manufactured_is_seeded(self):
        """The same seed gives the same manufacturing error."""
        a = targets.CodedTarget.manufactured("020812", np.random.default_rng(1))
        b = targets.CodedTarget.manufactured("020812", np.random.default_rng(1))
        np.testing.assert_array_equal(a.dots_mm, b.dots_mm)
        assert 0 < np.max(np.abs(a.dots_mm - targets.nominal_dots("020812"))) < 0.5

    def test_bad_shape(self):
        """Dots of the wrong shape are refused."""
        with pytest.raises(ValueError, match=r"shape \(8, 3\)"):
            targets.CodedTarget("061015", np.zeros((7, 3)))
