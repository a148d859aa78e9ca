"""The task registry: every task the engine can run, behind one uniform surface.

docs/architecture.md, "The simulation core": a task is one module under `sim/tasks/` (its world) and
one under `learners/` (its teams and rewards), which do not import each other; this registry
joins them, and is the only place in `pipeline` that names a task. The engine, planner, study
validation, sinks, MCAP writer and reductions go through `get(name)`.

A simulation module provides:

    NAME, BEHAVIOURS, FEATURES, N_STATES        names of behaviours and perceptual features
    Params                                      frozen dataclass of every parameter, defaults set
    parameter_problems(values) -> [(name, problem, fix)]
    classification(p) -> analysis.taxonomy.TaskClass
    max_steps(p) -> int                         control cycles a trial may last
    expected_steps(p) -> int                    ... and typically lasts (for cost estimates)
    cycle_cost(p, learning) -> (per batch, per world, per robot)   core-seconds per 1000 of
                                                those cycles of one trial (for cost estimates)
    PERFORMANCE_LAST_TRIALS                     optional: performance is the mean of each run's
                                                last K trials (movement), else of all trials
    steps_params(steps) -> ((name, value), ...)  overrides giving trials of `steps` cycles (bench)
    robots_per_world(team_size) -> int          every robot of a world, opponents included
    BATCH_WORLDS                                optional: the most worlds worth a batch
    MIXED_TEAM_SIZES                            optional, True: learning runs of different
                                                team sizes may share a batch (Worlds take
                                                layouts of different robot counts; robot
                                                arrays are (B, N) for the largest team N, a
                                                world's own robots its first columns, the rest
                                                never stepped, seen or rewarded)
    make_layout(p, world_rng, start_rng, team_size) -> Layout   a world, fixed for its run
    scene(p, layout) -> dict                    the fields of `pipeline.contract.Scene`
    Worlds(p, layouts, rngs, **options)         B worlds in lockstep for one trial, with
        n_robots, done (B,), observe() -> (B, R) states, step(behaviour (B, R)) -> events,
        step_events(events) -> [(kind, world, robot, a, b)] (kind: an EVENT_KINDS name, or
        (names, (K,) each event's index into names) for a block of several kinds),
        performance() -> (B,),
        trial_metrics() -> [{name: float}], robot_metrics() -> [{name: (R,) values}],
        trace_raw() -> arrays (B, ...) a traced step records, as they are (copied by the
        engine), trace_decode(raw: those of one world, (T, ...)) -> robot_xy (T, R, 2),
        robot_heading (T, R), object_xy (T, M, 2), object_active (T, M), robot_target
        (T, R, 2) the point each robot steers to, or None (replays), object_kinds() (B, M),
        restart(b, layout, rng): world b starts a new trial as a fresh world would (the
        engine's slots then start a run's next trial as soon as its world's ends), and
        stepped_finely (B,) bool: the worlds the last step drove in substeps (bench)

and a team module provides:

    HAND_CODED                                  names of the fixed teams
    make_team(name, team_size, p, behaviours, features) -> a team with roles (N,),
        initial(B) -> (B, N) and act(current (B, N), state (B, N)) -> (B, N)
    world_options(p, team_size, team | None) -> dict   keyword arguments of Worlds
    opponent(p, team_size, behaviours, features) -> team | None   robots [N, R) of each world
    LEARNING_ACTIONS                            behaviour names a learner chooses among
    learning_state(state (B, N)) -> (B, N), N_LEARNING_STATES    what a learner perceives
    REWARD_FUNCTIONS {name: f(events, team_size, p) -> (B, N)}, REWARD_CLASSIFICATION
    REWARD_PARAMS, OPPONENT_PARAMS              optional: task parameters only its rewards /
                                                its opponent read (never the world), so worlds
                                                of one batch may differ in them; a reward reads
                                                each as a number or a (B, 1) column (the
                                                engine's one call for all worlds of a reward)
    policy_name(actions (S,)) -> str            optional: a learned policy's name (Table 7.2)

and, where the task has tables of its own (soccer's Table 7.3), a results module under
`analysis/` with TABLE (its name), TITLE, COLUMNS {name: Arrow type name}, SORT and
table_rows(runs, trials, entropy) -> rows, computed per experiment like the generic tables.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from types import ModuleType
from typing import Any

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


@dataclass(frozen=True)
class Task:
    """A registered task: its simulation module and its team module."""

    sim: ModuleType
    team: ModuleType
    results: ModuleType | None = None
    compiled_trial: str | None = None
    more_results: tuple[ModuleType, ...] = ()
    """Further results modules of the task, each one table more (soccer's calibration)."""
    learner_defaults: tuple[tuple[str, Any], ...] = ()
    """The task's own defaults of Q-learner parameters (`learners.qlearning.QParams` names),
    where its reading differs from the learner's shared default (docs/model.md section 6)."""
    """Optional: the name of the function of `pipeline.simulate.compiled_trial` that plays
    whole trials of the task's worlds (learning or hand-coded) in one compiled call, the
    engine's cycle with the same numbers (named, not imported: the engine's stage holds it)."""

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
        return tuple(getattr(self.team, "REWARD_PARAMS", ()))

    @property
    def opponent_params(self) -> tuple[str, ...]:
        """Task parameters only the opposing team reads (the team module's OPPONENT_PARAMS)."""
        return tuple(getattr(self.team, "OPPONENT_PARAMS", ()))

    @property
    def batch_worlds(self) -> int | None:
        """The most worlds the planner puts in one of the task's batches (the simulation
        module's BATCH_WORLDS), None for no limit."""
        return getattr(self.sim, "BATCH_WORLDS", None)

    @property
    def mixes_team_sizes(self) -> bool:
        """Whether learning runs of different team sizes may share a batch (the simulation
        module's MIXED_TEAM_SIZES): one wide batch then pays a control cycle's fixed cost once
        for every size."""
        return bool(getattr(self.sim, "MIXED_TEAM_SIZES", False))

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
                   learner_defaults=(("query", "step"),)),
    "movement": Task(sim.tasks.movement, learners.movement, analysis.movement),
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
