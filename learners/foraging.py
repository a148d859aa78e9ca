"""Foraging teams and reward functions (thesis 6.2.3, 6.4; docs/model.md section 3).

Hand-coded teams are FSAs over the perceptual features of Table 6.2 (perceptual sequencing),
vectorised over (B, N): each robot has a role, each role a transition function from
(current behaviour, features) to the next behaviour, applied once per control cycle.

Reads the task's features and events by name only (`learners` does not import `sim`): the
task's behaviour and feature names are passed in, and behaviour indices follow their order.

Choice where the thesis is silent: every FSA returns to its search behaviour when the attractor
it is acquiring is no longer visible (the thesis states this transition for the colour
specialists, Fig. 6.5; without it a homogeneous or territorial robot whose target was taken by a
teammate drifts at the noise gain of 0.2 until another attractor of that colour comes into view).
Where a robot in its search behaviour sees both colours it goes for red.

Territorial team (6.2, Fig. 6.6), as the task's `territorial_scope` reads it. "percept" (6.2.3:
the sorter's approach is "similar to the approach for homogeneous foragers ... the sorting agent
utilizes a stay_near_home behavior rather than wander"; Balch's Clay capture node filters what
the roamers see): the sorter runs the homogeneous FSA searching with stay_near_home; the roamers
trigger on the outside-zone features and do not see attractors within the home zone plus
`roamer_margin` (`blind_within`), so what a roamer hands off stays for the sorter; grippers
unscoped. "gripper": the sorter triggers on an attractor visible inside the zone (a colour
visible and none of it outside) and the task lets it steer to and capture only attractors inside
the zone (`inside_only`), the roamers only outside (`outside_only`). Alone the sorter "starves"
(6.3.2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from analysis.taxonomy import REWARDS
from learners import fsa


def features(state: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Unpack packed perceptual states (B, N) into named boolean arrays (B, N).

    names: the task's features, first = most significant bit (Table 6.2 order for foraging).
    """
    top = len(names) - 1
    return {name: ((state >> (top - i)) & 1).astype(bool) for i, name in enumerate(names)}


@dataclass(frozen=True)
class Behaviours:
    """Behaviour indices of the foraging task (its BEHAVIOURS order)."""

    wander: int
    stay_near_home: int
    acquire_red: int
    acquire_blue: int
    deliver_red: int
    deliver_blue: int

    @classmethod
    def from_names(cls, names: tuple[str, ...]) -> Behaviours:
        return cls(**{name: names.index(name) for name in cls.__dataclass_fields__})


def _forager(
    cur: np.ndarray,
    f: dict[str, np.ndarray],
    b: Behaviours,
    search: int,
    see_red: np.ndarray,
    see_blue: np.ndarray,
    drop_red: np.ndarray,
    drop_blue: np.ndarray,
    red: bool = True,
    blue: bool = True,
) -> np.ndarray:
    """Generic foraging FSA (Figs. 6.3, 6.5, 6.6): search -> acquire -> deliver -> search.

    search: the search behaviour; see_*: the trigger to acquire; drop_*: where to open the
    gripper while delivering; red / blue: which colours this robot collects.
    """
    nxt = cur.copy()
    searching = cur == search
    if red:
        nxt = np.where(searching & see_red, b.acquire_red, nxt)
    if blue:
        nxt = np.where(searching & see_blue & ~(see_red & red), b.acquire_blue, nxt)
    for acquire, deliver, see, held, drop in (
        (b.acquire_red, b.deliver_red, see_red, f["red_in_gripper"], drop_red),
        (b.acquire_blue, b.deliver_blue, see_blue, f["blue_in_gripper"], drop_blue),
    ):
        acq = cur == acquire
        nxt = np.where(acq & held, deliver, np.where(acq & ~see, search, nxt))
        dlv = cur == deliver
        nxt = np.where(dlv & (drop | ~held), search, nxt)
    return nxt


class HandCodedTeam:
    """A hand-coded foraging team: roles (N,) and their FSAs, vectorised over (B, N).

    roles: caste label per robot (the team's social entropy comes from these, thesis 6.3.2).
    scope: where a territorial team's zone scope sits (the task's `territorial_scope`):
    "percept" or "gripper". outside_only, inside_only: (N,) bool, the robots the task must let
    steer to and capture only attractors outside / inside the home zone (the "gripper" reading's
    roamers / sorter; `ForagingWorlds(..., outside_only=..., inside_only=...)`); roamers: (N,)
    bool, the territorial roamers.
    """

    def __init__(
        self,
        name: str,
        n_robots: int,
        behaviour_names: tuple[str, ...],
        feature_names: tuple[str, ...],
        scope: str = "percept",
    ) -> None:
        self.name = name
        self.scope = scope
        self.b = Behaviours.from_names(behaviour_names)
        self.feature_names = feature_names
        n = n_robots
        if name == "homogeneous":
            self.roles = np.zeros(n, dtype=np.int64)
        elif name == "territorial":
            self.roles = np.where(np.arange(n) == 0, 0, 1)
        elif name == "colour":
            self.roles = np.where(np.arange(n) < (n + 1) // 2, 0, 1)
        else:
            raise ValueError(f"unknown hand-coded foraging team {name!r}")
        territorial = name == "territorial"
        self.roamers = territorial & (self.roles == 1)
        scoped = territorial and scope == "gripper"
        self.outside_only = scoped & (self.roles == 1)
        self.inside_only = scoped & (self.roles == 0)
        self._table = fsa.transition_table(self._rules, len(behaviour_names),
                                           1 << len(feature_names), n)

    @property
    def table(self) -> np.ndarray:
        """(A, S, N) the team's next behaviour of robot n from behaviour a in state s
        (`learners.fsa.transition_table`; compiled trials look it up)."""
        return self._table

    def initial(self, n_worlds: int) -> np.ndarray:
        """Starting behaviours (B, N): every robot searches (the sorter near home)."""
        b = self.b
        start = np.full(self.roles.shape, b.wander)
        if self.name == "territorial":
            start = np.where(self.roles == 0, b.stay_near_home, b.wander)
        return np.broadcast_to(start, (n_worlds, len(self.roles))).copy()

    def act(self, cur: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Next behaviours (B, N) from the current ones and the perceptual states (B, N): the
        rules' table (`learners.fsa`)."""
        return fsa.look_up(self._table, cur, state)

    def _rules(self, cur: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The team's FSAs: next behaviours (K, N) from the current ones and the states."""
        f = features(state, self.feature_names)
        b = self.b
        rv, bv = f["red_visible"], f["blue_visible"]
        at_red, at_blue = f["close_to_red_bin"], f["close_to_blue_bin"]
        if self.name == "homogeneous":
            return _forager(cur, f, b, b.wander, rv, bv, at_red, at_blue)
        if self.name == "colour":
            reds = _forager(cur, f, b, b.wander, rv, bv, at_red, at_blue, blue=False)
            blues = _forager(cur, f, b, b.wander, rv, bv, at_red, at_blue, red=False)
            return np.where(self.roles == 0, reds, blues)
        if self.scope == "percept":
            sorter = _forager(cur, f, b, b.stay_near_home, rv, bv, at_red, at_blue)
        else:
            red_inside = rv & ~f["red_visible_outside_homezone"]
            blue_inside = bv & ~f["blue_visible_outside_homezone"]
            sorter = _forager(cur, f, b, b.stay_near_home, red_inside, blue_inside, at_red,
                              at_blue)
        zone = f["close_to_homezone"]
        roamer = _forager(
            cur,
            f,
            b,
            b.wander,
            f["red_visible_outside_homezone"],
            f["blue_visible_outside_homezone"],
            zone,
            zone,
        )
        return np.where(self.roles == 0, sorter, roamer)


HAND_CODED = ("homogeneous", "territorial", "colour")

REWARD_PARAMS = ()
"""No task parameter is read by the rewards alone."""

OPPONENT_PARAMS = ()
"""No opponent."""

policy_name = None
"""A learned foraging policy (512 states) has no name."""

N_LEARNING_STATES = 512
"""A foraging learner perceives the whole 9-bit state of Table 6.2."""

LEARNING_ACTIONS = ("wander", "stay_near_home", "acquire_red", "acquire_blue", "deliver_red",
                    "deliver_blue")
"""A foraging learner picks among all six behaviours (thesis 6.4)."""


def make_team(name: str, team_size: int, p: Any, behaviours: tuple[str, ...],
              features: tuple[str, ...]) -> HandCodedTeam:
    """The hand-coded team `name` of `team_size` robots (the task surface, `pipeline.tasks`);
    p: the task's parameters (None: the default territorial scope, "percept")."""
    return HandCodedTeam(name, team_size, behaviours, features,
                         getattr(p, "territorial_scope", "percept"))


def world_options(p: Any, team_size: int, team: HandCodedTeam | None) -> dict[str, Any]:
    """What the worlds need to know of the team: the territorial scopes (thesis 6.2.2, 6.2.3):
    the "gripper" reading's steering and capture scopes, the "percept" reading's roamers blind
    within the home zone plus roamer_margin of the homebase."""
    if team is None:
        return {}
    blind = np.where(team.roamers & (team.scope == "percept"),
                     p.home_zone_radius + p.roamer_margin, -1.0)
    return {"outside_only": team.outside_only, "inside_only": team.inside_only,
            "blind_within": blind}


def opponent(p: Any, team_size: int, behaviours: tuple[str, ...],
             features: tuple[str, ...]) -> None:
    """Foraging has no opposing team."""
    return None


def learning_state(state: np.ndarray) -> np.ndarray:
    """The learner's state: the perceptual state itself, (B, N)."""
    return state


REWARD_KINDS = ("local", "global", "shaped")
"""The foraging rewards, in the order of their codes in `reward_kernel`."""


@njit(cache=True)
def reward_kernel(kinds, delivered, picked, dropped, progress, out) -> None:
    """Each world b's rewards of kind REWARD_KINDS[kinds[b]] into out[b] (B, N), from the
    cycle's events (B, N): delivered, picked, dropped (bool), progress (int8, +1 / -1 / 0). Every
    column is rewarded, a team's own robots and the columns past them alike.

    R_local (thesis 6.4): +1 to the robot that delivered, else -1. R_global: +1 to every robot
    when any robot of its team delivered, else -1. R_shaped = R_event + R_progress (R_intruder
    not used, docs/model.md section 3): R_event +1 delivered, +1 picked up, -3 dropped outside its
    bin, else -1; R_progress +0.5 / -0.5 when holding an attractor and moving towards / away
    from its bin. (One kernel for the engine's compiled trials and the functions below.)"""
    B, N = delivered.shape
    for b in range(B):
        kind = kinds[b]
        if kind == 1:
            team = -1.0
            for n in range(N):
                if delivered[b, n]:
                    team = 1.0
            for n in range(N):
                out[b, n] = team
        else:
            for n in range(N):
                if kind == 0:
                    out[b, n] = 1.0 if delivered[b, n] else -1.0
                else:
                    event = 1.0 if delivered[b, n] or picked[b, n] else (
                        -3.0 if dropped[b, n] else -1.0)
                    out[b, n] = event + 0.5 * progress[b, n]


def _rewards(kind: str, ev) -> np.ndarray:
    """Every world's rewards of one kind (B, N) from the task's events (`reward_kernel`)."""
    out = np.empty(ev.delivered.shape)
    kinds = np.full(len(out), REWARD_KINDS.index(kind), dtype=np.int64)
    reward_kernel(kinds, ev.delivered, ev.picked, ev.dropped, ev.progress, out)
    return out


def reward_local(ev, team_size: int = 0, p: Any = None) -> np.ndarray:
    """R_local (thesis 6.4): +1 to the robot that delivered, else -1. ev: the task's events."""
    return _rewards("local", ev)


def reward_global(ev, team_size: int = 0, p: Any = None) -> np.ndarray:
    """R_global (thesis 6.4): +1 to every robot when any robot of its team delivered, else -1."""
    return _rewards("global", ev)


def reward_shaped(ev, team_size: int = 0, p: Any = None) -> np.ndarray:
    """R_shaped = R_event + R_progress (thesis 6.4; R_intruder not used, docs/model.md section 3).

    R_event: +1 delivered, +1 picked up, -3 dropped outside its bin, else -1;
    R_progress: +0.5 / -0.5 when holding an attractor and moving towards / away from its bin.
    """
    return _rewards("shaped", ev)


RewardFn = Callable[..., np.ndarray]

REWARD_FUNCTIONS: dict[str, RewardFn] = {
    "local": reward_local,
    "global": reward_global,
    "shaped": reward_shaped,
}
"""Reward name -> function of the task's StepEvents giving (B, N) rewards."""

REWARD_CLASSIFICATION = {name: REWARDS[("foraging", name)] for name in REWARD_FUNCTIONS}
"""Table 4.2 classification of each reward function (chapter 9, Table 9.1)."""
