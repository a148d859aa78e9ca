"""Motor schemas of the Clay vocabulary as vectorised numpy functions (thesis 2.2, Appendix A).

Every schema maps percepts to a motion vector whose magnitude says how much the schema wants it.
2-D vectors are complex numbers (x + iy): sums, lengths (`abs`), directions and rotations are
then single numpy operations on contiguous arrays. All functions work on any leading batch
shape, typically (B, N) for B worlds and N robots, with an extra last object axis K where a
schema sums over objects.
"""

from __future__ import annotations

import numpy as np

INFINITE_REPULSION = 1e6
"""Stand-in for the infinite magnitude of Appendix A inside the safety margin (SPEC.md 2)."""


def unit(z: np.ndarray, length: np.ndarray | None = None) -> np.ndarray:
    """Unit vectors of z (complex, any shape); zero where z is zero."""
    if length is None:
        length = np.abs(z)
    return z / np.where(length > 0.0, length, 1.0)


def avoid_magnitude(r: np.ndarray, sphere: float, margin: float) -> np.ndarray:
    """Appendix A avoid magnitude: 0 (r > S), (S-r)/(S-M) (M < r <= S), 'infinite' (r <= M)."""
    linear = (sphere - r) / (sphere - margin)
    return np.where(r > sphere, 0.0, np.where(r > margin, linear, INFINITE_REPULSION))


def clip_sum(total: np.ndarray, largest: np.ndarray) -> np.ndarray:
    """Clay's array avoid: a summed repulsion longer than 1 takes the largest single magnitude."""
    length = np.abs(total)
    return np.where(length > 1.0, total * (largest / np.where(length > 0.0, length, 1.0)), total)


def avoid(away: np.ndarray, r: np.ndarray, sphere: float, margin: float) -> np.ndarray:
    """avoid_static_obstacles / avoid_robots: repulsion from K objects, summed and clipped.

    away: (..., K) complex vectors pointing from each object towards the robot (any length);
    r: (..., K) distances used for the magnitude (np.inf for objects not sensed).
    Returns (...) complex. Where the sum is longer than 1 it takes the largest single
    magnitude instead, as Clay's array avoid does (SPEC.md section 2).
    """
    mag = avoid_magnitude(r, sphere, margin)
    total = (unit(away) * mag).sum(axis=-1)
    return clip_sum(total, mag.max(axis=-1, initial=0.0))


def attract(towards: np.ndarray, controlled: float, dead: float) -> np.ndarray:
    """Linear attraction (move_to_*, stay_near_homebase), Appendix A, Figure A.2.

    towards: (...) complex vector from the robot to the goal (zero where there is no goal).
    Magnitude 1 for r > C, (r-D)/(C-D) for D < r <= C, 0 for r <= D; C = D = 0 gives 1.
    """
    r = np.abs(towards)
    if controlled > dead:
        mag = np.minimum(np.maximum((r - dead) / (controlled - dead), 0.0), 1.0)
    else:
        mag = np.where(r > dead, 1.0, 0.0)
    return unit(towards, r) * mag


def repel_zone(away: np.ndarray, sphere: float) -> np.ndarray:
    """avoid_home_zone / avoid_delivered_attractors: away from a centre, magnitude (S-r)/S.

    away: (..., K) complex vectors from each zone centre to the robot; returns the sum over K.
    """
    r = np.abs(away)
    mag = np.maximum((sphere - r) / sphere, 0.0)
    return (unit(away, r) * mag).sum(axis=-1)


def noise(angle: np.ndarray) -> np.ndarray:
    """noise: unit vector in a pseudo-random direction; angle (...) radians -> (...) complex."""
    return np.exp(1j * angle)


VECTOR_SUMS = ("clip", "normalise")
"""How an assemblage's summed vector becomes a command: "clip" (SPEC.md 2, Clay's weighted sum:
a sum longer than 1 is cut to length 1) or "normalise" (every non-zero sum scaled to length 1:
chapter 2's "the vectors are summed and normalized", read literally)."""


def combine(vectors: np.ndarray, gains: np.ndarray, speed: float,
            vector_sum: str = "clip") -> np.ndarray:
    """An assemblage's output: sum_i gain_i * v_i, clipped (or normalised, `VECTOR_SUMS`) to
    length 1, times the speed.

    vectors: (..., K) complex schema outputs; gains: (..., K) the active behaviour's row of the
    gains table. Returns the commanded velocity (...) complex.
    """
    total = (vectors * gains).sum(axis=-1)
    length = np.abs(total)
    if vector_sum == "normalise":
        return total * (speed / np.where(length > 0.0, length, 1.0))
    return total * (speed / np.where(length > 1.0, length, 1.0))
