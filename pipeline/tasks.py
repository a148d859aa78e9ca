"""The task registry: every task the engine can run, behind one typed surface.

docs/architecture.md, "The task interface": a task is one module under `sim/tasks/` (its world)
and one under `learners/` (its teams and rewards), which do not import each other; this registry
joins them, and is the only place in `pipeline` that names a task. The engine, planner, study
validation, sinks, MCAP writer and reductions go through `get(name)`. What a simulation module,
its `Worlds` and a team module must give is written down once, as `SimModule`, `WorldsBatch` and
`TeamModule`; what a task may do beyond that is declared on its `Task`, never probed for
(tests/test_task_conformance.py holds every task to both).

A task with tables of its own (soccer's Table 7.3) has a results module under `analysis/` with
TABLE (its name), TITLE, COLUMNS {name: Arrow type name}, SORT and
table_rows(runs, trials, entropy) -> rows, computed per experiment like the generic tables.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from types import ModuleType
from typing import Any, Protocol, runtime_checkable

import numpy as np

import analysis.movement
import analysis.soccer
import analysis.soccer_calibration
import learners.foraging
import learners.movement
import learners.soccer
import sim.tasks.foraging
import sim.tasks.movement
import sim.tasks.soccer
from learners import qlearning


@runtime_checkable
class WorldsBatch(Protocol):
    """B worlds in lockstep for one trial (`SimModule.Worlds(p, layouts, rngs, **options)`).

    Robot arrays are (B, R), R = `robots_per_world` of the largest team, the experimental team
    first (a world's own robots its first columns where team sizes mix, the rest never stepped,
    seen or rewarded), then the opponent. Worlds whose physics steps some worlds in substeps
    (foraging, movement) also give stepped_finely (B,) bool for the last step (bench)."""

    n_robots: int
    done: np.ndarray
    """(B,) bool: worlds whose trial has ended."""

    def observe(self) -> np.ndarray:
        """(B, R) perceptual states, integers in [0, N_STATES)."""

    def step(self, behaviour: np.ndarray) -> Any:
        """One control cycle of behaviours (B, R); the cycle's events, as the rewards read them."""

    def step_events(self, events: Any) -> Sequence[tuple]:
        """(kind, world, robot, a, b) per event block; kind an EVENT_KINDS name, or (names,
        (K,) each event's index into names) for a block of several kinds."""

    def performance(self) -> np.ndarray:
        """(B,) each world's performance in the trial so far."""

    def trial_metrics(self) -> list[dict[str, float]]: ...

    def robot_metrics(self) -> list[dict[str, np.ndarray]]: ...

    def trace_raw(self) -> tuple[np.ndarray, ...]:
        """Arrays (B, ...) a traced step records, as they are (the engine copies them)."""

    def trace_decode(self, raw: tuple[np.ndarray, ...]) -> dict[str, Any]:
        """One world's raw trace (T, ...) as robot_xy (T, R, 2), robot_heading (T, R),
        object_xy (T, M, 2), object_active (T, M), robot_target (T, R, 2) or None and, where
        the robots have one, robot_turret (T, R)."""

    def object_kinds(self) -> np.ndarray:
        """(B, M) each object's kind index."""


@runtime_checkable
class SimModule(Protocol):
    """A task's world (`sim/tasks/<task>.py`)."""

    NAME: str
    BEHAVIOURS: tuple[str, ...]
    FEATURES: tuple[str, ...]
    """Perceptual features, the most significant bit first."""
    N_STATES: int
    Params: type
    """Frozen dataclass of every parameter, defaults set."""
    PERFORMANCE_LAST_TRIALS: int | None
    """Performance is the mean of each run's last K trials (movement); None: of all trials."""
    BATCH_WORLDS: int | None
    """The most worlds worth one batch; None: no limit."""
    MIXED_TEAM_SIZES: bool
    """Learning runs of different team sizes may share a batch (see `WorldsBatch`)."""
    Worlds: Callable[..., WorldsBatch]

    def parameter_problems(self, values: Mapping[str, Any]) -> list[tuple[str, str, str]]:
        """(name, problem, fix) for each impossible value."""

    def classification(self, p: Any) -> Any:
        """The task's `analysis.taxonomy.TaskClass`."""

    def max_steps(self, p: Any) -> int:
        """Control cycles a trial may last."""

    def expected_steps(self, p: Any) -> int:
        """Control cycles a trial typically lasts (for cost estimates)."""

    def cycle_cost(self, p: Any, learning: bool) -> tuple[float, float, float]:
        """Core-seconds per 1000 of those cycles of one trial: per batch, world and robot."""

    def steps_params(self, steps: int) -> tuple[tuple[str, Any], ...]:
        """Overrides giving trials of `steps` cycles (bench)."""

    def robots_per_world(self, team_size: int) -> int:
        """Every robot of a world, opponents included."""

    def make_layout(self, p: Any, world_rng: Any, start_rng: Any, team_size: int) -> Any:
        """A world, fixed for its run."""

    def scene(self, p: Any, layout: Any) -> dict:
        """The fields of `pipeline.contract.Scene`."""


@runtime_checkable
class TeamModule(Protocol):
    """A task's teams, learner's view and rewards (`learners/<task>.py`). A team has roles (N,),
    initial(B) -> (B, N) and act(current (B, N), state (B, N)) -> (B, N)."""

    HAND_CODED: tuple[str, ...]
    LEARNING_ACTIONS: tuple[str, ...]
    """Behaviour names a learner chooses among."""
    N_LEARNING_STATES: int
    REWARD_FUNCTIONS: Mapping[str, Callable[..., np.ndarray]]
    """name -> f(events, team_size, p) -> (B, N)."""
    REWARD_CLASSIFICATION: Mapping[str, Any]
    REWARD_PARAMS: tuple[str, ...]
    """Task parameters only the rewards read (never the world), so worlds of one batch may
    differ in them; a reward reads each as a number or a (B, 1) column."""
    OPPONENT_PARAMS: tuple[str, ...]
    """Task parameters only the opposing team reads."""
    policy_name: Callable[[np.ndarray], str] | None
    """A learned policy's name from its actions (S,) (Table 7.2), None where policies have none."""

    def make_team(self, name: str, team_size: int, p: Any, behaviours: tuple[str, ...],
                  features: tuple[str, ...]) -> Any: ...

    def world_options(self, p: Any, team_size: int, team: Any) -> dict[str, Any]:
        """Keyword arguments of Worlds for a world of `team` (None: learners)."""

    def opponent(self, p: Any, team_size: int, behaviours: tuple[str, ...],
                 features: tuple[str, ...]) -> Any:
        """The team of robots [N, R) of each world, or None."""

    def learning_state(self, state: np.ndarray) -> np.ndarray:
        """(B, N) perceptual states -> (B, N) what a learner perceives."""


@dataclass(frozen=True)
class Task:
    """A registered task: its simulation module and its team module."""

    sim: ModuleType
    team: ModuleType
    results: ModuleType | None = None
    compiled_trial: str | None = None
    """The name of the function of `pipeline.simulate.compiled_trial` that plays whole trials
    of the task's worlds (learning or hand-coded) in one compiled call, the engine's cycle with
    the same numbers (named, not imported: the engine's stage holds it); None: the engine's."""
    more_results: tuple[ModuleType, ...] = ()
    """Further results modules of the task, each one table more (soccer's calibration)."""
    learner_defaults: tuple[tuple[str, Any], ...] = ()
    """The task's own defaults of Q-learner parameters (`learners.qlearning.QParams` names),
    where its reading differs from the learner's shared default (docs/model.md section 6)."""
    restarts: bool = False
    """Its Worlds have restart(b, layout, rng): world b starts a new trial as a fresh world
    would, so the engine's slots start a run's next trial as soon as its world's ends."""
    physics: str = "batch"
    """How its Worlds hold their physics (bench's bare-physics replay): "batch", a
    `sim.physics.PhysicsBatch` at `worlds.physics` with `stepped_finely` (and, with a compiled
    trial, `fine_history`); "spaces", their own pymunk spaces through a `sim.physics.SpaceIO`
    at `worlds.io`, every world stepped in substeps."""

    @property
    def name(self) -> str:
        return self.sim.NAME

    @property
    def results_modules(self) -> tuple[ModuleType, ...]:
        """Every results module of the task: `results`, then `more_results`."""
        return (() if self.results is None else (self.results,)) + self.more_results

    def defaults(self) -> dict[str, Any]:
        """The task's parameters with their defaults."""
        return {f.name: f.default for f in fields(self.sim.Params)}

    def make_params(self, given: dict[str, Any]) -> Any:
        """The task's Params from a run's parameters (names of other kinds are ignored)."""
        names = set(self.defaults())
        return self.sim.Params(**{k: v for k, v in given.items() if k in names})

    def conditions(self) -> dict[str, bool]:
        """Condition name -> whether it is a learning team (a reward name)."""
        return {**{t: False for t in self.team.HAND_CODED},
                **{r: True for r in self.team.REWARD_FUNCTIONS}}

    @property
    def learning_actions(self) -> tuple[int, ...]:
        """Behaviour index of each learner action."""
        return tuple(self.sim.BEHAVIOURS.index(name) for name in self.team.LEARNING_ACTIONS)

    @property
    def learning_states(self) -> int:
        return self.team.N_LEARNING_STATES

    @property
    def reward_params(self) -> tuple[str, ...]:
        """Task parameters only the rewards read (the team module's REWARD_PARAMS)."""
        return tuple(self.team.REWARD_PARAMS)

    @property
    def opponent_params(self) -> tuple[str, ...]:
        """Task parameters only the opposing team reads (the team module's OPPONENT_PARAMS)."""
        return tuple(self.team.OPPONENT_PARAMS)

    @property
    def batch_worlds(self) -> int | None:
        """The most worlds the planner puts in one of the task's batches (the simulation
        module's BATCH_WORLDS), None for no limit."""
        return self.sim.BATCH_WORLDS

    @property
    def mixes_team_sizes(self) -> bool:
        """Whether learning runs of different team sizes may share a batch (the simulation
        module's MIXED_TEAM_SIZES): one wide batch then pays a control cycle's fixed cost once
        for every size."""
        return bool(self.sim.MIXED_TEAM_SIZES)

    @property
    def per_world_params(self) -> tuple[str, ...]:
        """Task parameters the worlds of one batch may differ in: those only the rewards or
        the opponent read (none by default)."""
        return self.reward_params + self.opponent_params


TASKS: dict[str, Task] = {
    "foraging": Task(sim.tasks.foraging, learners.foraging,
                     compiled_trial="foraging_trial", learner_defaults=(("query", "step"),)),
    "soccer": Task(sim.tasks.soccer, learners.soccer, analysis.soccer,
                   more_results=(analysis.soccer_calibration,),
                   learner_defaults=(("query", "step"),), restarts=True, physics="spaces"),
    "movement": Task(sim.tasks.movement, learners.movement, analysis.movement, restarts=True),
}
"""Every task, by name."""


def result_tables() -> dict[str, ModuleType]:
    """The tables tasks add to the generic ones, by table name."""
    return {m.TABLE: m for t in TASKS.values() for m in t.results_modules}


def get(name: str) -> Task:
    """The task called `name`; ValueError naming the known ones otherwise."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}")
    return TASKS[name]


ENGINE_PARAMS = {"evaluation_trials": 0}
"""Run-level parameters: the last `evaluation_trials` trials of a learning run act greedily
with learning frozen (the lab calibration of docs/model.md section 9: train 300 trials, evaluate
5)."""


def task_defaults(task: str) -> dict[str, Any]:
    """Every parameter a study may override for this task, with its default value: the task's,
    the Q-learner's (`learners.qlearning.QParams`) and the engine's (`ENGINE_PARAMS`)."""
    q_defaults = {f.name: f.default for f in fields(qlearning.QParams)}
    t = get(task)
    return {**t.defaults(), **q_defaults, **dict(t.learner_defaults), **ENGINE_PARAMS}


def param_problems(task: str, params: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(name, what is wrong, the fix) for each impossible value among a task's resolved
    parameters (every name of `task_defaults`), for study validation before anything runs."""
    out = get(task).sim.parameter_problems(params) + qlearning.parameter_problems(params)
    if params["evaluation_trials"] < 0:
        out.append(("evaluation_trials", "must not be negative", "use 0 or more"))
    return out


def split_params(run: Any) -> tuple[Any, qlearning.QParams, dict[str, Any]]:
    """A run's (`pipeline.contract.RunSpec`) overrides as the task's Params, the learner's
    QParams and the engine's parameters (`ENGINE_PARAMS`); ValueError on an unknown name."""
    task = get(run.task)
    given = dict(run.params)
    task_names = set(task.defaults())
    q_names = {f.name for f in fields(qlearning.QParams)}
    unknown = set(given) - task_names - q_names - set(ENGINE_PARAMS)
    if unknown:
        raise ValueError(f"unknown parameters for {run.task}: {sorted(unknown)}")
    q_given = {**dict(task.learner_defaults), **{k: v for k, v in given.items() if k in q_names}}
    q_p = qlearning.QParams(**q_given)
    engine_p = {**ENGINE_PARAMS, **{k: v for k, v in given.items() if k in ENGINE_PARAMS}}
    return task.make_params(given), q_p, engine_p


def batch_key(run: Any) -> tuple:
    """What runs stepped in one batch must share (`pipeline.simulate.engine.Batch`): task,
    experiment, learning or not, team size, trials, the task's parameters and the engine's.
    Conditions (teams, rewards), learner parameters and the task's `per_world_params` (read by
    its rewards and opponent only) may differ within a batch, and so may the team size of
    learning runs where the task mixes team sizes (`Task.mixes_team_sizes`)."""
    task_p, _, engine_p = split_params(run)
    task = get(run.task)
    defaults = task.defaults()
    task_p = replace(task_p, **{name: defaults[name] for name in task.per_world_params})
    size = None if run.learning and task.mixes_team_sizes else run.team_size
    return (run.task, run.experiment, run.learning, size, run.trials, task_p,
            tuple(sorted(engine_p.items())))
