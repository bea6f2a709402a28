"""Box-plot numbers (Tukey's hinges, as SPSS box plots) and effect-size wording, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.effect import box_summary, vd_a_magnitude


def test_tukey_hinges_odd_and_even() -> None:
    # 1..9: median 5; hinges are the medians of 1..5 and 5..9 → 3 and 7.
    b = box_summary("x", np.arange(1.0, 10.0))
    assert (b.median, b.q1, b.q3) == (5.0, 3.0, 7.0)
    assert (b.whisker_low, b.whisker_high, b.n_outliers) == (1.0, 9.0, 0)
    # 1..8: median 4.5; hinges at depth 2.5 → 2.5 and 6.5.
    b = box_summary("x", np.arange(1.0, 9.0))
    assert (b.median, b.q1, b.q3) == (4.5, 2.5, 6.5)


def test_whiskers_outliers_and_extremes() -> None:
    # n = 11: hinge depth (6 + 1)/2 = 3.5 → (2+3)/2 = 2.5 and (4+5)/2 = 4.5; IQR 2, fences −0.5
    # and 7.5: 8 and 20 are outliers, 20 also beyond 3 IQR (10.5): an extreme.
    xs = np.sort(np.array([1.0, 2, 2, 3, 3, 3, 4, 4, 5, 8, 20]))
    b = box_summary("x", xs)
    assert (b.q1, b.median, b.q3) == (2.5, 3.0, 4.5)
    assert (b.whisker_low, b.whisker_high) == (1.0, 5.0)
    assert (b.n_outliers, b.n_extremes) == (2, 1)
    assert (b.minimum, b.maximum, b.n) == (1.0, 20.0, 11)
    assert b.mean == pytest.approx(xs.mean())


def test_constant_box() -> None:
    b = box_summary("c", np.full(7, 2.5))
    assert {b.median, b.q1, b.q3, b.whisker_low, b.whisker_high} == {2.5}
    assert b.n_outliers == 0


@pytest.mark.parametrize(
    ("a", "word"), [(0.5, "negligible"), (0.6, "small"), (0.3, "medium"), (0.95, "large")]
)
def test_vargha_delaney_magnitude(a: float, word: str) -> None:
    assert vd_a_magnitude(a) == word
