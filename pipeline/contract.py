"""What the simulation hands to the sinks: plain dataclasses of numpy arrays.

The records of a run (`RunRecord`, `TrialRecord`: what a simulated trial produced) are not the
store's sealed checkpoint records (`pipeline.store.folder`): these live in memory only.

This is the contract between the planner (`pipeline.study.plan`, which hands `RunSpec`s out), the
engine (`pipeline.simulate.engine`, which wires a task, a team and the sinks together) and the
sinks and reductions (`pipeline.store.sinks`, `pipeline.results.reduce`). Nothing here depends on
Ray, Parquet or MCAP.

Shapes use T = steps in a trial, N = robots, M = objects (attractors, ball), S = perceptual
states, A = actions (behaviours).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True)
class RunSpec:
    """One team in one world for its whole sequence of trials (thesis 3.7, 6.4).

    `condition` is a hand-coded team name (e.g. "homogeneous") or a reward name for learning
    teams (e.g. "local"); `learning` says which. `params` are the task-parameter overrides of the
    experiment, as sorted (name, value) pairs so the spec stays hashable, the swept values
    included; `sweep` holds the swept (name, value) pairs alone (an experiment's
    `[experiment.sweep]`, one combination of the cross product), empty when nothing is swept.
    """

    task: str
    experiment: str
    condition: str
    learning: bool
    team_size: int
    world: int
    trials: int
    params: tuple[tuple[str, Any], ...] = ()
    sweep: tuple[tuple[str, Any], ...] = ()

    @property
    def variant(self) -> str:
        """The condition with its swept values, e.g. ``touch.gamma-0.1`` (just ``touch``
        without a sweep): what names the run and keys its random draws."""
        return self.condition + "".join(f".{name}-{value}" for name, value in self.sweep)

    @property
    def sweep_json(self) -> str:
        """The swept values as canonical JSON (`{}` without a sweep): a column of the tables."""
        return json.dumps(dict(self.sweep), sort_keys=True)

    @property
    def run_id(self) -> str:
        """Stable, path-safe identifier, e.g. ``foraging.hand-coded.homogeneous.n4.w0`` or
        ``soccer.robocup-gamma.touch.gamma-0.1.n5.w3``."""
        return f"{self.task}.{self.experiment}.{self.variant}.n{self.team_size}.w{self.world}"

    @property
    def key(self) -> tuple[str, str, str, int, int]:
        """The run's key for seeding (docs/architecture.md, "Randomness and determinism")."""
        return (self.task, self.experiment, self.variant, self.team_size, self.world)


@dataclass
class Scene:
    """The static layout of a world, for replays (MCAP) and figures.

    arena: (width, height) in metres; origin: the (x, y) of its lower-left corner ((0, 0) in
    foraging; soccer's field is centred on (0, 0), SoccerBots' coordinates).
    obstacles: (K, 3) float discs x, y, radius, or (K, 4) float rectangles x0, y0, x1, y1.
    zones: named discs, each {"name", "x", "y", "radius", "color": (r, g, b, a)}.
    robot_radius, object_radius: metres.
    object_kind_names: names of the object kinds (e.g. ["red", "blue"], ["ball"]).
    robot_teams: per robot, the index of its team in team_names (empty: every robot is of the
    one team); team_names: e.g. ["learning (west)", "control (east)"].
    """

    arena: tuple[float, float]
    obstacles: np.ndarray
    zones: list[dict[str, Any]]
    robot_radius: float
    object_radius: float
    object_kind_names: list[str]
    origin: tuple[float, float] = (0.0, 0.0)
    robot_teams: list[int] = field(default_factory=list)
    team_names: list[str] = field(default_factory=list)


@dataclass
class TrialTrace:
    """Per-step record of one traced trial (for the `steps` table and MCAP).

    dt: control cycle in seconds; step k is at time (k + 1) * dt.
    robot_xy: (T, N, 2) float; robot_heading: (T, N) float radians.
    behaviour: (T, N) int active behaviour index; state: (T, N) int perceptual state;
    reward: (T, N) float (0 for hand-coded teams).
    object_xy: (T, M, 2) float; object_active: (T, M) bool (False once delivered / out of play);
    object_kind: (M,) int index into Scene.object_kind_names.
    scene: the world's static layout and behaviour_names: the names of the behaviour indices,
    so a replay can be drawn from the trace alone.
    robot_target: (T, N, 2) float, where a task has them (movement's attachment sites), the
    point each robot steers to, NaN where none; None otherwise.
    robot_turret: (T, N) float radians, where a task's robots turn a turret apart from their
    wheels (foraging, thesis 6.6.1: vision and the gripper look along it); None otherwise.
    """

    dt: float
    robot_xy: np.ndarray
    robot_heading: np.ndarray
    behaviour: np.ndarray
    state: np.ndarray
    reward: np.ndarray
    object_xy: np.ndarray
    object_active: np.ndarray
    object_kind: np.ndarray
    scene: Scene | None = None
    behaviour_names: tuple[str, ...] = ()
    robot_target: np.ndarray | None = None
    robot_turret: np.ndarray | None = None


EVENT_KINDS = ("pickup", "drop", "delivery", "switch", "policy_change", "goal", "own_goal",
               "kick", "shot_clock_reset", "stall_reset", "crossing")
"""Event kinds. Columns a, b mean: pickup/drop/delivery: attractor index, attractor colour;
switch: old behaviour, new behaviour; policy_change: state, new greedy action; goal / own_goal
(robot: the scorer's team-mate closest to the ball, -1 if none): +1 scored / -1 conceded by the
experimental team, 0; kick: 0, 0; shot_clock_reset / stall_reset (robot -1): 0, 0; crossing
(movement: the robot crossed the finish line): its crossing time in ms (rounded), its place
(0 = first across)."""


@dataclass
class TrialRecord:
    """Everything one trial of one run produced.

    performance: the task's performance measure for the trial (thesis 6.1.2: attractors
    delivered).
    metrics: scalar per-trial measures, e.g. "policy_changes" (team total), "policy_changes_mean"
    (per robot), "steps", "pickups", "drops", "deliveries", "reward_mean".
    events: columns of equal length: step (int32), robot (int16), kind (int8, index into
    EVENT_KINDS), a (int32), b (int32).
    trace: per-step record when the trial is traced, else None.
    robot_metrics: per-robot measures of the trial, name -> one value per robot of the world
    (soccer: ball touches), e.g. {"touches": [3, 0, 5, ...]}.
    """

    run: RunSpec
    trial: int
    performance: float
    metrics: dict[str, float]
    events: dict[str, np.ndarray]
    trace: TrialTrace | None = None
    robot_metrics: dict[str, list[float]] = field(default_factory=dict)


@dataclass
class RunRecord:
    """What a run leaves at its end (thesis 6.4, docs/model.md section 6).

    final_policy: (N, S) int greedy action per state at the end of the last trial (learning
    teams), None for hand-coded teams.
    visits: (N, S) int64 steps each robot spent in each state over the run's last 10 % of trials.
    roles: (N,) int caste label per robot for hand-coded teams (their social entropy comes from
    their roles), None for learning teams.
    behaviour_names: names of the A actions.
    scene: the world's static layout.
    """

    run: RunSpec
    final_policy: np.ndarray | None
    visits: np.ndarray
    roles: np.ndarray | None
    behaviour_names: list[str]
    scene: Scene
    extra: dict[str, Any] = field(default_factory=dict)


class Sink(Protocol):
    """Receives a batch's records as they are produced (one call per trial, one per run end)."""

    def trial(self, record: TrialRecord) -> None: ...

    def run_end(self, record: RunRecord) -> None: ...
