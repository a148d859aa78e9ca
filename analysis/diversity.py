"""Behavioural difference, castes and social entropy (thesis chapter 5; docs/model.md section 7).

The three prongs of the thesis's measurement of diversity:

- *difference* between two robots: the visit-weighted behavioural difference of eq. 5.8 and the
  unweighted mean character difference of eq. 5.6 (section 5.3.2);
- *classification* of a society into castes: C_u clustering with u = 1 (section 5.2.2), i.e. the
  maximal cliques of the graph whose edges join robots that differ by at most h;
- *diversity* of the society: simple social entropy (eq. 5.1), hierarchic social entropy (eq. 5.4),
  plus the Meyer index (eq. 5.2) and System Neural Diversity (Bettini et al. 2023) for comparison.

A difference matrix ``D`` is an ``(N, N)`` float array, symmetric, non-negative; its diagonal is
ignored. Robots are numbered 0 .. N-1.

Tolerance: a difference ``d`` counts as ``<= h`` when ``d <= h * (1 + 1e-12)``. The tolerance is
relative, so a clustering does not change when every difference is scaled by the same factor
(the scale invariance of section 5.2.4), and it absorbs the rounding of differences that are sums
of visit proportions (``0.1 + 0.2`` against ``0.3``). At ``h = 0`` only exactly equal robots
(difference 0) share a caste.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

RELATIVE_TOLERANCE = 1e-12
"""Relative slack on the ``D <= h`` comparison of C_u clustering (see the module docstring)."""


def social_entropy(sizes: Sequence[float] | np.ndarray) -> float:
    """Simple social entropy in bits of castes of these sizes (thesis eq. 5.1, section 5.1.1).

    ``H = -sum p_i log2 p_i`` with ``p_i = size_i / sum(sizes)``. With overlapping castes a robot
    counts once for every caste it belongs to (docs/model.md section 7): castes of sizes (3, 2) in a
    society of four robots give H(3/5, 2/5) = 0.971, the thesis's 0.97 of Figure 6.15.

    sizes: (M,) non-negative caste sizes (counts or weights); zero sizes contribute nothing.
    Raises ValueError when sizes is empty, has a negative entry or sums to zero.
    """
    p = _proportions(sizes)
    p = p[p > 0]
    return float(max(0.0, -np.sum(p * np.log2(p))))


def meyer_index(sizes: Sequence[float] | np.ndarray) -> float:
    """Meyer and McIntosh's index of diversity ``1 - sum p_i^2`` (thesis eq. 5.2, section 5.1.3).

    The probability that two robots drawn at random with replacement belong to different castes.
    sizes: (M,) non-negative caste sizes, as for `social_entropy`.
    """
    p = _proportions(sizes)
    return float(1.0 - np.sum(p * p))


def castes(D: np.ndarray, h: float) -> list[frozenset[int]]:
    """C_u clustering with u = 1 at taxonomic level h (thesis section 5.2.2, docs/model.md section
    7).

    A caste is a maximal set of robots whose pairwise differences are all <= h (with the relative
    tolerance of the module docstring): the maximal cliques of the graph with an edge wherever
    ``D <= h``. Contained (redundant) sets are discarded; castes may overlap. The cliques are found
    with Bron-Kerbosch with pivoting (Tomita et al. 2006), exact for any N.

    D: (N, N) difference matrix, N >= 1. h: level, h >= 0.
    Returns each caste once, sorted by smallest member, then lexicographically.
    """
    D = _check_difference_matrix(D)
    if not h >= 0:
        raise ValueError(f"level h must be >= 0, got {h}")
    n = D.shape[0]
    linked = D <= h * (1.0 + RELATIVE_TOLERANCE)
    neighbours = [frozenset(j for j in range(n) if j != i and linked[i, j]) for i in range(n)]
    found: list[frozenset[int]] = []
    _bron_kerbosch(frozenset(), frozenset(range(n)), frozenset(), neighbours, found)
    return sorted(found, key=lambda caste: sorted(caste))


def entropy_at(D: np.ndarray, h: float) -> float:
    """H(R, h): simple social entropy of the C_u castes at level h (thesis eq. 5.3).

    D: (N, N) difference matrix. h: level, h >= 0.
    """
    return social_entropy([len(caste) for caste in castes(D, h)])


def hierarchic_social_entropy(D: np.ndarray, upper: float | None = 1.0) -> float:
    """Hierarchic social entropy ``S = integral_0^upper H(R, h) dh`` (thesis eq. 5.4, 5.2.3).

    Computed exactly: H(R, h) only changes where h crosses a pairwise difference, so the integral is
    the sum over the intervals between the sorted distinct differences of width times H, with H
    evaluated at each interval's left end (castes use ``<=``, so the left end belongs to the
    interval). Beyond the largest difference all robots form one caste and H = 0.

    D: (N, N) difference matrix. upper: upper limit of integration, 1.0 for the thesis's behavioural
    difference (whose maximum is 1), None for the largest difference in D (general distances,
    docs/model.md section 7). A single robot, or robots that are all identical, give 0.
    """
    D = _check_difference_matrix(D)
    pairwise = D[np.triu_indices(D.shape[0], k=1)]
    largest = float(pairwise.max()) if pairwise.size else 0.0
    top = largest if upper is None else float(upper)
    if not top >= 0:
        raise ValueError(f"upper limit must be >= 0 or None, got {upper}")
    inner = np.unique(pairwise[(pairwise > 0) & (pairwise < top)])
    edges = np.concatenate(([0.0], inner, [top]))
    widths = np.diff(edges)
    return float(
        sum(width * entropy_at(D, left) for left, width in zip(edges[:-1], widths, strict=True))
    )


def behavioral_difference(policies: np.ndarray, visits: np.ndarray) -> np.ndarray:
    """Visit-weighted behavioural difference of every pair of robots (thesis eq. 5.8, 5.3.2).

    ``D(a, b) = sum_i (p_a^i + p_b^i) / 2 * [pi_a(i) != pi_b(i)]`` where ``p_a^i`` is the
    proportion of robot a's visits spent in state i. Values lie in [0, 1].

    policies: (N, S) int, the action each robot selects in each perceptual state.
    visits: (N, S) non-negative visit counts (or any weights), normalised per robot. A robot with no
    visits at all has all proportions 0: its differences then come from the other robot's visits
    alone (at most 0.5), and two robots without visits differ by 0.
    Returns (N, N) float, symmetric, zero diagonal.
    """
    policies = np.asarray(policies)
    visits = np.asarray(visits, dtype=float)
    if policies.ndim != 2 or visits.shape != policies.shape:
        raise ValueError(
            f"policies and visits must both be (N, S); got {policies.shape} and {visits.shape}"
        )
    if np.any(visits < 0):
        raise ValueError("visit counts must be non-negative")
    totals = visits.sum(axis=1, keepdims=True)
    proportions = np.divide(visits, totals, out=np.zeros_like(visits), where=totals > 0)
    differs = policies[:, None, :] != policies[None, :, :]
    weights = (proportions[:, None, :] + proportions[None, :, :]) / 2.0
    return np.sum(weights * differs, axis=2)


def mean_character_difference(policies: np.ndarray) -> np.ndarray:
    """Unweighted behavioural difference of every pair (thesis eq. 5.6, section 5.3.2).

    ``D'(a, b) = (1 / S) sum_i [pi_a(i) != pi_b(i)]``: the fraction of the S perceptual states in
    which the two policies select different actions (the *mean character difference* of numerical
    taxonomy).

    policies: (N, S) int. Returns (N, N) float, symmetric, zero diagonal.
    """
    policies = np.asarray(policies)
    if policies.ndim != 2 or policies.shape[1] == 0:
        raise ValueError(f"policies must be (N, S) with S >= 1; got {policies.shape}")
    return np.mean(policies[:, None, :] != policies[None, :, :], axis=2)


def system_neural_diversity(D: np.ndarray) -> float:
    """System Neural Diversity: the mean pairwise difference (Bettini et al. 2023).

    SND's aggregation (the mean over all pairs of robots) applied to the thesis's behavioural
    difference; docs/model.md section 7 reports it beside Balch's entropies.

    D: (N, N) difference matrix. Returns the mean of the off-diagonal entries; 0 for N < 2.
    """
    D = _check_difference_matrix(D)
    n = D.shape[0]
    if n < 2:
        return 0.0
    return float(D[~np.eye(n, dtype=bool)].mean())


def _proportions(sizes: Sequence[float] | np.ndarray) -> np.ndarray:
    """Caste sizes (M,) as proportions of their sum."""
    sizes = np.asarray(sizes, dtype=float).ravel()
    if sizes.size == 0:
        raise ValueError("at least one caste size is needed")
    if np.any(sizes < 0) or not np.all(np.isfinite(sizes)):
        raise ValueError(f"caste sizes must be finite and non-negative, got {sizes}")
    total = sizes.sum()
    if total <= 0:
        raise ValueError("caste sizes sum to zero")
    return sizes / total


def _check_difference_matrix(D: np.ndarray) -> np.ndarray:
    """D as a float (N, N) array; raises ValueError unless square, N >= 1, finite, non-negative
    and symmetric."""
    D = np.asarray(D, dtype=float)
    if D.ndim != 2 or D.shape[0] != D.shape[1] or D.shape[0] == 0:
        raise ValueError(f"difference matrix must be (N, N) with N >= 1, got shape {D.shape}")
    if not np.all(np.isfinite(D)) or np.any(D < 0):
        raise ValueError("differences must be finite and non-negative")
    if not np.allclose(D, D.T, rtol=1e-9, atol=0.0):
        raise ValueError("difference matrix must be symmetric")
    return D


def _bron_kerbosch(
    clique: frozenset[int],
    candidates: frozenset[int],
    excluded: frozenset[int],
    neighbours: list[frozenset[int]],
    found: list[frozenset[int]],
) -> None:
    """Append to `found` every maximal clique that extends `clique` with members of
    `candidates` and none of `excluded` (Bron-Kerbosch with Tomita pivoting)."""
    if not candidates and not excluded:
        found.append(clique)
        return
    pivot = max(candidates | excluded, key=lambda u: len(candidates & neighbours[u]))
    for v in sorted(candidates - neighbours[pivot]):
        _bron_kerbosch(
            clique | {v}, candidates & neighbours[v], excluded & neighbours[v], neighbours, found
        )
        candidates = candidates - {v}
        excluded = excluded | {v}
