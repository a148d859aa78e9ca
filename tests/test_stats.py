"""Tests of analysis.stats: Student-t intervals, Appendix B's Spearman test, tie-aware ranks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as scipy_stats

from analysis.stats import (
    diversity_performance_correlation,
    mean_ci,
    mean_ci_along,
    rank_conditions,
    spearman,
)

# --- confidence intervals ---------------------------------------------------------------------


def test_mean_ci_by_hand():
    values = [1.0, 2.0, 3.0, 4.0]
    mean, half = mean_ci(values)
    sd = math.sqrt(sum((v - 2.5) ** 2 for v in values) / 3)
    assert mean == 2.5
    assert half == pytest.approx(3.182446305284263 * sd / 2.0, rel=1e-12)  # t_{0.975, 3}


def test_mean_ci_other_level_matches_scipy_interval():
    values = np.array([3.1, 2.7, 3.9, 4.4, 2.2, 3.0])
    mean, half = mean_ci(values, level=0.9)
    low, high = scipy_stats.t.interval(0.9, 5, loc=values.mean(), scale=scipy_stats.sem(values))
    assert (mean - half, mean + half) == pytest.approx((low, high), rel=1e-12)


def test_mean_ci_of_one_value_has_no_width():
    mean, half = mean_ci([7.0])
    assert mean == 7.0
    assert math.isnan(half)


def test_mean_ci_of_constant_values_has_zero_width():
    assert mean_ci([2.0] * 5) == (2.0, 0.0)


def test_mean_ci_rejects_empty_samples_and_bad_levels():
    with pytest.raises(ValueError):
        mean_ci([])
    with pytest.raises(ValueError):
        mean_ci([1.0, 2.0], level=1.0)


def test_mean_ci_along_an_axis():
    values = np.array([[1.0, 10.0], [3.0, 10.0], [5.0, 10.0]])
    mean, half = mean_ci_along(values, axis=0)
    assert mean == pytest.approx([3.0, 10.0])
    assert half == pytest.approx([4.302652729911275 * 2.0 / math.sqrt(3), 0.0])  # t_{0.975, 2}
    assert mean_ci_along(values, axis=1)[0] == pytest.approx([5.5, 6.5, 7.5])


# --- Spearman (Appendix B) ----------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(
    st.integers(3, 40).flatmap(
        lambda n: st.tuples(
            st.lists(st.integers(0, 5), min_size=n, max_size=n),
            st.lists(st.integers(0, 5), min_size=n, max_size=n),
        )
    )
)
def test_spearman_matches_scipy_with_ties(xy):
    x, y = xy
    if len(set(x)) < 2 or len(set(y)) < 2:
        r, p = spearman(x, y)
        assert math.isnan(r) and math.isnan(p)
        return
    r, p = spearman(x, y)
    assert r == pytest.approx(scipy_stats.spearmanr(x, y).statistic, abs=1e-12)
    assert p == pytest.approx(math.erfc(abs(r) * math.sqrt(len(x)) / math.sqrt(2)), rel=1e-12)


def test_spearman_on_random_data_with_ties():
    rng = np.random.default_rng(3)
    x = rng.integers(0, 10, size=50).astype(float)
    y = x + rng.normal(0.0, 3.0, size=50).round()
    r, p = spearman(x, y)
    assert r == pytest.approx(scipy_stats.spearmanr(x, y).statistic, abs=1e-12)
    assert p == pytest.approx(math.erfc(abs(r) * math.sqrt(50 / 2)), rel=1e-12)


def test_spearman_mid_ranks_by_hand():
    # Ranks of x: 1, 2.5, 2.5, 4; of y: 1, 2, 3, 4. Pearson of the ranks by hand.
    r, p = spearman([1, 2, 2, 5], [10, 20, 30, 40])
    rx = np.array([1, 2.5, 2.5, 4]) - 2.5
    ry = np.array([1, 2, 3, 4]) - 2.5
    expected = float(rx @ ry / math.sqrt((rx @ rx) * (ry @ ry)))
    assert r == pytest.approx(expected, abs=1e-12)
    assert p == pytest.approx(math.erfc(expected * 2.0 / math.sqrt(2)), rel=1e-12)


def test_spearman_perfect_and_reversed_orders():
    assert spearman([1, 2, 3], [4, 5, 9]) == pytest.approx((1.0, math.erfc(math.sqrt(1.5))))
    r, _ = spearman([1, 2, 3, 4], [4, 3, 2, 1])
    assert r == pytest.approx(-1.0)


def test_spearman_rejects_unpaired_samples():
    with pytest.raises(ValueError):
        spearman([1, 2, 3], [1, 2])
    with pytest.raises(ValueError):
        spearman([1], [1])


# --- ranking with overlapping confidence intervals (6.3.3) --------------------------------------


def test_ranks_without_overlap_are_ordinal():
    assert rank_conditions([3.0, 1.0, 2.0], [0.1, 0.1, 0.1]) == pytest.approx([3, 1, 2])


def test_overlapping_intervals_share_a_mid_rank():
    # Local and shaped foraging teams overlap (6.5.1); global is apart and worst.
    ranks = rank_conditions([32.0, 20.0, 33.0], [2.0, 1.5, 1.5])
    assert ranks == pytest.approx([2.5, 1.0, 2.5])


def test_exactly_equal_values_tie():
    # Homogeneous teams always have entropy 0; a NaN half width counts as zero width.
    assert rank_conditions([0.0, 0.0, 1.0], [0.0, float("nan"), 0.0]) == pytest.approx(
        [1.5, 1.5, 3.0]
    )


def test_touching_intervals_overlap():
    assert rank_conditions([1.0, 2.0], [0.5, 0.5]) == pytest.approx([1.5, 1.5])
    assert rank_conditions([1.0, 2.0], [0.5, 0.49]) == pytest.approx([1.0, 2.0])


def test_chains_of_overlaps_form_one_tie_group():
    # A overlaps B and B overlaps C although A and C are apart: all three tie (transitive
    # closure); D stays apart.
    ranks = rank_conditions([1.0, 2.0, 3.0, 10.0], [0.6, 0.6, 0.6, 0.1])
    assert ranks == pytest.approx([2.0, 2.0, 2.0, 4.0])


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 20), st.integers(0, 4)), min_size=1, max_size=8).map(
        lambda rows: (np.array([m for m, _ in rows], float), np.array([w for _, w in rows], float))
    )
)
def test_ranks_are_a_weak_order_with_the_right_sum(conditions):
    means, widths = conditions
    ranks = rank_conditions(means, widths)
    k = means.size
    assert ranks.sum() == pytest.approx(k * (k + 1) / 2)
    for i in range(k):
        for j in range(k):
            if means[i] < means[j]:
                assert ranks[i] <= ranks[j]
            if abs(means[i] - means[j]) <= widths[i] + widths[j]:
                assert ranks[i] == ranks[j]
    if not np.any(widths):
        assert ranks == pytest.approx(scipy_stats.rankdata(means))


def test_rank_conditions_rejects_bad_inputs():
    with pytest.raises(ValueError):
        rank_conditions([1.0, 2.0], [0.1])
    with pytest.raises(ValueError):
        rank_conditions([1.0, float("nan")], [0.1, 0.1])
    with pytest.raises(ValueError):
        rank_conditions([1.0, 2.0], [0.1, -0.1])


def test_diversity_performance_correlation_pools_ranks_over_team_sizes():
    # Two team sizes, three strategies (homogeneous, territorial, colour): the diverse strategies
    # perform worse. Team size 2: territorial and colour tie in diversity (both 1.0).
    div_m = np.array([[0.0, 1.0, 1.0], [0.0, 0.81, 0.92]])
    div_w = np.zeros((2, 3))
    perf_m = np.array([[20.0, 15.0, 14.0], [30.0, 22.0, 18.0]])
    perf_w = np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    r, p = diversity_performance_correlation(div_m, div_w, perf_m, perf_w)
    diversity_ranks = [1, 2.5, 2.5, 1, 2, 3]
    performance_ranks = [3, 1.5, 1.5, 3, 2, 1]  # 15 +- 1 and 14 +- 1 overlap
    assert (r, p) == pytest.approx(spearman(diversity_ranks, performance_ranks))
    assert r == pytest.approx(-1.0)


def test_diversity_performance_correlation_rejects_ragged_inputs():
    with pytest.raises(ValueError):
        diversity_performance_correlation(
            np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 2)), np.zeros((2, 2))
        )
