"""Motor schemas of the Clay vocabulary as vectorised numpy functions (thesis 2.2, Appendix A).

Every schema maps percepts to a motion vector whose magnitude says how much the schema wants it.
All functions work on any leading batch shape: typically (B, N) for B worlds and N robots, with
an extra object axis K before the final coordinate axis where a schema sums over objects.
"""

from __future__ import annotations

import numpy as np

INFINITE_REPULSION = 1e6
"""Stand-in for the infinite magnitude of Appendix A inside the safety margin (SPEC.md 2)."""


def norm(v: np.ndarray) -> np.ndarray:
    """Euclidean length over the last axis: (..., 2) -> (...)."""
    return np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])


def unit(v: np.ndarray, length: np.ndarray | None = None) -> np.ndarray:
    """Unit vectors of v (..., 2); zero where v has zero length."""
    if length is None:
        length = norm(v)
    safe = np.where(length > 0.0, length, 1.0)
    return v / safe[..., None]


def avoid_magnitude(r: np.ndarray, sphere: float, margin: float) -> np.ndarray:
    """Appendix A avoid magnitude: 0 for r > S, (S-r)/(S-M) for M < r <= S, 'infinite' for r <= M."""
    linear = (sphere - r) / (sphere - margin)
    return np.where(r > sphere, 0.0, np.where(r > margin, linear, INFINITE_REPULSION))


def avoid(away: np.ndarray, r: np.ndarray, sphere: float, margin: float) -> np.ndarray:
    """avoid_static_obstacles / avoid_robots: repulsion from K objects, summed and clipped.

    away: (..., K, 2) vectors pointing from each object towards the robot (any length);
    r: (..., K) distances used for the magnitude (np.inf for objects not sensed).
    Returns (..., 2). Where the summed vector is longer than 1 it takes the largest single
    magnitude instead, as Clay's array avoid does (SPEC.md section 2).
    """
    mag = avoid_magnitude(r, sphere, margin)
    total = (unit(away) * mag[..., None]).sum(axis=-2)
    length = norm(total)
    largest = mag.max(axis=-1, initial=0.0)
    scale = np.where(length > 1.0, largest / np.where(length > 0.0, length, 1.0), 1.0)
    return total * scale[..., None]


def attract(towards: np.ndarray, controlled: float, dead: float) -> np.ndarray:
    """Linear attraction (move_to_*, stay_near_homebase), Appendix A, Figure A.2.

    towards: (..., 2) vector from the robot to the goal (zero where there is no goal).
    Magnitude 1 for r > C, (r-D)/(C-D) for D < r <= C, 0 for r <= D; C = D = 0 gives 1.
    """
    r = norm(towards)
    if controlled > dead:
        mag = np.clip((r - dead) / (controlled - dead), 0.0, 1.0)
    else:
        mag = np.where(r > dead, 1.0, 0.0)
    return unit(towards, r) * mag[..., None]


def repel_zone(away: np.ndarray, sphere: float) -> np.ndarray:
    """avoid_home_zone / avoid_delivered_attractors: away from a centre, magnitude (S-r)/S.

    away: (..., K, 2) vectors from each zone centre to the robot; returns the sum over K, (..., 2).
    """
    r = norm(away)
    mag = np.clip((sphere - r) / sphere, 0.0, None)
    return (unit(away, r) * mag[..., None]).sum(axis=-2)


def noise(angle: np.ndarray) -> np.ndarray:
    """noise: unit vector in a pseudo-random direction (..., ) radians -> (..., 2)."""
    return np.stack((np.cos(angle), np.sin(angle)), axis=-1)


def combine(vectors: np.ndarray, gains: np.ndarray, speed: float) -> np.ndarray:
    """An assemblage's output: sum_i gain_i * v_i, clipped to length 1, times the speed.

    vectors: (..., K, 2) schema outputs; gains: (..., K) the active behaviour's row of the gains
    table. Returns the commanded velocity (..., 2).
    """
    total = (vectors * gains[..., None]).sum(axis=-2)
    length = norm(total)
    scale = np.where(length > 1.0, 1.0 / np.where(length > 0.0, length, 1.0), 1.0)
    return total * (scale * speed)[..., None]
