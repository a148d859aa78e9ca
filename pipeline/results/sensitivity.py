"""The `sensitivity` table: what each variant of a study does to learning (issue 13; docs/model.md
section 7, "Where the thesis is silent or ambiguous").

One row per (task, experiment, swept combination, condition, team size): a *variant* is an
experiment with its swept values (the built-in `sensitivity` study puts one reading of the
learner or the controller in each experiment). For learning groups, from the `learning_curve`
table (per trial, the mean over the group's runs):

- `early` and `late`: mean performance over the first and the last `WINDOW` trials (trials 0-49
  and 250-299 of a 300-trial run) with a Student-t 95 % interval over the window's per-trial
  means;
- `trial_90`: the first trial at which the `SMOOTHING`-trial moving average of performance
  reaches 90 % of the late level (0 where it starts there: nothing was learned); for a negative
  level (a cost: movement's -(team time), eq. 8.1) the cost comes within 1/0.9 of the late cost;
- `late_policy_changes`: the team's policy changes per trial, mean over the last window (thesis
  Figure 6.13);

and for every group: the mean hierarchic social entropy of its runs (`diversity`, thesis 5.3)
with its 95 % interval; hand-coded groups carry the performance table's mean over all trials in
`late`. `findings_reproduced` / `findings_not_reproduced` / `findings_undetermined` list the
foraging findings (`pipeline.results.findings`) about the group's kind (hand-coded: F1-F3;
learning: F4-F7) judged on this variant alone: its own rows, and the hand-coded rows of the same
swept values (or, where there are none, the unswept hand-coded rows), so F4's "learners as good
as homogeneous" compares like with like.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Mapping
from typing import Any

import numpy as np
import pyarrow as pa

from analysis import stats
from pipeline.results import findings
from pipeline.store import arrow_schemas

WINDOW = 50
"""Trials in the early and the late window."""

SMOOTHING = 10
"""Trials of the moving average `trial_90` reads."""

Group = tuple[str, str, str, str, bool, int]  # task, experiment, sweep, condition, learning, size

FINDINGS_OF = {False: ("F1", "F2", "F3"), True: ("F4", "F5", "F6", "F7")}
"""The foraging findings about hand-coded (False) and learning (True) teams."""


def _group(row: Mapping[str, Any]) -> Group:
    return (row["task"], row["experiment"], row["sweep"], row["condition"], row["learning"],
            row["team_size"])


def _window(values: np.ndarray) -> tuple[float, float | None]:
    """Mean and 95 % half width (None with one value) of a window's per-trial means."""
    if len(values) < 2:
        return float(values.mean()), None
    return stats.mean_ci(values)


def trial_90(performance: np.ndarray, late: float) -> int | None:
    """First trial whose trailing SMOOTHING-trial mean reaches 0.9 x the late level (a negative
    level, a cost: late / 0.9); None if none does (or the late level is 0)."""
    if late == 0 or len(performance) == 0:
        return None
    k = min(SMOOTHING, len(performance))
    smooth = np.convolve(performance, np.ones(k) / k, mode="valid")  # (T - k + 1,)
    hit = np.flatnonzero(smooth >= (0.9 * late if late > 0 else late / 0.9))
    return int(hit[0]) + k - 1 if len(hit) else None


def _curves(curve: pa.Table) -> dict[Group, tuple[np.ndarray, np.ndarray]]:
    """Per learning group: performance and policy changes per trial, in trial order."""
    rows: dict[Group, list[tuple[int, float, float]]] = defaultdict(list)
    for r in curve.to_pylist():
        rows[_group(r)].append((r["trial"], r["performance"], r["policy_changes"]))
    out = {}
    for g, values in rows.items():
        values.sort()
        out[g] = (np.array([v[1] for v in values]), np.array([v[2] for v in values]))
    return out


def _entropy(diversity: pa.Table) -> dict[Group, tuple[float, float | None]]:
    values: dict[Group, list[float]] = defaultdict(list)
    for r in diversity.to_pylist():
        values[_group(r)].append(r["hierarchic_entropy"])
    return {g: _window(np.array(v)) for g, v in values.items()}


def _variant_findings(tables: Mapping[str, pa.Table], task: str, experiment: str,
                      sweep: str) -> dict[str, list[str]]:
    """Foraging findings' ids by verdict, judged on one variant's rows (module docstring)."""
    if task != "foraging":
        return {}
    perf = tables["performance"].to_pylist()
    hand_sweeps = {r["sweep"] for r in perf if r["task"] == task and not r["learning"]}
    hand_sweep = sweep if sweep in hand_sweeps else "{}"

    def keep(row: Mapping[str, Any]) -> bool:
        if row.get("task") != task:
            return False
        if row["experiment"] == experiment and row["sweep"] == sweep:
            return True
        return not row["learning"] and row["sweep"] == hand_sweep

    chosen = {}
    for name, table in tables.items():
        if name in ("performance", "learning_curve", "convergence", "diversity"):
            chosen[name] = pa.Table.from_pylist([r for r in table.to_pylist() if keep(r)],
                                                schema=table.schema)
    judged = findings.evaluate(chosen).to_pylist()
    out: dict[str, list[str]] = defaultdict(list)
    for r in judged:
        if r["id"].startswith("F"):
            out[r["verdict"]].append(r["id"])
    return out


def sensitivity_table(tables: Mapping[str, pa.Table]) -> pa.Table:
    """The `sensitivity` table (`arrow_schemas.SENSITIVITY`) from a study's result tables."""
    curves = _curves(tables["learning_curve"])
    entropy = _entropy(tables["diversity"])
    verdicts: dict[tuple[str, str, str], dict[str, list[str]]] = {}
    rows = []
    for perf in tables["performance"].to_pylist():
        g = _group(perf)
        task, experiment, sweep, condition, learning, size = g
        row: dict[str, Any] = {
            "task": task, "experiment": experiment, "sweep": sweep, "condition": condition,
            "learning": learning, "team_size": size, "runs": perf["runs"],
            "variant": experiment + "".join(f" {k}={v}" for k, v in json.loads(sweep).items()),
            "early": None, "early_ci95": None, "late": perf["mean"], "late_ci95": perf["ci95"],
            "trial_90": None, "late_policy_changes": None,
        }
        if learning and g in curves:
            performance, changes = curves[g]
            row["early"], row["early_ci95"] = _window(performance[:WINDOW])
            row["late"], row["late_ci95"] = _window(performance[-WINDOW:])
            row["trial_90"] = trial_90(performance, row["late"])
            row["late_policy_changes"] = float(changes[-WINDOW:].mean())
        row["hierarchic_entropy"], row["hierarchic_entropy_ci95"] = entropy.get(g, (None, None))
        key = (task, experiment, sweep)
        if key not in verdicts:
            verdicts[key] = _variant_findings(tables, *key)
        for verdict, column in (("reproduced", "findings_reproduced"),
                                ("not reproduced", "findings_not_reproduced"),
                                ("undetermined", "findings_undetermined")):
            ids = [i for i in verdicts[key].get(verdict, []) if i in FINDINGS_OF[learning]]
            row[column] = ",".join(ids) or None
        rows.append(row)
    return pa.Table.from_pylist(rows, schema=arrow_schemas.SENSITIVITY).sort_by(
        [(k, "ascending") for k in ("task", "experiment", "sweep", "learning", "condition",
                                    "team_size")])
