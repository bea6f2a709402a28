"""The paper's tests agree with scipy and scikit-posthocs to 1e-9, including awkward data."""

from __future__ import annotations

import numpy as np
import pytest
import scikit_posthocs as skp
from scipy import stats

from analysis.posthoc import dunn_matrix, pairwise_comparisons
from analysis.stats import anova_oneway, kruskal_wallis, levene_mean, rank_groups
from sim.errors import AnalysisError

RTOL = 1e-9


def _datasets() -> dict[str, list[np.ndarray]]:
    rng = np.random.default_rng(20181213)
    return {
        # Integer data: nearly every value is tied many times.
        "many_ties_unequal": [
            rng.integers(0, 5, 40).astype(float),
            rng.integers(0, 7, 73).astype(float),
            rng.integers(1, 4, 19).astype(float),
            rng.integers(0, 3, 5).astype(float),
        ],
        "continuous": [rng.normal(0, 1, 200), rng.normal(0.3, 2, 150), rng.normal(0, 1, 90)],
        # One group constant, the others not: every test is still defined in scipy.
        "one_constant_group": [
            np.full(30, 2.0),
            rng.integers(0, 4, 25).astype(float),
            rng.normal(2, 1, 41),
        ],
        "two_groups": [rng.exponential(1, 64), rng.exponential(1.5, 33)],
        # Mostly distinct values plus one large tie block (a vehicle at standstill): the
        # per-position path of the U statistic with its tie correction.
        "light_ties": [
            np.concatenate([np.zeros(40), rng.normal(5, 1, 160)]),
            np.concatenate([np.zeros(25), rng.normal(5, 1, 150), np.full(3, 4.5)]),
            np.concatenate([np.zeros(31), np.round(rng.normal(5, 1, 140), 2)]),
        ],
        # Quantised power-like data: a big tie block at zero (fuel cell off).
        "zero_block": [
            np.concatenate([np.zeros(300), rng.integers(1, 60, 700) * 50.0]),
            np.concatenate([np.zeros(350), rng.integers(1, 60, 650) * 50.0]),
            np.concatenate([np.zeros(280), rng.integers(1, 61, 720) * 50.0]),
        ],
    }


DATA = _datasets()


@pytest.mark.parametrize("name", sorted(DATA))
def test_levene_is_scipy_mean_centred(name: str) -> None:
    groups = DATA[name]
    ours = levene_mean(groups)
    ref = stats.levene(*groups, center="mean")
    assert ours.statistic == pytest.approx(ref.statistic, rel=RTOL)
    assert ours.pvalue == pytest.approx(ref.pvalue, rel=RTOL, abs=1e-300)
    assert (ours.df1, ours.df2) == (len(groups) - 1, sum(map(len, groups)) - len(groups))


def test_levene_differs_from_scipy_default_median() -> None:
    # SPSS centres on the mean; scipy's default (median, Brown–Forsythe) is another test.
    groups = DATA["continuous"]
    assert levene_mean(groups).statistic != pytest.approx(stats.levene(*groups).statistic)


@pytest.mark.parametrize("name", sorted(DATA))
def test_anova_is_scipy_f_oneway(name: str) -> None:
    groups = DATA[name]
    ours, ref = anova_oneway(groups), stats.f_oneway(*groups)
    assert ours.statistic == pytest.approx(ref.statistic, rel=RTOL)
    assert ours.pvalue == pytest.approx(ref.pvalue, rel=RTOL, abs=1e-300)


@pytest.mark.parametrize("name", sorted(DATA))
def test_kruskal_is_scipy_with_tie_correction(name: str) -> None:
    groups = DATA[name]
    ours, ref = kruskal_wallis(groups), stats.kruskal(*groups)
    assert ours.statistic == pytest.approx(ref.statistic, rel=RTOL)
    assert ours.pvalue == pytest.approx(ref.pvalue, rel=RTOL, abs=1e-300)
    assert ours.df == len(groups) - 1
    assert ours.epsilon_squared == pytest.approx(ours.statistic / (sum(map(len, groups)) - 1))


@pytest.mark.parametrize("name", sorted(DATA))
def test_ranks_are_scipy_rankdata(name: str) -> None:
    groups = DATA[name]
    r = rank_groups(groups)
    ranks = stats.rankdata(np.concatenate(groups))
    sums = [s.sum() for s in np.split(ranks, np.cumsum([len(g) for g in groups])[:-1])]
    np.testing.assert_allclose(r.rank_sums, sums, rtol=RTOL)


@pytest.mark.parametrize("name", sorted(DATA))
@pytest.mark.parametrize("adjust", [False, True])
def test_pairwise_is_scikit_posthocs_dunn(name: str, adjust: bool) -> None:
    groups = DATA[name]
    ref = skp.posthoc_dunn(groups, p_adjust="bonferroni" if adjust else None).to_numpy()
    np.testing.assert_allclose(dunn_matrix(rank_groups(groups), adjust), ref, rtol=RTOL, atol=1e-15)


@pytest.mark.parametrize("name", sorted(DATA))
def test_vargha_delaney_a_is_mann_whitney_u_over_n1n2(name: str) -> None:
    groups = DATA[name]
    rows = pairwise_comparisons(rank_groups(groups), [str(i) for i in range(len(groups))])
    for row in rows:
        a, b = groups[int(row.sample1)], groups[int(row.sample2)]
        u = stats.mannwhitneyu(a, b).statistic
        assert row.vd_a == pytest.approx(u / (len(a) * len(b)), rel=RTOL)


def test_all_values_equal_is_defined_and_said() -> None:
    groups = [np.full(5, 3.0), np.full(7, 3.0), np.full(2, 3.0)]
    kw, lev, an = kruskal_wallis(groups), levene_mean(groups), anova_oneway(groups)
    assert (kw.statistic, kw.pvalue) == (0.0, 1.0) and "all values are equal" in kw.note
    assert (lev.statistic, lev.pvalue) == (0.0, 1.0) and "same spread" in lev.note
    assert (an.statistic, an.pvalue) == (0.0, 1.0) and "no variation" in an.note
    rows = pairwise_comparisons(rank_groups(groups), ["a", "b", "c"])
    assert all(r.sig == 1.0 and r.adj_sig == 1.0 and r.vd_a == 0.5 for r in rows)
    assert all("all values are equal" in r.note for r in rows)


def test_constant_groups_with_different_values_are_defined() -> None:
    groups = [np.full(5, 1.0), np.full(4, 2.0)]
    an, lev, kw = anova_oneway(groups), levene_mean(groups), kruskal_wallis(groups)
    assert an.statistic == float("inf") and an.pvalue == 0.0 and "within groups" in an.note
    # Both groups have zero spread: Levene has nothing to tell apart.
    assert (lev.statistic, lev.pvalue) == (0.0, 1.0)
    assert kw.statistic == pytest.approx(stats.kruskal(*groups).statistic, rel=RTOL)


def test_constant_large_offset_is_recognised_despite_rounding() -> None:
    # 0.1 + 1e6 is not exact in binary: rounding must not be mistaken for variation.
    groups = [np.full(1000, 1e6 + 0.1), np.full(999, 1e6 + 0.1)]
    assert anova_oneway(groups).note.startswith("no variation at all")


@pytest.mark.parametrize(
    ("groups", "word"),
    [
        ([np.ones(3)], "at least 2 groups"),
        ([np.ones(3), np.array([])], "empty"),
        ([np.ones(3), np.array([1.0, np.nan])], "NaN"),
    ],
)
def test_bad_groups_raise_one_line_error(groups: list[np.ndarray], word: str) -> None:
    with pytest.raises(AnalysisError, match=word):
        kruskal_wallis(groups)
