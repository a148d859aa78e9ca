"""Seeds: every random draw comes from a numpy SeedSequence keyed by the study seed and names.

(docs/architecture.md, "Randomness and determinism".) Keys are tuples of ints; strings enter through
a stable 32-bit digest so the same names give the same seeds on every machine and Python run.
"""

from __future__ import annotations

import hashlib

import numpy as np

from pipeline.contract import RunSpec


def name_key(name: str) -> int:
    """Stable 32-bit integer for a name (sha256 prefix; Python's hash() is salted per process)."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "little")


def _sequence(study_seed: int, *key: int | str) -> np.random.SeedSequence:
    ints = tuple(name_key(k) if isinstance(k, str) else int(k) for k in key)
    return np.random.SeedSequence(study_seed, spawn_key=ints)


def world_rng(study_seed: int, task: str, world: int) -> np.random.Generator:
    """A world's layout (obstacles, objects): the same for every team and size (thesis 3.7)."""
    return np.random.default_rng(_sequence(study_seed, task, "world", world))


def start_rng(study_seed: int, task: str, world: int, team_size: int) -> np.random.Generator:
    """Robot start poses of a world for a team of this size."""
    return np.random.default_rng(_sequence(study_seed, task, "start", world, team_size))


def run_rng(study_seed: int, run: RunSpec) -> np.random.Generator:
    """Draws made once per run (initial Q-tables)."""
    return np.random.default_rng(_sequence(study_seed, *run.key, "run"))


def trial_rngs(study_seed: int, run: RunSpec, trial: int, n: int) -> list[np.random.Generator]:
    """n independent streams for one trial of one run (noise, exploration, ...)."""
    seq = _sequence(study_seed, *run.key, "trial", trial)
    return [np.random.default_rng(child) for child in seq.spawn(n)]
