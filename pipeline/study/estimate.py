"""Time left of a study: the plan's cost model (`BatchPlan.cost`, core-seconds per segment),
corrected per batch shape by the segments' measured times, scheduled as the driver schedules.

docs/architecture.md, "The pipeline": Executor. Trials differ in cost by orders of magnitude (a
3000-step learning trial against a two-minute soccer game), so a rate of trials per second says
little; the cost model orders the work and the measured seconds of each shape's committed
segments (task, team size, batch width, learning: the shapes `pipeline bench --plan` times) scale
it. What is left is then laid out on the workers as `plan.next_batches` does (started batches
first, then the costliest), one segment of a batch at a time, so that a long batch's chain of
segments bounds the time left however many workers are idle.
"""

from __future__ import annotations

import heapq
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

Shape = tuple[str, int | str, int, bool]
"""(task, team size or "least-most", batch width, learning)."""


def shape(task: str, team_sizes: Iterable[int], learning: bool) -> Shape:
    """A batch's shape from its task, its runs' team sizes (one per run) and its kind."""
    sizes = list(team_sizes)
    least, most = min(sizes), max(sizes)
    return (task, least if least == most else f"{least}-{most}", len(sizes), learning)


@dataclass
class BatchWork:
    """One batch's part of the estimate: its experiment, shape, predicted core-seconds per
    segment, the segments left to run (in order) and whether one of its segments ran already
    (started batches go first, `plan.next_batches`)."""

    experiment: str
    shape: Shape
    costs: list[float]
    left: list[int]
    started: bool = False


@dataclass
class _Ratio:
    """Measured seconds over predicted cost, summed over committed segments: warm ones, and
    cold ones (a worker's first of its task and kind, which also loads and compiles that
    kind's kernels: a one-off, not a rate), used only where no warm one is measured."""

    seconds: float = 0.0
    cost: float = 0.0
    cold_seconds: float = 0.0
    cold_cost: float = 0.0
    count: int = 0
    """Warm segments summed."""

    def add(self, seconds: float, cost: float, warm: bool = True) -> None:
        if warm:
            self.seconds += seconds
            self.cost += cost
            self.count += 1
        else:
            self.cold_seconds += seconds
            self.cold_cost += cost

    def value(self) -> float | None:
        if self.cost > 0 and self.seconds > 0:
            return self.seconds / self.cost
        if self.cold_cost > 0 and self.cold_seconds > 0:
            return self.cold_seconds / self.cold_cost
        return None

    def copy(self) -> _Ratio:
        return _Ratio(self.seconds, self.cost, self.cold_seconds, self.cold_cost, self.count)

    def shrunk(self, prior: float) -> float:
        """The warm ratio drawn toward `prior` (its parent's) by one mean segment's worth of
        cost: one segment counts half, four 80 %; `prior` where none is measured."""
        if self.count == 0 or self.cost <= 0 or self.seconds <= 0:
            return prior
        weight = self.cost / self.count
        return (self.seconds + weight * prior) / (self.cost + weight)


IN_FLIGHT_KEEPS = 0.25
"""A segment in flight past its predicted time is given this share of its time so far still
to run (it has shown the prediction low; how low, only its end will tell)."""


def _keys(s: Shape) -> tuple[object, ...]:
    """The ratios a shape reads and feeds, nearest first: its own, its task and kind's, its
    kind's (learning or not, every task: a learner's own work is the model's largest
    shared error), the study's (None)."""
    return (s, (s[0], s[3]), ("kind", s[3]), None)


@dataclass
class TimeLeft:
    """Seconds left of the study and of each experiment on `workers` workers.

    `measured(batch, k, seconds)` records a committed segment; `seconds_left(running)` lays out
    what is left, `running` giving the seconds each segment in flight has run so far."""

    batches: dict[str, BatchWork]
    workers: int
    ratios: dict[object, _Ratio] = field(default_factory=dict)
    warmed: Counter = field(default_factory=Counter)
    """Per (task, learning), the workers that have run a segment of it in this session (each
    worker's first, which also compiles, is reported cold)."""
    gap_seconds: float = 0.0
    """Summed over this session's committed segments: the seconds from each one's sending to
    its commit beyond its worker's own (Ray's hand-off, the driver noticing and committing it,
    time its worker idles before the next)."""
    gap_count: int = 0

    def measured(self, batch_id: str, segment: int, seconds: float | None,
                 warm: bool = True, wall: float | None = None) -> None:
        """Segment `segment` of `batch_id` is committed; `seconds` it took its worker (None:
        unknown); not `warm`: its worker's first of its task and kind (`learn`); `wall`:
        seconds from its sending to its commit (None: unknown)."""
        b = self.batches[batch_id]
        if segment in b.left:
            b.left.remove(segment)
        b.started = True
        self.warmed[(b.shape[0], b.shape[3])] += not warm
        self.learn(batch_id, segment, seconds, warm)
        if wall is not None and seconds is not None:
            self.gap_seconds += max(0.0, wall - seconds)
            self.gap_count += 1

    def gap(self) -> float:
        """The mean driver-side seconds a segment adds to its worker's (`gap_seconds`), 0
        before any."""
        return self.gap_seconds / self.gap_count if self.gap_count else 0.0

    def learn(self, batch_id: str, segment: int, seconds: float | None,
              warm: bool = True) -> None:
        """Add a committed segment's measured `seconds` to the ratios of measured to predicted
        time of its shape, its task and kind, its kind and the study (`_keys`); a cold one
        (not `warm`) only to the study's, which uses it while no warm one is measured (its
        compiling says nothing of its shape's rate)."""
        b = self.batches[batch_id]
        if seconds is not None and seconds > 0:
            for key in _keys(b.shape) if warm else (None,):
                self.ratios.setdefault(key, _Ratio()).add(seconds, b.costs[segment], warm)

    def scale(self, s: Shape, running: Mapping[str, float] | None = None) -> float:
        """Measured seconds per cost unit of shape `s`: all segments' (else 1: the cost model
        is in core-seconds), then its kind's, its task and kind's and its own, each drawn
        toward the one before by one segment's worth (`_Ratio.shrunk`: a shape's few first
        segments, of trials that differ widely, do not swing it). A segment in flight that has
        run longer than its ratio allows counts as if it ended now (`running`: batch id ->
        seconds so far)."""
        live = self._with_running(running or {})
        study = live.get(None)
        value = study.value() if study is not None and study.value() is not None else 1.0
        for key in reversed(_keys(s)[:-1]):
            if key in live:
                value = live[key].shrunk(value)
        return value

    def _with_running(self, running: Mapping[str, float]) -> dict[object, _Ratio]:
        """The ratios with each segment in flight that is over its predicted time added, once
        every worker has run a segment of its task and kind (until then it may be a worker's
        first, which compiles the kind's kernels)."""
        out = {key: r.copy() for key, r in self.ratios.items()}
        for bid, elapsed in running.items():
            b = self.batches[bid]
            if not b.left or self.warmed[(b.shape[0], b.shape[3])] < self.workers:
                continue  # perhaps a worker's first of its kind, compiling
            cost = b.costs[b.left[0]]
            for key in _keys(b.shape):
                ratio = out.setdefault(key, _Ratio())
                if elapsed > cost * (ratio.value() or 1.0):
                    ratio.add(elapsed, cost)
        return out

    def remaining(self, batch_id: str, elapsed: float | None = None,
                  scale: float | None = None) -> list[float]:
        """Predicted seconds of each segment of `batch_id` left, each with the driver's `gap`,
        the first less the `elapsed` seconds it has been running (at least IN_FLIGHT_KEEPS of
        `elapsed` stays); `scale`: seconds per cost unit (default `self.scale` of the batch's
        shape)."""
        b = self.batches[batch_id]
        scale = self.scale(b.shape) if scale is None else scale
        gap = self.gap()
        out = [b.costs[k] * scale + gap for k in b.left]
        if out and elapsed:
            out[0] = max(out[0] - elapsed, IN_FLIGHT_KEEPS * elapsed)
        return out

    def seconds_left(self, running: Mapping[str, float] | None = None
                     ) -> tuple[float, dict[str, float]]:
        """(seconds until the last segment is done, {experiment: seconds until its last
        segment is done}); `running`: batch id -> seconds its segment in flight has run."""
        return _schedule(self, dict(running or {}))


def _schedule(est: TimeLeft, running: dict[str, float]) -> tuple[float, dict[str, float]]:
    """List-schedule the segments left on `est.workers` workers (`plan.next_batches` order:
    batches in flight keep their worker, then started batches, then the rest, costliest
    remaining work first), a batch's segments one after another; the finish times."""
    scales = {b.shape: est.scale(b.shape, running) for b in est.batches.values()}
    chains = {bid: est.remaining(bid, running.get(bid), scales[b.shape])
              for bid, b in est.batches.items() if b.left}
    finish: dict[str, float] = {est.batches[bid].experiment: 0.0 for bid in chains}
    events: list[tuple[float, str]] = []  # (time its current segment ends, batch)
    ready: list[tuple[bool, float, str]] = []  # (not started, -remaining work, batch)
    position = dict.fromkeys(chains, 0)
    for bid, chain in chains.items():
        if bid in running:
            events.append((chain[0], bid))
        else:
            ready.append((not est.batches[bid].started, -sum(chain), bid))
    heapq.heapify(events)
    heapq.heapify(ready)
    free, now = max(1, est.workers) - len(events), 0.0
    while events or ready:
        while free > 0 and ready:
            _, _, bid = heapq.heappop(ready)
            heapq.heappush(events, (now + chains[bid][position[bid]], bid))
            free -= 1
        now, bid = heapq.heappop(events)
        free += 1
        position[bid] += 1
        experiment = est.batches[bid].experiment
        finish[experiment] = max(finish[experiment], now)
        if position[bid] < len(chains[bid]):
            heapq.heappush(ready, (False, -sum(chains[bid][position[bid]:]), bid))
    return now, finish


def record_seconds(health: Iterable[Any]) -> dict[int, tuple[float, bool]]:
    """Segment -> (measured seconds, warm) of a batch's committed segments (`SegmentHealth`
    with its record; a record without "warm" counts as warm)."""
    return {k: (h.record["seconds"], bool(h.record.get("warm", True)))
            for k, h in enumerate(health) if h.done and h.record and "seconds" in h.record}


def from_plan(batches: Iterable[Mapping], left: Mapping[str, Iterable[int]],
              seconds: Mapping[str, Mapping[int, tuple[float, bool]]], workers: int
              ) -> TimeLeft:
    """The estimate of a plan given as manifest.json holds it (`Plan.to_json()["batches"]`),
    the segments `left` to run per batch id, and the measured (seconds, warm) of committed
    segments per batch id and segment (earlier sessions' records included,
    `record_seconds`)."""
    works = {}
    for b in batches:
        sizes = b.get("team_sizes") or [b["team_size"]] * len(b["worlds"])
        todo = sorted(left.get(b["id"], ()))
        works[b["id"]] = BatchWork(b["experiment"], shape(b["task"], sizes, b["learning"]),
                                   list(b["segment_costs"]), todo,
                                   started=len(todo) < len(b["segment_costs"]))
    est = TimeLeft(works, workers)
    for bid, measured in seconds.items():
        for k, (s, warm) in measured.items():
            est.learn(bid, k, s, warm)
    return est
