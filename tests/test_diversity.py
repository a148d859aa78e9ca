"""Tests of analysis.diversity against the worked examples of thesis chapter 5 and 6.5.3 (with the
corrections of docs/model.md section 7, errata) and against the properties the thesis claims."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.diversity import (
    behavioral_difference,
    castes,
    entropy_at,
    hierarchic_social_entropy,
    mean_character_difference,
    meyer_index,
    social_entropy,
    system_neural_diversity,
)


def H(*p: float) -> float:
    """Shannon entropy in bits of proportions p, computed independently of the code under test."""
    return -sum(q * math.log2(q) for q in p if q > 0)


def triangle(x: float, k: int) -> np.ndarray:
    """Society R_kx of thesis 5.2.4 (Figure 5.19): two robots x apart, a third kx from both."""
    return np.array([[0.0, x, k * x], [x, 0.0, k * x], [k * x, k * x, 0.0]])


# Figure 6.15: the four-robot shaped-reinforcement team.
FIGURE_6_15 = np.array(
    [
        [0.000, 0.196, 0.203, 0.571],
        [0.196, 0.000, 0.378, 0.586],
        [0.203, 0.378, 0.000, 0.199],
        [0.571, 0.586, 0.199, 0.000],
    ]
)

# Figure 5.10: element positions; Table 5.1 is their Euclidean difference matrix.
FIGURE_5_10 = np.array(
    [
        [-0.35, 0.25],
        [-0.25, 0.25],
        [-0.35, -0.25],
        [-0.25, -0.25],
        [0.35, 0.25],
        [0.35, 0.0],
        [0, 0],
    ]
)
TABLE_5_1_LOWER = [
    [0.000],
    [0.100, 0.000],
    [0.500, 0.510, 0.000],
    [0.510, 0.500, 0.100, 0.000],
    [0.700, 0.600, 0.860, 0.781, 0.000],
    [0.743, 0.650, 0.743, 0.650, 0.250, 0.000],
    [0.430, 0.354, 0.430, 0.354, 0.430, 0.350, 0.000],
]


def euclidean(xy: np.ndarray) -> np.ndarray:
    return np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)


def fs(*members: int) -> frozenset[int]:
    return frozenset(members)


# Tables 5.2-5.5: states are the bits red_visible, red_in_gripper, close_to_red_bin,
# close_to_blue_bin; actions: 0 wander, 1 acquire_red, 2 deliver_blue, 3 deliver_red.
W, ACQ, DB, DR = 0, 1, 2, 3
TABLE_5_4 = {  # state: (r_red action, r_blue action)
    "0000": (W, W), "0001": (W, W), "0010": (W, W), "0011": (W, W),
    "0100": (DR, DB), "0101": (DR, W), "0110": (W, DB), "0111": (W, W),
    "1000": (ACQ, ACQ), "1001": (ACQ, ACQ), "1010": (ACQ, ACQ), "1011": (ACQ, ACQ),
    "1100": (DR, DB), "1101": (DR, W), "1110": (W, DB), "1111": (W, W),
}  # fmt: skip
TABLE_5_5 = {  # state: (times r_red visited, times r_blue visited); other states unvisited
    "0000": (100, 100), "0001": (0, 100), "0010": (100, 0),
    "0100": (200, 200), "0101": (0, 200), "0110": (200, 0),
    "1000": (100, 100), "1001": (0, 100), "1010": (100, 0),
    "1100": (100, 100), "1101": (0, 100), "1110": (100, 0),
}  # fmt: skip


def table_5_4_policies() -> np.ndarray:
    policies = np.zeros((2, 16), dtype=int)
    for state, actions in TABLE_5_4.items():
        policies[:, int(state, 2)] = actions
    return policies


def table_5_5_visits() -> np.ndarray:
    visits = np.zeros((2, 16))
    for state, counts in TABLE_5_5.items():
        visits[:, int(state, 2)] = counts
    return visits


# --- simple social entropy and the Meyer index (5.1) -------------------------------------------


def test_one_square_three_stars_is_0_811():
    assert social_entropy([3, 1]) == pytest.approx(0.811, abs=5e-4)
    assert social_entropy([3, 1]) == pytest.approx(H(0.75, 0.25), rel=1e-12)


def test_homogeneous_society_has_zero_entropy():
    assert social_entropy([4]) == 0.0


def test_overlapping_castes_count_each_membership():
    # Figure 6.15's text: castes {0, 1, 2} and {2, 3} of four robots give H(3/5, 2/5) = 0.97.
    assert social_entropy([3, 2]) == pytest.approx(0.971, abs=5e-4)


def test_recursive_property_of_figure_5_3():
    lhs = social_entropy([5, 1, 6, 6])
    rhs = H(1 / 3, 2 / 3) + H(5 / 6, 1 / 6) / 3 + 2 * H(1 / 2, 1 / 2) / 3
    assert lhs == pytest.approx(rhs, rel=1e-12)


def test_zero_sizes_are_ignored_and_bad_sizes_rejected():
    assert social_entropy([2, 0, 2]) == pytest.approx(1.0)
    for bad in ([], [0, 0], [1, -1]):
        with pytest.raises(ValueError):
            social_entropy(bad)


def test_meyer_index():
    assert meyer_index([3, 1]) == pytest.approx(1 - 0.75**2 - 0.25**2)
    assert meyer_index([5]) == 0.0
    assert meyer_index([1] * 4) == pytest.approx(0.75)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(1, 50), min_size=1, max_size=10))
def test_social_entropy_is_maximal_for_equal_castes(sizes):
    m = len(sizes)
    assert social_entropy(sizes) <= math.log2(m) + 1e-12
    assert social_entropy([sizes[0]] * m) == pytest.approx(math.log2(m), abs=1e-12)


# --- C_u clustering (5.2.2) ------------------------------------------------------------------


def test_figure_5_10_matches_table_5_1():
    D = euclidean(FIGURE_5_10)
    for i, row in enumerate(TABLE_5_1_LOWER):
        for j, value in enumerate(row):
            assert D[i, j] == pytest.approx(value, abs=5e-4)


@pytest.mark.parametrize(
    ("h", "expected"),
    [
        (0.05, [fs(0), fs(1), fs(2), fs(3), fs(4), fs(5), fs(6)]),
        (0.10, [fs(0, 1), fs(2, 3), fs(4), fs(5), fs(6)]),
        (0.25, [fs(0, 1), fs(2, 3), fs(4, 5), fs(6)]),
        (0.36, [fs(0, 1), fs(1, 6), fs(2, 3), fs(3, 6), fs(4, 5), fs(5, 6)]),
        # Figure 5.14's level: element 7 (index 6) is claimed by two clusters.
        (0.51, [fs(0, 1, 2, 3, 6), fs(4, 5, 6)]),
        (0.80, [fs(0, 1, 2, 3, 5, 6), fs(0, 1, 3, 4, 5, 6)]),
        (0.87, [fs(0, 1, 2, 3, 4, 5, 6)]),
    ],
)
def test_castes_of_figure_5_10(h, expected):
    assert castes(euclidean(FIGURE_5_10), h) == expected


@pytest.mark.parametrize(
    ("h", "entropy"),
    [
        (0.05, math.log2(7)),
        (0.10, H(2 / 7, 2 / 7, 1 / 7, 1 / 7, 1 / 7)),
        (0.25, H(2 / 7, 2 / 7, 2 / 7, 1 / 7)),
        (0.36, math.log2(6)),
        (0.51, H(5 / 8, 3 / 8)),
        (0.80, 1.0),
        (0.87, 0.0),
    ],
)
def test_entropy_of_figure_5_10(h, entropy):
    assert entropy_at(euclidean(FIGURE_5_10), h) == pytest.approx(entropy, abs=1e-12)


@pytest.mark.parametrize(("scale", "entropy"), [(0.5, 0.0), (1e5, math.log2(7)), (1e-5, 0.0)])
def test_scaled_figure_5_10_at_h_0_51(scale, entropy):
    # 5.2.2: scaled by 1/2 or 1/100000 C_u puts everything in one cluster; by 100000, all apart.
    assert entropy_at(euclidean(FIGURE_5_10 * scale), 0.51) == pytest.approx(entropy, abs=1e-12)


def test_figure_6_15_at_h_0_2_gives_two_castes_and_one_bit():
    # docs/model.md section 7, erratum 3: d(0, 2) = 0.203 and d(1, 2) = 0.378 exceed 0.2, so the
    # castes are {0, 1}, {2, 3} and H = 1.0, not the text's {0, 1, 2}, {2, 3} and 0.97.
    assert castes(FIGURE_6_15, 0.2) == [fs(0, 1), fs(2, 3)]
    assert entropy_at(FIGURE_6_15, 0.2) == pytest.approx(1.0)
    # The text's castes (H = 0.97) appear only once h reaches d(1, 2) = 0.378.
    assert castes(FIGURE_6_15, 0.378) == [fs(0, 1, 2), fs(2, 3)]
    assert entropy_at(FIGURE_6_15, 0.378) == pytest.approx(H(0.6, 0.4))


def test_castes_compare_with_a_relative_tolerance():
    D = np.array([[0.0, 0.1 + 0.2], [0.1 + 0.2, 0.0]])  # 0.30000000000000004
    assert castes(D, 0.3) == [fs(0, 1)]
    assert castes(D, 0.3 * (1 - 1e-9)) == [fs(0), fs(1)]
    assert castes(D * 1e9, 0.3e9) == [fs(0, 1)]


def test_castes_are_maximal_cliques_of_a_path_and_a_cycle():
    path = np.array([[0, 1, 2, 3], [1, 0, 1, 2], [2, 1, 0, 1], [3, 2, 1, 0]], dtype=float)
    assert castes(path, 1) == [fs(0, 1), fs(1, 2), fs(2, 3)]
    cycle = np.full((5, 5), 2.0)
    np.fill_diagonal(cycle, 0.0)
    for i in range(5):
        cycle[i, (i + 1) % 5] = cycle[(i + 1) % 5, i] = 1.0
    assert castes(cycle, 1) == [fs(0, 1), fs(0, 4), fs(1, 2), fs(2, 3), fs(3, 4)]


def test_bad_difference_matrices_are_rejected():
    for bad in (np.zeros((2, 3)), np.zeros((0, 0)), np.array([[0, 1], [2, 0]]), -np.ones((2, 2))):
        with pytest.raises(ValueError):
            castes(bad, 0.5)
    with pytest.raises(ValueError):
        castes(np.zeros((2, 2)), -0.1)


# --- hierarchic social entropy (5.2.3, 5.2.4) -------------------------------------------------


@pytest.mark.parametrize("x", [1e-6, 1e6])
def test_triangle_societies_of_5_2_4(x):
    # docs/model.md section 7, erratum 1: H(2/3, 1/3) = 0.918, so S(R_2x) = 2.503x and S(R_4x) =
    # 4.340x.
    s2 = hierarchic_social_entropy(triangle(x, 2), upper=None)
    s4 = hierarchic_social_entropy(triangle(x, 4), upper=None)
    assert s2 == pytest.approx(2.503 * x, rel=5e-4)
    assert s4 == pytest.approx(4.340 * x, rel=5e-4)
    assert s2 == pytest.approx((math.log2(3) + H(2 / 3, 1 / 3)) * x, rel=1e-12)
    assert s4 == pytest.approx((math.log2(3) + 3 * H(2 / 3, 1 / 3)) * x, rel=1e-12)
    assert s4 / s2 == pytest.approx(1.73, abs=5e-3)


def test_upper_limit_truncates_the_integral():
    # With the thesis's upper limit 1, x = 1e-6 integrates fully and x = 1e6 only over [0, 1).
    assert hierarchic_social_entropy(triangle(1e-6, 2)) == pytest.approx(2.503e-6, rel=5e-4)
    assert hierarchic_social_entropy(triangle(1e6, 2)) == pytest.approx(math.log2(3))
    assert hierarchic_social_entropy(triangle(0.1, 2), upper=0.15) == pytest.approx(
        0.1 * math.log2(3) + 0.05 * H(2 / 3, 1 / 3)
    )


def test_hierarchic_entropy_of_figure_6_15_from_its_breakpoints():
    expected = (
        0.196 * 2.0  # four singletons
        + (0.199 - 0.196) * H(0.5, 0.25, 0.25)  # {0,1} {2} {3}
        + (0.203 - 0.199) * 1.0  # {0,1} {2,3}
        + (0.378 - 0.203) * math.log2(3)  # {0,1} {0,2} {2,3}
        + (0.571 - 0.378) * H(0.6, 0.4)  # {0,1,2} {2,3}
        + (0.586 - 0.571) * 1.0  # {0,1,2} {0,2,3}
    )
    assert hierarchic_social_entropy(FIGURE_6_15) == pytest.approx(expected, rel=1e-12)


def test_single_robot_and_identical_robots_have_zero_hierarchic_entropy():
    assert hierarchic_social_entropy(np.zeros((1, 1))) == 0.0
    assert hierarchic_social_entropy(np.zeros((5, 5))) == 0.0
    assert hierarchic_social_entropy(np.zeros((5, 5)), upper=None) == 0.0


def test_moving_an_outlier_farther_raises_entropy_linearly():
    # Figure 5.22: a group and one robot moved farther away; S grows linearly with the distance.
    group = euclidean(FIGURE_5_10[:4] * 0.2)
    values = []
    for d in (0.3, 0.5, 0.7):
        D = np.full((5, 5), d)
        D[:4, :4] = group
        D[4, 4] = 0.0
        values.append(hierarchic_social_entropy(D))
    assert values[1] - values[0] == pytest.approx(values[2] - values[1], rel=1e-9)
    assert values[1] - values[0] == pytest.approx(0.2 * H(0.8, 0.2), rel=1e-9)


def test_overlapping_castes_can_lower_entropy_when_a_robot_moves_away():
    # Not every move away raises S: robots 1-3 are mutually 1 apart, robot 0 is 0.5 from each.
    # Moving robot 0 to 0.51, 0.52, 0.6 breaks the three castes {0, i} unevenly, and H between
    # 0.51 and 0.6 drops below log2(3). The outlier property above needs d >= the group's spread.
    before = np.ones((4, 4)) - np.eye(4)
    before[0, 1:] = before[1:, 0] = 0.5
    after = before.copy()
    after[0, 1:] = after[1:, 0] = [0.51, 0.52, 0.6]
    loss = 0.01 * (H(0.5, 0.25, 0.25) - math.log2(3)) + 0.08 * (H(0.4, 0.4, 0.2) - math.log2(3))
    gain = 0.01 * (2.0 - math.log2(3))
    delta = hierarchic_social_entropy(after) - hierarchic_social_entropy(before)
    assert delta == pytest.approx(gain + loss, rel=1e-9)
    assert delta < 0


GRID = st.integers(0, 16).map(lambda k: k / 16)  # exact values, with frequent ties


@st.composite
def difference_matrices(draw, min_n: int = 1, max_n: int = 6) -> np.ndarray:
    n = draw(st.integers(min_n, max_n))
    values = draw(st.lists(GRID, min_size=n * (n - 1) // 2, max_size=n * (n - 1) // 2))
    D = np.zeros((n, n))
    D[np.triu_indices(n, k=1)] = values
    return D + D.T


@settings(max_examples=50, deadline=None)
@given(difference_matrices(), st.randoms(use_true_random=False))
def test_hierarchic_entropy_is_invariant_under_relabelling(D, rnd):
    order = list(range(D.shape[0]))
    rnd.shuffle(order)
    P = D[np.ix_(order, order)]
    assert hierarchic_social_entropy(P) == pytest.approx(hierarchic_social_entropy(D), abs=1e-12)
    relabelled = castes(P, 0.5)
    assert sorted(sorted(order[i] for i in c) for c in relabelled) == [
        sorted(c) for c in castes(D, 0.5)
    ]


@settings(max_examples=50, deadline=None)
@given(difference_matrices())
def test_hierarchic_entropy_is_zero_iff_robots_are_identical(D):
    identical = not np.any(D)
    assert (hierarchic_social_entropy(D) == 0.0) == identical
    assert (hierarchic_social_entropy(D, upper=None) == 0.0) == identical


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 12), GRID.filter(lambda d: d > 0), st.floats(0.0, 2.0))
def test_n_robots_at_mutual_difference_d_give_d_log2_n(n, d, extra):
    D = np.full((n, n), d)
    np.fill_diagonal(D, 0.0)
    expected = d * math.log2(n)
    assert hierarchic_social_entropy(D, upper=d + extra) == pytest.approx(expected, abs=1e-12)
    assert hierarchic_social_entropy(D, upper=None) == pytest.approx(expected, abs=1e-12)


@settings(max_examples=50, deadline=None)
@given(difference_matrices(), st.floats(1e-6, 1e6))
def test_hierarchic_entropy_scales_with_the_differences(D, k):
    scaled = hierarchic_social_entropy(k * D, upper=None)
    assert scaled == pytest.approx(k * hierarchic_social_entropy(D, upper=None), rel=1e-9, abs=0)


@settings(max_examples=50, deadline=None)
@given(difference_matrices(min_n=2), GRID, st.integers(1, 16))
def test_outlier_moving_farther_never_lowers_entropy(D, d, step):
    # One robot at the same difference d from all others, d at least the others' spread, moves
    # to d + step / 16: S grows by the width of the move times H(N-1, 1).
    n = D.shape[0] + 1
    d = max(d, float(D.max()))
    farther = d + step / 16

    def with_outlier(distance: float) -> np.ndarray:
        E = np.full((n, n), distance)
        E[1:, 1:] = D
        E[0, 0] = 0.0
        return E

    near, far = with_outlier(d), with_outlier(farther)
    gain = (farther - d) * social_entropy([n - 1, 1])
    for upper in (None, 2.0):
        delta = hierarchic_social_entropy(far, upper) - hierarchic_social_entropy(near, upper)
        assert delta == pytest.approx(gain, abs=1e-12)
        assert delta >= 0


# --- behavioural difference (5.3.2) -----------------------------------------------------------


def test_table_5_5_behavioral_difference_is_0_60():
    # docs/model.md section 7, erratum 2: the difference in state 1110 is 0.05, so D(r_red, r_blue)
    # = 0.60.
    D = behavioral_difference(table_5_4_policies(), table_5_5_visits())
    assert D.shape == (2, 2)
    assert D[0, 1] == pytest.approx(0.60, abs=1e-12)
    assert D[1, 0] == pytest.approx(0.60, abs=1e-12)
    assert np.all(np.diag(D) == 0.0)


def test_table_5_5_difference_in_state_1110_is_0_05():
    policies = table_5_4_policies()
    same_elsewhere = np.repeat(policies[:1], 2, axis=0)
    state = int("1110", 2)
    same_elsewhere[1, state] = policies[1, state]
    D = behavioral_difference(same_elsewhere, table_5_5_visits())
    assert D[0, 1] == pytest.approx(0.05, abs=1e-12)


def test_table_5_4_mean_character_difference_is_six_of_sixteen_states():
    D = mean_character_difference(table_5_4_policies())
    assert D[0, 1] == pytest.approx(6 / 16)
    assert np.all(np.diag(D) == 0.0)


def test_behavioral_difference_of_robots_without_visits():
    policies = np.array([[0, 1], [1, 1], [1, 0]])
    visits = np.array([[0, 0], [3, 1], [0, 0]])
    D = behavioral_difference(policies, visits)
    assert D[0, 1] == pytest.approx(0.75 / 2)  # only robot 1's visits weigh state 0
    assert D[0, 2] == 0.0  # neither robot visited anything
    assert D[1, 2] == pytest.approx(0.25 / 2)  # they differ in state 1 only


def test_behavioral_difference_of_a_team_is_bounded_and_symmetric():
    rng = np.random.default_rng(7)
    policies = rng.integers(0, 6, size=(8, 512))
    visits = rng.integers(0, 20, size=(8, 512))
    D = behavioral_difference(policies, visits)
    assert D.shape == (8, 8)
    assert np.allclose(D, D.T)
    assert np.all((D >= 0) & (D <= 1 + 1e-12))
    assert behavioral_difference(policies, visits * 7.0) == pytest.approx(D)


def test_behavioral_difference_rejects_mismatched_inputs():
    with pytest.raises(ValueError):
        behavioral_difference(np.zeros((2, 3), dtype=int), np.zeros((2, 4)))
    with pytest.raises(ValueError):
        behavioral_difference(np.zeros((2, 3), dtype=int), -np.ones((2, 3)))


# --- System Neural Diversity ------------------------------------------------------------------


def test_system_neural_diversity_is_the_mean_pairwise_difference():
    pairs = [0.196, 0.203, 0.571, 0.378, 0.586, 0.199]
    assert system_neural_diversity(FIGURE_6_15) == pytest.approx(sum(pairs) / 6)
    assert system_neural_diversity(np.zeros((1, 1))) == 0.0
