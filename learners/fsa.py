"""Hand-coded teams as lookup tables: a team's FSA tabulated once over every (current behaviour,
perceptual state) of every robot, then one indexing per control cycle (thesis 6.2.3, 7.4: the
teams are perceptual sequences, so the next behaviour is a function of these two alone).

The table is computed by the team's own vectorised rules, so it gives exactly their numbers; it
replaces a few dozen small array operations per cycle by one.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Rules = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""A team's rules: next behaviours (K, N) from current behaviours and states (K, N)."""


def transition_table(rules: Rules, n_behaviours: int, n_states: int, n_robots: int) -> np.ndarray:
    """(A, S, N) int64: rules' next behaviour of robot n from behaviour a in state s, for every
    behaviour a < n_behaviours and state s < n_states."""
    cur = np.repeat(np.arange(n_behaviours), n_states)[:, None]  # (A * S, 1)
    state = np.tile(np.arange(n_states), n_behaviours)[:, None]
    shape = (n_behaviours * n_states, n_robots)
    table = rules(np.broadcast_to(cur, shape).copy(), np.broadcast_to(state, shape).copy())
    return np.ascontiguousarray(table.reshape(n_behaviours, n_states, n_robots), dtype=np.int64)


def look_up(table: np.ndarray, cur: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Next behaviours (B, N) of robots in behaviours cur and states state (B, N)."""
    return table[cur, state, np.arange(table.shape[2])]
