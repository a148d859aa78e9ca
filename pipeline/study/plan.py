"""Plan: a study expands to runs, runs group into batches, batches cut into segments.

docs/architecture.md, "The pipeline": Plan. A *run* is one team in one world for its whole sequence
of trials (thesis 3.7, 6.4). Runs of one experiment and team size that share their kind (learning
or hand-coded), trial count and world parameters (`pipeline.tasks.batch_key`) form a *group*:
every condition (hand-coded team or reward) and every learner variant of a sweep, all worlds
(and the learning runs of every team size together where the task mixes team sizes: foraging
and movement; such batches are cut at the task's `batch_worlds`). A group's runs are stepped
in lockstep in *batches* (a wide batch pays the fixed cost of a control cycle once for many
worlds); the batch size follows the cluster size so that there are
several tasks per CPU. A batch's trials are cut into *segments* of K
trials, its commit points. Results do not depend on the grouping (docs/architecture.md, "Randomness
and determinism"), so the plan only trades vectorisation against parallelism; but checkpoints
name batches, so a study keeps the batch size it started with (the store records it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pipeline import tasks
from pipeline.contract import RunSpec
from pipeline.study.spec import Study, trace_selector

TASKS_PER_CPU = 4
"""Batches wanted per CPU, so that long and short batches even out across the workers."""

SEGMENT_S = 0.1
"""Core-seconds a segment costs beyond its trials (its shards, state and checkpoint), for
planning; measured on this project's 2-core machine."""

TRACED_ROBOT_STEP_S = 2e-6
"""Core-seconds a traced robot-step costs beyond the step (its steps row and replay frame),
for planning; measured on this project's 2-core machine."""


@dataclass(frozen=True)
class BatchPlan:
    """Runs stepped together, and the trial ranges [start, stop) at which they commit."""

    batch_id: str
    runs: tuple[RunSpec, ...]
    segments: tuple[tuple[int, int], ...]
    trace: str
    seed: int = 0
    """The seed its runs draw from: the study's, or its replication's (`Study.replicas`)."""

    @property
    def experiment(self) -> str:
        return self.runs[0].experiment

    def trials(self, segment: int | None = None) -> int:
        """Trials (summed over the batch's runs) of one segment, or of the whole batch."""
        start, stop = (0, self.runs[0].trials) if segment is None else self.segments[segment]
        return (stop - start) * len(self.runs)

    def cost(self, segment: int | None = None) -> float:
        """Work estimate of one segment, or of the whole batch, in seconds of one core.

        Each trial of the batch's B worlds costs the task's `cycle_cost` (per batch, per world,
        per robot, N counting every robot of every world) per 1000 of its typical cycles
        (`expected_steps`); a segment adds SEGMENT_S (its commit) and TRACED_ROBOT_STEP_S per
        robot-step it traces. Used for ordering and time-left estimates only."""
        r = self.runs[0]
        task = tasks.get(r.task)
        p = task.make_params(dict(r.params))
        per_batch, per_world, per_robot = task.sim.cycle_cost(p, r.learning)
        worlds = len(self.runs)
        robots = sum(task.sim.robots_per_world(run.team_size) for run in self.runs)
        cycles = task.sim.expected_steps(p)
        trial = cycles / 1000 * (per_batch + per_world * worlds + per_robot * robots)
        start, stop = (0, r.trials) if segment is None else self.segments[segment]
        traced = sum(map(trace_selector(self.trace, r.trials), range(start, stop)))
        commits = len(self.segments) if segment is None else 1
        return (SEGMENT_S * commits + trial * (stop - start)
                + TRACED_ROBOT_STEP_S * traced * cycles * robots)

    def to_json(self) -> dict[str, Any]:
        """Plain description for manifest.json."""
        r = self.runs[0]
        return {
            "id": self.batch_id,
            "task": r.task,
            "experiment": r.experiment,
            "conditions": [run.variant for run in self.runs],
            "learning": r.learning,
            "team_size": r.team_size,
            "team_sizes": [run.team_size for run in self.runs],
            "worlds": [run.world for run in self.runs],
            "trials": r.trials,
            "segments": [list(s) for s in self.segments],
            "seed": self.seed,
            "segment_costs": [round(self.cost(k), 3) for k in range(len(self.segments))],
        }


@dataclass(frozen=True)
class Plan:
    """Every batch of a study, in study order (experiment, condition, team size, worlds)."""

    seed: int
    batch_size: int
    batches: tuple[BatchPlan, ...]

    def trials(self) -> int:
        return sum(b.trials() for b in self.batches)

    def experiments(self) -> dict[str, list[BatchPlan]]:
        """Batches of each experiment, experiments in study order."""
        out: dict[str, list[BatchPlan]] = {}
        for b in self.batches:
            out.setdefault(b.experiment, []).append(b)
        return out

    def matches(self, stored: dict[str, Any]) -> bool:
        """Whether a plan read from manifest.json has these batches, worlds and segments (the
        names checkpoints rely on); cost estimates may differ."""

        def shape(batches: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
            return [(b["id"], b["worlds"], b["segments"]) for b in batches]

        return shape(stored["batches"]) == shape(self.to_json()["batches"])

    def to_json(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "batch_size": self.batch_size,
            "batches": [b.to_json() for b in self.batches],
        }


def run_groups(study: Study) -> list[list[RunSpec]]:
    """The study's runs in groups that may share a batch (`pipeline.tasks.batch_key`): per
    experiment (of every replication, `Study.replicas`), team size and kind, every condition
    and swept combination with the same world parameters. Groups in order of first appearance;
    runs in (condition, swept combination, world) order within each."""
    groups = []
    for e, _ in study.replicas():
        by_key: dict[tuple, list[RunSpec]] = {}
        for condition, learning in e.conditions():
            for variant in e.variants():
                for size in e.team_sizes:
                    for world in range(e.worlds):
                        run = RunSpec(e.task, e.name, condition, learning, size, world,
                                      e.run_trials(learning), e.run_params(learning, variant),
                                      variant)
                        by_key.setdefault(tasks.batch_key(run), []).append(run)
        groups.extend(sorted(by_key.values(), key=lambda g: g[0].team_size))
    return groups


def group_names(groups: list[list[RunSpec]]) -> list[str]:
    """`task.experiment.n<size>` per group (`n<least>-<most>` for a group of several team
    sizes, `pipeline.tasks.batch_key`), with `.g<k>` (k = 0, 1, ...) where an experiment has
    several groups of one name (hand-coded and learning runs, or a swept world parameter)."""

    def sizes(group: list[RunSpec]) -> str:
        least, most = min(r.team_size for r in group), max(r.team_size for r in group)
        return f"n{least}" if least == most else f"n{least}-{most}"

    base = [f"{g[0].task}.{g[0].experiment}.{sizes(g)}" for g in groups]
    seen: dict[str, int] = {}
    out = []
    for name in base:
        k = seen.get(name, 0)
        seen[name] = k + 1
        out.append(f"{name}.g{k}" if base.count(name) > 1 else name)
    return out


def batch_size_for(study: Study, cpus: int) -> int:
    """The largest batch size that still gives TASKS_PER_CPU batches per CPU (or 1)."""
    groups = run_groups(study)
    wanted = TASKS_PER_CPU * max(1, cpus)
    for size in range(max(map(len, groups)), 1, -1):
        if sum(_batch_count(g, size) for g in groups) >= wanted:
            return size
    return 1


def _batch_count(group: list[RunSpec], batch_size: int) -> int:
    """Batches a group is cut into: of at most `batch_size` runs, and at most the task's
    `batch_worlds` (the width past which a wider batch no longer pays)."""
    cap = tasks.get(group[0].task).batch_worlds
    return math.ceil(len(group) / min(batch_size, cap or batch_size))


def segments(trials: int, every: int) -> tuple[tuple[int, int], ...]:
    """[start, stop) ranges of `every` trials covering 0..trials-1; the last may be shorter."""
    return tuple((s, min(s + every, trials)) for s in range(0, trials, every))


def make_plan(study: Study, batch_size: int) -> Plan:
    """Cut each run group into batches of at most `batch_size` runs (and of the task's
    `batch_worlds`), sizes as even as possible, and each batch into segments of the
    experiment's `segment_trials`."""
    every = {e.name: e.segment_trials for e, _ in study.replicas()}
    seeds = {e.name: seed for e, seed in study.replicas()}
    batches = []
    groups = run_groups(study)
    for group, name in zip(groups, group_names(groups), strict=True):
        count = _batch_count(group, batch_size)
        base, extra = divmod(len(group), count)
        start = 0
        for i in range(count):
            runs = tuple(group[start : start + base + (i < extra)])
            batch_id = f"{name}.r{start}-{start + len(runs) - 1}"
            start += len(runs)
            first = runs[0]
            batches.append(
                BatchPlan(
                    batch_id, runs, segments(first.trials, every[first.experiment]), study.trace,
                    seeds[first.experiment],
                )
            )
    return Plan(study.seed, batch_size, tuple(batches))


def next_batches(plan: Plan, done: dict[str, int], busy: set[str], slots: int) -> list[BatchPlan]:
    """The batches whose next segment should run now, given `done` segments per batch id, the
    batches `busy` with a segment in flight, and `slots` free places in the window.

    Started batches go first, so that batches finish (and experiments are reduced) as the study
    goes rather than all at its end; among the rest the costliest remaining work goes first, so
    that no long batch is left for last (longest-processing-time order)."""

    def remaining(b: BatchPlan) -> float:
        return sum(b.cost(k) for k in range(done[b.batch_id], len(b.segments)))

    ready = [
        b for b in plan.batches if done[b.batch_id] < len(b.segments) and b.batch_id not in busy
    ]
    ready.sort(key=lambda b: (done[b.batch_id] == 0, -remaining(b)))
    return ready[: max(0, slots)]
