"""Cooperative movement's own results table: the data of Figures 8.8, 8.9 and 8.11 in the
thesis's units, with the trial statistics behind them (thesis 8.4-8.6, docs/model.md sections 5 and
9). Plain rows in, plain rows out: the pipeline's reductions (`pipeline.tasks`: a task's results
module) call `table_rows` for every experiment of the movement task and write the final table
`TABLE`.

One row per (experiment, condition, swept values, team size): the team's time to cross in
seconds over each run's last 50 trials (8.4: fixed teams are averaged over all their 50 trials
per world, which is the same window; 8.5.2: learning teams over "the final 50 trials in each of
the five experimental environments") with its 95 % interval, the number and the share of those
trials that hit the 10-minute cap (a timeout counts at the cap), obstacle collisions per trial,
the hierarchic social entropy of the runs' final teams (Figure 8.11) with its interval, and the
team compositions: how often each mix of formations was held in the runs' last trials (8.6:
teams that mix formations, "carrot on a stick" pairs, leaders on no_formation).
"""

from __future__ import annotations

import json
import math
from collections import Counter, defaultdict
from typing import Any

import numpy as np

from analysis import stats

FORMATIONS = ("diamond", "line", "column", "no_formation")
"""The behaviours of `sim.tasks.movement.BEHAVIOURS`, by index (analysis imports no task; a test
checks that the two agree)."""

WINDOW = 50
"""Trials at the end of each run that measure performance (8.4, 8.5.2)."""

TABLE = "movement"
TITLE = "Cooperative movement: team time by formation and team size (Figures 8.8, 8.9, 8.11)"
SORT = ("experiment", "condition", "sweep", "team_size")

COLUMNS: dict[str, str] = {
    "experiment": "string",
    "condition": "string",
    "sweep": "string",
    "learning": "bool",
    "team_size": "int16",
    "runs": "int32",
    "window": "string",
    "team_time_s": "float64",
    "team_time_ci95": "float64",
    "timeouts": "int32",
    "timeout_share": "float64",
    "collisions": "float64",
    "entropy": "float64",
    "entropy_ci95": "float64",
    "compositions": "string",
}
"""The columns of the `movement` table and their Arrow type names."""


def table_rows(runs: list[dict[str, Any]], trials: list[dict[str, Any]],
               entropy: dict[str, float]) -> list[dict[str, Any]]:
    """The rows of finished movement runs.

    runs: rows of the `runs` table (run_id, experiment, condition, sweep, learning, team_size);
    trials: rows of `trials` of those runs (run_id, trial, team_time_ms, timeouts, collisions,
    robot_metrics_json with each robot's "formation"); entropy: hierarchic social entropy of each
    run's final team.
    """
    by_run: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for row in trials:
        by_run[row["run_id"]].append(row)
    groups: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for run in runs:
        key = (run["experiment"], run["condition"], run["sweep"], run["learning"],
               run["team_size"])
        groups[key].append(run)
    out = []
    for (experiment, condition, sweep, learning, size), members in sorted(groups.items()):
        window, mixes = [], Counter()
        for run in members:
            rows = sorted(by_run[run["run_id"]], key=lambda r: r["trial"])
            window += rows[-WINDOW:]
            if rows:
                held = json.loads(rows[-1]["robot_metrics_json"]).get("formation", [])
                names = Counter(FORMATIONS[int(k)] for k in held)
                mixes[" + ".join(f"{n} {name}" for name, n in sorted(names.items()))] += 1
        seconds = [r["team_time_ms"] / 1000 for r in window if r["team_time_ms"] is not None]
        time_mean, time_half = stats.mean_ci(seconds) if seconds else (math.nan, math.nan)
        ent = [entropy[run["run_id"]] for run in members if run["run_id"] in entropy]
        ent_mean, ent_half = stats.mean_ci(ent) if ent else (math.nan, math.nan)
        per_run = min(WINDOW, min(len(by_run[r["run_id"]]) for r in members))
        capped = [r["timeouts"] > 0 for r in window if r["timeouts"] is not None]
        out.append({
            "experiment": experiment, "condition": condition, "sweep": sweep,
            "learning": learning, "team_size": size, "runs": len(members),
            "window": f"last {per_run} trials of each run",
            "team_time_s": _finite(time_mean), "team_time_ci95": _finite(time_half),
            "timeouts": int(sum(capped)), "timeout_share": _mean(capped),
            "collisions": _mean([r["collisions"] for r in window if r["collisions"] is not None]),
            "entropy": _finite(ent_mean), "entropy_ci95": _finite(ent_half),
            "compositions": "; ".join(f"{mix} ({n} runs)" for mix, n in
                                      sorted(mixes.items(), key=lambda kv: (-kv[1], kv[0]))),
        })
    return out


def _mean(values: list[float]) -> float | None:
    """The mean, None for no values (trials that lack the measure)."""
    return float(np.mean(values)) if values else None


def _finite(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)
