"""Confidence intervals, Spearman's rank-order correlation and the ranking of conditions.

Implements the statistics of the thesis: means with 95 % Student-t confidence intervals (the error
bars of chapters 6 to 8), Spearman's test exactly as printed in Appendix B, and the ranking of the
strategies of each team size by diversity and by performance, with ties where confidence
intervals overlap, whose rank correlation gives the thesis's r = -0.92 (hand-coded foraging,
section 6.3.3) and r = -0.96 (learning foraging, section 6.5.3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats as scipy_stats


def mean_ci_along(
    values: np.ndarray, axis: int = 0, level: float = 0.95
) -> tuple[np.ndarray, np.ndarray]:
    """Means and Student-t confidence-interval half widths along one axis.

    The half width is ``t_{(1 + level) / 2, n - 1} * s / sqrt(n)`` with s the sample standard
    deviation (ddof = 1) of the n values along `axis`. With n < 2 there is no estimate of spread
    and the half widths are NaN (a zero width would claim certainty the data do not give).

    values: array of any shape, n = values.shape[axis] >= 1. level: confidence level in (0, 1).
    Returns (mean, half_width), both of values' shape without `axis`.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"confidence level must lie in (0, 1), got {level}")
    values = np.asarray(values, dtype=float)
    n = values.shape[axis]
    if n == 0:
        raise ValueError("no values to average")
    mean = values.mean(axis=axis)
    if n < 2:
        return mean, np.full_like(mean, np.nan)
    t = scipy_stats.t.ppf((1.0 + level) / 2.0, n - 1)
    return mean, t * values.std(axis=axis, ddof=1) / math.sqrt(n)


def mean_ci(values: Sequence[float] | np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Mean and Student-t confidence-interval half width of a sample (thesis chapters 6 to 8).

    values: (n,) sample, n >= 1 (flattened if not 1-D). level: confidence level in (0, 1).
    Returns (mean, half_width); the half width is NaN for n = 1 (see `mean_ci_along`).
    """
    mean, half_width = mean_ci_along(np.ravel(np.asarray(values, dtype=float)), 0, level)
    return float(mean), float(half_width)


def spearman(
    x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray
) -> tuple[float, float]:
    """Spearman's rank-order correlation and its significance (thesis Appendix B).

    Each sample is replaced by its ranks, ties taking their mid-rank; ``r_s`` is the linear
    (Pearson) correlation of the ranks (eq. B.1) and ``p = erfc(|r_s| sqrt(N) / sqrt(2))``
    (eq. B.2, with sqrt(N) as docs/model.md section 7 and Appendix B print it), the probability of a
    correlation this strong arising by chance.

    x, y: (N,) paired samples, N >= 2.
    Returns (r_s, p); both are NaN when either sample is constant (its ranks have no spread).
    """
    x = np.ravel(np.asarray(x, dtype=float))
    y = np.ravel(np.asarray(y, dtype=float))
    if x.shape != y.shape or x.size < 2:
        raise ValueError(f"need two paired samples of equal length >= 2, got {x.size}, {y.size}")
    rx = scipy_stats.rankdata(x) - (x.size + 1) / 2.0
    ry = scipy_stats.rankdata(y) - (y.size + 1) / 2.0
    spread = math.sqrt(float(np.sum(rx * rx)) * float(np.sum(ry * ry)))
    if spread == 0.0:
        return math.nan, math.nan
    r = float(np.clip(np.sum(rx * ry) / spread, -1.0, 1.0))
    return r, math.erfc(abs(r) * math.sqrt(x.size) / math.sqrt(2.0))


def rank_conditions(
    means: Sequence[float] | np.ndarray, half_widths: Sequence[float] | np.ndarray
) -> np.ndarray:
    """Rank conditions by their means, tying those whose confidence intervals overlap (6.3.3).

    The thesis ranks the strategies of each team size by diversity and by performance and
    declares "ties in cases where values are exactly the same or when confidence intervals
    overlap" (section 6.3.3, footnote 2; 6.5.3, footnote 3). Overlap is not transitive (A may
    overlap B and B overlap C while A and C are apart), so the rule used here is its transitive
    closure:

    - conditions i and j *overlap* when ``|m_i - m_j| <= w_i + w_j`` (closed intervals
      ``[m - w, m + w]`` meet; equal means always tie);
    - the tie groups are the connected components of the overlap graph (chains of overlapping
      intervals form one group);
    - ranks ascend with the mean (1 = smallest) and every member of a group takes the group's
      mid-rank, the mean of the ordinal ranks 1 .. K its members occupy.

    Because each mean lies inside its own interval, a group's members are consecutive in the order
    of the means, so the ranks are a weak order consistent with the means and always sum to
    K (K + 1) / 2, as Spearman's mid-ranks do. A NaN half width (a single run) is taken as 0: such
    a condition ties only through its mean.

    means, half_widths: (K,) per condition, means finite, half widths >= 0 or NaN.
    Returns (K,) float ranks.
    """
    means = np.ravel(np.asarray(means, dtype=float))
    widths = np.nan_to_num(np.ravel(np.asarray(half_widths, dtype=float)), nan=0.0)
    if means.shape != widths.shape:
        raise ValueError(f"means and half widths differ in length: {means.size}, {widths.size}")
    if not np.all(np.isfinite(means)) or np.any(widths < 0) or not np.all(np.isfinite(widths)):
        raise ValueError("means must be finite and half widths finite and non-negative (or NaN)")
    k = means.size
    overlap = np.abs(means[:, None] - means[None, :]) <= widths[:, None] + widths[None, :]
    group = np.full(k, -1)
    for start in range(k):
        if group[start] >= 0:
            continue
        group[start] = start
        frontier = [start]
        while frontier:
            i = frontier.pop()
            for j in np.flatnonzero(overlap[i] & (group < 0)):
                group[j] = start
                frontier.append(int(j))
    ordinal = np.empty(k)
    ordinal[np.argsort(means, kind="stable")] = np.arange(1, k + 1)
    ranks = np.empty(k)
    for label in np.unique(group):
        members = group == label
        ranks[members] = ordinal[members].mean()
    return ranks


def diversity_performance_correlation(
    diversity_means: np.ndarray,
    diversity_half_widths: np.ndarray,
    performance_means: np.ndarray,
    performance_half_widths: np.ndarray,
) -> tuple[float, float]:
    """Spearman's correlation between diversity ranks and performance ranks (6.3.3, 6.5.3).

    Within each group (a team size; the thesis uses team sizes 2 to 8, since diversity means
    nothing for one robot) the conditions (strategies or reward functions) are ranked by diversity
    and by performance with `rank_conditions`; the pairs of ranks of all groups are pooled and
    passed to `spearman`, which ranks them again with mid-ranks as Appendix B prescribes.
    N = G * K pairs.

    All four arrays: (G, K), G groups by K conditions; half widths may be NaN (see
    `rank_conditions`). Returns (r_s, p).
    """
    div_m, div_w, perf_m, perf_w = (
        np.asarray(a, dtype=float)
        for a in (
            diversity_means,
            diversity_half_widths,
            performance_means,
            performance_half_widths,
        )
    )
    if div_m.ndim != 2 or any(a.shape != div_m.shape for a in (div_w, perf_m, perf_w)):
        raise ValueError("all four arrays must share one (groups, conditions) shape")
    return spearman(_ranks_per_group(div_m, div_w), _ranks_per_group(perf_m, perf_w))


def _ranks_per_group(means: np.ndarray, half_widths: np.ndarray) -> np.ndarray:
    """`rank_conditions` of each row of (G, K) means and half widths, concatenated: (G * K,)."""
    return np.concatenate([rank_conditions(m, w) for m, w in zip(means, half_widths, strict=True)])
