"""The tests behind the `findings` table: each thesis claim is cut into parts, each part is one of
the tests here, and the parts' verdicts combine into the claim's (thesis 6.3.3 and Appendix B for
the statistics; docs/model.md section 7).

Verdicts are `REPRODUCED`, `NOT_REPRODUCED` or `UNDETERMINED`, always computed, never typed.
Estimates are means with Student-t 95 % half widths (`analysis.stats.mean_ci`); two estimates
*overlap* when their closed intervals meet, the rule the thesis itself uses to tie strategies
(6.3.3, footnote 2). The rules:

- learning runs shorter than the thesis's (`Scale.run_trials`) decide nothing: a claim about
  what 300 trials of learning give cannot be refuted, nor confirmed, by 8; every test on such
  estimates is undetermined.
- ordering `a > b` (`order`): reproduced when a's interval lies wholly above b's; not reproduced
  when b's lies wholly above a's, or when they overlap although the study has at least the
  thesis's samples (`Scale.n`), so the difference the thesis reports is not there; undetermined
  when they overlap on fewer samples than the thesis had, or an interval is unknown (a single
  sample).
- sameness `a ~ b` (`same`; the thesis: "no statistically significant difference"): reproduced
  when the intervals overlap on the thesis's samples; not reproduced when they do not overlap;
  undetermined when they overlap on fewer.
- sign `a > c` for a constant c (`exceeds`, `below`): `order` against a point.
- band (`band`): reproduced when the value lies in the stated band, else not reproduced.
- correlation (`correlation`): Spearman's r_s of Appendix B with the claimed sign and p < 0.05 is
  reproduced; the other sign with p < 0.05 is not; p >= 0.05 is not reproduced on the thesis's
  number of rank pairs, else undetermined; fewer than 4 pairs cannot reach p < 0.05 at all
  (p = erfc(sqrt(N / 2)) > 0.05 for N <= 3) and are undetermined. The ranks are centred within
  each group (rank minus the group's mean rank) before they are pooled, so that groups of
  different sizes, whose mid-ranks differ, add no correlation of their own; with groups of one
  size, as in the thesis, this changes nothing.
- a claim of several parts (`combine`): not reproduced when any part is, reproduced when every
  part is, else undetermined; a claim without parts (no rows) is undetermined.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from analysis import stats

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
UNDETERMINED = "undetermined"
VERDICTS = (REPRODUCED, NOT_REPRODUCED, UNDETERMINED)

SIGNIFICANCE = 0.05
"""p below which a Spearman correlation counts as found (Appendix B)."""

MIN_PAIRS = 4
"""The fewest rank pairs whose Spearman p can fall below 0.05 (erfc(sqrt(N / 2)))."""


@dataclass(frozen=True)
class Scale:
    """The thesis's amount of data behind an estimate: `n` samples in its window (trials, or runs
    for per-run measures) and, for learning teams, runs of at least `run_trials` trials."""

    n: int
    run_trials: int | None = None


@dataclass(frozen=True)
class Estimate:
    """A mean with its 95 % half width (None: unknown, a single sample) over `n` samples, from
    runs of `run_trials` trials (None where it does not matter)."""

    label: str
    mean: float
    half: float | None
    n: int
    run_trials: int | None = None

    @property
    def low(self) -> float:
        return self.mean - (self.half or 0.0)

    @property
    def high(self) -> float:
        return self.mean + (self.half or 0.0)

    def text(self) -> str:
        """"label 12.3 ± 0.45 (n 500)"."""
        spread = "" if self.half is None else f" ± {self.half:.2g}"
        return f"{self.label} {self.mean:.3g}{spread} (n {self.n})"


@dataclass(frozen=True)
class Outcome:
    """A test's verdict, what it measured and why it decided so."""

    verdict: str
    measured: str
    reason: str


def _overlap(a: Estimate, b: Estimate) -> bool:
    return a.low <= b.high and b.low <= a.high


def short_runs(estimates: Iterable[Estimate | None], scale: Scale) -> str:
    """Why these estimates come from learning runs shorter than the thesis's ('' if not)."""
    if scale.run_trials is None:
        return ""
    for e in estimates:
        if e is not None and e.run_trials is not None and e.run_trials < scale.run_trials:
            return (f"learning runs of {e.run_trials} trials ({e.label}), the thesis's of "
                    f"{scale.run_trials}")
    return ""


def _few(estimates: Sequence[Estimate], scale: Scale) -> str:
    """Why these estimates rest on fewer samples than the thesis's ('' when they do not)."""
    for e in estimates:
        if e.n < scale.n:
            return f"{e.label} rests on n {e.n}, the thesis on n {scale.n}"
    return ""


def order(a: Estimate, b: Estimate, scale: Scale, measured: str | None = None) -> Outcome:
    """The claim a > b (see the module docstring)."""
    measured = measured or f"{a.text()} vs {b.text()}"
    short = short_runs([a, b], scale)
    if short:
        return Outcome(UNDETERMINED, measured, short)
    if a.half is None or b.half is None:
        return Outcome(UNDETERMINED, measured, "a single sample gives no interval")
    if a.low > b.high:
        return Outcome(REPRODUCED, measured, f"{a.label} above {b.label}, intervals apart")
    if b.low > a.high:
        return Outcome(NOT_REPRODUCED, measured, f"{b.label} above {a.label}, intervals apart")
    few = _few([a, b], scale)
    if few:
        return Outcome(UNDETERMINED, measured, f"intervals overlap; {few}")
    return Outcome(NOT_REPRODUCED, measured,
                   f"intervals of {a.label} and {b.label} overlap on the thesis's samples")


def _point(value: float, scale: Scale) -> Estimate:
    return Estimate(f"{value:g}", value, 0.0, scale.n)


def exceeds(a: Estimate, value: float, scale: Scale) -> Outcome:
    """The claim a > value."""
    return order(a, _point(value, scale), scale, a.text())


def below(a: Estimate, value: float, scale: Scale) -> Outcome:
    """The claim a < value."""
    return order(_point(value, scale), a, scale, a.text())


def same(a: Estimate, b: Estimate, scale: Scale) -> Outcome:
    """The claim a ~ b: no significant difference (see the module docstring)."""
    measured = f"{a.text()} vs {b.text()}"
    short = short_runs([a, b], scale)
    if short:
        return Outcome(UNDETERMINED, measured, short)
    if a.half is None or b.half is None:
        return Outcome(UNDETERMINED, measured, "a single sample gives no interval")
    if not _overlap(a, b):
        return Outcome(NOT_REPRODUCED, measured,
                       f"{a.label} and {b.label} differ, intervals apart")
    few = _few([a, b], scale)
    if few:
        return Outcome(UNDETERMINED, measured, f"intervals overlap; {few}")
    return Outcome(REPRODUCED, measured, "intervals overlap on the thesis's samples")


def band(label: str, value: float, low: float, high: float, short: str = "") -> Outcome:
    """The claim low <= value <= high; `short`: why the data cannot decide (`short_runs`)."""
    measured = f"{label} {value:.3g} (band {low:g} to {high:g})"
    if short:
        return Outcome(UNDETERMINED, measured, short)
    if low <= value <= high:
        return Outcome(REPRODUCED, measured, "inside the band")
    return Outcome(NOT_REPRODUCED, measured, "outside the band")


def centred_ranks(groups: Iterable[tuple[Sequence[float], Sequence[float | None]]]
                  ) -> list[float]:
    """Ranks within each group (`analysis.stats.rank_conditions`: overlapping 95 % CIs tied)
    minus the group's mean rank, pooled in order. groups: (means (K,), half widths (K,)) each,
    K >= 2; a None half width is unknown (NaN)."""
    out: list[float] = []
    for means, halves in groups:
        ranks = stats.rank_conditions(list(means),
                                      [math.nan if h is None else h for h in halves])
        out += list(ranks - (len(ranks) + 1) / 2.0)
    return out


def correlation(x_ranks: Sequence[float], y_ranks: Sequence[float], positive: bool,
                thesis_pairs: int, short: str = "") -> Outcome:
    """Spearman's test (Appendix B) on pooled rank pairs, claimed positive or negative;
    `short`: why the data cannot decide (`short_runs`)."""
    n = len(x_ranks)
    if short:
        return Outcome(UNDETERMINED, f"N = {n} rank pairs", short)
    if n < MIN_PAIRS:
        return Outcome(UNDETERMINED, f"N = {n} rank pairs",
                       f"fewer than {MIN_PAIRS} rank pairs cannot reach p < {SIGNIFICANCE}")
    r, p = stats.spearman(x_ranks, y_ranks)
    if math.isnan(r):
        return Outcome(UNDETERMINED, f"N = {n} rank pairs, ranks all tied",
                       "no spread in the ranks (every interval overlaps)")
    measured = f"r = {r:.2f}, p = {p:.2g}, N = {n}"
    sign = "positive" if positive else "negative"
    if p < SIGNIFICANCE:
        if (r > 0) == positive:
            return Outcome(REPRODUCED, measured, f"{sign} and significant")
        return Outcome(NOT_REPRODUCED, measured, f"significant, but not {sign}")
    if n >= thesis_pairs:
        return Outcome(NOT_REPRODUCED, measured,
                       f"not significant on the thesis's N = {thesis_pairs}")
    return Outcome(UNDETERMINED, measured,
                   f"not significant on N = {n}; the thesis had N = {thesis_pairs}")


def monotone(points: Sequence[tuple[float, Estimate]], rising: bool, scale: Scale) -> Outcome:
    """The claim that an estimate rises (or falls) with x: every step between neighbouring x
    goes the claimed way, and the first and last points are apart.

    Not reproduced when a step goes the wrong way with intervals apart, or on the thesis's data
    at all; undetermined when a step's mean goes the wrong way within overlapping intervals on
    less data. points: (x, estimate) sorted by x, at least two.
    """
    measured = ", ".join(f"{x:g}: {e.mean:.3g}" for x, e in points)
    if len(points) < 2:
        return Outcome(UNDETERMINED, measured, "a trend needs two points or more")
    short = short_runs([e for _, e in points], scale)
    if short:
        return Outcome(UNDETERMINED, measured, short)
    sign = 1 if rising else -1
    wrong = [(x0, x1) for (x0, e0), (x1, e1) in zip(points, points[1:], strict=False)
             if sign * (e1.mean - e0.mean) <= 0]
    ends = order(points[-1][1], points[0][1], scale) if rising else order(
        points[0][1], points[-1][1], scale)
    for (x0, e0), (x1, e1) in zip(points, points[1:], strict=False):
        if (x0, x1) in wrong and e0.half is not None and e1.half is not None and not _overlap(
                e0, e1):
            return Outcome(NOT_REPRODUCED, measured, f"goes the wrong way from {x0:g} to {x1:g}")
    if wrong:
        few = _few([e for _, e in points], scale)
        if few:
            return Outcome(UNDETERMINED, measured,
                           f"the mean goes the wrong way from {wrong[0][0]:g} to {wrong[0][1]:g}"
                           f" within overlapping intervals; {few}")
        return Outcome(NOT_REPRODUCED, measured,
                       f"the mean goes the wrong way from {wrong[0][0]:g} to {wrong[0][1]:g}")
    if ends.verdict != REPRODUCED:
        return Outcome(ends.verdict, measured, f"first and last: {ends.reason}")
    return Outcome(REPRODUCED, measured, "every step goes the claimed way; ends apart")


def combine(parts: Iterable[tuple[str, Outcome]]) -> Outcome:
    """One verdict from a claim's labelled parts (see the module docstring)."""
    parts = list(parts)
    if not parts:
        return Outcome(UNDETERMINED, "no rows", "the study has no rows for this claim")
    verdicts = [o.verdict for _, o in parts]
    measured = "; ".join(f"{label}: {o.measured}" if label else o.measured for label, o in parts)
    for wanted in (NOT_REPRODUCED, UNDETERMINED):
        if wanted in verdicts:
            label, first = next((lbl, o) for lbl, o in parts if o.verdict == wanted)
            more = verdicts.count(wanted) - 1
            others = f" (and {more} more)" if more else ""
            return Outcome(wanted, measured,
                           f"{label + ': ' if label else ''}{first.reason}{others}")
    return Outcome(REPRODUCED, measured, f"all {len(parts)} parts reproduced")


@dataclass(frozen=True)
class Magnitude:
    """Our estimate beside a number the thesis gives: their ratio and whether the thesis's
    number lies inside our 95 % interval (thesis numbers are read as points)."""

    label: str
    ours: Estimate
    thesis: float

    @property
    def inside(self) -> bool | None:
        """Whether the thesis's number lies in our interval; None without an interval."""
        if self.ours.half is None:
            return None
        return self.ours.low <= self.thesis <= self.ours.high

    def text(self) -> str:
        """"R_global: ours 0.13 ± 0.05 / thesis 0.5 (0.26 of it), thesis outside our CI"."""
        ratio = (f" ({self.ours.mean / self.thesis:.2g} of it)" if self.thesis != 0
                 else "")
        where = {True: "thesis inside our CI", False: "thesis outside our CI",
                 None: "no interval"}[self.inside]
        spread = "" if self.ours.half is None else f" ± {self.ours.half:.2g}"
        return (f"{self.label}: ours {self.ours.mean:.3g}{spread} / thesis {self.thesis:g}"
                f"{ratio}, {where}")


def magnitude_summary(found: Sequence[Magnitude], verdict: str) -> str:
    """The row's word on magnitude: "matches" when every thesis number lies inside our
    interval, "direction only" when the verdict is reproduced but some number lies outside,
    "misses" when it lies outside and the direction fails too; "" without numbers."""
    if not found:
        return ""
    if all(m.inside for m in found):
        return "matches"
    return "direction only" if verdict == REPRODUCED else "misses"
