"""Robot soccer's own results table: Table 7.3 of the thesis, reduced from a study's runs
(thesis 7.4-7.6, docs/model.md sections 4 and 9). Plain rows in, plain rows out: the pipeline's
reductions (`pipeline.tasks`: a task's results module) call `table_rows` for every experiment of
the soccer task and write the rows as the final table `TABLE`.

One row per (experiment, condition, swept values, opponent, domain): the mean performance
(goals for - goals against, eq. 7.1) over the thesis's window with its 95 % interval, the mean
hierarchic social entropy of the runs' final teams (7.5, Figure 7.7) with its interval, the game
statistics behind them (goals, own goals, shot-clock and stall resets per game, goals per simulated
minute, the share of simplified games stopped at the step cap), and the thesis's own numbers
where Table 7.3 has the row.

Windows, as the thesis reports them: simplified soccer averaged over all games of every run
(7.4: "averaged over all 100 games"); RoboCup against the control team over all trials (7.5, the
gamma sweep and Figure 7.4); against a human-designed team over each run's last 10 trials (7.6:
"the average score difference in the last 10 trials of each experimental run").
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from typing import Any

import numpy as np

from analysis import stats

HUMAN_DESIGNED_LAST_TRIALS = 10
"""Trials at the end of each run that measure performance against a human-designed team."""

THESIS_TABLE_7_3: dict[tuple[str, str, str, float | None], tuple[float, float]] = {
    ("local", "control", "simplified", None): (-2.0, 0.0),
    ("global", "control", "simplified", None): (2.0, 1.5),
    ("touch", "control", "robocup", 0.1): (0.0, 1.4),
    ("touch", "control", "robocup", 1.0): (0.7, 1.5),
    ("touch", "brispec", "robocup", 1.0): (0.3, 1.7),
    ("touch", "dteam", "robocup", 1.0): (0.5, 1.9),
    ("touch", "kechze", "robocup", 1.0): (0.6, 1.2),
}
"""Table 7.3: (reward, opponent, domain, gamma of R_touch) -> (performance, social entropy)."""

COLUMNS: dict[str, str] = {
    "experiment": "string",
    "condition": "string",
    "sweep": "string",
    "learning": "bool",
    "opponent": "string",
    "domain": "string",
    "touch_gamma": "float64",
    "runs": "int32",
    "window": "string",
    "performance": "float64",
    "performance_ci95": "float64",
    "entropy": "float64",
    "entropy_ci95": "float64",
    "goals_for": "float64",
    "goals_against": "float64",
    "own_goals": "float64",
    "shot_clock_resets": "float64",
    "stall_resets": "float64",
    "goals_per_minute": "float64",
    "capped_share": "float64",
    "thesis_performance": "float64",
    "thesis_entropy": "float64",
}
"""The columns of the `soccer` table and their Arrow type names (performance and entropy means
with 95 % half widths; game statistics are means per game over the window)."""

TABLE = "soccer"
TITLE = "Robot soccer: Table 7.3 (performance and diversity; game statistics)"
SORT = ("experiment", "condition", "sweep", "opponent", "domain")


def trials_by_run(trials: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """The `trials` rows grouped by their run id, in their order."""
    by_run: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for row in trials:
        by_run[row["run_id"]].append(row)
    return by_run


def table_rows(runs: list[dict[str, Any]], trials: list[dict[str, Any]],
                 entropy: dict[str, float]) -> list[dict[str, Any]]:
    """The Table 7.3 rows of finished soccer runs.

    runs: rows of the `runs` table (run_id, experiment, condition, sweep, learning, trials,
    params_json); trials: rows of `trials` of those runs (run_id, trial, performance, steps,
    goals_for, goals_against, own_goals_for, own_goals_against, shot_clock_resets,
    stall_resets, capped); entropy: hierarchic social entropy of each run's final team.
    """
    by_run = trials_by_run(trials)
    groups: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for run in runs:
        p = json.loads(run["params_json"])
        key = (run["experiment"], run["condition"], run["sweep"], run["learning"],
               p["opponent"], p["domain"], float(p["touch_gamma"]), float(p["dt"]))
        groups[key].append(run)
    out = []
    for key, members in sorted(groups.items()):
        experiment, condition, sweep, learning, opponent, domain, gamma, dt = key
        last = HUMAN_DESIGNED_LAST_TRIALS if opponent != "control" else None
        window_rows = []
        for run in members:
            rows = sorted(by_run[run["run_id"]], key=lambda r: r["trial"])
            window_rows.append(rows[-last:] if last else rows)
        flat = [r for rows in window_rows for r in rows]
        perf_mean, perf_half = stats.mean_ci([r["performance"] for r in flat])
        ent = [entropy[run["run_id"]] for run in members if run["run_id"] in entropy]
        ent_mean, ent_half = stats.mean_ci(ent) if ent else (math.nan, math.nan)
        minutes = sum(r["steps"] for r in flat) * dt / 60
        goals = sum(r["goals_for"] + r["goals_against"] for r in flat)
        thesis_gamma = gamma if condition == "touch" else None
        thesis = (THESIS_TABLE_7_3.get((condition, opponent, domain, thesis_gamma))
                  if learning else None)
        per_game = len(flat)
        out.append({
            "experiment": experiment, "condition": condition, "sweep": sweep,
            "learning": learning, "opponent": opponent, "domain": domain, "touch_gamma": gamma,
            "runs": len(members),
            "window": f"last {last} trials of each run" if last else f"all {per_game} games",
            "performance": perf_mean, "performance_ci95": _finite(perf_half),
            "entropy": _finite(ent_mean), "entropy_ci95": _finite(ent_half),
            "goals_for": _mean(flat, "goals_for"), "goals_against": _mean(flat, "goals_against"),
            "own_goals": float(np.mean([r["own_goals_for"] + r["own_goals_against"]
                                        for r in flat])),
            "shot_clock_resets": _mean(flat, "shot_clock_resets"),
            "stall_resets": _mean(flat, "stall_resets"),
            "goals_per_minute": goals / minutes if minutes > 0 else None,
            "capped_share": _mean(flat, "capped"),
            "thesis_performance": thesis[0] if thesis else None,
            "thesis_entropy": thesis[1] if thesis else None,
        })
    return out


def _mean(rows: list[dict[str, Any]], name: str) -> float:
    return float(np.mean([r[name] for r in rows]))


def _finite(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)
