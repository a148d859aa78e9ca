"""Motor schema formulas (Appendix A, docs/model.md section 2) on hand-computed cases."""

import numpy as np
import pytest

from sim import schemas
from sim.tasks import foraging


def test_avoid_magnitude_zones():
    r = np.array([2.0, 1.5, 0.8, 0.1, 0.05])
    mag = schemas.avoid_magnitude(r, sphere=1.5, margin=0.1)
    assert mag[0] == 0.0 and mag[1] == 0.0
    assert mag[2] == pytest.approx((1.5 - 0.8) / 1.4)
    assert mag[3] == schemas.INFINITE_REPULSION and mag[4] == schemas.INFINITE_REPULSION


def test_avoid_points_away_from_the_object():
    v = schemas.avoid(np.array([[1.0 + 0j]]), np.array([[0.8]]), 1.5, 0.1)
    assert v[0] == pytest.approx(0.5 + 0j)


def test_summed_avoid_is_clipped_to_the_largest_single_magnitude():
    away = np.array([1.0 + 0j, 1.0 + 0j])
    v = schemas.avoid(away, np.array([0.66, 0.8]), 1.5, 0.1)  # 0.6 + 0.5 = 1.1 > 1
    assert abs(v) == pytest.approx(0.6)
    assert v.imag == pytest.approx(0.0) and v.real > 0
    small = schemas.avoid(np.array([1.0 + 0j, 1j]), np.array([0.8, 0.8]), 1.5, 0.1)
    assert small == pytest.approx(0.5 + 0.5j)  # |sum| = 0.707 <= 1: unchanged
    opposite = schemas.avoid(np.array([1.0 + 0j, -1.0 + 0j]), np.array([0.8, 0.8]), 1.5, 0.1)
    assert abs(opposite) == pytest.approx(0.0)


def test_avoid_ignores_unsensed_objects():
    v = schemas.avoid(np.array([1.0 + 0j]), np.array([np.inf]), 1.5, 0.1)
    assert v == 0


def test_linear_attraction_zones():
    towards = np.array([3.0 + 4.0j, 0.2 + 0j, 0.05j])
    v = schemas.attract(towards, controlled=0.4, dead=0.1)
    assert v[0] == pytest.approx(0.6 + 0.8j)
    assert abs(v[1]) == pytest.approx((0.2 - 0.1) / 0.3)
    assert v[2] == 0
    constant = schemas.attract(np.array([0.01 + 0j, 0j]), 0.0, 0.0)
    assert constant[0] == pytest.approx(1.0) and constant[1] == 0


def test_repel_zone_magnitude():
    v = schemas.repel_zone(np.array([[1.0j], [5.0 + 0j]]), sphere=4.0)
    assert v[0] == pytest.approx(0.75j)
    assert v[1] == 0


def test_noise_is_a_unit_vector():
    v = schemas.noise(np.array([0.0, np.pi / 2]))
    assert v == pytest.approx(np.array([1.0, 1j]))


def test_combine_clips_to_one_then_scales_by_speed():
    vectors = np.array([[1.0 + 0j, 1.0 + 0j], [0.3 + 0j, 0.0j]])
    gains = np.array([[1.0, 2.0], [1.0, 1.0]])
    v = schemas.combine(vectors, gains, speed=0.1)
    assert v[0] == pytest.approx(0.1)
    assert v[1] == pytest.approx(0.03)


def test_gains_table_reproduces_table_a1():
    g = dict(zip(foraging.BEHAVIOURS, foraging.GAINS, strict=True))
    col = {name: i for i, name in enumerate(foraging.SCHEMAS)}

    def active(behaviour):
        return {s: g[behaviour][i] for s, i in col.items() if g[behaviour][i] != 0}

    assert active("wander") == {
        "noise": 1.0,
        "avoid_static_obstacles": 1.0,
        "avoid_robots": 1.0,
        "avoid_home_zone": 2.0,
    }
    assert active("stay_near_home") == {
        "stay_near_homebase": 1.0,
        "avoid_static_obstacles": 1.0,
        "avoid_robots": 1.0,
        "noise": 1.0,
        "avoid_delivered_attractors": 1.0,
    }
    for colour in ("red", "blue"):
        assert active(f"acquire_{colour}") == {
            f"move_to_{colour}_attractor": 1.0,
            "avoid_static_obstacles": 1.0,
            "avoid_robots": 1.0,
            "noise": 0.2,
            "avoid_delivered_attractors": 1.0,
        }
        assert active(f"deliver_{colour}") == {
            f"move_to_{colour}_bin": 1.0,
            "avoid_static_obstacles": 1.0,
            "avoid_robots": 1.0,
            "noise": 0.2,
            "avoid_delivered_attractors": 1.0,
        }
    p = foraging.ForagingParams()
    assert (p.noise_persistence, p.avoid_sphere, p.avoid_margin) == (5.0, 1.5, 0.1)
    assert (p.avoid_home_sphere, p.home_controlled, p.home_dead) == (4.0, 4.0, 3.0)
    assert (p.avoid_delivered_sphere, p.attractor_controlled, p.attractor_dead) == (1.0, 0.4, 0.0)
    assert (p.bin_controlled, p.bin_dead) == (0.4, 0.0)


def test_as_xy_is_a_copy_of_x_and_y_in_pairs():
    z = np.array([[1.5 - 2j, -0.25 + 4j], [0j, 3 + 0.5j]])
    flipped = z[:, ::-1]  # not contiguous: still x, y per element
    xy = schemas.as_xy(flipped)
    assert xy.shape == (2, 2, 2)
    assert np.array_equal(xy[..., 0], flipped.real) and np.array_equal(xy[..., 1], flipped.imag)
    xy[0, 0, 0] = 99.0
    assert z[0, 1].real == -0.25  # a copy, not a view of the positions
    whole = schemas.as_xy(z)  # contiguous: a copy too
    whole[0, 0, 0] = 99.0
    assert z[0, 0].real == 1.5


def test_a_term_out_of_range_is_skipped_without_changing_a_bit():
    """avoid_term_one skips a zero-magnitude term: over random sums from 0j with exact
    cancellations and signed zeros among the terms, skipping them gives the bits of adding
    them in full (x + 0 and x - 0 are x, and a sum from +0 never becomes -0)."""
    rng = np.random.default_rng(7)

    def full(total, largest, away, length, mag):  # the term as it is when not skipped
        return total + schemas.scale_one(schemas.unit_one(away, length), mag), max(largest, mag)

    for _ in range(300):
        total = skipped = 0j
        largest = largest_skipped = 0.0
        values = rng.choice([-1.0, -0.5, -0.0, 0.0, 0.5, 1.0], size=(12, 2))
        for k, (x, y) in enumerate(values):
            away = complex(x, y)
            length = schemas.length_one(away)
            mag = 0.0 if k % 3 else float(rng.choice([0.25, 0.5]))
            total, largest = full(total, largest, away, length, mag)
            skipped, largest_skipped = schemas.avoid_term_one(skipped, largest_skipped, away,
                                                              length, mag)
            assert np.array([total]).view(np.uint64).tolist() == \
                np.array([skipped]).view(np.uint64).tolist()
            assert largest == largest_skipped
