"""Motor schemas of the Clay vocabulary (thesis 2.2, Appendix A), one implementation each.

Every schema maps percepts to a motion vector whose magnitude says how much the schema wants it.
2-D vectors are complex numbers (x + iy). Each schema is written once, as a compiled scalar
function (numba, `*_one`: one robot, one object), which the tasks' fused per-cycle kernels call
directly (sim.tasks.foraging); the array functions below (`unit`, `avoid`, `attract`, ...) are
numpy ufuncs built from the same scalar functions, so they work on any leading batch shape,
typically (B, N) for B worlds and N robots, with an extra last object axis K where a schema sums
over objects (soccer, movement and the tests call these).

Arithmetic: real and imaginary parts are computed explicitly (a complex times a real scales
both parts; a unit vector divides both parts by the length) and sums run in object order. The
compiled functions are cached on disk (`cache=True`): the first process on a machine compiles
them (a few seconds, `pipeline bench` reports it), later ones load them.
"""

from __future__ import annotations

import numpy as np
from numba import guvectorize, njit, vectorize

INFINITE_REPULSION = 1e6
"""Stand-in for the infinite magnitude of Appendix A inside the safety margin (docs/model.md
section 2)."""

VECTOR_SUMS = ("clip", "normalise")
"""How an assemblage's summed vector becomes a command: "clip" (docs/model.md section 2, Clay's
weighted sum: a sum longer than 1 is cut to length 1) or "normalise" (every non-zero sum scaled to
length 1: chapter 2's "the vectors are summed and normalized", read literally)."""

CLIP, NORMALISE = 0, 1
"""`VECTOR_SUMS` as the integer codes the kernels take."""


# --- scalar schemas (compiled; called from the tasks' kernels) -------------------------------


@njit(cache=True)
def length_one(z: complex) -> float:
    """|z| as sqrt(x^2 + y^2) (no over- or underflow guard: lengths here are metres, and this is
    several times faster than hypot)."""
    return np.sqrt(z.real * z.real + z.imag * z.imag)


@njit(cache=True)
def scale_one(z: complex, k: float) -> complex:
    """z times the real k (both parts scaled)."""
    return complex(z.real * k, z.imag * k)


@njit(cache=True)
def unit_one(z: complex, length: float) -> complex:
    """z / length, the unit vector of z given its length; zero where the length is zero."""
    if length > 0.0:
        return complex(z.real / length, z.imag / length)
    return 0j


@njit(cache=True)
def avoid_magnitude_one(r: float, sphere: float, margin: float) -> float:
    """Appendix A avoid magnitude: 0 (r > S), (S-r)/(S-M) (M < r <= S), 'infinite' (r <= M)."""
    if r > sphere:
        return 0.0
    if r > margin:
        return (sphere - r) / (sphere - margin)
    return INFINITE_REPULSION


@njit(cache=True)
def clip_sum_one(total: complex, largest: float) -> complex:
    """Clay's array avoid: a summed repulsion longer than 1 takes the largest single magnitude."""
    length = length_one(total)
    if length > 1.0:
        return scale_one(total, largest / length)
    return total


@njit(cache=True)
def attract_one(towards: complex, controlled: float, dead: float) -> complex:
    """Linear attraction (move_to_*, stay_near_homebase), Appendix A, Figure A.2: towards the
    goal `towards` (zero: no goal) with magnitude 1 for r > C, (r-D)/(C-D) for D < r <= C, 0 for
    r <= D; C = D = 0 gives 1."""
    r = length_one(towards)
    if controlled > dead:
        mag = min(max((r - dead) / (controlled - dead), 0.0), 1.0)
    else:  # a step at the dead zone
        mag = 1.0 if r > dead else 0.0
    return scale_one(unit_one(towards, r), mag)


@njit(cache=True)
def repel_one(away: complex, sphere: float) -> complex:
    """avoid_home_zone / avoid_delivered_attractors for one zone: away from its centre (`away`
    points from the centre to the robot), magnitude (S-r)/S inside the sphere."""
    r = length_one(away)
    return scale_one(unit_one(away, r), max((sphere - r) / sphere, 0.0))


@njit(cache=True)
def command_one(total: complex, speed: float, vector_sum: int) -> complex:
    """An assemblage's summed vector as a velocity: clipped (CLIP) or normalised (NORMALISE) to
    length 1, times the speed."""
    length = length_one(total)
    if length > (0.0 if vector_sum == NORMALISE else 1.0):
        return scale_one(total, speed / length)
    return scale_one(total, speed)


@njit(cache=True)
def avoid_term_one(total: complex, largest: float, away: complex, length: float,
                   mag: float) -> tuple[complex, float]:
    """One object's term of an array avoid: the running sum and largest magnitude after adding
    the object's repulsion of magnitude `mag` along `away` (of length `length`).

    An object out of range (mag 0) leaves both as they are: its term would add a signed zero,
    which changes no sum that starts from 0j (x + 0 and x - 0 are x, and a sum starting from +0
    is never -0), so the unit vector's two divisions are skipped for it."""
    if mag == 0.0:
        return total, largest
    return total + scale_one(unit_one(away, length), mag), max(largest, mag)


@njit(cache=True)
def assemblage_one(vectors: np.ndarray, gains: np.ndarray, speed: float,
                   vector_sum: int) -> complex:
    """An assemblage's command for one robot: sum_k gains[k] vectors[k] (K,), clipped or
    normalised (`command_one`), times the speed."""
    total = 0j
    for k in range(vectors.shape[0]):
        total += scale_one(vectors[k], gains[k])
    return command_one(total, speed, vector_sum)


# --- array schemas (numpy ufuncs of the scalar ones) ------------------------------------------
# The compiled code may evaluate a division of a branch it then discards (a zero vector's unit
# vector, an unclipped sum's scale), which raises numpy's floating-point flags for values never
# used: the wrappers silence those flags (`_QUIET`); results are unaffected.

_QUIET = {"divide": "ignore", "invalid": "ignore"}


@vectorize(["complex128(complex128)"], cache=True)
def _unit(z):
    return unit_one(z, length_one(z))


@vectorize(["complex128(complex128, float64)"], cache=True)
def _unit_of_length(z, length):
    return unit_one(z, length)


def unit(z: np.ndarray, length: np.ndarray | None = None) -> np.ndarray:
    """Unit vectors of z (complex, any shape), given their lengths or not; zero where z is
    zero."""
    with np.errstate(**_QUIET):
        return _unit(z) if length is None else _unit_of_length(z, length)


@vectorize(["float64(float64, float64, float64)"], cache=True)
def _avoid_magnitude(r, sphere, margin):
    return avoid_magnitude_one(r, sphere, margin)


def avoid_magnitude(r: np.ndarray, sphere: float, margin: float) -> np.ndarray:
    """Appendix A avoid magnitude of distances r (any shape), `avoid_magnitude_one`."""
    with np.errstate(**_QUIET):
        return _avoid_magnitude(r, sphere, margin)


@guvectorize(["void(complex128[:], float64[:], float64, float64, complex128[:])"],
             "(k),(k),(),()->()", cache=True)
def _avoid(away, r, sphere, margin, out):
    total = 0j
    largest = 0.0
    for k in range(away.shape[0]):
        total, largest = avoid_term_one(total, largest, away[k], length_one(away[k]),
                                        avoid_magnitude_one(r[k], sphere, margin))
    out[0] = clip_sum_one(total, largest)


def avoid(away: np.ndarray, r: np.ndarray, sphere: float, margin: float) -> np.ndarray:
    """avoid_static_obstacles / avoid_robots: repulsion from K objects, summed and clipped.

    away: (..., K) complex vectors pointing from each object towards the robot (any length);
    r: (..., K) distances used for the magnitude (np.inf for objects not sensed).
    Returns (...) complex. Where the sum is longer than 1 it takes the largest single
    magnitude instead, as Clay's array avoid does (docs/model.md section 2).
    """
    with np.errstate(**_QUIET):
        return _avoid(np.asarray(away, dtype=np.complex128), np.asarray(r, dtype=np.float64),
                      float(sphere), float(margin))


@vectorize(["complex128(complex128, float64, float64)"], cache=True)
def _attract(towards, controlled, dead):
    return attract_one(towards, controlled, dead)


def attract(towards: np.ndarray, controlled: float, dead: float) -> np.ndarray:
    """Linear attraction (`attract_one`): towards (...) complex -> (...) complex."""
    with np.errstate(**_QUIET):
        return _attract(towards, controlled, dead)


@guvectorize(["void(complex128[:], float64, complex128[:])"], "(k),()->()", cache=True)
def _repel_zone(away, sphere, out):
    total = 0j
    for k in range(away.shape[0]):
        total += repel_one(away[k], sphere)
    out[0] = total


def repel_zone(away: np.ndarray, sphere: float) -> np.ndarray:
    """avoid_home_zone / avoid_delivered_attractors: away from K zone centres, magnitude (S-r)/S.

    away: (..., K) complex vectors from each zone centre to the robot; returns the sum over K.
    """
    with np.errstate(**_QUIET):
        return _repel_zone(np.asarray(away, dtype=np.complex128), float(sphere))


def as_xy(z: np.ndarray) -> np.ndarray:
    """Complex positions (...) as a new (..., 2) float array of x, y (one copy: a complex128
    array's memory is already x, y pairs)."""
    z = np.array(z, dtype=np.complex128, order="C")  # (a copy, however z lies)
    return z.view(np.float64).reshape(z.shape + (2,))


def noise(angle: np.ndarray) -> np.ndarray:
    """noise: unit vector in a pseudo-random direction; angle (...) radians -> (...) complex."""
    return np.exp(1j * angle)


def noise_draws(rngs: list[np.random.Generator], robots: np.ndarray, draws: int,
                width: int) -> np.ndarray:
    """A trial's noise directions for B worlds: world b's `draws` x robots[b] uniform angles
    from its own Generator (the draws it makes alone, whatever shares its batch), as unit
    vectors (draws, B, width) complex; columns past a world's robots point along +x (angle 0,
    no robot there)."""
    angles = np.zeros((draws, len(rngs), width))
    for b, (rng, n) in enumerate(zip(rngs, robots, strict=True)):
        angles[:, b, :n] = rng.uniform(0.0, 2 * np.pi, size=(draws, n))
    return noise(angles)


@guvectorize(["void(complex128[:], float64[:], float64, int64, complex128[:])"],
             "(k),(k),(),()->()", cache=True)
def _combine(vectors, gains, speed, vector_sum, out):
    out[0] = assemblage_one(vectors, gains, speed, vector_sum)


def combine(vectors: np.ndarray, gains: np.ndarray, speed: float,
            vector_sum: str = "clip") -> np.ndarray:
    """An assemblage's output: sum_i gain_i * v_i, clipped (or normalised, `VECTOR_SUMS`) to
    length 1, times the speed.

    vectors: (..., K) complex schema outputs; gains: (..., K) the active behaviour's row of the
    gains table. Returns the commanded velocity (...) complex.
    """
    with np.errstate(**_QUIET):
        return _combine(vectors, np.asarray(gains, dtype=np.float64), float(speed),
                        VECTOR_SUMS.index(vector_sum))
