"""Cooperative movement teams and reward functions (thesis 8.4, 8.5; docs/model.md section 5).

Fixed teams are homogeneous: every robot uses the same formation for the whole trial (8.4).
A learning robot perceives one state and picks one of the four assemblages; the engine queries
it when its state changes, so once, at the trial's first cycle, and its choice holds for the
whole trial (8.5: "each agent selects a single behavior to follow for an entire trial, at which
point it receives a reward"). The rewards are 0 until the trial ends and then the terminal reward
in milliseconds (8.5.1): R_local = -(own crossing time), R_global = -(team time). A robot that
has not crossed at the cap gets -(cap).

Reads the task's behaviours by name only (`learners` does not import `sim`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from analysis.taxonomy import REWARDS

HAND_CODED = ("diamond", "line", "column", "no_formation")

REWARD_PARAMS = ()
"""No task parameter is read by the rewards alone."""

OPPONENT_PARAMS = ()
"""No opponent."""

LEARNING_ACTIONS = ("diamond", "line", "column", "no_formation")
"""A learner picks among the four assemblages of Table A.3 (8.5)."""

N_LEARNING_STATES = 1
"""One state: "the problem can be viewed as a sequential task with one step" (8.5)."""


class FormationTeam:
    """A fixed homogeneous team: every robot in formation `name`. roles (N,): all 0."""

    def __init__(self, name: str, n_robots: int, behaviour_names: tuple[str, ...]) -> None:
        if name not in HAND_CODED:
            raise ValueError(f"unknown fixed movement team {name!r}")
        self.name = name
        self.behaviour = behaviour_names.index(name)
        self.roles = np.zeros(n_robots, dtype=np.int64)

    def initial(self, n_worlds: int) -> np.ndarray:
        """(B, N): every robot's formation."""
        return np.full((n_worlds, len(self.roles)), self.behaviour, dtype=np.int64)

    def act(self, cur: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The formation never changes within a trial."""
        return cur


def make_team(name: str, team_size: int, p: Any, behaviours: tuple[str, ...],
              features: tuple[str, ...]) -> FormationTeam:
    """The fixed homogeneous team `name` (the task surface, `pipeline.tasks`)."""
    return FormationTeam(name, team_size, behaviours)


def world_options(p: Any, team_size: int, team: FormationTeam | None) -> dict[str, Any]:
    """The worlds need nothing of the team."""
    return {}


def opponent(p: Any, team_size: int, behaviours: tuple[str, ...],
             features: tuple[str, ...]) -> None:
    """Movement has no opposing team."""
    return None


def learning_state(state: np.ndarray) -> np.ndarray:
    """The learner's state: always 0, (B, N)."""
    return np.zeros(np.shape(state), dtype=np.int64)


def reward_local(ev, team_size: int = 0, p: Any = None) -> np.ndarray:
    """R_local = -t (eq. 8.2), t the robot's own crossing time in ms, at the cycle its world's
    trial ends; 0 before."""
    return np.where(ev.ended[:, None], -ev.own_ms, 0.0)


def reward_global(ev, team_size: int = 0, p: Any = None) -> np.ndarray:
    """R_global = -t_team (eq. 8.3) in ms to every robot at the cycle the trial ends; 0 before."""
    team = np.where(ev.ended, -ev.team_ms, 0.0)
    return np.repeat(team[:, None], ev.own_ms.shape[1], axis=1)


RewardFn = Callable[..., np.ndarray]

REWARD_FUNCTIONS: dict[str, RewardFn] = {"local": reward_local, "global": reward_global}
"""Reward name -> function (events, team_size, params) giving (B, N) rewards."""

REWARD_CLASSIFICATION = {name: REWARDS[("movement", name)] for name in REWARD_FUNCTIONS}
"""Table 4.2 classification of each reward function (8.5.1, Table 9.1)."""


def policy_name(policy) -> str:
    """A learned policy by name: the formation its one state chooses (8.5, 8.6: the team's
    composition is the formations its robots settle on)."""
    return LEARNING_ACTIONS[int(np.asarray(policy).reshape(-1)[0])]
