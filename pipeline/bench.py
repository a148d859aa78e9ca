"""`pipeline bench`: simulation throughput in robot-steps per second per core.

Times `engine.run_batch` itself (learning and event collection on, a sink that keeps nothing)
after a warm-up trial, pinned to one CPU core, so the figure is the simulation's raw rate that
the pipeline's overhead is measured against.
"""

from __future__ import annotations

import json
import os
import time
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from pipeline import tasks
from pipeline.contract import RunRecord, RunSpec, TrialRecord
from pipeline.simulate import engine


class _NullSink:
    """Receives records and drops them (the bench measures the simulation, not the store)."""

    def trial(self, record: TrialRecord) -> None:
        pass

    def run_end(self, record: RunRecord) -> None:
        pass


def _condition(task: str, team: str) -> tuple[str, bool]:
    known = tasks.get(task).conditions()
    if team == "learning":
        team = next(name for name, learning in known.items() if learning)
    elif team == "hand-coded":
        team = next(name for name, learning in known.items() if not learning)
    if team not in known:
        raise typer.BadParameter(
            f"unknown team {team!r} for {task}; use learning, hand-coded or one of {sorted(known)}",
            param_hint="--team",
        )
    return team, known[team]


def measure(task: str, robots: int, batch: int, team: str, steps: int, seed: int = 0) -> dict:
    """Time one trial of `steps` cycles for `batch` worlds of teams of `robots` robots; returns
    figures. Robot-steps count every robot of a world (soccer: both teams)."""
    condition, learning = _condition(task, team)
    world = tasks.get(task).sim

    def runs(trial_steps: int) -> engine.Batch:
        params = world.steps_params(trial_steps)
        specs = tuple(
            RunSpec(task, "bench", condition, learning, robots, w, 1, params) for w in range(batch)
        )
        return engine.Batch(specs, seed)

    engine.run_batch(runs(min(steps, 100)), _NullSink(), 0, 1)
    timed = runs(steps)
    start = time.perf_counter()
    engine.run_batch(timed, _NullSink(), 0, 1)
    wall = time.perf_counter() - start
    robot_steps = world.robots_per_world(robots) * batch * steps
    return {
        "task": task,
        "team": condition,
        "learning": learning,
        "robots": robots,
        "batch": batch,
        "steps": steps,
        "robot_steps": robot_steps,
        "wall_s": round(wall, 4),
        "robot_steps_per_s_per_core": round(robot_steps / wall, 1),
    }


def _pin_one_core() -> None:
    """Run on a single core (the figure is per core); also keeps BLAS single-threaded."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def bench(
    task: Annotated[str, typer.Option(help="Task to simulate.")] = "foraging",
    robots: Annotated[
        int | None, typer.Option(min=1, help="Robots per world (default: a sweep).")
    ] = None,
    batch: Annotated[
        int | None, typer.Option(min=1, help="Worlds in lockstep (default: a sweep).")
    ] = None,
    team: Annotated[
        str, typer.Option(help="learning, hand-coded, or a team / reward name.")
    ] = "learning",
    steps: Annotated[int, typer.Option(min=10, help="Control cycles timed per world.")] = 3000,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object per measurement.")
    ] = False,
) -> None:
    """Simulation throughput (robot-steps per second per core)."""
    if task not in tasks.TASKS:
        raise typer.BadParameter(
            f"unknown task {task!r}; known: {', '.join(tasks.TASKS)}", param_hint="--task"
        )
    _condition(task, team)
    _pin_one_core()
    sizes = [robots] if robots else [1, 8]
    batches = [batch] if batch else [1, 16]
    results = [measure(task, n, b, team, steps) for n in sizes for b in batches]
    if as_json:
        for r in results:
            typer.echo(json.dumps(r))
        return
    table = Table(title=f"{task} throughput, one core ({steps} cycles per world)")
    for col in ("team", "robots", "batch", "wall s", "robot-steps/s/core"):
        table.add_column(col, justify="right")
    for r in results:
        table.add_row(
            r["team"],
            str(r["robots"]),
            str(r["batch"]),
            f"{r['wall_s']:.2f}",
            f"{r['robot_steps_per_s_per_core']:,.0f}",
        )
    Console().print(table)
