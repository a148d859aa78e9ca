"""Policy convergence of learning teams (thesis 6.5.2, 7.4; docs/model.md sections 6 and 7).

The thesis tracks learning rate as the number of policy changes per trial (a policy change is an
update of a Q-table that changes the greedy action of a state) and reports when the curve
"converges to and remains at zero" (e.g. after 220 trials for shaped reinforcement, 6.5.2). Inputs
here are arrays of policy changes, ``(R, T)`` for R runs of T trials (team totals or per-robot
means, whichever the caller chose), trials numbered 0 .. T-1.
"""

from __future__ import annotations

import numpy as np

from analysis.stats import mean_ci_along


def learning_curve(changes: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Mean policy changes per trial across runs, with Student-t confidence intervals.

    The curves of thesis Figures 6.12 and 7.2. Also serves for performance-versus-trial curves
    (Figure 6.13): any (R, T) per-run, per-trial measure.

    changes: (R, T), R runs >= 1 by T trials. level: confidence level in (0, 1).
    Returns (mean, half_width), each (T,); half widths are NaN when R = 1.
    """
    changes = _as_runs_by_trials(changes)
    return mean_ci_along(changes, axis=0, level=level)


def trials_to_convergence(changes_per_trial: np.ndarray) -> int | None:
    """The first trial after which a run's policy never changes again.

    Defined as the index of the last trial with a non-zero number of changes, plus one: the
    smallest t such that trials t .. T-1 have no changes and t < T. With trials numbered from 0
    this is also the number of trials the run needed to converge ("converges to zero after 220
    trials" means the last change happened in trial index 219). A run that never changes gives 0.
    A run whose final trial still has changes has not been seen to converge and gives None:
    convergence needs at least one quiet trial at the end.

    changes_per_trial: (T,) non-negative policy changes of one run (or a mean curve), T >= 1.
    """
    changes = np.asarray(changes_per_trial, dtype=float)
    if changes.ndim != 1 or changes.size == 0:
        raise ValueError(f"need a (T,) array with T >= 1, got shape {changes.shape}")
    if np.any(np.isnan(changes)) or np.any(changes < 0):
        raise ValueError("policy changes must be non-negative numbers")
    active = np.flatnonzero(changes)
    if active.size == 0:
        return 0
    converged_at = int(active[-1]) + 1
    return converged_at if converged_at < changes.size else None


def run_convergence(changes: np.ndarray) -> list[int | None]:
    """`trials_to_convergence` of every run.

    changes: (R, T) policy changes of R runs. Returns R entries, None for runs not converged.
    """
    return [trials_to_convergence(run) for run in _as_runs_by_trials(changes)]


def _as_runs_by_trials(changes: np.ndarray) -> np.ndarray:
    """changes as a float (R, T) array with R, T >= 1."""
    changes = np.asarray(changes, dtype=float)
    if changes.ndim != 2 or 0 in changes.shape:
        raise ValueError(f"need an (R, T) array of runs by trials, got shape {changes.shape}")
    return changes
