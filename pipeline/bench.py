"""`pipeline bench`: simulation throughput in robot-steps per second per core, against the physics.

Pinned to one CPU core, after a warm-up trial, it times three things (issue 12, items 4 and 5):

- the full rate: `engine.run_batch` itself (learning and event collection on, a sink that keeps
  nothing), the simulation's raw rate that the pipeline's overhead is measured against;
- the bare-physics rate of the same worlds in the same run: the task's own `Worlds` built for the
  same runs and layouts, of which only the physics is driven (velocities of random heading at
  the task's top speed, set through `pymunk.batch` as the task sets them; in each cycle every
  world takes the physics steps the task gave it in the full run, `substeps` near a contact and
  one elsewhere; no perception, behaviour, rules or learning), and the full rate's ratio to it;
- with `--trace`, what tracing costs and a worker's peak memory: the timed trial traced into the
  store's real sink (as a Ray worker runs a segment: its `steps` rows and MCAP replay written
  and committed), its CPU seconds beside the same trial's untraced into no sink (timed
  interleaved with it; their ratio is issue 12's "a traced trial / an untraced trial"), in a
  fresh subprocess whose `ru_maxrss` is read.

`--plan STUDY` instead times a short slice of every distinct batch shape of the study's own plan
(task, team size, batch size, learning) and estimates the plan's core-time from those rates.

Rates are per CPU second of the pinned process (`time.process_time`), so that other jobs on a
shared machine count less; `--repeat K` reports the median of K interleaved timings.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

import sim.physics
from pipeline import tasks
from pipeline.contract import RunRecord, RunSpec, TrialRecord
from pipeline.simulate import engine, seeding
from pipeline.store.sinks import ShardSink
from pipeline.study import estimate
from pipeline.study import plan as planning
from pipeline.study import spec as studies

HEADING_HOLD = 10
"""Control cycles a bare-physics robot keeps its random heading (2 s, like the noise schema's
persistence), so robots travel and meet walls, obstacles and each other as a team does."""
HEADING_DRAWS = 16
"""Random headings per robot, used in turn (the table stays small at batch 256)."""
PLAN_STEPS = 300
"""Default control cycles of a `--plan` slice (one trial of each batch shape)."""
CAP_PARAMS = {"trial_steps": 1, "step_cap": 1, "trial_seconds": None, "cap_s": None}
"""The parameters that bound a trial's length, in cycles (1) or in seconds (None: cycles x dt),
among the registered tasks' parameters: a `--plan` slice lowers whichever a task has."""


def _clock() -> tuple[float, float]:
    """Wall and CPU seconds now: rates are per CPU second of this (pinned) process, so that
    other jobs sharing the core do not count; wall time is reported beside them."""
    return time.perf_counter(), time.process_time()


def _since(start: tuple[float, float]) -> tuple[float, float]:
    """(wall, CPU) seconds since `start` (a `_clock()`)."""
    wall, cpu = _clock()
    return wall - start[0], cpu - start[1]


class _NullSink:
    """Drops the records (the bench measures the simulation, not the store); counts the control
    cycles the worlds played, so early-ending worlds count only the cycles they ran."""

    def __init__(self) -> None:
        self.world_cycles = 0

    def trial(self, record: TrialRecord) -> None:
        self.world_cycles += int(record.metrics["steps"])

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


def _bench_batch(task: str, condition: str, learning: bool, robots: int, batch: int,
                 steps: int, seed: int) -> engine.Batch:
    """`batch` one-trial runs of `steps` cycles (worlds 0..batch-1)."""
    params = tasks.get(task).sim.steps_params(steps)
    specs = tuple(
        RunSpec(task, "bench", condition, learning, robots, w, 1, params) for w in range(batch)
    )
    return engine.Batch(specs, seed)


# --- the full rate ------------------------------------------------------------------------


@contextmanager
def _fine_masks(task: tasks.Task) -> Iterator[list[np.ndarray | None]]:
    """Records, after every `step` of the task's worlds inside the block, which worlds it stepped
    in `substeps` physics steps that cycle (the worlds' `stepped_finely`, (B,) bool), so the
    bare physics replays the task's own stepping; for trials played by a compiled trial
    (`pipeline.simulate.compiled_trial`, which calls no `step`), each world set's
    `fine_history` rows at the block's end. A task whose worlds step their own spaces
    (`Task.physics` "spaces": soccer) records nothing: it steps every world finely."""
    log: list[np.ndarray | None] = []
    if task.physics == "spaces":
        yield log
        return
    built: list[Any] = []
    worlds_class = task.sim.Worlds
    step_method, init_method = worlds_class.step, worlds_class.__init__

    def step(self, *args, **kwargs):
        out = step_method(self, *args, **kwargs)
        log.append(np.array(self.stepped_finely, dtype=bool))
        return out

    def init(self, *args, **kwargs):
        init_method(self, *args, **kwargs)
        built.append(self)

    worlds_class.step, worlds_class.__init__ = step, init
    try:
        yield log
    finally:
        worlds_class.step, worlds_class.__init__ = step_method, init_method
    if not log and task.compiled_trial is not None:
        for worlds in built:
            log.extend(worlds.fine_history)


def _time_full(batch: engine.Batch, sink: Any, trace: bool = False,
               trials: int = 1) -> tuple[tuple, int, list]:
    """(wall, CPU) seconds of trials [0, trials) of `batch` through the engine, world-cycles
    played (from `sink` when it counts them, else from the runs' trial lengths), the physics'
    fine masks."""
    with _fine_masks(tasks.get(batch.runs[0].task)) as masks:
        start = _clock()
        engine.run_batch(batch, sink, 0, trials, trace=lambda trial: trace)
        took = _since(start)
    cycles = getattr(sink, "world_cycles", None)
    if cycles is None:
        r = batch.runs[0]
        task = tasks.get(r.task)
        cycles = trials * len(batch.runs) * task.sim.max_steps(task.make_params(dict(r.params)))
    return took, cycles, masks


def _traced_full(batch: engine.Batch) -> tuple[tuple, int, list]:
    """`_time_full` traced, into the store's `ShardSink` in a scratch folder, committed and read
    back as a Ray worker does with a segment (`pipeline.run.executor.run_segment`)."""
    with tempfile.TemporaryDirectory(prefix="balch-bench-") as scratch:
        sink = ShardSink(scratch, "bench", 0, batch.runs[0].task)
        with sink:
            result = _time_full(batch, sink, trace=True)
            sink.commit()
            sink.committed_files()
    return result


# --- the bare physics ---------------------------------------------------------------------


def build_worlds(batch: engine.Batch) -> Any:
    """The task's own `Worlds` for trial 0 of `batch`: the layouts, trial streams and world
    options `engine.run_batch` gives it (the same pymunk bodies and spaces)."""
    runs, seed = batch.runs, batch.study_seed
    first = runs[0]
    task = tasks.get(first.task)
    world, n = task.sim, first.team_size
    p = task.make_params(dict(first.params))
    layouts = [
        world.make_layout(p, seeding.world_rng(seed, r.task, r.world),
                          seeding.start_rng(seed, r.task, r.world, n), n)
        for r in runs
    ]
    team = None
    if not first.learning:
        team = task.team.make_team(first.condition, n, p, world.BEHAVIOURS, world.FEATURES)
    streams = [seeding.trial_rngs(seed, r, 0, 2)[0] for r in runs]
    return world.Worlds(p, layouts, streams, **task.team.world_options(p, n, team))


Drive = Callable[[np.ndarray, "np.ndarray | None"], None]
"""One control cycle of bare physics: commanded velocities (B, R) complex, fine mask (B,) or
None (every world in `substeps` steps), then the positions read back as the task reads them."""


def physics_drive(worlds: Any, kind: str) -> Drive:
    """The physics of a task's `Worlds` as `Task.physics` declares it: "batch", its `physics`
    (a `sim.physics.PhysicsBatch`: foraging, movement) driven as its `step` drives it;
    "spaces", its own spaces (`_spaces_drive`: soccer)."""
    if kind == "spaces":
        return _spaces_drive(worlds)
    physics = worlds.physics
    if not isinstance(physics, sim.physics.PhysicsBatch):
        raise TypeError(f"{type(worlds).__name__}.physics is not a PhysicsBatch")
    dt = worlds.p.dt

    def drive(velocity: np.ndarray, fine: np.ndarray | None) -> None:
        physics.drive_read(velocity, dt, fine)

    return drive


def _spaces_drive(worlds: Any) -> Drive:
    """The physics block of `SoccerWorlds.step`, for worlds that step their own pymunk spaces
    through a `sim.physics.SpaceIO` (`io`): every body keeps the velocity the solver left it
    (the ball included), the control bodies (rows N + 1 .. 2N, after the N robots and the ball)
    get the command, each space takes `physics_substeps` steps of dt / substeps and is read
    back. TypeError where the worlds' `io` is not a SpaceIO."""
    io = worlds.io
    if not isinstance(io, sim.physics.SpaceIO):
        raise TypeError(f"{type(worlds).__name__}.io is not a SpaceIO")
    p, n = worlds.p, worlds.n_robots

    def drive(velocity: np.ndarray, fine: np.ndarray | None) -> None:
        io.out[...] = io.rows[:, :, 2:4]
        io.out[:, n + 1 : 2 * n + 1, 0] = velocity.real
        io.out[:, n + 1 : 2 * n + 1, 1] = velocity.imag
        io.step(p.dt, p.physics_substeps)
        io.read()

    return drive


def _headings(worlds: Any, n_worlds: int, seed: int) -> np.ndarray:
    """(HEADING_DRAWS, B, R) velocities: random directions at the task's top speed."""
    p = worlds.p
    speed = getattr(p, "speed", None) or p.top_speed
    shape = (HEADING_DRAWS, n_worlds, worlds.n_robots)
    return speed * np.exp(2j * np.pi * np.random.default_rng(seed).random(shape))


def time_physics(batch: engine.Batch, steps: int, masks: list) -> tuple[float, float]:
    """(wall, CPU) seconds of `steps` control cycles of bare physics on the batch's worlds; cycle t
    steps finely the worlds of `masks[t]` (the task's own choice in the full run; every world
    where the full run recorded no masks)."""
    worlds = build_worlds(batch)
    drive = physics_drive(worlds, tasks.get(batch.runs[0].task).physics)
    velocity = _headings(worlds, len(batch.runs), batch.study_seed)
    fine = masks if len(masks) == steps else [None] * steps
    start = _clock()
    for t in range(steps):
        drive(velocity[(t // HEADING_HOLD) % HEADING_DRAWS], fine[t])
    return _since(start)


def _fine_share(masks: list, steps: int) -> float:
    """Share of world-cycles the physics stepped finely (1.0 where the task always does)."""
    if len(masks) != steps or any(m is None for m in masks):
        return 1.0
    return float(np.mean([m.mean() for m in masks]))


# --- one measurement ----------------------------------------------------------------------


def measure(task: str, robots: int, batch: int, team: str, steps: int, seed: int = 0,
            repeat: int = 1, trace: bool = False) -> dict:
    """Time one trial of `steps` cycles for `batch` worlds of teams of `robots` robots, then the
    bare physics of the same worlds; the median of `repeat` timings of each. Returns figures;
    robot-steps count every robot of a world (soccer: both teams). trace: the full trial is
    traced into the store's sink, and the process's peak RSS is reported (`measure_traced`
    runs this in a fresh process, so that the peak is the traced batch's)."""
    condition, learning = _condition(task, team)
    world = tasks.get(task).sim

    def full_trial(runs: engine.Batch) -> tuple[tuple, int, list]:
        return _traced_full(runs) if trace else _time_full(runs, _NullSink())

    warm = _bench_batch(task, condition, learning, robots, batch, min(steps, 100), seed)
    full_trial(warm)  # compiles (or loads) every kernel the timings call, outside them
    if trace:
        _time_full(warm, _NullSink())
    time_physics(warm, 2, [])
    timed = _bench_batch(task, condition, learning, robots, batch, steps, seed)
    fulls, physics, untraced = [], [], []
    for _ in range(repeat):  # interleaved, so that a change of load hits every figure
        took, cycles, masks = full_trial(timed)
        fulls.append(took)
        physics.append(time_physics(timed, steps, masks))
        if trace:
            untraced.append(_time_full(timed, _NullSink())[0])
    peak = _peak_rss_mib()
    (wall, cpu), (physics_wall, physics_cpu) = _median(fulls), _median(physics)
    robot_steps = world.robots_per_world(robots) * cycles
    full_rate = robot_steps / cpu
    physics_rate = robot_steps / physics_cpu
    out = {
        "task": task,
        "team": condition,
        "learning": learning,
        "robots": robots,
        "batch": batch,
        "steps": steps,
        "robot_steps": robot_steps,
        "wall_s": round(wall, 6),
        "cpu_s": round(cpu, 6),
        "robot_steps_per_s_per_core": round(full_rate, 1),
        "physics_wall_s": round(physics_wall, 6),
        "physics_cpu_s": round(physics_cpu, 6),
        "physics_robot_steps_per_s_per_core": round(physics_rate, 1),
        "ratio": round(full_rate / physics_rate, 4),
        "physics_fine_share": round(_fine_share(masks, steps), 3),
        "repeat": repeat,
        "traced": trace,
    }
    if trace:
        plain = _median(untraced)[1]
        out |= {"untraced_cpu_s": round(plain, 6), "trace_ratio": round(cpu / plain, 3),
                "peak_rss_mib": peak}
    return out


def _median(timings: list[tuple[float, float]]) -> tuple[float, float]:
    """The median wall and CPU seconds of repeated timings."""
    return statistics.median(t[0] for t in timings), statistics.median(t[1] for t in timings)


def _peak_rss_mib() -> float:
    """This process's peak resident set so far, MiB (Linux reports ru_maxrss in KiB)."""
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)


def measure_traced(task: str, robots: int, batch: int, team: str, steps: int,
                   repeat: int = 1) -> dict:
    """`measure(..., trace=True)` in a fresh Python process (pinned like this one), so that its
    `peak_rss_mib` is the traced batch's worker alone; `baseline_rss_mib` is that process's
    peak after importing the pipeline, before any world is built."""
    args = json.dumps([task, robots, batch, team, steps, repeat])
    code = "import sys; from pipeline.bench import _traced_child; _traced_child(sys.argv[1])"
    done = subprocess.run([sys.executable, "-c", code, args], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"the traced bench process failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _traced_child(args: str) -> None:
    """Entry point of `measure_traced`'s subprocess: prints the figures as one JSON line."""
    task, robots, batch, team, steps, repeat = json.loads(args)
    baseline = _peak_rss_mib()
    figures = measure(task, robots, batch, team, steps, repeat=repeat, trace=True)
    print(json.dumps({**figures, "baseline_rss_mib": baseline}))


# --- a study's own batches ----------------------------------------------------------------


def slice_params(run: RunSpec, steps: int) -> tuple[tuple[str, Any], ...]:
    """The run's parameters with its trials cut to at most `steps` cycles (the `CAP_PARAMS`
    the task has, lowered); ValueError where none of them bounds the task's trials."""
    task = tasks.get(run.task)
    given = dict(run.params)
    p = task.make_params(given)
    for name, unit in CAP_PARAMS.items():
        if hasattr(p, name):
            value = steps if unit else steps * p.dt
            given[name] = min(getattr(p, name), type(getattr(p, name))(value))
    if task.sim.max_steps(task.make_params(given)) > steps:
        raise ValueError(f"cannot cut {run.task}'s trials to {steps} cycles (no known cap)")
    return tuple(sorted(given.items()))


def plan_shapes(plan: planning.Plan) -> dict[tuple, list[planning.BatchPlan]]:
    """The plan's batches by shape (task, team size, batch size, learning), in plan order; a
    batch of several team sizes (`pipeline.tasks.batch_key`) has the size "least-most"."""
    shapes: dict[tuple, list[planning.BatchPlan]] = {}
    for b in plan.batches:
        r = b.runs[0]
        key = estimate.shape(r.task, [run.team_size for run in b.runs], r.learning)
        shapes.setdefault(key, []).append(b)
    return shapes


def _robots(runs: tuple[RunSpec, ...]) -> int:
    """Robots of every world of the runs together (opponents included)."""
    sim = tasks.get(runs[0].task).sim
    return sum(sim.robots_per_world(r.team_size) for r in runs)


def _plan_robot_steps(b: planning.BatchPlan) -> float:
    """Robot-steps of a whole planned batch: its trials x typical cycles x robots per world."""
    r = b.runs[0]
    task = tasks.get(r.task)
    cycles = task.sim.expected_steps(task.make_params(dict(r.params)))
    return b.trials() * cycles * _robots(b.runs) / len(b.runs)


def time_slice(b: planning.BatchPlan, steps: int, seed: int) -> float:
    """Robot-steps per second per core of the real batch `b`'s first trials, cut to `steps`
    cycles: one trial of a learning batch, one cycle's worth of side-by-side trials of a
    hand-coded one (`engine.trial_groups`), as `pipeline run` plays them."""
    runs = tuple(
        RunSpec(r.task, r.experiment, r.condition, r.learning, r.team_size, r.world, r.trials,
                slice_params(r, steps), r.sweep)
        for r in b.runs
    )
    sink = _NullSink()
    lanes = 1 if runs[0].learning else max(1, engine.LANE_WORLDS // len(runs))
    trials = min(runs[0].trials, lanes)
    (_, cpu), cycles, _ = _time_full(engine.Batch(runs, seed), sink, trials=trials)
    return _robots(runs) / len(runs) * cycles / cpu  # world-cycles x robots a world


def measure_plan(study: studies.Study, workers: int, steps: int,
                 task: str | None = None) -> dict:
    """The rate each batch shape of the study's plan (made for `workers` CPUs, as `pipeline run`
    makes it) reaches, timed on its first batch (`time_slice`, trials cut to at most `steps`
    cycles), and the plan's core-time estimated from them: every trial of a shape's batches at
    the shape's rate, at its task's typical length; beside it the planner's own cost model
    (`BatchPlan.cost`, commits and traces included: what the time left starts from). `task`:
    only that task's batches."""
    batch_size = planning.batch_size_for(study, workers)
    plan = planning.make_plan(study, batch_size)
    warmed: set[tuple[str, bool]] = set()
    rows, work = [], 0.0
    for (name, size, width, learning), batches in plan_shapes(plan).items():
        if task is not None and name != task:
            continue
        if (name, learning) not in warmed:  # one untimed slice per task and kind: imports and
            time_slice(batches[0], min(steps, 20), study.seed)  # compiling (the learners' too)
            warmed.add((name, learning))
        rate = time_slice(batches[0], steps, study.seed)
        shape_work = sum(_plan_robot_steps(b) for b in batches)
        work += shape_work
        rows.append({
            "task": name, "team_size": size, "batch": width, "learning": learning,
            "batches": len(batches), "trials": sum(b.trials() for b in batches),
            "timed_batch": batches[0].batch_id,
            "robot_steps_per_s_per_core": round(rate, 1),
            "estimated_core_s": round(shape_work / rate, 1),
            "model_core_s": round(sum(b.cost() for b in batches), 1),
        })
    core_s = sum(r["estimated_core_s"] for r in rows)
    return {
        "study": study.name, "workers": workers, "batch_size": batch_size, "steps": steps,
        "trials": sum(r["trials"] for r in rows), "shapes": rows,
        "overall_robot_steps_per_s_per_core": round(work / core_s, 1) if core_s else 0.0,
        "estimated_core_s": round(core_s, 1),
        "model_core_s": round(sum(r["model_core_s"] for r in rows), 1),
    }


# --- the command --------------------------------------------------------------------------


def _pin_one_core() -> None:
    """Run on a single core (the figure is per core); also keeps BLAS single-threaded."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def _load_study(ref: str) -> studies.Study:
    try:
        return studies.load(ref)
    except studies.StudyError as e:
        raise typer.BadParameter("\n".join(e.errors), param_hint="--plan") from None


def _print_measurements(results: list[dict], task: str, steps: int) -> None:
    traced = any(r["traced"] for r in results)
    table = Table(title=f"{task}: robot-steps per second, one core ({steps} cycles per world"
                        f"{', traced' if traced else ''})")
    columns = ["team", "robots", "batch", "CPU s", "full", "physics", "ratio"]
    for col in columns + (["untraced s", "trace ratio", "peak MiB", "base MiB"]
                          if traced else []):
        table.add_column(col, justify="right")
    for r in results:
        table.add_row(
            r["team"], str(r["robots"]), str(r["batch"]), f"{r['cpu_s']:.2f}",
            f"{r['robot_steps_per_s_per_core']:,.0f}",
            f"{r['physics_robot_steps_per_s_per_core']:,.0f}", f"{r['ratio']:.2f}",
            *([f"{r['untraced_cpu_s']:.2f}", f"{r['trace_ratio']:.2f}",
               f"{r['peak_rss_mib']:,.0f}", f"{r['baseline_rss_mib']:,.0f}"] if traced else []),
        )
    Console().print(table)
    typer.echo("full: the engine (perception, behaviour, learning, events, physics); physics: "
               "the same worlds' pymunk alone; ratio: full / physics"
               + ("; traced: into the store, committed; untraced: into no sink" if traced
                  else ""))


def _print_plan(figures: dict) -> None:
    table = Table(title=f"{figures['study']}: its batches' rates, one core "
                        f"(plan for {figures['workers']} CPUs, slices of {figures['steps']} "
                        "cycles)")
    for col in ("task", "size", "batch", "learns", "batches", "trials", "rate", "core s",
                "model s"):
        table.add_column(col, justify="right")
    for r in figures["shapes"]:
        table.add_row(r["task"], str(r["team_size"]), str(r["batch"]),
                      "yes" if r["learning"] else "no", str(r["batches"]), f"{r['trials']:,}",
                      f"{r['robot_steps_per_s_per_core']:,.0f}", f"{r['estimated_core_s']:,.0f}",
                      f"{r['model_core_s']:,.0f}")
    Console().print(table)
    typer.echo(f"rate: robot-steps per second per core; core s: the shape's trials at that rate "
               f"(untraced simulation, no store); model s: the planner's cost model (commits "
               f"and traces included), where the time left starts\noverall: "
               f"{figures['overall_robot_steps_per_s_per_core']:,.0f} robot-steps/s per core; "
               f"the plan's {figures['trials']:,} trials: about "
               f"{figures['estimated_core_s']:,.0f} core-seconds (model: "
               f"{figures['model_core_s']:,.0f})")


def _run_plan(study: studies.Study, workers: int | None, steps: int | None, task: str | None,
              as_json: bool) -> None:
    figures = measure_plan(study, workers or os.cpu_count() or 1, steps or PLAN_STEPS, task)
    if as_json:
        typer.echo(json.dumps(figures))
    else:
        _print_plan(figures)


def bench(
    task: Annotated[
        str | None, typer.Option(help="Task to simulate (default foraging; with --plan: only "
                                      "this task's batches).", show_default=False)
    ] = None,
    robots: Annotated[
        int | None, typer.Option(min=1, help="Robots per world (default: a sweep).")
    ] = None,
    batch: Annotated[
        int | None, typer.Option(min=1, help="Worlds in lockstep (default: a sweep).")
    ] = None,
    team: Annotated[
        str, typer.Option(help="learning, hand-coded, or a team / reward name.")
    ] = "learning",
    steps: Annotated[
        int | None, typer.Option(min=10, help="Control cycles timed per world (default 3000; "
                                              f"with --plan {PLAN_STEPS}).", show_default=False)
    ] = None,
    repeat: Annotated[
        int, typer.Option(min=1, help="Time each figure this many times; report the median.")
    ] = 1,
    trace: Annotated[
        bool, typer.Option("--trace", help="Trace the timed trial into the store's sink, in a "
                                           "fresh process; report its CPU time against the "
                                           "same trial untraced, and its peak RSS.")
    ] = False,
    plan: Annotated[
        str | None, typer.Option(help="Time the batch shapes of this study's plan instead (a "
                                      "built-in name or a study file).", show_default=False)
    ] = None,
    workers: Annotated[
        int | None, typer.Option(min=1, help="With --plan: CPUs the plan is made for (default: "
                                             "all cores, as `pipeline run`).", show_default=False)
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object per measurement.")
    ] = False,
) -> None:
    """Simulation throughput (robot-steps per second per core), against the bare physics."""
    if task is not None and task not in tasks.TASKS:
        raise typer.BadParameter(
            f"unknown task {task!r}; known: {', '.join(tasks.TASKS)}", param_hint="--task"
        )
    if plan is not None:
        for given, hint in ((robots, "--robots"), (batch, "--batch"), (trace or None, "--trace")):
            if given is not None:
                raise typer.BadParameter("the plan sets it; drop it or --plan", param_hint=hint)
        study = _load_study(plan)
        _pin_one_core()
        _run_plan(study, workers, steps, task, as_json)
        return
    task = task or "foraging"
    steps = steps or 3000
    _condition(task, team)
    _pin_one_core()
    sizes = [robots] if robots else [1, 8]
    batches = [batch] if batch else [1, 16]
    one = measure_traced if trace else measure
    results = [one(task, n, b, team, steps, repeat=repeat) for n in sizes for b in batches]
    if as_json:
        for r in results:
            typer.echo(json.dumps(r))
        return
    _print_measurements(results, task, steps)
