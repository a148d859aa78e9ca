"""Soccer teams and reward functions (thesis 7.2, 7.3, 7.6; docs/model.md section 4).

Hand-coded teams are lookup tables from perceptual features to assemblages (7.2: "the strategies
may be equivalently viewed as lookup tables", Table 7.1), one per role, vectorised over (B, N).
Reads the task's behaviours and features by name only (`learners` does not import `sim`).

Team robot i is SoccerBots player i: player 0 starts in front of its own goal (kick-off
position (1.2, 0) mirrored), players 2-4 near the half-way line, player 3 on the centre spot
when its team kicks off. Roles follow those positions.

- control (Table 7.1): player 0 the goalie (gbb when not behind the ball, mtbf behind it), the
  others forwards (gbb / mtb): 3 forwards + 1 goalie for 4 robots, 4 + 1 for 5.
- brispec (7.6, Brian McNamara): "one player always remains at the back of the field; it aligns
  itself between the ball and the goal" (player 0, guard_goal always); "three players play
  mid-field positions; they stay behind the ball and attempt to spread out from one another"
  (players 1, 2, 4: gbb when not behind the ball; behind it, mtb if no teammate is nearer the
  ball, else support); "the remaining agent stays in front of the ball, in expectation of a pass"
  (player 3: wait_ahead while in front of the ball, mtb once behind it, i.e. once the ball has
  come past it towards the goal it attacks). The mtb of the nearest mid-fielder is our choice:
  a team that never goes to the ball cannot score, and the description says nothing of who
  plays it.
- dteam (7.6, David H. Johnson, "four specialized roles"): player 0 the goalie and players 2, 4
  forwards (the control team's tables: "the remaining three players serve as a goalie and two
  forwards"); player 1 the blocker ("always moves to block the opponent's goalie": block_goalie
  always); player 3 the centre waiter ("always waits near the center of the field for the ball
  to appear": wait_at_centre, switching to mtb while the ball is within centre_radius of the
  centre and the waiter is behind it; it "does not contribute to play until the ball is
  re-located").
- kechze (7.6, Lyons, Jurney, Hunter): "similar to DTeam in that it exploits the ball
  re-positioning rule", with the refinement that "the agent assigned to wait in the middle of the
  field for the ball does not do so until a certain time elapses": player 0 the goalie, players
  1, 2, 4 forwards, player 3 a forward until the shot clock has run waiter_delay_s
  (shot_clock_late), then the centre waiter. No blocker: the description names only the waiter
  as shared with DTeam.
- all_forward: every player a control-team forward (gbb / mtb), SoccerBots' SchemaDemo with its
  goalie made a forward (the oracle's all-forward row, teambots/reference/summary.txt).
With fewer than 5 robots the roles are those of the first n players.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from analysis.taxonomy import REWARDS
from learners import fsa

HAND_CODED = ("control", "brispec", "dteam", "kechze", "all_forward")

TASK_FEATURES = ("behind_ball", "closest_to_ball", "ball_near_centre", "shot_clock_late")
"""The soccer task's features (sim.tasks.soccer.FEATURES, first = most significant bit), which
`learning_state` reads without importing the task; a test checks the two agree."""

LEARNING_ACTIONS = ("move_to_ball", "get_behind_ball", "move_to_backfield")
"""The learning team's assemblages (7.3): the control team's three, in Table A.2's order."""

N_LEARNING_STATES = 2
"""A learner perceives behind_ball only: 2 states x 3 actions (7.3)."""


def features(state: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Unpack packed states (B, N) into named boolean arrays (first name = highest bit)."""
    top = len(names) - 1
    return {name: ((state >> (top - i)) & 1).astype(bool) for i, name in enumerate(names)}


def learning_state(state: np.ndarray, feature_names: tuple[str, ...] = TASK_FEATURES) -> np.ndarray:
    """The learners' perceptual state (B, N) in {0, 1}: behind_ball only (7.3, Table 7.2)."""
    bit = len(feature_names) - 1 - feature_names.index("behind_ball")
    return (np.asarray(state) >> bit) & 1


# role labels (caste labels per team)
_ROLES = {
    "control": ("goalie", "forward", "forward", "forward", "forward"),
    "brispec": ("back", "mid", "mid", "front", "mid"),
    "dteam": ("goalie", "blocker", "forward", "waiter", "forward"),
    "kechze": ("goalie", "forward", "forward", "delayed_waiter", "forward"),
    "all_forward": ("forward",) * 5,
}
_CASTES = {
    "control": ("forward", "goalie"),
    "brispec": ("back", "mid", "front"),
    "dteam": ("goalie", "blocker", "forward", "waiter"),
    "kechze": ("goalie", "forward", "delayed_waiter"),
    "all_forward": ("forward",),
}


class SoccerTeam:
    """A fixed soccer team: per-robot roles and their lookup tables, vectorised over (B, N).

    roles: (N,) caste label per robot (index into `castes`; control: forwards 0, goalie 1).
    role_names: (N,) the role of each robot.
    """

    def __init__(
        self,
        name: str,
        n_robots: int,
        behaviour_names: tuple[str, ...],
        feature_names: tuple[str, ...],
    ) -> None:
        if name not in HAND_CODED:
            raise ValueError(f"unknown hand-coded soccer team {name!r}")
        if not 1 <= n_robots <= 5:
            raise ValueError(f"soccer teams have 1 to 5 players, got {n_robots}")
        self.name = name
        self.n_robots = n_robots
        self.feature_names = feature_names
        self.b = {n: i for i, n in enumerate(behaviour_names)}
        self.role_names = _ROLES[name][:n_robots]
        self.castes = _CASTES[name]
        self.roles = np.array([self.castes.index(r) for r in self.role_names], dtype=np.int64)
        self._is = {r: np.array([x == r for x in self.role_names]) for r in set(_ROLES[name])}
        self._table = fsa.transition_table(self._rules, len(behaviour_names),
                                           1 << len(feature_names), n_robots)

    def initial(self, n_worlds: int) -> np.ndarray:
        """Starting behaviours (B, N): get_behind_ball, or the role's fixed assemblage."""
        b = self.b
        start = {
            "back": b["guard_goal"] if "guard_goal" in b else b["get_behind_ball"],
            "blocker": b.get("block_goalie", b["get_behind_ball"]),
            "waiter": b.get("wait_at_centre", b["get_behind_ball"]),
        }
        row = np.array([start.get(r, b["get_behind_ball"]) for r in self.role_names])
        return np.broadcast_to(row, (n_worlds, self.n_robots)).copy()

    def act(self, cur: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Next behaviours (B, N) from the perceptual states (B, N): the rules' table
        (`learners.fsa`)."""
        return fsa.look_up(self._table, cur, state)

    def _rules(self, cur: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The team's lookup rules: next behaviours (K, N) from the states (K, N)."""
        f = features(np.asarray(state), self.feature_names)
        b = self.b
        behind = f["behind_ball"]
        forward = np.where(behind, b["move_to_ball"], b["get_behind_ball"])
        out = forward.copy()
        iz = self._is
        if "goalie" in iz:
            goalie = np.where(behind, b["move_to_backfield"], b["get_behind_ball"])
            out = np.where(iz["goalie"], goalie, out)
        if self.name == "brispec":
            mid = np.where(
                behind,
                np.where(f["closest_to_ball"], b["move_to_ball"], b["support"]),
                b["get_behind_ball"],
            )
            front = np.where(behind, b["move_to_ball"], b["wait_ahead"])
            out = np.where(iz["back"], b["guard_goal"], out)
            out = np.where(iz["mid"], mid, out)
            out = np.where(iz["front"], front, out)
        if "waiter" in iz or "delayed_waiter" in iz:
            waiter = np.where(
                f["ball_near_centre"] & behind, b["move_to_ball"], b["wait_at_centre"]
            )
            if "waiter" in iz:
                out = np.where(iz["waiter"], waiter, out)
            if "delayed_waiter" in iz:
                out = np.where(iz["delayed_waiter"] & f["shot_clock_late"], waiter, out)
        if "blocker" in iz:
            out = np.where(iz["blocker"], b["block_goalie"], out)
        return out


# --- rewards (thesis 7.3.1) -------------------------------------------------------------------


def reward_global(ev, n_team: int, params=None) -> np.ndarray:
    """R_global: +1 / -1 / 0 to every robot of the team when it scored / conceded / neither."""
    return np.repeat(np.asarray(ev.scored, dtype=np.float64)[:, None], n_team, axis=1)


def reward_local(ev, n_team: int, params=None) -> np.ndarray:
    """R_local: the +1 / -1 only to the team's robot closest to the ball at the goal."""
    scored = np.asarray(ev.scored, dtype=np.float64)
    out = np.zeros((len(scored), n_team))
    hit = np.nonzero((scored != 0) & (ev.closest >= 0))[0]
    out[hit, ev.closest[hit]] = scored[hit]
    return out


def reward_touch(ev, n_team: int, params) -> np.ndarray:
    """R_touch = R_global * gamma ** t_touch (7.3.1), t_touch in params.touch_time_unit.

    A robot that has not touched the ball this trial has t_touch = inf: gamma ** inf is 0 for
    gamma < 1 and 1 at gamma = 1, so that R_touch equals R_global at gamma = 1 exactly, as the
    thesis states. params.touch_gamma: a number, or a (B, 1) column of each world's own (the
    engine's per-world reward parameters).
    """
    scale = 1000.0 if params.touch_time_unit == "ms" else 1.0
    gamma = np.asarray(params.touch_gamma, dtype=np.float64)
    out = reward_global(ev, n_team)
    # Only the worlds where a goal fell this cycle need gamma ** t (numpy's power is slow on
    # these exponents: 4 % of a soccer cycle where every world was computed): elsewhere
    # R_global is +0.0 and so is the product, gamma ** t being finite and >= 0 for gamma in
    # [0, 1] (the parameter's bounds, SoccerParams) and t >= 0. The same elementwise power and
    # product as over the whole batch, so the same bits.
    rows = np.flatnonzero(np.asarray(ev.scored)) if ((gamma >= 0) & (gamma <= 1)).all() \
        else np.arange(len(out))
    if len(rows):
        t = np.asarray(ev.since_touch_s, dtype=np.float64)[rows, :n_team] * scale
        with np.errstate(over="ignore", under="ignore"):
            out[rows] = out[rows] * np.power(gamma[rows] if gamma.ndim else gamma, t)
    return out


RewardFn = Callable[..., np.ndarray]

REWARD_FUNCTIONS: dict[str, RewardFn] = {
    "local": reward_local,
    "global": reward_global,
    "touch": reward_touch,
}
"""Reward name -> function (events, n_team, params) giving (B, n_team) rewards."""

REWARD_CLASSIFICATION = {name: REWARDS[("soccer", name)] for name in REWARD_FUNCTIONS}
"""Table 4.2 classification of each reward function (7.3.1, Table 9.1)."""

# Neither of the next two is read by the simulated world: runs that differ in them may share a
# batch, each world with its own values (`pipeline.tasks.batch_key`), so a gamma sweep or the
# human-designed opponents play in one wide batch.
REWARD_PARAMS = ("touch_gamma",)
"""Task parameters the rewards alone read (R_touch's gamma, 7.3.1): a number, or a (B, 1)
column of each world's own where a batch's worlds differ in it."""

OPPONENT_PARAMS = ("opponent",)
"""Task parameters the opposing team alone reads (7.6)."""


# --- policy names (Table 7.2) -----------------------------------------------------------------

_SHORT = ("mtb", "gbb", "mtbf")
_NAMED = {
    (1, 0): "forward",  # Table 7.1 forward: gbb when not behind the ball, mtb behind it
    (1, 2): "goalie",  # Table 7.1 goalie: gbb / mtbf
    (1, 1): "mid-back",  # 7.4.3: "always selecting the get_behind_ball assemblage"
}


def policy_name(policy) -> str:
    """Name of a 2-state policy (action index per state: not behind ball, behind ball).

    Table 7.2's names where the thesis gives one (forward, goalie, mid-back, 7.4.3); otherwise
    "always-<a>" for a policy that ignores the feature, else "<not bb>/<bb>" in the assemblage
    abbreviations of 7.2 (e.g. "mtbf/mtb").
    """
    a0, a1 = (int(x) for x in np.asarray(policy).reshape(-1)[:2])
    if (a0, a1) in _NAMED:
        return _NAMED[(a0, a1)]
    if a0 == a1:
        return f"always-{_SHORT[a0]}"
    return f"{_SHORT[a0]}/{_SHORT[a1]}"


# --- the uniform task surface (pipeline.tasks) ------------------------------------------------

def make_team(name: str, team_size: int, p: Any, behaviours: tuple[str, ...],
              features: tuple[str, ...]) -> SoccerTeam:
    """The fixed team `name` as the experimental team (control against control is a study row)."""
    return SoccerTeam(name, team_size, behaviours, features)


def world_options(p: Any, team_size: int, team: SoccerTeam | None) -> dict[str, int]:
    """Both teams play with `team_size` robots (4 a side simplified, 5 RoboCup)."""
    return {"n_team": team_size, "n_opponent": team_size}


def opponent(p: Any, team_size: int, behaviours: tuple[str, ...],
             features: tuple[str, ...]) -> SoccerTeam:
    """The opposing team named by the task parameter `opponent` (control, brispec, dteam or
    kechze: Table 7.1 and 7.6), as many robots as the experimental team."""
    return SoccerTeam(p.opponent, team_size, behaviours, features)
