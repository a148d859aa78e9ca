"""The thesis's findings judged from a study's data: the final table `findings`, one row per
testable claim (thesis 6.3, 6.5, 6.6, 6.7, 7.4-7.7, Table 7.3, 8.4-8.7, 9.4 and Table 9.2).

`evaluate(tables)` is pure: it takes result tables by name (`performance`, `learning_curve`,
`convergence`, `diversity`, `soccer`, `movement`; any may be missing or hold any subset of rows)
and returns the `findings` rows (`pipeline.store.arrow_schemas.FINDINGS`). Verdicts come from the
tests of `pipeline.results.verdicts`, whose docstring states the rules; a claim whose rows are
missing, or that rests on less data than the thesis had without a clear answer, is undetermined.

Ids: F foraging (F1 to F6 in the order other issues cite, then F7), S soccer, M cooperative
movement, T Table 9.2's correlation sign per task, L the laboratory calibration (Tables 6.3, 6.4).

Which rows a claim reads. Experiments are recognised by what they hold, not by name: the lab
calibration is the foraging experiment whose learning rows have an evaluation window (docs/model.md
section 9, `evaluation_trials`); the other foraging experiments are the simulation's, split into
hand-coded and learning families; soccer rows are told apart by the `soccer` table's domain,
opponent and gamma; movement's by family. When several (experiment, sweep) variants hold a role,
the unswept one (`sweep` = `{}`) is used, else the one with the most trials, then by name.

Sweeps (a sensitivity study, issue 13): every row carries its variant as canonical JSON in
`sweep`. To judge one variant, filter first: `evaluate(select_sweep(tables, {"speed": 0.2}))`;
`evaluate_per_sweep(tables)` does this for every variant found and adds a `sweep` column. Soccer's
gamma sweep (S4 to S6) reads gamma from the `soccer` table's column, so it needs every gamma's
rows at once: evaluate it unfiltered.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import pyarrow as pa

from analysis import stats
from pipeline.results.verdicts import (
    REPRODUCED,
    Estimate,
    Magnitude,
    Outcome,
    Scale,
    band,
    centred_ranks,
    combine,
    correlation,
    exceeds,
    magnitude_summary,
    monotone,
    order,
    same,
    short_runs,
)
from pipeline.store import arrow_schemas
from pipeline.study.spec import replica_of

HAND_CODED_FORAGING = ("homogeneous", "territorial", "colour")
LEARNING_FORAGING = ("local", "global", "shaped")
FORMATIONS = ("diamond", "line", "column", "no_formation")
HUMAN_TEAMS = ("brispec", "dteam", "kechze")
TABLE_9_2_FORMATIONS = ("diamond", "line", "column")
"""Table 9.2's fixed strategies of cooperative movement: "homogeneous diamond, homogeneous
line, homogeneous column" (no_formation is not among them)."""

# The thesis's amount of data per estimate (docs/model.md section 9), counted in independent runs
# (worlds), one number per run: the trials of one learning run are not independent samples, the
# runs are (6.3.1 averages "the teams in each of the five randomly generated environments"); and
# the learning runs' length.
FORAGING_HAND = Scale(5)
FORAGING_LEARN = Scale(5, 300)
FORAGING_RUNS = Scale(5, 300)
LEARNED_VS_HAND = Scale(5, 300)
LAB = Scale(5)
LAB_LEARN = Scale(5, 300)
SOCCER = Scale(10, 100)
SOCCER_RUNS = Scale(10, 100)
HUMAN = Scale(10, 200)
MOVEMENT_FIXED = Scale(5)
MOVEMENT_LEARN = Scale(5, 300)
MOVEMENT_RUNS = Scale(5, 300)

ROBOT_TRIALS = {
    ("homogeneous", 1): (10.0, 8.0, 11.0, 12.0, 8.0),
    ("homogeneous", 2): (15.0, 16.0, 17.0, 12.0, 15.0),
    ("local", 1): (9.0, 10.0, 8.0, 7.0, 8.0),
    ("local", 2): (15.0, 15.0, 16.0, 14.0, 13.0),
}
"""Attractors collected by the Nomad 150 robots per 10-minute trial: Table 6.3 (homogeneous) and
Table 6.4 (R_local policies after 300 simulated training trials)."""

ENTROPY_TOLERANCE = 0.01
"""Band half width of F2: the thesis prints social entropies to two decimals."""

GAMMA_ENTROPY = (1.5, 0.3)
"""S6: "approximately 1.5 for all values of gamma" (7.5.3), read as 1.5 +- 0.3."""


# --- the rows a claim reads --------------------------------------------------------------------

Key = tuple[str, str, str, str, int]
"""(task, experiment, condition, sweep, team_size)."""


def _key(row: Mapping[str, Any]) -> Key:
    return (row["task"], row["experiment"], row["condition"], row["sweep"], row["team_size"])


def _rows(tables: Mapping[str, pa.Table], name: str) -> list[dict[str, Any]]:
    table = tables.get(name)
    return [] if table is None else table.to_pylist()


def _estimate(label: str, values: list[float], run_trials: int | None = None) -> Estimate:
    mean, half = stats.mean_ci(values)
    return Estimate(label, mean, None if math.isnan(half) else half, len(values), run_trials)


def _pick(candidates: Mapping[tuple[str, str], int]) -> tuple[str, str] | None:
    """The (experiment, sweep) variant to judge: unswept first, then most trials, then name."""
    if not candidates:
        return None
    return min(candidates, key=lambda k: (k[1] != "{}", -candidates[k], k))


class Data:
    """The result tables indexed for the claims: estimates by role, condition and team size.

    A *role* is one family of one task's experiments: ("foraging", "hand-coded"),
    ("foraging", "learning"), ("foraging", "lab"), ("movement", "hand-coded"),
    ("movement", "learning"); each maps to one (experiment, sweep) variant (module docstring).
    """

    def __init__(self, tables: Mapping[str, pa.Table]) -> None:
        self.performance = {_key(r): r for r in _rows(tables, "performance")}
        self.movement = {("movement", r["experiment"], r["condition"], r["sweep"],
                          r["team_size"]): r for r in _rows(tables, "movement")}
        self.soccer = _rows(tables, "soccer")
        self.runs: dict[Key, list[dict]] = defaultdict(list)
        for r in _rows(tables, "run_summary"):
            self.runs[_key(r)].append(r)
        self.curve: dict[Key, list[dict]] = defaultdict(list)
        for r in _rows(tables, "learning_curve"):
            self.curve[_key(r)].append(r)
        self.converge: dict[Key, list[dict]] = defaultdict(list)
        for r in _rows(tables, "convergence"):
            self.converge[_key(r)].append(r)
        self.entropies: dict[Key, list[float]] = defaultdict(list)
        self.simple: dict[Key, list[float]] = defaultdict(list)
        for r in _rows(tables, "diversity"):
            self.entropies[_key(r)].append(r["hierarchic_entropy"])
            self.simple[_key(r)].append(r["simple_entropy"])
        lab = {r["experiment"] for r in self.performance.values()
               if r["task"] == "foraging" and _window_of(r).startswith("evaluation")}
        self.roles: dict[tuple[str, str], tuple[str, str] | None] = {}
        for task, family in (("foraging", "hand-coded"), ("foraging", "learning"),
                             ("foraging", "lab"), ("movement", "hand-coded"),
                             ("movement", "learning")):
            counts: dict[tuple[str, str], int] = defaultdict(int)
            for r in self.performance.values():
                in_lab = r["experiment"] in lab
                if r["task"] != task or in_lab != (family == "lab"):
                    continue
                if family != "lab" and r["learning"] != (family == "learning"):
                    continue
                counts[(r["experiment"], r["sweep"])] += r["trials"]
            self.roles[(task, family)] = _pick(counts)

    def key(self, role: tuple[str, str], condition: str, size: int) -> Key | None:
        variant = self.roles.get(role)
        return None if variant is None else (role[0], variant[0], condition, variant[1], size)

    def sizes(self, role: tuple[str, str], condition: str) -> list[int]:
        """Team sizes with a performance row of the role's condition, ascending."""
        variant = self.roles.get(role)
        if variant is None:
            return []
        return sorted(k[4] for k in self.performance
                      if (k[0], k[1], k[2], k[3]) == (role[0], variant[0], condition, variant[1]))

    def run_trials(self, key: Key) -> int | None:
        """The length of the runs behind a key (learning runs), None if unknown."""
        runs = self.converge.get(key)
        return max(r["trials"] for r in runs) if runs else None

    def per_run(self, key: Key, column: str, label: str) -> Estimate | None:
        """The mean over a key's runs of one `run_summary` column (one number per run), with
        its 95 % interval over the runs; None without run rows."""
        values = [r[column] for r in self.runs.get(key, ()) if r[column] is not None]
        return _estimate(label, values, self.run_trials(key)) if values else None

    def perf(self, role: tuple[str, str], condition: str, size: int,
             label: str | None = None) -> Estimate | None:
        """Mean performance of a condition and team size over its window, the runs the unit
        (`run_summary`; else `performance`, whose interval is over runs)."""
        key = self.key(role, condition, size)
        row = self.performance.get(key) if key else None
        if row is None:
            return None
        label = label or condition_name(condition)
        return self.per_run(key, "performance", label) or Estimate(
            label, row["mean"], row["ci95"], row["runs"], self.run_trials(key))

    def team_time(self, condition: str, size: int, role_family: str) -> Estimate | None:
        """Movement: team time to cross in seconds over the last 50 trials (8.5.2), the runs
        the unit (`run_summary`; else `movement`), n the runs."""
        key = self.key(("movement", role_family), condition, size)
        row = self.movement.get(key) if key else None
        perf = self.performance.get(key) if key else None
        if key is None or perf is None:
            return None
        found = self.per_run(key, "team_time_s", condition_name(condition))
        if found is not None or row is None or row["team_time_s"] is None:
            return found
        return Estimate(condition_name(condition), row["team_time_s"], row["team_time_ci95"],
                        perf["runs"], self.run_trials(key))

    def entropy(self, role: tuple[str, str], condition: str, sizes: Iterable[int],
                simple: bool = False) -> Estimate | None:
        """Mean social entropy (hierarchic, or simple at h = 0) over the runs of these sizes."""
        source = self.simple if simple else self.entropies
        values, trials = [], None
        for size in sizes:
            key = self.key(role, condition, size)
            if key and key in source:
                values += source[key]
                trials = self.run_trials(key) or trials
        return _estimate(condition_name(condition), values, trials) if values else None

    def convergence(self, role: tuple[str, str] | tuple[str, str, str], condition: str,
                    size: int) -> Estimate | None:
        """Mean trials to convergence over runs, a run that never converged counted at its
        length (a lower bound). role: a role, or a (task, experiment, sweep) variant."""
        key = (self.key(role, condition, size) if len(role) == 2
               else (role[0], role[1], condition, role[2], size))
        runs = self.converge.get(key) if key else None
        if not runs:
            return None
        values = [r["trials"] if r["trials_to_convergence"] is None
                  else r["trials_to_convergence"] for r in runs]
        return _estimate(condition_name(condition), values, max(r["trials"] for r in runs))

    def final_changes(self, key: Key) -> Estimate | None:
        """Policy changes per robot in the last trial of the runs ("the number of times an
        agent's policy changes", 6.5.2), over runs (`run_summary`; else the learning curve)."""
        found = self.per_run(key, "final_policy_changes_per_robot", "per robot, last trial")
        rows = self.curve.get(key)
        if found is not None or not rows:
            return found
        last = max(rows, key=lambda r: r["trial"])
        return Estimate("per robot, last trial", last["policy_changes_per_robot"],
                        last.get("policy_changes_per_robot_ci95"), last["runs"],
                        self.run_trials(key))


def _window_of(row: Mapping[str, Any]) -> str:
    """A performance row's window, by today's column name or an older folder's."""
    return row.get("trial_window") or row.get("window") or ""


def condition_name(condition: str) -> str:
    """A condition as the thesis writes it: R_local for rewards, the strategy's name otherwise."""
    return f"R_{condition}" if condition in ("local", "global", "shaped", "touch") else condition


# --- foraging (chapter 6) ----------------------------------------------------------------------

HAND = ("foraging", "hand-coded")
LEARN = ("foraging", "learning")
LABR = ("foraging", "lab")


def f1_hand_coded_order(d: Data) -> Outcome:
    """6.3.1: homogeneous > territorial > colour at every size; each rises with team size."""
    parts = []
    sizes = sorted(set.intersection(*(set(d.sizes(HAND, c)) for c in HAND_CODED_FORAGING)))
    for n in sizes:
        h, t, c = (d.perf(HAND, name, n) for name in HAND_CODED_FORAGING)
        parts += [(_robots_label(n), order(h, t, FORAGING_HAND)),
                  (_robots_label(n), order(t, c, FORAGING_HAND))]
    for name in HAND_CODED_FORAGING:
        points = [(n, d.perf(HAND, name, n)) for n in d.sizes(HAND, name)]
        if len(points) >= 2:
            parts.append((f"{name} by team size", monotone(points, True, FORAGING_HAND)))
    return combine(parts)


def _thesis_hand_coded_entropy(condition: str, n: int) -> float:
    """Figure 6.9's entropy of a hand-coded team of n robots, by its roles (6.3.3)."""
    if condition == "homogeneous" or n == 1:
        return 0.0
    sizes = (1, n - 1) if condition == "territorial" else (math.ceil(n / 2), n // 2)
    return -sum(s / n * math.log2(s / n) for s in sizes)


def f2_hand_coded_diversity(d: Data) -> Outcome:
    """6.3.3, Figure 6.9: the hand-coded teams' social entropies."""
    parts = []
    for name in HAND_CODED_FORAGING:
        for n in d.sizes(HAND, name):
            e = d.entropy(HAND, name, [n], simple=True)
            if e is None or n < 2:
                continue
            want = _thesis_hand_coded_entropy(name, n)
            parts.append((f"{name} {n} robots",
                          band("H", e.mean, round(want - ENTROPY_TOLERANCE, 3),
                               round(want + ENTROPY_TOLERANCE, 3))))
    return combine(parts)


def _systems(d: Data, roles: Iterable[tuple[tuple[str, str], tuple[str, ...]]],
             sizes: Iterable[int]) -> list[list[tuple[Estimate, Estimate]]]:
    """Per team size, the (performance, hierarchic entropy) of every condition of these roles
    that has both."""
    groups = []
    for n in sizes:
        group = []
        for role, conditions in roles:
            for name in conditions:
                p, e = d.perf(role, name, n), d.entropy(role, name, [n])
                if p is not None and e is not None:
                    group.append((p, e))
        groups.append(group)
    return groups


def _rank_pairs(groups: Iterable[list[tuple[Estimate, Estimate]]]
                ) -> tuple[list[float], list[float], list[Estimate]]:
    """Diversity and performance ranks of each group's systems (ties: overlapping 95 % CIs,
    6.3.3), centred per group and pooled over the groups of two systems or more
    (`verdicts.centred_ranks`); also every estimate used."""
    groups = [g for g in groups if len(g) >= 2]
    perf = centred_ranks(([p.mean for p, _ in g], [p.half for p, _ in g]) for g in groups)
    div = centred_ranks(([e.mean for _, e in g], [e.half for _, e in g]) for g in groups)
    return div, perf, [x for g in groups for pair in g for x in pair]


def _spearman(groups: list[list[tuple[Estimate, Estimate]]], positive: bool, pairs: int,
              scale: Scale) -> Outcome:
    """The claimed sign of Spearman's correlation of diversity and performance ranks."""
    div, perf, used = _rank_pairs(groups)
    if not div:
        return combine([])
    return correlation(div, perf, positive=positive, thesis_pairs=pairs,
                       short=short_runs(used, scale))


def _family_correlation(d: Data, role: tuple[str, str], conditions: tuple[str, ...]) -> Outcome:
    """6.3.3 / 6.5.3: Spearman's test on one family's ranks, team sizes >= 2, negative."""
    sizes = sorted({n for c in conditions for n in d.sizes(role, c) if n >= 2})
    return _spearman(_systems(d, [(role, conditions)], sizes), False, 21, FORAGING_RUNS)


def f3_hand_coded_correlation(d: Data) -> Outcome:
    return _family_correlation(d, HAND, HAND_CODED_FORAGING)


def f4_learning_order(d: Data) -> Outcome:
    """6.5.1, Figures 6.10 and 6.11: R_local ~ R_shaped > R_global; best learner ~ homogeneous."""
    parts = []
    sizes = sorted(set.intersection(*(set(d.sizes(LEARN, c)) for c in LEARNING_FORAGING)))
    for n in sizes:
        local, glob, shaped = (d.perf(LEARN, c, n) for c in LEARNING_FORAGING)
        if n >= 2:
            parts += [(f"{n} robots", order(local, glob, FORAGING_LEARN)),
                      (f"{n} robots", order(shaped, glob, FORAGING_LEARN))]
        parts.append((f"{n} robots", same(local, shaped, FORAGING_LEARN)))
        homogeneous = d.perf(HAND, "homogeneous", n)
        if homogeneous is not None:
            best = max(local, shaped, key=lambda e: e.mean)
            parts.append((f"{n} robots", same(best, homogeneous, LEARNED_VS_HAND)))
    return combine(parts)


def f5_convergence_order(d: Data) -> Outcome:
    """6.5.2, Figure 6.12: shaped converges first, then global, then local (8 robots)."""
    sizes = sorted(set.intersection(*(set(d.sizes(LEARN, c)) for c in LEARNING_FORAGING)))
    if not sizes:
        return combine([])
    n = sizes[-1]
    local, glob, shaped = (d.convergence(LEARN, c, n) for c in LEARNING_FORAGING)
    if None in (local, glob, shaped):
        return combine([])
    finals = {c: d.final_changes(d.key(LEARN, c, n)) for c in LEARNING_FORAGING}
    changes = ", ".join(f"{condition_name(c)} {v.mean:.3g}" for c, v in finals.items()
                        if v is not None)
    outcome = combine([(f"{n} robots, trials to convergence", order(glob, shaped, FORAGING_RUNS)),
                       (f"{n} robots, trials to convergence", order(local, glob, FORAGING_RUNS))])
    return Outcome(outcome.verdict, f"{outcome.measured}; policy changes per robot in the last "
                   f"trial: {changes}", outcome.reason)


def f6_learned_diversity_order(d: Data) -> Outcome:
    """6.5.3, Figure 6.14: R_global most diverse, R_shaped least, R_local between."""
    sizes = sorted({n for c in LEARNING_FORAGING for n in d.sizes(LEARN, c) if n >= 2})
    local, glob, shaped = (d.entropy(LEARN, c, sizes) for c in LEARNING_FORAGING)
    if None in (local, glob, shaped):
        return combine([])
    label = f"sizes {','.join(map(str, sizes))} pooled"
    return combine([(label, order(glob, local, FORAGING_RUNS)),
                    (label, order(local, shaped, FORAGING_RUNS))])


def f7_learned_correlation(d: Data) -> Outcome:
    return _family_correlation(d, LEARN, LEARNING_FORAGING)


# --- the laboratory (6.6, Tables 6.3 and 6.4) ----------------------------------------------------

def _robots(condition: str, n: int) -> Estimate:
    return _estimate("robots", list(ROBOT_TRIALS[(condition, n)]))


def _lab_agreement(d: Data, condition: str, scale: Scale) -> Outcome:
    parts = []
    for n in (1, 2):
        sim = d.perf(LABR, condition, n, label="simulated")
        if sim is not None:
            parts.append((_robots_label(n), same(sim, _robots(condition, n), scale)))
    return combine(parts)


def _robots_label(n: int) -> str:
    return f"{n} robot{'s' if n > 1 else ''}"


def l1_lab_homogeneous(d: Data) -> Outcome:
    return _lab_agreement(d, "homogeneous", LAB)


def l2_lab_learned(d: Data) -> Outcome:
    return _lab_agreement(d, "local", LAB_LEARN)


def l3_lab_two_beat_one(d: Data) -> Outcome:
    parts = []
    for condition, scale in (("homogeneous", LAB), ("local", LAB_LEARN)):
        one, two = d.perf(LABR, condition, 1), d.perf(LABR, condition, 2)
        if one is not None and two is not None:
            parts.append((condition_name(condition), order(_relabel(two, "2 robots"),
                                                  _relabel(one, "1 robot"), scale)))
    return combine(parts)


def l4_lab_learned_as_hand_coded(d: Data) -> Outcome:
    parts = []
    for n in (1, 2):
        learned, hand = d.perf(LABR, "local", n), d.perf(LABR, "homogeneous", n)
        if learned is not None and hand is not None:
            parts.append((_robots_label(n), same(learned, hand, LAB_LEARN)))
    return combine(parts)


def _relabel(e: Estimate, label: str) -> Estimate:
    return Estimate(label, e.mean, e.half, e.n, e.run_trials)


# --- soccer (chapter 7) --------------------------------------------------------------------------

def soccer_rows(d: Data, domain: str, opponent: Callable[[str], bool], condition: str,
                 learning: bool = True) -> dict[float, dict]:
    """Soccer table rows of a domain, opponent and condition, one per gamma (and opponent):
    the preferred variant (module docstring) where several experiments hold the same one."""
    found: dict[tuple[float, str], list[dict]] = defaultdict(list)
    for r in d.soccer:
        if (r["domain"] == domain and opponent(r["opponent"]) and r["condition"] == condition
                and r["learning"] == learning):
            found[(r["touch_gamma"], r["opponent"])].append(r)
    out = {}
    for key, rows in found.items():
        runs = {(r["experiment"], r["sweep"]): r["runs"] for r in rows}
        chosen = _pick(runs)
        out[key] = next(r for r in rows if (r["experiment"], r["sweep"]) == chosen)
    return out


def soccer_estimates(d: Data, row: dict, label: str) -> tuple[Estimate, Estimate | None]:
    """A soccer row's performance and hierarchic entropy, the runs the unit (n: runs): against
    the control team over all games of each run, against a human-designed team over "the last
    10 trials of each experimental run" (7.6). Only learning teams have a learning run's length:
    the control team does not learn, so its few games are no short learning run."""
    key = next((k for k in d.performance
                if k[:4] == ("soccer", row["experiment"], row["condition"], row["sweep"])), None)
    runs = d.runs.get(key, []) if key else []
    length = runs[0]["trials"] if runs else (
        d.performance[key]["trials"] // max(row["runs"], 1) if key else 0)
    length = length if row["learning"] else None
    column = "performance" if row["opponent"] == "control" else "performance_last_10"
    perf = d.per_run(key, column, label) if key else None
    if perf is not None:
        perf = Estimate(label, perf.mean, perf.half, perf.n, length)
    else:
        perf = Estimate(label, row["performance"], row["performance_ci95"], row["runs"], length)
    entropy = (None if row["entropy"] is None else
               Estimate(label, row["entropy"], row["entropy_ci95"], row["runs"], length))
    return perf, entropy


def simplified_teams(d: Data) -> dict[str, tuple[Estimate, Estimate | None, dict]]:
    """Simplified soccer's R_local and R_global teams against the control team (7.4): per
    reward its performance, hierarchic entropy and `soccer` row."""
    out = {}
    for condition in ("local", "global"):
        rows = soccer_rows(d, "simplified", lambda o: o == "control", condition)
        if rows:
            row = rows[min(rows)]
            out[condition] = (*soccer_estimates(d, row, condition_name(condition)), row)
    return out


def s1_simplified_performance(d: Data) -> Outcome:
    teams = simplified_teams(d)
    parts = []
    if "global" in teams:
        parts.append(("R_global wins", exceeds(teams["global"][0], 0.0, SOCCER)))
    if "local" in teams:
        parts.append(("R_local loses", exceeds(Estimate(
            "-R_local", -teams["local"][0].mean, teams["local"][0].half, teams["local"][0].n,
            teams["local"][0].run_trials), 0.0, SOCCER)))
    return combine(parts)


def simplified_entropy(d: Data, condition: str, simple: bool = True) -> Estimate | None:
    """Simplified soccer's social entropy of one reward's teams over runs: simple (7.4.3: "The
    teams are classified as hetero- or homogeneous depending on whether the robot's policies
    are the same"), or hierarchic."""
    teams = simplified_teams(d)
    if condition not in teams:
        return None
    row = teams[condition][2]
    sizes = [k[4] for k in d.simple if k[:4] == ("soccer", row["experiment"], condition,
                                                 row["sweep"])]
    source = d.simple if simple else d.entropies
    values = [v for n in sizes for v in source[("soccer", row["experiment"], condition,
                                                row["sweep"], n)]]
    return (_estimate(condition_name(condition), values, teams[condition][0].run_trials)
            if values else None)


def s2_simplified_entropy(d: Data) -> Outcome:
    """7.4.3, Table 7.3: simple social entropy R_global > R_local; hierarchic beside it."""
    glob, local = simplified_entropy(d, "global"), simplified_entropy(d, "local")
    if glob is None or local is None:
        return combine([])
    outcome = combine([("simple entropy", order(glob, local, SOCCER_RUNS))])
    hg, hl = simplified_entropy(d, "global", False), simplified_entropy(d, "local", False)
    beside = "" if hg is None or hl is None else (
        f"; hierarchic entropy (not judged): {hg.text()} vs {hl.text()}")
    return Outcome(outcome.verdict, outcome.measured + beside, outcome.reason)


def s3_simplified_convergence(d: Data) -> Outcome:
    teams = simplified_teams(d)
    if not {"local", "global"} <= set(teams):
        return combine([])
    est = {}
    for condition, (_, _, row) in teams.items():
        sizes = [k[4] for k in d.converge if k[:4] == ("soccer", row["experiment"], condition,
                                                       row["sweep"])]
        if sizes:
            est[condition] = d.convergence(("soccer", row["experiment"], row["sweep"]),
                                           condition, sizes[0])
    if len(est) < 2:
        return combine([])
    return combine([("trials to convergence", order(est["global"], est["local"], SOCCER_RUNS))])


def gamma_points(d: Data) -> list[tuple[float, Estimate, Estimate | None]]:
    """RoboCup R_touch against the control team (7.5): (gamma, performance, hierarchic
    entropy) per gamma, ascending."""
    rows = soccer_rows(d, "robocup", lambda o: o == "control", "touch")
    return [(gamma, *soccer_estimates(d, row, f"gamma {gamma:g}"))
            for (gamma, _), row in sorted(rows.items())]


def s4_gamma_performance(d: Data) -> Outcome:
    """7.5.1, Figure 7.4: performance rises with gamma, best at 1.0."""
    points = gamma_points(d)
    if len(points) < 2:
        return combine([])
    parts = [("largest vs smallest gamma", order(points[-1][1], points[0][1], SOCCER))]
    if len(points) >= 3:
        short = short_runs([p[1] for p in points], SOCCER)
        best = max(points, key=lambda p: p[1].mean)
        parts.append(("best gamma", band("gamma of the best mean", best[0], points[-1][0],
                                         points[-1][0], short)))
        ranks = centred_ranks([([p[1].mean for p in points], [p[1].half for p in points])])
        parts.append(("trend", correlation([p[0] for p in points], ranks, positive=True,
                                           thesis_pairs=10, short=short)))
    return combine(parts)


def s5_touch_beats_control(d: Data) -> Outcome:
    return combine([(f"gamma {g:g}", exceeds(_relabel(p, "R_touch"), 0.0, SOCCER))
                    for g, p, _ in gamma_points(d)])


def s6_gamma_entropy(d: Data) -> Outcome:
    """7.5.3, Figure 7.7: entropy about 1.5 whatever gamma."""
    points = [(g, e) for g, _, e in gamma_points(d) if e is not None]
    if not points:
        return combine([])
    low = min(points, key=lambda p: p[1].mean)[1]
    high = max(points, key=lambda p: p[1].mean)[1]
    parts = [] if len(points) < 2 else [("least vs most diverse", same(high, low, SOCCER_RUNS))]
    centre, width = GAMMA_ENTROPY
    mean = sum(e.mean for _, e in points) / len(points)
    parts.append(("mean over gamma", band("H", mean, centre - width, centre + width,
                                          short_runs([e for _, e in points], SOCCER_RUNS))))
    return combine(parts)


def s7_beat_human_teams(d: Data) -> Outcome:
    rows = soccer_rows(d, "robocup", lambda o: o in HUMAN_TEAMS, "touch")
    parts = []
    for (gamma, opponent), row in sorted(rows.items(), key=lambda kv: kv[0][1]):
        if gamma == 1.0:
            perf, _ = soccer_estimates(d, row, f"vs {opponent}")
            parts.append((opponent, exceeds(perf, 0.0, HUMAN)))
    return combine(parts)


# --- cooperative movement (chapter 8) ------------------------------------------------------------

MFIX = ("movement", "hand-coded")
MLEARN = ("movement", "learning")


def m1_column_best_line_worst(d: Data) -> Outcome:
    parts = []
    for n in sorted(set(d.sizes(MFIX, "column")) & set(d.sizes(MFIX, "line"))
                    & set(d.sizes(MFIX, "diamond"))):
        if n < 2:
            continue
        times = {c: d.team_time(c, n, "hand-coded") for c in ("diamond", "line", "column")}
        if None in times.values():
            continue
        parts += [(f"{n} robots, time", order(times["diamond"], times["column"],
                                              MOVEMENT_FIXED)),
                  (f"{n} robots, time", order(times["line"], times["diamond"], MOVEMENT_FIXED))]
    return combine(parts)


def m2_learners_beat_column(d: Data) -> Outcome:
    parts = []
    for reward in ("local", "global"):
        for n in d.sizes(MLEARN, reward):
            column, learned = d.team_time("column", n, "hand-coded"), d.team_time(
                reward, n, "learning")
            if n >= 2 and column is not None and learned is not None:
                parts.append((f"{n} robots, time", order(column, learned, MOVEMENT_LEARN)))
    return combine(parts)


def m3_local_as_global(d: Data) -> Outcome:
    parts = []
    for n in sorted(set(d.sizes(MLEARN, "local")) & set(d.sizes(MLEARN, "global"))):
        a, b = d.team_time("local", n, "learning"), d.team_time("global", n, "learning")
        if a is not None and b is not None:
            parts.append((f"{n} robots, time", same(a, b, MOVEMENT_LEARN)))
    return combine(parts)


M4_SIZES = (2, 8)
"""8.5.3: "For two and eight robots, convergence is good ... In the case of one agent, however,
convergence is poor": the team sizes one robot is compared with."""


def m4_one_robot_does_not_converge(d: Data) -> Outcome:
    one = d.convergence(MLEARN, "local", 1)
    if one is None:
        return combine([])
    parts = []
    for n in M4_SIZES:
        other = d.convergence(MLEARN, "local", n) if n in d.sizes(MLEARN, "local") else None
        if other is not None:
            parts.append((f"trials to convergence, 1 vs {n} robots",
                          order(_relabel(one, "1 robot"), _relabel(other, f"{n} robots"),
                                MOVEMENT_RUNS)))
    return combine(parts)


def m5_both_diversify(d: Data) -> Outcome:
    parts = []
    for reward in ("local", "global"):
        sizes = [n for n in d.sizes(MLEARN, reward) if n >= 2]
        e = d.entropy(MLEARN, reward, sizes)
        if e is not None:
            parts.append((f"sizes {','.join(map(str, sizes))} pooled",
                          exceeds(e, 0.0, MOVEMENT_RUNS)))
    return combine(parts)


def m6_diversity_local_as_global(d: Data) -> Outcome:
    parts = []
    for n in sorted(set(d.sizes(MLEARN, "local")) & set(d.sizes(MLEARN, "global"))):
        a, b = d.entropy(MLEARN, "local", [n]), d.entropy(MLEARN, "global", [n])
        if n >= 2 and a is not None and b is not None:
            parts.append((f"{n} robots, entropy", same(a, b, MOVEMENT_RUNS)))
    return combine(parts)


def m7_no_formation_improves(d: Data) -> Outcome:
    """8.4: "The performance of teams using no_formation improves consistently as the number
    of robots increases": a trend, Spearman's test (Appendix B) of team size against each run's
    time to cross, negative (time falls), the runs the unit."""
    pairs = []
    for n in d.sizes(MFIX, "no_formation"):
        key = d.key(MFIX, "no_formation", n)
        pairs += [(n, r["team_time_s"]) for r in d.runs.get(key, ())
                  if r["team_time_s"] is not None]
    if len({n for n, _ in pairs}) < 2:
        return combine([])
    sizes = sorted({n for n, _ in pairs})
    trend = correlation([n for n, _ in pairs], [t for _, t in pairs], positive=False,
                        thesis_pairs=len(sizes) * MOVEMENT_FIXED.n)
    means = ", ".join(f"{n}: {d.team_time('no_formation', n, 'hand-coded').mean:.3g} s"
                      for n in sizes)
    return combine([("team size vs time to cross", Outcome(
        trend.verdict, f"{trend.measured}; means {means}", trend.reason))])


# --- Table 9.2: diversity and performance, per task ----------------------------------------------

def _soccer_systems(d: Data, domain: str) -> list[list[tuple[Estimate, Estimate]]]:
    """Every team of a soccer domain measured against the control team: the learning teams
    (each reward, each gamma) and the control team itself (its mirror match)."""
    group = []
    for condition, learning in (("local", True), ("global", True), ("touch", True),
                                ("control", False)):
        rows = soccer_rows(d, domain, lambda o: o == "control", condition, learning)
        for (gamma, _), row in sorted(rows.items()):
            perf, entropy = soccer_estimates(d, row, f"{condition_name(condition)} {gamma:g}")
            if entropy is not None:
                group.append((perf, entropy))
    return [group]


def _movement_systems(d: Data) -> list[list[tuple[Estimate, Estimate]]]:
    sizes = sorted({n for c in (*TABLE_9_2_FORMATIONS, "local", "global")
                    for role in (MFIX, MLEARN) for n in d.sizes(role, c) if n >= 2})
    return _systems(d, [(MFIX, TABLE_9_2_FORMATIONS), (MLEARN, ("local", "global"))], sizes)


def _table_9_2(systems: Callable[[Data], list], positive: bool, pairs: int,
               scale: Scale) -> Callable[[Data], Outcome]:
    def judge(d: Data) -> Outcome:
        return _spearman(systems(d), positive, pairs, scale)
    return judge


def _foraging_systems(d: Data) -> list[list[tuple[Estimate, Estimate]]]:
    sizes = sorted({n for role, cs in ((HAND, HAND_CODED_FORAGING), (LEARN, LEARNING_FORAGING))
                    for c in cs for n in d.sizes(role, c) if n >= 2})
    return _systems(d, [(HAND, HAND_CODED_FORAGING), (LEARN, LEARNING_FORAGING)], sizes)


# --- the claims ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Claim:
    """One testable statement of the thesis: where it is, what it says, the number it gives
    (None where it gives none), the test applied, and the function that applies it."""

    id: str
    task: str
    section: str
    claim: str
    thesis_value: str | None
    test: str
    judge: Callable[[Data], Outcome]


_ORDER = ("ordering with non-overlapping 95 % CIs over runs, each run one number (6.3.1 "
          "averages each of the five worlds)")
_SAME = "sameness: overlapping 95 % CIs on the thesis's data"
_SPEARMAN = ("Spearman's rank-order correlation (Appendix B) of diversity and performance "
             "ranks per team size >= 2, overlapping 95 % CIs tied (6.3.3); sign with p < 0.05")

CLAIMS: tuple[Claim, ...] = (
    Claim("F1", "foraging", "6.3.1, Figure 6.7",
          "In all cases, performance increases monotonically with the number of agents; "
          "regardless of team size, the homogeneous strategy performs best, followed by the "
          "territorial method and finally the specialize-by-color approach.",
          None, f"per team size homogeneous > territorial > colour ({_ORDER}); per strategy "
          "the mean rises at every step of team size, smallest and largest sizes apart",
          f1_hand_coded_order),
    Claim("F2", "foraging", "6.3.3, Figure 6.9",
          "The homogeneous teams always exhibit zero diversity; territorial entropy is 1.0 for "
          "two agents and declines to 0.54 for eight; specialize-by-color is 1.0 for even "
          "numbers of robots and slightly less for odd.",
          "homogeneous 0; territorial 1.0 (2 robots) to 0.54 (8); colour 1.0 (even sizes)",
          "simple social entropy of each strategy and team size >= 2 within +-0.01 of "
          "H(roles): territorial H(1/N, (N-1)/N), colour H(ceil(N/2)/N, floor(N/2)/N)",
          f2_hand_coded_diversity),
    Claim("F3", "foraging", "6.3.3",
          "Diversity and performance are strongly negatively correlated in this foraging task "
          "(hand-coded teams).",
          "r = -0.92, p = 0.000043 (N = 21)", f"{_SPEARMAN}: negative",
          f3_hand_coded_correlation),
    Claim("F4", "foraging", "6.5.1, Figures 6.10, 6.11",
          "The local performance-based and heuristic (shaped) reinforcement systems perform "
          "best, with no statistically significant difference between them; the globally "
          "reinforced system is worse; there is no statistically significant difference "
          "between the homogeneous hand-coded systems and the best learning systems.",
          None, f"per team size >= 2 R_local > R_global and R_shaped > R_global ({_ORDER}); "
          f"per size R_local ~ R_shaped and the better of them ~ homogeneous ({_SAME})",
          f4_learning_order),
    Claim("F5", "foraging", "6.5.2, Figure 6.12",
          "Shaped reinforcement converges most quickly (zero policy changes after 220 trials), "
          "then global reinforcement (after 290); the locally reinforced teams do not fully "
          "converge (about five changes per trial).",
          "R_shaped 220 trials, R_global 290, R_local not converged (~5 changes/trial), "
          "8 robots",
          "at the largest team size, trials to convergence per run (a run that never converges "
          f"counted at its length): R_shaped < R_global < R_local ({_ORDER})",
          f5_convergence_order),
    Claim("F6", "foraging", "6.5.3, Figure 6.14",
          "The globally reinforced teams are the most diverse; teams using shaped "
          "reinforcement are the least diverse; locally reinforced teams lie between.",
          None, "hierarchic social entropy of the runs of team sizes >= 2 pooled: R_global > "
          f"R_local > R_shaped ({_ORDER})",
          f6_learned_diversity_order),
    Claim("F7", "foraging", "6.5.3",
          "As in the hand-coded teams, diversity and performance are negatively correlated in "
          "learning teams.",
          "r = -0.96, p = 0.000028 (N = 21)", f"{_SPEARMAN}: negative",
          f7_learned_correlation),
    Claim("L1", "foraging", "6.6, Table 6.3",
          "Homogeneous robots in the laboratory (10 x 5 m, 20 attractors) collect 9.8 "
          "attractors alone and 15.0 as a pair; the simulation performs slightly better.",
          "9.8 (1 robot), 15.0 (2 robots)",
          "per team size the simulated lab arena ~ the robots' five trials (Table 6.3) "
          f"({_SAME}; the thesis had 5 trials)", l1_lab_homogeneous),
    Claim("L2", "foraging", "6.6, Table 6.4",
          "R_local policies trained for 300 simulated trials collect 8.4 attractors with one "
          "robot and 14.6 with two in the laboratory.",
          "8.4 (1 robot), 14.6 (2 robots)",
          "per team size the simulated lab arena's evaluation trials ~ the robots' five trials "
          f"(Table 6.4) ({_SAME})", l2_lab_learned),
    Claim("L3", "foraging", "6.6",
          "As expected, two robots perform better than a single robot.",
          "9.8 -> 15.0 (homogeneous), 8.4 -> 14.6 (R_local)",
          f"in the lab arena, 2 robots > 1 robot for homogeneous and R_local ({_ORDER})",
          l3_lab_two_beat_one),
    Claim("L4", "foraging", "6.6",
          "As in simulated systems, learning systems perform nearly as well as hand-coded "
          "robots.",
          "8.4 vs 9.8 (1 robot), 14.6 vs 15.0 (2 robots)",
          f"in the lab arena, per team size R_local ~ homogeneous ({_SAME})",
          l4_lab_learned_as_hand_coded),
    Claim("S1", "soccer", "7.4.1, Table 7.3",
          "Rewarded with R_global the learning teams out-score the control team (six points to "
          "four); trained with R_local they lose (four to six). Global reinforcement performs "
          "best.",
          "R_global 2.0, R_local -2.0",
          "simplified soccer against the control team, all games: R_global > 0 and R_local < 0 "
          "(95 % CI clear of 0)", s1_simplified_performance),
    Claim("S2", "soccer", "7.4.3, Table 7.3",
          "All locally reinforced teams converge to fully homogeneous behaviour; all globally "
          "reinforced teams diversify.",
          "H = 0.0 (R_local), 1.5 (R_global)",
          "simple social entropy over runs (7.4.3: 'The teams are classified as hetero- or "
          "homogeneous depending on whether the robot's policies are the same'): R_global > "
          f"R_local ({_ORDER}); hierarchic entropy shown beside it, not judged",
          s2_simplified_entropy),
    Claim("S3", "soccer", "7.4.2, Figure 7.2",
          "Teams using local rewards show better policy convergence properties than teams "
          "using global rewards.",
          "0.05 (R_local) vs 0.25 (R_global) policy changes per game after 100 games",
          "trials to convergence per run (a run that never converges counted at its length): "
          f"R_local < R_global ({_ORDER})", s3_simplified_convergence),
    Claim("S4", "soccer", "7.5.1, Figure 7.4",
          "Performance improves as gamma increases, to a maximum when gamma = 1.0.",
          "0.72 at gamma = 1.0 (Table 7.3: 0.0 at 0.1, 0.7 at 1.0)",
          f"RoboCup against the control team: largest gamma > smallest ({_ORDER}); with 3 or "
          "more gammas also the best mean at the largest gamma and Spearman's r of gamma and "
          "performance rank > 0 with p < 0.05", s4_gamma_performance),
    Claim("S5", "soccer", "7.5.1",
          "In all cases, the teams trained using R_touch out-perform the pre-programmed "
          "control team.",
          "0.0 (gamma 0.1) to 0.72 (gamma 1.0); Table 7.3's 0.0 at gamma 0.1 contradicts "
          "'in all cases'",
          "every gamma: performance > 0 (95 % CI clear of 0)", s5_touch_beats_control),
    Claim("S6", "soccer", "7.5.3, Figure 7.7",
          "Measured diversity is approximately 1.5 for all values of gamma: diversity is not "
          "impacted by gamma.",
          "H = 1.5 (Table 7.3: 1.4 at gamma 0.1, 1.5 at 1.0)",
          f"least and most diverse gamma ~ each other ({_SAME}); mean over gamma within "
          "1.5 +- 0.3", s6_gamma_entropy),
    Claim("S7", "soccer", "7.6, Table 7.3",
          "Learning soccer teams out-perform the best human-designed strategies (BriSpec, "
          "DTeam, Kechze).",
          "0.3 (BriSpec), 0.5 (DTeam), 0.6 (Kechze); last 10 trials of each run",
          "R_touch (gamma = 1) against each human-designed team, last 10 trials of each run: "
          "performance > 0 (95 % CI clear of 0)", s7_beat_human_teams),
    Claim("M1", "movement", "8.4, 8.7, Figure 8.8",
          "Column formations are best for navigation across cluttered terrain; line formations "
          "perform worst.",
          None, f"per team size >= 2, time to cross: column < diamond < line ({_ORDER})",
          m1_column_best_line_worst),
    Claim("M2", "movement", "8.5.2, Figure 8.9",
          "Both locally and globally rewarded learning teams out-perform the best homogeneous "
          "fixed strategy (column).",
          None, f"per team size >= 2, time to cross: R_local < column and R_global < column "
          f"({_ORDER})", m2_learners_beat_column),
    Claim("M3", "movement", "8.5.2, 8.7",
          "The difference in performance between teams trained with local versus global "
          "rewards is not statistically significant.",
          None, f"per team size, time to cross R_local ~ R_global ({_SAME})", m3_local_as_global),
    Claim("M4", "movement", "8.5.3, Figure 8.10",
          "For two and eight robots convergence is good, policy changes dropping to zero; with "
          "one agent convergence is poor.",
          None, "R_local, trials to convergence per run (a run that never converges counted at "
          f"its length): 1 robot > 2 robots and 1 robot > 8 robots ({_ORDER}; 8.5.3: 'For two "
          "and eight robots, convergence is good ... In the case of one agent, however, "
          "convergence is poor'); policy changes per robot (8.5.3: 'a robot can only switch "
          "policies zero or one times per trial')",
          m4_one_robot_does_not_converge),
    Claim("M5", "movement", "8.7, Figure 8.11",
          "Both types of rewards lead to diversification in the robot teams.",
          None, "hierarchic social entropy of the runs of team sizes >= 2 pooled, each reward: "
          "> 0 (95 % CI clear of 0)", m5_both_diversify),
    Claim("M6", "movement", "8.5.4, Figure 8.11",
          "No significant difference in diversity between teams trained using local rewards "
          "and those trained using global rewards.",
          None, f"per team size >= 2, hierarchic entropy R_local ~ R_global ({_SAME})",
          m6_diversity_local_as_global),
    Claim("M7", "movement", "8.4, Figure 8.8",
          "The performance of teams using no_formation improves consistently as the number of "
          "robots increases.",
          None, "a trend (8.4: 'improves consistently as the number of robots increases'): "
          "Spearman's r (Appendix B) of team size against each run's time to cross, negative "
          "with p < 0.05, the runs the unit", m7_no_formation_improves),
    Claim("T1", "foraging", "9.4, Table 9.2",
          "Multi-foraging: diversity and performance are correlated, negatively (the best "
          "teams are homogeneous).",
          "yes, negatively",
          f"{_SPEARMAN}, over every hand-coded and learning system: negative",
          _table_9_2(_foraging_systems, False, 42, FORAGING_RUNS)),
    Claim("T2", "soccer", "9.4, Table 9.2",
          "Simplified soccer: diversity and performance are correlated, positively.",
          "yes, positively",
          f"{_SPEARMAN}, over R_local, R_global and the control team against the control team: "
          "positive (the thesis's 3 systems cannot reach p < 0.05)",
          _table_9_2(lambda d: _soccer_systems(d, "simplified"), True, 3, SOCCER_RUNS)),
    Claim("T3", "soccer", "9.4, Table 9.2",
          "RoboCup soccer: diversity and performance are correlated, positively.",
          "yes, positively",
          f"{_SPEARMAN}, over R_touch at every gamma and the control team against the control "
          "team: positive",
          _table_9_2(lambda d: _soccer_systems(d, "robocup"), True, 11, SOCCER_RUNS)),
    Claim("T4", "movement", "9.4, Table 9.2",
          "Cooperative movement: diversity and performance are correlated, positively.",
          "yes, positively",
          f"{_SPEARMAN}, over Table 9.2's systems (homogeneous diamond, line, column; R_local, "
          "R_global): positive",
          _table_9_2(_movement_systems, True, 42, MOVEMENT_RUNS)),
)
"""Every claim, in the order of the table."""


NO_NUMBER = "no number given"
"""The thesis-value cell of a claim for which the thesis states no number."""

_RUN = "one number per run (the mean of its trials in the window), intervals over runs"
WINDOWS = {
    **{c: f"each run's 100 trials (6.3.1 averages each of the five worlds over 100 trials); {_RUN}"
       for c in ("F1", "F3", "T1")},
    "F2": "each run's roles (6.3.3); one entropy per run",
    "F4": f"each run's 300 trials, learning included (Figure 6.10's averages); {_RUN}",
    "F5": "each run's trials to convergence (8 robots) and its last trial's policy changes per "
          "robot (Figure 6.12); one number per run",
    "F6": "each run's final policies (6.5.3); one entropy per run",
    "F7": f"each run's 300 trials and final policies; {_RUN}",
    **{c: f"the 5 evaluation trials after 300 of training (6.6, Tables 6.3, 6.4); {_RUN}"
       for c in ("L1", "L2", "L3", "L4")},
    "S1": f"every game of each run of 100 games (7.4.1); {_RUN}",
    "S2": "each run's final policies (7.4.3); one entropy per run",
    "S3": "each run's trials to convergence, and its last game's policy changes per robot "
          "(Figure 7.2, 'after 100 games'); one number per run",
    "S4": f"every game of each run of 100 games, per gamma (7.5.1); {_RUN}",
    "S5": f"every game of each run of 100 games, per gamma (7.5.1); {_RUN}",
    "S6": "each run's final policies, per gamma (7.5.3); one entropy per run",
    "S7": f"the last 10 trials of each run of 200 (7.6: 'the last 10 trials of each "
          f"experimental run'); {_RUN}",
    **{c: f"the last 50 trials of each run (8.5.2); {_RUN}" for c in ("M1", "M2", "M3", "M7")},
    "M4": "each run's trials to convergence and its last trial's policy changes per robot "
          "(Figure 8.10); one number per run",
    **{c: "each run's final policies (8.5.4); one entropy per run" for c in ("M5", "M6")},
    "T2": f"each run's games and final policies (7.4); {_RUN}",
    "T3": f"each run's games and final policies (7.5); {_RUN}",
    "T4": f"the last 50 trials and final policies of each run (8.5); {_RUN}",
}
"""Which trials each claim judges, and the unit of its intervals."""


def _magnitude(label: str, ours: Estimate | None, thesis: float) -> list[Magnitude]:
    return [] if ours is None else [Magnitude(label, ours, thesis)]


def _lab_numbers(condition: str, thesis: tuple[float, float]) -> Callable[[Data], list]:
    def numbers(d: Data) -> list[Magnitude]:
        return [m for n, value in zip((1, 2), thesis, strict=True)
                for m in _magnitude(f"{condition_name(condition)} {_robots_label(n)}",
                                    d.perf(LABR, condition, n), value)]
    return numbers


def _lab_both(d: Data) -> list[Magnitude]:
    return _lab_numbers("homogeneous", (9.8, 15.0))(d) + _lab_numbers("local", (8.4, 14.6))(d)


def _f2_numbers(d: Data) -> list[Magnitude]:
    wanted = (("territorial", 2, 1.0), ("territorial", 8, 0.54), ("colour", 2, 1.0))
    return [m for c, n, v in wanted if n in d.sizes(HAND, c)
            for m in _magnitude(f"{c} {n} robots", d.entropy(HAND, c, [n], simple=True), v)]


def _f5_numbers(d: Data) -> list[Magnitude]:
    if 8 not in d.sizes(LEARN, "local"):
        return []
    return (_magnitude("R_shaped trials to convergence", d.convergence(LEARN, "shaped", 8), 220)
            + _magnitude("R_global trials to convergence", d.convergence(LEARN, "global", 8),
                         290)
            + _magnitude("R_local changes per robot, last trial",
                         d.final_changes(d.key(LEARN, "local", 8)), 5.0))


def _r_numbers(groups: Callable[[Data], list], thesis: float) -> Callable[[Data], list]:
    def numbers(d: Data) -> list[Magnitude]:
        div, perf, _ = _rank_pairs(groups(d))
        if len(div) < 2:
            return []
        r, _ = stats.spearman(div, perf)
        return [] if math.isnan(r) else [Magnitude("r", Estimate("r", r, None, len(div)), thesis)]
    return numbers


def _soccer_numbers(d: Data) -> list[Magnitude]:
    teams = simplified_teams(d)
    return [m for c, v in (("global", 2.0), ("local", -2.0)) if c in teams
            for m in _magnitude(condition_name(c), teams[c][0], v)]


def _s2_numbers(d: Data) -> list[Magnitude]:
    return [m for c, v in (("local", 0.0), ("global", 1.5))
            for m in _magnitude(f"{condition_name(c)} simple entropy",
                                simplified_entropy(d, c), v)]


def _s3_numbers(d: Data) -> list[Magnitude]:
    out = []
    for c, v in (("local", 0.05), ("global", 0.25)):
        teams = simplified_teams(d)
        if c in teams:
            row = teams[c][2]
            key = next((k for k in d.converge if k[:4] == ("soccer", row["experiment"], c,
                                                           row["sweep"])), None)
            if key:
                out += _magnitude(f"{condition_name(c)} changes per robot, last game",
                                  d.final_changes(key), v)
    return out


def _gamma_numbers(which: int, thesis: dict[float, float]) -> Callable[[Data], list]:
    def numbers(d: Data) -> list[Magnitude]:
        return [m for g, *est in gamma_points(d) if g in thesis
                for m in _magnitude(f"gamma {g:g}", est[which], thesis[g])]
    return numbers


def _s7_numbers(d: Data) -> list[Magnitude]:
    rows = soccer_rows(d, "robocup", lambda o: o in HUMAN_TEAMS, "touch")
    thesis = {"brispec": 0.3, "dteam": 0.5, "kechze": 0.6}
    return [m for (g, o), row in sorted(rows.items(), key=lambda kv: kv[0][1]) if g == 1.0
            for m in _magnitude(f"vs {o}", soccer_estimates(d, row, f"vs {o}")[0], thesis[o])]


def _m4_numbers(d: Data) -> list[Magnitude]:
    return [m for n in M4_SIZES if n in d.sizes(MLEARN, "local")
            for m in _magnitude(f"{n} robots changes per robot, last trial",
                                d.final_changes(d.key(MLEARN, "local", n)), 0.0)]


NUMBERS: dict[str, Callable[[Data], list[Magnitude]]] = {
    "F2": _f2_numbers, "F3": _r_numbers(lambda d: _systems(
        d, [(HAND, HAND_CODED_FORAGING)], [n for n in range(2, 9)]), -0.92),
    "F5": _f5_numbers, "F7": _r_numbers(lambda d: _systems(
        d, [(LEARN, LEARNING_FORAGING)], [n for n in range(2, 9)]), -0.96),
    "L1": _lab_numbers("homogeneous", (9.8, 15.0)), "L2": _lab_numbers("local", (8.4, 14.6)),
    "L3": _lab_both, "L4": _lab_both, "S1": _soccer_numbers, "S2": _s2_numbers,
    "S3": _s3_numbers, "S4": _gamma_numbers(0, {0.1: 0.0, 1.0: 0.72}),
    "S5": _gamma_numbers(0, {0.1: 0.0, 1.0: 0.72}), "S6": _gamma_numbers(1, {0.1: 1.4, 1.0: 1.5}),
    "S7": _s7_numbers, "M4": _m4_numbers,
}
"""Per claim with numbers, our estimates beside the thesis's (magnitude beside direction)."""


def _ours(found: list[Magnitude], outcome: Outcome) -> str:
    """One or a few of our numbers: those beside the thesis's, else the first measured parts."""
    if found:
        return "; ".join(f"{m.label} {m.ours.mean:.3g}" for m in found)
    parts = outcome.measured.split("; ")
    return "; ".join(parts[:2]) + (" ..." if len(parts) > 2 else "")


def evaluate(tables: Mapping[str, pa.Table]) -> pa.Table:
    """The `findings` table (`arrow_schemas.FINDINGS`) judged from these result tables: of a
    replicated study (`pipeline.study.spec.replica_name`), each claim judged in every
    replication apart; the row is the first replication's (the study's own seed), with every
    replication's verdict and "k of K" reproduced beside it."""
    found = replications(tables)
    if found == [1]:
        return _evaluate_one(tables)
    judged = {k: _evaluate_one(select_replication(tables, k)).to_pylist() for k in found}
    rows = []
    for i, row in enumerate(judged[found[0]]):
        verdicts = [judged[k][i]["verdict"] for k in found]
        rows.append({**row, "replication_verdicts": ", ".join(
                         f"{k}: {v}" for k, v in zip(found, verdicts, strict=True)),
                     "reproduced_in": f"{verdicts.count(REPRODUCED)} of {len(found)}"})
    return pa.Table.from_pylist(rows, schema=arrow_schemas.FINDINGS)


def replications(tables: Mapping[str, pa.Table]) -> list[int]:
    """The replications whose rows these tables hold (1 for an unreplicated study)."""
    found = {replica_of(e)[1] for table in tables.values()
             if "experiment" in table.column_names for e in set(table["experiment"].to_pylist())}
    return sorted(found) or [1]


def select_replication(tables: Mapping[str, pa.Table], k: int) -> dict[str, pa.Table]:
    """The rows of replication k, experiment names given back their unreplicated form; tables
    without an `experiment` column are kept whole."""
    out = {}
    for name, table in tables.items():
        if "experiment" in table.column_names:
            pairs = [replica_of(e) for e in table["experiment"].to_pylist()]
            table = table.filter(pa.array([r == k for _, r in pairs], pa.bool_()))
            table = table.set_column(table.column_names.index("experiment"), "experiment",
                                     pa.array([b for b, r in pairs if r == k], pa.string()))
        out[name] = table
    return out


def _evaluate_one(tables: Mapping[str, pa.Table]) -> pa.Table:
    """The `findings` of one replication."""
    data = Data(tables)
    rows = []
    for claim in CLAIMS:
        outcome = claim.judge(data)
        found = NUMBERS[claim.id](data) if claim.id in NUMBERS else []
        rows.append({"id": claim.id, "task": claim.task, "section": claim.section,
                     "claim": claim.claim, "thesis_value": claim.thesis_value or NO_NUMBER,
                     "ours": _ours(found, outcome), "measured": outcome.measured,
                     "magnitude": "; ".join(m.text() for m in found),
                     "magnitude_verdict": magnitude_summary(found, outcome.verdict),
                     "trials_judged": WINDOWS.get(claim.id, ""), "test": claim.test,
                     "verdict": outcome.verdict, "reason": outcome.reason,
                     "replication_verdicts": outcome.verdict,
                     "reproduced_in": f"{int(outcome.verdict == REPRODUCED)} of 1"})
    return pa.Table.from_pylist(rows, schema=arrow_schemas.FINDINGS)


def select_sweep(tables: Mapping[str, pa.Table], sweep: Mapping[str, Any] | str
                 ) -> dict[str, pa.Table]:
    """The rows of one swept variant: every table with a `sweep` column filtered to this value
    (a dict of swept values, or its canonical JSON as the tables hold it); tables without the
    column are kept whole."""
    text = sweep if isinstance(sweep, str) else json.dumps(dict(sweep), sort_keys=True)
    out = {}
    for name, table in tables.items():
        if "sweep" in table.column_names:
            mask = pa.array([value == text for value in table["sweep"].to_pylist()],
                            pa.bool_())
            table = table.filter(mask)
        out[name] = table
    return out


def sweep_values(tables: Mapping[str, pa.Table], task: str | None = None) -> list[str]:
    """Every variant (canonical JSON) in the tables' `sweep` columns, of one task if given."""
    found = set()
    for table in tables.values():
        if "sweep" in table.column_names and "task" in table.column_names:
            for t, value in zip(table["task"].to_pylist(), table["sweep"].to_pylist(),
                                strict=True):
                if task is None or t == task:
                    found.add(value)
    return sorted(found)


def evaluate_per_sweep(tables: Mapping[str, pa.Table], task: str | None = None) -> pa.Table:
    """`evaluate` once per variant of `sweep_values(tables, task)`, with a leading `sweep`
    column; the claims of tasks a variant lacks come out undetermined."""
    parts = []
    for value in sweep_values(tables, task):
        found = evaluate(select_sweep(tables, value))
        parts.append(found.add_column(0, "sweep", pa.array([value] * found.num_rows,
                                                           pa.string())))
    if not parts:
        schema = arrow_schemas.FINDINGS.insert(0, pa.field("sweep", pa.string()))
        return schema.empty_table()
    return pa.concat_tables(parts)
