"""The thesis's figures redrawn from a study's result tables (thesis Figures 6.7, 6.9 to 6.14,
7.2, 7.4 to 7.7, 7.9/7.10, 8.8 to 8.11, and the caste dendrograms of Figures 5.22 and 6.16), each
with the thesis's caption and the values its text states.

Matplotlib's object API on the Agg canvas (no pyplot, no global state): `draw_all(tables)`
returns one `Drawn` per figure, holding the `matplotlib.figure.Figure` or, where the study lacks
the rows, the reason it was not drawn. Error bars are 95 % Student-t intervals (the result
tables' `ci95` columns); learning curves shade theirs. Rows are found as `pipeline.results.
findings` finds them (`findings.Data`: the same experiments and variants the verdicts judge).
"""

from __future__ import annotations

import io
import json
import math
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.container import ErrorbarContainer
from matplotlib.figure import Figure
from matplotlib.patches import StepPatch
from scipy.cluster import hierarchy
from scipy.spatial.distance import squareform

from analysis import diversity
from pipeline.results import findings
from pipeline.results.findings import HAND, LEARN, MFIX, MLEARN, Data, condition_name
from pipeline.results.verdicts import Estimate

SIZE = (6.4, 3.8)
"""Inches of one panel; PNGs are written at `DPI`."""

DPI = 100

STYLE = {"homogeneous": "C0", "territorial": "C1", "colour": "C2", "local": "C3",
         "global": "C4", "shaped": "C5", "touch": "C6", "diamond": "C0", "line": "C1",
         "column": "C2", "no_formation": "C7"}
"""One colour per condition across every figure."""


@dataclass(frozen=True)
class Drawn:
    """One thesis figure: its number, task, title, the thesis's caption and stated values, and
    the redrawn figure with a line of the numbers drawn (or `missing`: why it was not drawn)."""

    number: str
    task: str
    title: str
    caption: str
    thesis: str
    figure: Figure | None = None
    measured: str = ""
    missing: str = ""

    def png(self) -> bytes:
        """The figure as PNG bytes."""
        sink = io.BytesIO()
        FigureCanvasAgg(self.figure).print_png(sink)
        return sink.getvalue()


MARGINS = {"left": 0.14, "right": 0.98, "bottom": 0.13, "top": 0.96, "wspace": 0.3}
"""Fixed subplot margins (fractions of the figure; the left one leaves room for five-digit tick
labels and the y label): a layout engine would redo its work at every render, doubling the time
a report takes."""


def _figure(panels: int = 1) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(SIZE[0] * (1 if panels == 1 else 0.62 * panels), SIZE[1]), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(**{**MARGINS, "left": MARGINS["left"] * (1 if panels == 1 else 1.4)})
    return fig, list(fig.subplots(1, panels, squeeze=False)[0])


def _errorbars(ax: Axes, label: str, points: Sequence[tuple[float, Estimate]],
               colour: str, offset: float = 0.0, dashed: bool = False) -> str:
    """Means with 95 % CI error bars against x; returns "label: x mean, ..." for the text."""
    xs = [x + offset for x, _ in points]
    ys = [e.mean for _, e in points]
    errs = [0.0 if e.half is None else e.half for _, e in points]
    ax.errorbar(xs, ys, yerr=errs, label=label, color=colour, marker="o", markersize=4,
                capsize=3, linestyle="--" if dashed else "-")
    return f"{label}: " + ", ".join(f"{x:g}: {e.mean:.3g}" for x, e in points)


def _finish(ax: Axes, xlabel: str, ylabel: str, integer_x: bool = False) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if integer_x:
        ax.xaxis.get_major_locator().set_params(integer=True)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)


def _by_size(d: Data, role: tuple[str, str], conditions: Sequence[str],
             value: Callable[[str, int], Estimate | None], ylabel: str,
             min_size: int = 1) -> tuple[Figure, str] | str:
    """One line per condition of `value(condition, team size)` against team size."""
    fig, (ax,) = _figure()
    lines = []
    for k, condition in enumerate(conditions):
        points = [(n, value(condition, n)) for n in d.sizes(role, condition) if n >= min_size]
        points = [(n, e) for n, e in points if e is not None]
        if points:
            lines.append(_errorbars(ax, condition_name(condition), points, STYLE[condition],
                                    offset=0.06 * (k - (len(conditions) - 1) / 2)))
    if not lines:
        return "no rows"
    _finish(ax, "robots per team", ylabel, integer_x=True)
    return fig, "; ".join(lines)


# --- foraging ---------------------------------------------------------------------------------

def fig_6_7(d: Data):
    return _by_size(d, HAND, findings.HAND_CODED_FORAGING,
                    lambda c, n: d.perf(HAND, c, n), "attractors delivered per trial")


def fig_6_9(d: Data):
    return _by_size(d, HAND, findings.HAND_CODED_FORAGING,
                    lambda c, n: d.entropy(HAND, c, [n], simple=True), "social entropy H (bits)")


def fig_6_10(d: Data):
    return _by_size(d, LEARN, findings.LEARNING_FORAGING,
                    lambda c, n: d.perf(LEARN, c, n), "attractors delivered per trial")


def fig_6_11(d: Data):
    fig, (ax,) = _figure()
    lines = []
    for k, (role, condition) in enumerate(((HAND, "homogeneous"), (LEARN, "local"),
                                           (LEARN, "shaped"))):
        points = [(n, d.perf(role, condition, n)) for n in d.sizes(role, condition)]
        if points:
            lines.append(_errorbars(ax, condition_name(condition), points, STYLE[condition],
                                    offset=0.06 * (k - 1)))
    if len(lines) < 2:
        return "needs hand-coded homogeneous and learning rows"
    _finish(ax, "robots per team", "attractors delivered per trial", integer_x=True)
    return fig, "; ".join(lines)


def fig_6_14(d: Data):
    return _by_size(d, LEARN, findings.LEARNING_FORAGING,
                    lambda c, n: d.entropy(LEARN, c, [n]), "hierarchic social entropy S",
                    min_size=2)


def _reference(ax: Axes, points: Sequence[tuple[float, float]], label: str) -> None:
    """The thesis's stated values as black crosses (reference marks, not data)."""
    ax.plot([x for x, _ in points], [y for _, y in points], linestyle="none", marker="x",
            markersize=9, markeredgewidth=2, color="k", label=label, zorder=5)


CHANGES = "policy_changes_per_robot"
"""The learning curves' policy changes: each agent's (6.5.2: "the number of times an agent's
policy changes"; 8.5.3: "a robot can only switch policies zero or one times per trial")."""


def _curves(d: Data, keys: Sequence[tuple[str, tuple]], column: str, ylabel: str,
            axes: Axes | None = None, every: int = 1) -> tuple[Figure | None, str] | str:
    """Learning curves (mean over runs per trial, 95 % CI over runs shaded) of these (label,
    key)s; a count's band stops at 0."""
    fig, ax = (None, axes) if axes is not None else _figure()
    if axes is None:
        ax = ax[0]
    lines = []
    for label, key in keys:
        rows = sorted(d.curve.get(key, []), key=lambda r: r["trial"])
        if not rows:
            continue
        t = np.array([r["trial"] for r in rows]) + 1
        y = np.array([r[column] for r in rows], dtype=float)
        half = np.array([np.nan if r.get(f"{column}_ci95") is None else r[f"{column}_ci95"]
                         for r in rows], dtype=float)
        colour = STYLE.get(key[2], "C0")
        ax.plot(t[::every], y[::every], label=label, color=colour, marker="." if len(t) < 30
                else None)
        low = y - np.nan_to_num(half)
        if column.startswith("policy_changes"):
            low = np.maximum(low, 0.0)
        ax.fill_between(t, low, y + np.nan_to_num(half), color=colour, alpha=0.2, linewidth=0)
        lines.append(f"{label}: trial 1 {y[0]:.3g}, trial {t[-1]} {y[-1]:.3g}")
    if not lines:
        return "no learning-curve rows"
    _finish(ax, "trial", ylabel)
    return fig, "; ".join(lines)


def _largest_team(d: Data, column: str, ylabel: str):
    """Learning curves of every foraging reward at the largest learning team size (the
    thesis: 8 robots)."""
    sizes = [n for c in findings.LEARNING_FORAGING for n in d.sizes(LEARN, c)]
    if not sizes:
        return "no foraging learning rows"
    n = max(sizes)
    return _curves(d, [(f"{condition_name(c)}, {n} robots", d.key(LEARN, c, n))
                       for c in findings.LEARNING_FORAGING], column, ylabel)


def fig_6_12(d: Data):
    drawn = _largest_team(d, CHANGES, "policy changes per robot per trial")
    if not isinstance(drawn, str):
        _reference(drawn[0].axes[0], [(220, 0.0), (290, 0.0)],
                   "thesis: 0 after 220 (R_shaped), 290 (R_global)")
        _reference(drawn[0].axes[0], [(300, 5.0)], "thesis: R_local about 5")
        drawn[0].axes[0].legend(fontsize=8)
    return drawn


def fig_6_13(d: Data):
    return _largest_team(d, "performance", "attractors delivered per trial")


# --- soccer -----------------------------------------------------------------------------------

def _soccer_key(d: Data, row: dict) -> tuple | None:
    return next((k for k in d.performance
                 if k[:4] == ("soccer", row["experiment"], row["condition"], row["sweep"])), None)


def fig_7_2(d: Data):
    teams = findings.simplified_teams(d)
    if not teams:
        return "no simplified-soccer learning rows against the control team"
    drawn = _curves(d, [(condition_name(c), _soccer_key(d, row)) for c, (_, _, row)
                        in sorted(teams.items())], CHANGES, "policy changes per robot per game")
    if not isinstance(drawn, str):
        _reference(drawn[0].axes[0], [(100, 0.05), (100, 0.25)],
                   "thesis after 100 games: 0.05 (R_local), 0.25 (R_global)")
        drawn[0].axes[0].legend(fontsize=8)
    return drawn


def _gamma_figure(d: Data, which: int, ylabel: str):
    points = [(g, p if which == 1 else e) for g, p, e in findings.gamma_points(d)]
    points = [(g, e) for g, e in points if e is not None]
    if not points:
        return "no RoboCup R_touch rows against the control team"
    fig, (ax,) = _figure()
    line = _errorbars(ax, "R_touch", points, STYLE["touch"])
    if which == 1:
        ax.axhline(0.0, color="k", linewidth=0.8)
        _reference(ax, [(0.1, 0.0), (1.0, 0.72)], "thesis: 0.0 at 0.1, 0.72 at 1.0")
    else:
        _reference(ax, [(0.1, 1.4), (1.0, 1.5)], "thesis (Table 7.3): 1.4, 1.5")
    _finish(ax, "gamma", ylabel)
    return fig, line


def fig_7_4(d: Data):
    return _gamma_figure(d, 1, "score difference per trial")


def fig_7_7(d: Data):
    return _gamma_figure(d, 2, "hierarchic social entropy S")


def _gamma_one_key(d: Data) -> tuple | None:
    rows = findings.soccer_rows(d, "robocup", lambda o: o == "control", "touch")
    row = rows.get((1.0, "control"))
    return None if row is None else _soccer_key(d, row)


def fig_7_5(d: Data):
    key = _gamma_one_key(d)
    if key is None:
        return "no RoboCup R_touch (gamma = 1) rows against the control team"
    return _curves(d, [("R_touch, gamma = 1", key)], CHANGES,
                   "policy changes per robot per trial")


def fig_7_6(d: Data):
    key = _gamma_one_key(d)
    if key is None:
        return "no RoboCup R_touch (gamma = 1) rows against the control team"
    return _curves(d, [("R_touch, gamma = 1", key)], "performance", "score difference per trial")


def fig_7_9(d: Data):
    """Figures 7.9 and 7.10: performance against each human-designed team, 10-trial means."""
    rows = findings.soccer_rows(d, "robocup", lambda o: o in findings.HUMAN_TEAMS, "touch")
    fig, (ax,) = _figure()
    lines = []
    for k, ((_, opponent), row) in enumerate(sorted(rows.items(), key=lambda kv: kv[0][1])):
        curve = sorted(d.curve.get(_soccer_key(d, row), []), key=lambda r: r["trial"])
        if not curve:
            continue
        y = np.array([r["performance"] for r in curve], dtype=float)
        blocks = [y[i:i + 10].mean() for i in range(0, len(y), 10)]
        x = [min(i + 10, len(y)) for i in range(0, len(y), 10)]
        ax.plot(x, blocks, marker="o", markersize=4, label=f"vs {opponent}", color=f"C{k}")
        lines.append(f"vs {opponent}: last block {blocks[-1]:.3g}")
    if not lines:
        return "no RoboCup R_touch rows against a human-designed team"
    ax.axhline(0.0, color="k", linewidth=0.8)
    _finish(ax, "trial (end of each 10-trial block)", "score difference, 10-trial mean")
    return fig, "; ".join(lines)


# --- cooperative movement ---------------------------------------------------------------------

def fig_8_8(d: Data):
    return _by_size(d, MFIX, findings.FORMATIONS,
                    lambda c, n: d.team_time(c, n, "hand-coded"), "time to cross (s)")


def fig_8_9(d: Data):
    drawn = _by_size(d, MLEARN, ("local", "global"),
                     lambda c, n: d.team_time(c, n, "learning"), "time to cross (s)")
    if isinstance(drawn, str):
        return drawn
    fig, text = drawn
    column = [(n, d.team_time("column", n, "hand-coded")) for n in d.sizes(MFIX, "column")]
    column = [(n, e) for n, e in column if e is not None]
    if column:
        text += "; " + _errorbars(fig.axes[0], "column (fixed)", column, STYLE["column"],
                                  dashed=True)
        fig.axes[0].legend(fontsize=8)
    return fig, text


def fig_8_10(d: Data):
    sizes = d.sizes(MLEARN, "local")
    shown = [n for n in (1, 2, 8) if n in sizes] or sizes[:3]
    if not shown:
        return "no movement R_local learning rows"
    fig, axes = _figure(len(shown))
    texts = []
    for ax, n in zip(axes, shown, strict=True):
        drawn = _curves(d, [(f"R_local, {n} robot{'s' if n > 1 else ''}",
                             d.key(MLEARN, "local", n))], CHANGES,
                        "policy changes per robot per trial", axes=ax)
        if not isinstance(drawn, str):
            texts.append(drawn[1])
    return (fig, "; ".join(texts)) if texts else "no movement learning-curve rows"


def fig_8_11(d: Data):
    return _by_size(d, MLEARN, ("local", "global"),
                    lambda c, n: d.entropy(MLEARN, c, [n]), "hierarchic social entropy S",
                    min_size=2)


# --- the castes of one learned team over h (Figures 5.22, 6.16) --------------------------------

def representative_runs(tables: Mapping[str, pa.Table]) -> list[dict]:
    """One learned team per (task, experiment, condition): of its largest team size (two robots
    or more), the run whose hierarchic entropy is nearest that size's median, then by run id."""
    groups: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    table = tables.get("diversity")
    for row in [] if table is None else table.to_pylist():
        if row["learning"] and row["team_size"] >= 2:
            groups[(row["task"], row["experiment"], row["condition"])].append(row)
    chosen = []
    for _, rows in sorted(groups.items()):
        n = max(r["team_size"] for r in rows)
        rows = [r for r in rows if r["team_size"] == n]
        median = float(np.median([r["hierarchic_entropy"] for r in rows]))
        chosen.append(min(rows, key=lambda r: (abs(r["hierarchic_entropy"] - median),
                                               r["run_id"])))
    return chosen


def caste_levels(D: np.ndarray) -> list[tuple[float, list[list[int]], float]]:
    """(h, the C_u castes at h, H(R, h)) at h = 0 and at every distinct pairwise difference
    below 1 (thesis 5.2.2-5.2.3: H is constant between them). D: (N, N)."""
    pairwise = D[np.triu_indices(D.shape[0], k=1)]
    levels = [0.0, *np.unique(pairwise[(pairwise > 0) & (pairwise < 1.0)]).tolist()]
    return [(h, [sorted(c) for c in diversity.castes(D, h)], diversity.entropy_at(D, h))
            for h in levels]


def dendrogram(run: dict) -> Drawn:
    """A learned team's castes over h: complete-linkage dendrogram of its difference matrix
    (robots join at the level where every pairwise difference is <= h, C_u's rule) above the
    step function H(R, h), whose area is the hierarchic social entropy (eq. 5.4)."""
    D = np.asarray(json.loads(run["difference_json"]), dtype=float)
    names = json.loads(run["policy_names_json"]) if run.get("policy_names_json") else None
    labels = [f"{i}" + (f" {names[i]}" if names else "") for i in range(D.shape[0])]
    fig = Figure(figsize=(SIZE[0], SIZE[1] * 1.5), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.09, top=0.95, hspace=0.45)
    top, bottom = fig.subplots(2, 1, height_ratios=(3, 2))
    levels = caste_levels(D)
    if np.any(D[np.triu_indices(D.shape[0], k=1)] > 0):
        links = hierarchy.linkage(squareform(D, checks=False), method="complete")
        hierarchy.dendrogram(links, ax=top, labels=labels, color_threshold=0,
                             above_threshold_color="k", leaf_rotation=30)
    else:
        top.scatter(range(len(labels)), [0.0] * len(labels), color="k")
        top.set_xticks(range(len(labels)), labels, rotation=30)
    top.set_ylabel("difference h")
    top.set_ylim(0.0, max(1.0, float(D.max())) * 1.02)
    top.set_title(run["run_id"], fontsize=9)
    edges = [h for h, _, _ in levels] + [1.0]
    values = [H for _, _, H in levels]
    bottom.stairs(values, edges, fill=True, alpha=0.3, color="C0")
    bottom.stairs(values, edges, color="C0", label=f"S = {run['hierarchic_entropy']:.3g}")
    bottom.set_xlim(0.0, 1.0)
    bottom.set_ylim(0.0, max(max(values) * 1.15, 0.1))
    _finish(bottom, "taxonomic level h", "H(R, h) (bits)")
    text = "; ".join(f"h {h:.3g}: {' '.join('{' + ','.join(map(str, c)) + '}' for c in cs)} "
                     f"(H {H:.3g})" for h, cs, H in levels)
    return Drawn(f"castes {run['experiment']} {condition_name(run['condition'])}",
                 run["task"], f"Castes of one {condition_name(run['condition'])} team over h "
                 f"({run['experiment']}, {run['team_size']} robots)",
                 "Figures 5.22 and 6.16 (style): the division of a learned team into castes by "
                 "behavioural difference at every taxonomic level h; hierarchic social entropy "
                 "is the area under H(R, h).",
                 "Figure 6.15/6.16's example (shaped, 4 robots): castes {0,1,2}, {2,3} at "
                 "h = 0.2, H = 0.97 (docs/model.md section 7, erratum 3: the printed matrix gives "
                 "{0,1}, {2,3}, H = 1.0)", fig, text)


# --- the catalogue ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Spec:
    """A thesis figure: number, task, title, caption, stated values, and how to draw it."""

    number: str
    task: str
    title: str
    caption: str
    thesis: str
    draw: Callable[[Data], tuple[Figure, str] | str]


CATALOGUE: tuple[Spec, ...] = (
    Spec("6.7", "foraging", "Hand-coded teams: performance by team size",
         "Performance of the hand-coded teams versus size of the team. Higher numbers are "
         "better; error bars indicate 95% confidence intervals. The homogeneous teams perform "
         "best in all cases.",
         "performance increases monotonically with team size; homogeneous > territorial > "
         "specialize-by-color at every size (6.3.1); 40 is the most possible", fig_6_7),
    Spec("6.9", "foraging", "Hand-coded teams: social entropy by team size",
         "Diversity, as measured by social entropy, versus size of the team for hand-coded "
         "teams. Larger numbers indicate greater diversity.",
         "homogeneous 0; territorial 1.0 at 2 robots declining to 0.54 at 8; "
         "specialize-by-color 1.0 at even sizes, slightly less at odd (6.3.3)", fig_6_9),
    Spec("6.10", "foraging", "Learning teams: performance by team size",
         "Performance for learning systems versus the number of robots on a team.",
         "R_local and R_shaped perform best and are not significantly different; R_global is "
         "worse (6.5.1)", fig_6_10),
    Spec("6.11", "foraging", "Best learning and hand-coded teams",
         "Performance of the best learning and non-learning systems combined in one graph.",
         "no statistically significant difference between the homogeneous hand-coded systems "
         "and the best learning systems (6.5.1)", fig_6_11),
    Spec("6.12", "foraging", "Learning teams: policy changes per trial",
         "Convergence for learning systems, measured as policy changes per trial; lower "
         "numbers indicate convergence to a stable policy. Shaped reinforcement shows the best "
         "convergence properties (reaching zero after 220 trials).",
         "8 robots: R_shaped zero after 220 trials, R_global after 290, R_local settles "
         "around 5 changes per trial (6.5.2)", fig_6_12),
    Spec("6.13", "foraging", "Learning teams: performance per trial",
         "Performance versus trial number for learning systems with eight robots. Local and "
         "shaped-reinforcement teams stabilize at about the same level, with "
         "globally-reinforced teams performing worst.",
         "R_global levels off at about 20 after 50 trials; R_local at 30 to 35 after about "
         "150 trials; R_shaped the same level, sooner (6.5.2)", fig_6_13),
    Spec("6.14", "foraging", "Learning teams: hierarchic social entropy by team size",
         "Hierarchic social entropy versus size of the team for learning teams; error bars "
         "indicate 95% confidence intervals. Shaped-reinforcement generates the least diverse "
         "teams, while globally-reinforced teams are the most diverse.",
         "R_global most diverse at every size >= 2; R_shaped least in all but one case; "
         "R_local between (6.5.3)", fig_6_14),
    Spec("7.2", "soccer", "Simplified soccer: policy changes per game",
         "Policy convergence measured as average number of policy changes per trial for teams "
         "using local and global rewards.",
         "R_local 0.05 changes per game after 100 games; R_global 0.25, not converged "
         "(7.4.2)", fig_7_2),
    Spec("7.4", "soccer", "RoboCup soccer: score difference by gamma",
         "Score differentials for teams using the R_touch reward function as gamma is swept "
         "from 0.1 to 1.0. Error bars show 95% confidence intervals.",
         "performance improves with gamma to a maximum of 0.72 at gamma = 1.0; every gamma "
         "out-performs the control team (7.5.1)", fig_7_4),
    Spec("7.5", "soccer", "RoboCup soccer: policy changes per trial (gamma = 1)",
         "Policy changes versus trial number for teams using the R_touch reward function "
         "(gamma = 1.0).",
         "good convergence; similar for other gammas (7.5.2)", fig_7_5),
    Spec("7.6", "soccer", "RoboCup soccer: score difference per trial (gamma = 1)",
         "Score versus trial number for teams trained using R_touch (gamma = 1.0).",
         "negative in early trials, improving throughout, levelling off near 0.7 (7.5.2)",
         fig_7_6),
    Spec("7.7", "soccer", "RoboCup soccer: hierarchic social entropy by gamma",
         "Hierarchic social entropy for soccer teams trained using R_touch as gamma varies "
         "from 0.1 to 1.0. Error bars show 95% confidence intervals.",
         "approximately 1.5 for every gamma (7.5.3)", fig_7_7),
    Spec("7.9, 7.10", "soccer", "RoboCup soccer against the human-designed teams",
         "Performance versus trial number for games against BriSpec, DTeam and Kechze. Each "
         "point is the average performance of the learning team over 10 trials.",
         "the learning teams converge to winning: 0.3 (BriSpec), 0.5 (DTeam), 0.6 (Kechze) "
         "over each run's last 10 trials (7.6, Table 7.3)", fig_7_9),
    Spec("8.8", "movement", "Fixed formations: time to cross by team size",
         "Average performance for fixed homogeneous teams.",
         "column best, line worst; no_formation improves as the team grows (8.4)", fig_8_8),
    Spec("8.9", "movement", "Learning teams: time to cross by team size",
         "Performance for learning navigating teams.",
         "R_local and R_global not significantly different; both faster than the best fixed "
         "formation, column (8.5.2)", fig_8_9),
    Spec("8.10", "movement", "Learning teams: policy changes per trial (R_local)",
         "Policy convergence measured as average number of policy changes per trial for teams "
         "using local rewards. Left to right: one agent, two agents, eight agents.",
         "2 and 8 robots converge to zero; one robot does not (8.5.3)", fig_8_10),
    Spec("8.11", "movement", "Learning teams: hierarchic social entropy by team size",
         "Hierarchic social entropy of learning navigational teams. Error bars indicate 95% "
         "confidence intervals.",
         "no significant difference between R_local and R_global (8.5.4)", fig_8_11),
)
"""Every thesis figure the report redraws, in the thesis's order."""


def draw_all(tables: Mapping[str, pa.Table]) -> list[Drawn]:
    """Every figure of `CATALOGUE` and a caste dendrogram per learned condition, drawn from
    these result tables (any subset; what cannot be drawn says why)."""
    d = Data(tables)
    out = []
    for spec in CATALOGUE:
        drawn = spec.draw(d)
        base = Drawn(spec.number, spec.task, spec.title, spec.caption, spec.thesis)
        if isinstance(drawn, str):
            out.append(_replace(base, missing=drawn))
        else:
            out.append(_replace(base, figure=drawn[0], measured=drawn[1]))
    return out + [dendrogram(run) for run in representative_runs(tables)]


def _replace(drawn: Drawn, **changes) -> Drawn:
    return Drawn(**{**drawn.__dict__, **changes})


def figure_data(fig: Figure) -> dict:
    """What a figure holds, read back from its matplotlib objects: `points`, the data points
    drawn (the points of error-bar series and labelled curves, scatter markers, the links of a
    dendrogram, the steps of a step plot), and per axes its x and y range; `nonempty`: every
    range finite and of positive width."""
    points = 0
    ranges = []
    for ax in fig.axes:
        bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
        lines = [c.lines[0] for c in bars]
        lines += [ln for ln in ax.lines if not str(ln.get_label()).startswith("_")]
        for line in lines:
            xy = np.asarray(line.get_xydata(), dtype=float).reshape(-1, 2)
            points += int(np.isfinite(xy).all(axis=1).sum())
        bar_lines = {id(col) for c in bars for col in c.lines[2]}
        for artist in ax.collections:
            if isinstance(artist, LineCollection) and id(artist) not in bar_lines:
                points += len(artist.get_segments())
            elif isinstance(artist, PathCollection):
                offsets = np.asarray(artist.get_offsets(), dtype=float).reshape(-1, 2)
                points += int(np.isfinite(offsets).all(axis=1).sum())
        points += sum(len(p.get_data().values) for p in ax.patches if isinstance(p, StepPatch))
        ranges.append((tuple(float(v) for v in ax.get_xlim()),
                       tuple(float(v) for v in ax.get_ylim())))
    return {"points": points, "ranges": ranges,
            "nonempty": bool(ranges) and all(math.isfinite(a) and math.isfinite(b) and b > a
                                             for rng in ranges for a, b in rng)}
