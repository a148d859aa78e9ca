"""Soccer's calibration table: the fixed RoboCup teams measured here beside SoccerBots' own
numbers (`analysis.soccer_oracle`), each marked inside or outside the oracle's 95 % interval
(docs/model.md section 4). Rows come from the fixed-team soccer runs against the control team of any
study (the built-in `soccer-calibration`); plain rows in, plain rows out, like `analysis.soccer`.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from typing import Any

import numpy as np

from analysis import soccer, soccer_oracle, stats

TABLE = "soccer_calibration"
TITLE = "Robot soccer calibration: fixed RoboCup teams beside SoccerBots (TeamBots 2.0e)"
SORT = ("experiment", "team", "measure")
COLUMNS: dict[str, str] = {
    "experiment": "string",
    "team": "string",
    "opponent": "string",
    "measure": "string",
    "games": "int32",
    "value": "float64",
    "value_ci95": "float64",
    "soccerbots": "float64",
    "soccerbots_ci95": "float64",
    "soccerbots_games": "int32",
    "inside": "bool",
    "source": "string",
}
"""Per (experiment, team, measure): this project's value and 95 % half width, SoccerBots' and its
95 % half width (1.96 standard errors), and whether ours lies inside SoccerBots' interval."""

Z95 = 1.96


def _share(k: float, n: float) -> tuple[float, float]:
    """A share and its binomial 95 % half width."""
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    return p, Z95 * math.sqrt(p * (1 - p) / n)


def _control_measures(games: list[dict[str, Any]], dt: float) -> dict[str, tuple[float, float]]:
    """The control team against itself: goals a minute each side, own goals' share, 0-0 games,
    stall and shot-clock resets a minute (means and 95 % half widths)."""
    minutes = np.array([g["steps"] * dt / 60 for g in games])
    west = np.array([g["goals_for"] for g in games])
    east = np.array([g["goals_against"] for g in games])
    own = sum(g["own_goals_for"] + g["own_goals_against"] for g in games)
    goals = float(west.sum() + east.sum())

    def per_minute(x):
        return stats.mean_ci(list(np.asarray(x) / minutes))

    return {
        "goals_per_minute_west": per_minute(west),
        "goals_per_minute_east": per_minute(east),
        "own_goal_share": _share(own, goals),
        "nil_nil_share": _share(float(((west + east) == 0).sum()), len(games)),
        "stall_resets_per_minute": per_minute([g["stall_resets"] for g in games]),
        "shot_clock_resets_per_minute": per_minute([g["shot_clock_resets"] for g in games]),
    }


def table_rows(runs: list[dict[str, Any]], trials: list[dict[str, Any]],
               entropy: dict[str, float]) -> list[dict[str, Any]]:
    """The calibration rows of the fixed RoboCup teams playing the control team.

    runs, trials: rows of the `runs` and `trials` tables as `analysis.soccer.table_rows` takes
    them; entropy is not read."""
    by_run = soccer.trials_by_run(trials)
    groups: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for run in runs:
        p = json.loads(run["params_json"])
        if run["learning"] or p["domain"] != "robocup" or p["opponent"] != "control":
            continue
        groups[(run["experiment"], run["condition"], float(p["dt"]))].extend(
            by_run[run["run_id"]])
    out = []
    for (experiment, team, dt), games in sorted(groups.items()):
        if not games:
            continue
        if team == "control":
            measures = _control_measures(games, dt)
        else:
            measures = {"difference_per_game": stats.mean_ci([g["performance"] for g in games])}
        for measure, (value, half) in measures.items():
            ref = soccer_oracle.REFERENCE.get((team, measure))
            oracle, o_half, o_games = ((ref[0], Z95 * ref[1], ref[2]) if ref
                                       else (None, None, None))
            inside = None if ref is None else bool(abs(value - oracle) <= o_half)
            out.append({
                "experiment": experiment, "team": team, "opponent": "control",
                "measure": measure, "games": len(games), "value": float(value),
                "value_ci95": None if not math.isfinite(half) else float(half),
                "soccerbots": oracle, "soccerbots_ci95": o_half, "soccerbots_games": o_games,
                "inside": inside, "source": soccer_oracle.SOURCE,
            })
    return out


REPORT_HEAD = ("team", "measure", "games", "measured (95 % CI)", "SoccerBots (95 % CI)",
               "inside")
"""The report's columns of this table (`report_rows`)."""


def report_rows(table: Any) -> list[list[str]]:
    """The table (a pyarrow Table or None) as the report's rows of text."""
    def pm(mean, half):
        return "-" if mean is None else f"{mean:.3g}" + ("" if half is None else f" ± {half:.2g}")

    rows = []
    for r in [] if table is None else table.to_pylist():
        inside = "-" if r["inside"] is None else ("yes" if r["inside"] else "no")
        rows.append([r["team"], r["measure"], str(r["games"]), pm(r["value"], r["value_ci95"]),
                     pm(r["soccerbots"], r["soccerbots_ci95"]), inside])
    return rows
