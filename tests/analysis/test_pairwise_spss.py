"""SPSS pairwise layout on hand-checkable data; the paper's Tables 18–21 as a consistency check."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from analysis.posthoc import pairwise_comparisons
from analysis.stats import kruskal_from_ranks, rank_groups


def test_spss_layout_by_hand_without_ties() -> None:
    # Ranks 1..9: mean ranks 2, 5, 8. SE = √(9·10/12 · (1/3 + 1/3)) = √5.
    rows = pairwise_comparisons(rank_groups([[1, 2, 3], [4, 5, 6], [7, 8, 9]]), ["A", "B", "C"])
    assert [(r.sample1, r.sample2) for r in rows] == [("A", "B"), ("A", "C"), ("B", "C")]
    ab, ac, bc = rows
    assert ab.test_statistic == pytest.approx(-3.0)
    assert ac.test_statistic == pytest.approx(-6.0)
    assert ab.std_error == pytest.approx(math.sqrt(5.0))
    assert ab.std_test_statistic == pytest.approx(-3.0 / math.sqrt(5.0))
    # Φ(−1.3416408) = 0.08985625 → Sig. 0.1797125; Bonferroni over 3 pairs: 0.5391375.
    assert ab.sig == pytest.approx(0.1797125, abs=1e-7)
    assert ab.adj_sig == pytest.approx(0.5391375, abs=1e-7)
    # z = −2.6832816: Sig. 0.0072903, Adj. Sig. 0.0218708.
    assert ac.sig == pytest.approx(0.0072903, abs=1e-7)
    assert ac.adj_sig == pytest.approx(3 * ac.sig)
    assert bc.adj_sig == ab.adj_sig
    # Every value of A is below every value of B: A(A > B) = 0.
    assert ab.vd_a == 0.0 and bc.vd_a == 0.0


def test_spss_layout_by_hand_with_ties_and_cap() -> None:
    # Pooled 1,1,2,2,3,3,3,4,4 → mid-ranks 1.5,1.5,3.5,3.5,6,6,6,8.5,8.5.
    # Rank sums 6.5, 15.5, 23 → mean ranks 13/6, 31/6, 23/3.
    # Ties t = 2,2,3,2: Σ(t³−t) = 6+6+24+6 = 42; variance term 7.5 − 42/96 = 7.0625.
    r = rank_groups([[1, 1, 2], [2, 3, 3], [3, 4, 4]])
    assert r.tie_sum == 42.0
    ab, _ac, bc = pairwise_comparisons(r, ["A", "B", "C"])
    se = math.sqrt(7.0625 * (2 / 3))
    assert ab.std_error == pytest.approx(se)
    assert ab.test_statistic == pytest.approx(13 / 6 - 31 / 6)
    assert ab.std_test_statistic == pytest.approx(-3.0 / se)
    assert bc.test_statistic == pytest.approx(31 / 6 - 23 / 3)
    # Sig. of B–C is 0.2498…; × 3 = 0.749 (below the cap); A–B 0.166 × 3 = 0.50.
    assert bc.adj_sig == pytest.approx(3 * bc.sig)
    big = pairwise_comparisons(rank_groups([[1, 2], [1, 2], [1, 2], [2, 1]]), list("abcd"))
    assert all(p.sig == pytest.approx(1.0) and p.adj_sig == 1.0 for p in big)


def test_bonferroni_uses_number_of_pairs() -> None:
    rng = np.random.default_rng(3)
    for k, m in ((3, 3), (4, 6), (7, 21)):
        groups = [rng.normal(0.05 * i, 1, 60) for i in range(k)]
        for row in pairwise_comparisons(rank_groups(groups), [str(i) for i in range(k)]):
            assert row.adj_sig == pytest.approx(min(1.0, m * row.sig))


def test_standard_error_for_180001_samples_without_ties() -> None:
    # The paper's group size; continuous data has no ties.
    n = 180_001
    rng = np.random.default_rng(9)
    groups = [rng.normal(0, 1, n) for _ in range(3)]
    r = rank_groups(groups)
    assert r.tie_sum == 0.0
    big_n = 3 * n
    se0 = math.sqrt(big_n * (big_n + 1) / 12 * (2 / n))
    for row in pairwise_comparisons(r, ["B1", "B2", "B3"]):
        assert row.std_error == pytest.approx(se0, rel=1e-12)
    assert kruskal_from_ranks(r).tie_correction == 1.0


# The paper's Tables 18–21 (Niu et al. 2018): (pair, Test Statistic, Std. Test Statistic, Sig.,
# Adj. Sig.), copied from the article as printed.
PAPER = {
    18: [
        ("A1-A3", 529.265, 0.611, 0.541, 1.000),
        ("A3-A4", -667.577, -0.771, 0.441, 1.000),
        ("A2-A3", 743.746, 0.859, 0.390, 1.000),
        ("A1-A4", -138.311, -0.160, 0.873, 1.000),
        ("A1-A2", -214.480, -0.248, 0.804, 1.000),
        ("A2-A4", 76.169, 0.088, 0.930, 1.000),
        ("B1-B2", 1450.539, 2.794, 0.005, 0.016),
        ("B1-B3", 1312.237, 2.528, 0.011, 0.034),
        ("B2-B3", -138.302, -0.266, 0.790, 1.000),
    ],
    19: [
        ("A1-A3", -1478.020, -2.206, 0.027, 0.164),
        ("A1-A2", -3761.324, -5.615, 0.000, 0.000),
        ("A1-A4", -3976.797, -5.936, 0.000, 0.000),
        ("A2-A3", 2283.304, 3.408, 0.001, 0.004),
        ("A3-A4", -2498.778, -3.730, 0.000, 0.001),
        ("A2-A4", -215.473, -0.322, 0.748, 1.000),
        ("B1-B2", 5665.610, 12.855, 0.000, 0.000),
        ("B1-B3", 8675.123, 19.683, 0.000, 0.000),
        ("B2-B3", 3009.513, 6.828, 0.000, 0.000),
    ],
    20: [
        ("A1-A3", -2555.392, -3.804, 0.000, 0.001),
        ("A1-A2", -3137.662, -4.671, 0.000, 0.000),
        ("A1-A4", -6808.588, -10.136, 0.000, 0.000),
        ("A2-A3", 582.270, 0.867, 0.386, 1.000),
        ("A3-A4", -4253.197, -6.332, 0.000, 0.000),
        ("A2-A4", -3670.927, -5.465, 0.000, 0.000),
        ("B1-B2", 5470.632, 10.681, 0.000, 0.000),
        ("B1-B3", 8268.968, 16.145, 0.000, 0.000),
        ("B2-B3", 2798.335, 5.464, 0.000, 0.000),
    ],
    21: [
        ("A1-A3", -3822.682, -4.414, 0.000, 0.000),
        ("A1-A2", -4214.088, -4.866, 0.000, 0.000),
        ("A1-A4", -5229.778, -6.039, 0.000, 0.000),
        ("A2-A3", 391.406, 0.452, 0.651, 1.000),
        ("A3-A4", -1407.096, -1.625, 0.104, 1.000),
        ("A2-A4", -1015.690, -1.173, 0.241, 1.000),
        ("B1-B2", 15285.072, 29.436, 0.000, 0.000),
        ("B1-B3", 24847.990, 47.852, 0.000, 0.000),
        ("B2-B3", 9562.919, 18.416, 0.000, 0.000),
    ],
}
N_GROUP = 180_001


def _se_no_ties(n_total: int) -> float:
    return math.sqrt(n_total * (n_total + 1) / 12 * (2 / N_GROUP))


def _pairs_used(table: int, pair: str) -> int:
    """Bonferroni factor: 3 for B1–B3 (3 groups), 6 for A1–A4 (4 groups) — except Tables 18
    and 21, whose A rows were computed over five groups (10 pairs; see the standard error test
    below): Table 21's A3–A4 has Sig. 0.104 and Adj. Sig. 1.000, which 6 × 0.104 = 0.62 is not."""
    if pair.startswith("B"):
        return 3
    return 10 if table in (18, 21) else 6


def test_paper_table21_contradicts_six_pairs_for_a_group() -> None:
    _pair, _stat, z, _sig, adj = next(r for r in PAPER[21] if r[0] == "A3-A4")
    p = 2 * stats.norm.sf(abs(z))
    assert min(1.0, 6 * p) < 0.7 and adj == 1.0 and min(1.0, 10 * p) == 1.0


@pytest.mark.parametrize("table", sorted(PAPER))
def test_paper_sig_and_bonferroni(table: int) -> None:
    for pair, _stat, z, sig, adj in PAPER[table]:
        m = _pairs_used(table, pair)
        p = 2 * stats.norm.sf(abs(z))  # from the printed z (rounded to 0.001)
        slack = 0.0005 * stats.norm.pdf(z) * 2  # what z's rounding can move p by
        assert abs(p - sig) <= 0.0005 + slack, (table, pair)
        assert abs(min(1.0, m * p) - adj) <= 0.0005 + m * slack, (table, pair)


@pytest.mark.parametrize("table", sorted(PAPER))
def test_paper_test_statistics_are_differences_of_mean_ranks(table: int) -> None:
    # Test Statistic(i–j) = R̄_i − R̄_j: solve for R̄ relative to the criterion, check the rest.
    rows = {pair: stat for pair, stat, *_ in PAPER[table]}
    for crit, others in (("A1", ("A2", "A3", "A4")), ("B1", ("B2", "B3"))):
        rel = {crit: 0.0} | {o: -rows[f"{crit}-{o}"] for o in others}
        for pair, stat in rows.items():
            i, j = pair.split("-")
            if i in rel and j in rel:
                assert rel[i] - rel[j] == pytest.approx(stat, abs=0.002), (table, pair)


@pytest.mark.parametrize("table", sorted(PAPER))
def test_paper_standard_errors_match_180001_samples_per_group(table: int) -> None:
    """|Test Statistic / Std. Test Statistic| is the Std. Error; ties can only lower it.

    B rows (3 × 180,001, N = 540,003): at or below the no-tie error 519.6, by the tie
    correction (vehicle standstill, fuel cell off). A rows of Tables 19–20 likewise sit below
    the no-tie error for 4 × 180,001 (692.8). The A rows of Tables 18 and 21, however, equal
    the no-tie error for N = 900,005 (866.0) — five groups' worth — although Tables 14 and 17
    give df2 = 720,000 (four groups): an inconsistency in the paper, recorded here.
    """
    for pair, stat, z, _sig, _adj in PAPER[table]:
        if abs(z) < 1.0:
            continue  # a 3-decimal z this small does not pin the error down
        se = abs(stat / z)
        slack = se * 0.0005 / abs(z)
        k = 4 if pair.startswith("A") else 3
        se0 = _se_no_ties(k * N_GROUP)
        if pair.startswith("A") and table in (18, 21):
            assert se == pytest.approx(_se_no_ties(5 * N_GROUP), abs=slack + 0.05), pair
        else:
            assert se <= se0 + slack, (table, pair)
            assert se >= 0.8 * se0, (table, pair)  # a tie correction, not another N
