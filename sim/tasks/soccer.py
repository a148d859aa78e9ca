"""Robot soccer (thesis chapter 7, Table A.2; docs/model.md section 4).

Two teams on a SoccerBots field try to bump or kick the ball into the other's goal. Performance
is goals for minus goals against (eq. 7.1). Two domains (7.1): *simplified* (4 a side, the goal
spans the whole end wall, continuous play, a game ends at the 10th goal) and *RoboCup* (5 a side,
0.5 m goals, kick-off positions after every goal, trials of 2 simulated minutes).

Coordinates are SoccerBots': centre (0, 0), x in [-1.37, 1.37], y in [-0.7625, 0.7625]. Robots
[0, n_team) are the experimental team, WEST: it defends x = -1.37 and attacks +x. Robots
[n_team, n_team + n_opponent) are the opponent, EAST, its mirror image. Team robot i is SoccerBots
player i and takes that player's kick-off position.

Physics (pymunk, one Space per world, bodies moved through pymunk.batch):
- Robots are dynamic discs of infinite moment, each dragged by a kinematic control body through a
  PivotJoint with max_bias 0 and the same bounded max_force (`drive_force`) for every robot, as in
  sim.physics, and held by a weaker friction joint to the floor (`ground_friction`): a robot that
  drives into another meets that robot's own bounded drive holding its commanded motion plus the
  floor's friction, so the push stalls ("one player cannot push another", 7.6).
- Steering (7.1, "set heading", "set drive speed"; SoccerBots SocSmallSim): the heading turns
  towards the direction of the assemblage's output by at most turn_rate * dt per cycle and the
  robot drives along its heading at |output| (clipped to top_speed).
- The ball is a dynamic disc (mass `ball_mass`, tiny, so it cannot shove a robot) whose velocity
  function (compiled, `sim.chipmunk`) applies the constant deceleration (7.1: "rolling friction
  is modeled with constant deceleration") and the top speed. Walls are thick static segments
  with elasticity 1, so the ball bounces elastically; robots have elasticity 0.
- Bump (a compiled robot-ball pre-solve, `_bump_pre_solve`, every physics substep), by
  `push_rule`: when the ball approaches the robot (relative normal velocity < 0), a robot
  advancing on it sets its velocity to the robot's own speed along the robot-to-ball line
  (SocSmallSim's push), turned by the noise; against any other robot the ball bounces, reflected
  about the contact normal at its own speed (GolfBallSim's obstacle bounce). Robots meet the
  ball at its centre (`ball_contact`, GolfBallSim's getClosestPoint), walls at its surface.
  pymunk's contact then keeps it out of the robot (a robot driving on keeps dribbling it).
- Noise (GolfBallNoiseSim, `deflection_sides`): every push and kick turns the ball by a uniform
  angle in [0, 0.1 rad), counter-clockwise.
- Kick (7.1 "kick", SocSmallSim.canKick/kick): every robot (`kick_rule`; SchemaDemo kicks
  whenever it can) kicks when the ball's centre is within kick_reach (0.02 m) of its kick spot,
  one robot radius ahead along its heading, at kick_speed along the heading, turned by the
  noise. Checked once per control cycle after steering and before physics; of several robots
  in reach the one whose kick spot is nearest the ball kicks (ties: lowest index).
- Moves (`move_rule`, SocSmallSim): a robot whose step would overlap another robot does not
  move on that step, and a step past a wall loses that axis (`_block_kernel`); the robots
  then make their steps exactly (drive joints without a force bound).
- Goal: the ball touching the end wall where the goal is (RoboCup: |y| < goal_width / 2;
  simplified: the whole end wall). The side that concedes is the side whose goal it is; an own
  goal is one where the last robot to touch the ball (bump or kick) defends that goal. After a
  goal the ball returns to the centre at rest; RoboCup: players go to their kick-off positions,
  the side conceded against kicking off (SoccerBots), headings towards the attacked goal;
  simplified: players stay (continuous play).
- Shot clock (7.6 "deadlock prevention scheme", GolfBallSim TIMEOUT): shot_clock_s without a goal
  returns the ball to the centre at rest, players stay, in both domains.
- Stall reset (GolfBallSim "check for no movement"): a running sum of the ball's movement per
  cycle, decayed by stall_decay per 50 ms cycle, below stall_threshold returns the ball to the
  centre and restarts the shot clock, as GolfBallSim does. A stall with the ball already on the
  centre spot (within one ball radius) changes nothing and is not counted (GolfBallSim fires it
  every step while the ball lies untouched at the centre, which also keeps restarting its clock;
  so does this rule).

Finished worlds (simplified: total goals >= goals_to_end or step_cap; RoboCup: max_steps) are not
stepped: no physics, no events.

Choices where the thesis and docs/model.md are silent are written beside each parameter. Every
random draw (the bump and kick deflections) comes from the world's Generator, consumed in the same
order whatever the batch, so a world's results do not depend on B.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
import pymunk
from numba import cfunc, njit

from analysis.taxonomy import TASKS
from sim import chipmunk, schemas
from sim.params import bound_problems, choice_problems
from sim.physics import SpaceIO

NAME = "soccer"

BEHAVIOURS = (
    "move_to_ball",
    "get_behind_ball",
    "move_to_backfield",
    "guard_goal",
    "support",
    "wait_ahead",
    "block_goalie",
    "wait_at_centre",
)
"""Table A.2's mtb, gbb, mtbf, then the assemblages of the human-designed opponents (7.6):

- guard_goal (BriSpec's back player: "always remains at the back of the field; it aligns itself
  between the ball and the goal"): move_to_guard_point, a point on the line from the defended
  goal's centre to the ball, guard_distance from the goal (half way when the ball is nearer),
  gain 1.0, C = D = 0; avoid_teammates as in Table A.2. Kicks (it clears the ball).
- support (BriSpec's three mid-fielders: "they stay behind the ball and attempt to spread out from
  one another"): move_to_support_point, support_distance behind the ball along the long axis,
  gain 1.0, C = D = 0; swirl_ball 1.2 (as gbb, so it does not bump the ball backwards);
  avoid_teammates at support_avoid_gain (spreading out). Does not kick.
- wait_ahead (BriSpec's remaining player: "stays in front of the ball, in expectation of a pass"):
  move_to_ahead_point, ahead_distance in front of the ball along the long axis, gain 1.0,
  C = D = 0; avoid_teammates as Table A.2. Does not kick.
- block_goalie (DTeam: "one player always moves to block the opponent's goalie"):
  move_to_block_point, next to the opponent nearest the goal this robot attacks, on its side
  facing the ball (2 robot radii + block_gap from its centre), gain 1.0, C = D = 0. Does not kick.
- wait_at_centre (DTeam's and Kechze's centre waiter: "waits near the center of the field for the
  ball to appear"): move_to_centre_spot, centre_wait_offset behind the centre spot on the side the
  robot defends (a ball put back on the centre lands just ahead of it), gain 1.0, C = 0.05 m,
  D = 0 (it settles on the spot). Does not kick; the team's selector switches it to mtb when the
  ball is near the centre.
"""
MTB, GBB, MTBF, GUARD, SUPPORT, AHEAD, BLOCK, WAIT = range(len(BEHAVIOURS))
KICKS = np.array([True, False, True, True, False, False, False, False])
"""Per behaviour: does a robot in it kick? mtb and mtbf do, gbb never (docs/model.md section 4: it
dodges)."""

SCHEMAS = (
    "move_to_kickspot",
    "avoid_teammates",
    "move_to_halfway_point",
    "swirl_ball",
    "move_to_defended_goal",
    "move_to_guard_point",
    "move_to_support_point",
    "move_to_ahead_point",
    "move_to_block_point",
    "move_to_centre_spot",
)
(
    S_KICKSPOT,
    S_AVOID,
    S_HALFWAY,
    S_SWIRL,
    S_DEFENDED,
    S_GUARD,
    S_SUPPORT,
    S_AHEAD,
    S_BLOCK,
    S_CENTRE,
) = range(len(SCHEMAS))

FEATURES = ("behind_ball", "closest_to_ball", "ball_near_centre", "shot_clock_late")
"""Perceptual features, first = most significant bit.

- behind_ball (7.2, docs/model.md section 4): the robot is farther than the ball from the goal
  it attacks, along the field's long axis (the only feature of the control and learning teams);
- closest_to_ball: no teammate is nearer the ball (ties: lowest index), for BriSpec's
  mid-fielders;
- ball_near_centre: the ball is within centre_radius of the centre spot, for the centre waiters;
- shot_clock_late: waiter_delay_s or more have passed since the shot clock last restarted, for
  Kechze's delayed waiter ("does not do so until a certain time elapses", 7.6).
"""
N_STATES = 1 << len(FEATURES)
FEATURE_BIT = {name: len(FEATURES) - 1 - i for i, name in enumerate(FEATURES)}
_BEHIND, _CLOSEST, _NEAR, _LATE = (1 << FEATURE_BIT[name] for name in FEATURES)

DOMAINS = ("simplified", "robocup")
OPPONENTS = ("control", "brispec", "dteam", "kechze", "all_forward")
TIME_UNITS = ("ms", "s")
PUSH_RULES = ("soccerbots", "robot_speed", "faster")
KICK_RULES = ("can_kick", "assemblage")
DEFLECTION_SIDES = ("counter_clockwise", "both")
BALL_CONTACTS = ("centre", "surface")
MOVE_RULES = ("blocked", "forces")

KICK_OFF = np.array([[1.2, 0.0], [0.5, 0.0], [0.15, 0.5], [0.15, 0.0], [0.15, -0.5]])
"""East team's kick-off positions of players 0-4 when kicking off (docs/model.md section 4,
SocSmallSim)."""
RECEIVE = np.array([[1.2, 0.0], [0.5, 0.25], [0.15, 0.5], [0.5, -0.25], [0.15, -0.5]])
"""East team's positions of players 0-4 when receiving; the west team mirrors x."""

# pymunk collision types: the ball has a shape for the robots (_BALL) and one for the walls
_ROBOT, _BALL, _GOAL_WEST, _GOAL_EAST, _BALL_WALLS = 1, 2, 3, 4, 5
_CAT_ROBOT, _CAT_BALL, _CAT_WALL = 1, 2, 4
"""Shape filter categories: the ball's two shapes each meet one of robots and walls."""
_WALL_THICKNESS = 0.05
"""Radius (m) of the wall segments, laid outside the field: the ball moves at most 0.5 m/s *
dt / substeps per physics step (17 mm), so it cannot tunnel through a 10 cm thick wall."""


@dataclass(frozen=True)
class SoccerParams:
    """Task parameters (docs/model.md section 4, Table A.2). Units: m, s, rad."""

    domain: str = "robocup"
    opponent: str = "control"
    field_length: float = 2.74
    field_width: float = 1.525
    goal_width: float = 0.5
    """RoboCup goal width (7.1: "Goals are 50cm wide"); the simplified goal is the whole end
    wall whatever this says."""
    robot_radius: float = 0.06
    top_speed: float = 0.3
    turn_rate: float = 2 * np.pi
    ball_radius: float = 0.02
    ball_top_speed: float = 0.5
    ball_deceleration: float = 0.1
    kick_speed: float = 0.5
    kick_reach: float = 0.02
    """canKick's reach: the ball's centre within this of the kick spot, one robot radius ahead
    along the heading (SocSmallSim.canKick 771-776, KICKER_SPOT_RADIUS 0.02 m, SocSmall 74);
    0.04 was an earlier reading."""
    kick_rule: str = "can_kick"
    """Who kicks: "can_kick" every robot whenever canKick holds, whatever its assemblage (each
    SoccerBots team, SchemaDemo 220-225: `if (kick_result) kick()` with PF_CAN_KICK), or
    "assemblage" only robots in a kicking behaviour (KICKS; an earlier reading)."""
    deflection_deg: float = float(np.degrees(0.1))
    """Largest turn of the ball on a push or kick: 0.1 rad (GolfBallNoiseSim NOISE_MAG 0.1, of
    the distributed robocupng.dsc); thesis 7.1 says a random +-10 deg (10 with "both")."""
    deflection_sides: str = "counter_clockwise"
    """"counter_clockwise": a uniform turn in [0, deflection) (GolfBallNoiseSim 42,
    `velocity.t + rando.nextDouble() * NOISE_MAG`); "both": uniform in +-deflection (7.1)."""
    push_rule: str = "soccerbots"
    """A robot-ball contact (an approach): "soccerbots" a robot advancing on the ball sets its
    velocity to the robot's own speed away from the robot (SocSmallSim 264-277, turned by the
    noise), any other contact reflects the ball at its own speed, unturned (GolfBallSim
    145-160: the ball's step into a robot's disc bounces, before the robots step); "robot_speed"
    always the robot's speed away (a standing robot stops the ball; docs/model.md section 4's
    reading); "faster" the larger of the two speeds, reflected when the ball is the faster
    (earlier)."""
    ball_contact: str = "centre"
    """Where robots meet the ball: "centre" at the ball's centre, robot_radius from the robot's
    (GolfBallSim's getClosestPoint is its centre, AttractorSim 117-128: SocSmallSim pushes when
    it is within RADIUS, and the ball stops short of entering a robot's disc), so the kick spot
    is where the ball rests against the robot; "surface" at robot_radius + ball_radius
    (earlier). Walls always meet the ball's surface (GolfBallSim 108-132)."""
    move_rule: str = "blocked"
    """"blocked": a robot whose step would bring it within 2 robot_radius of another robot
    does not move on that step, and a step past a wall loses that axis (SocSmallSim 227-261;
    the robots step in index order, each against the others' positions so far); "forces":
    pymunk's contacts resolve it (drive_force, ground_friction; earlier)."""
    shot_clock_s: float = 60.0
    stall_reset: bool = True
    stall_decay: float = 0.9
    """Decay of the ball's running movement sum per control cycle (GolfBallSim 219: 0.9 per
    simulator step, 50 ms, as dt here)."""
    stall_threshold: float = 0.01
    goals_to_end: int = 10
    step_cap: int = 36000
    """Simplified games only: the cycle count (36,000 x 0.05 s = 30 simulated minutes) after which
    a game that has not reached goals_to_end stops and counts as capped. The thesis has no time
    limit (7.1); at the 2-6 goals per simulated minute of control-team play a 10-goal game takes
    2-5 minutes, so 30 minutes stops only deadlocked games, and the share of capped games is
    reported (`trial_metrics()["capped"])`."""
    trial_seconds: float = 120.0
    dt: float = 0.05
    """The control cycle and simulator step, 50 ms (robocupng.dsc 76, `maxtimestep 50`: the
    control systems and the physics step once per 50 ms); 0.1 was an earlier reading."""
    physics_substeps: int = 2
    """Physics steps per control cycle: at 2 a robot moves at most 0.75 cm and the ball 1.25 cm
    per physics step, under the 6 cm contact distance of robot and ball."""
    touch_gamma: float = 1.0
    touch_time_unit: str = "ms"
    """Unit of t_touch in R_touch = R_global gamma^t_touch: "ms" is the thesis's literal
    definition (7.3.1, "t_touch is time in milliseconds"), "s" the reading under which gamma in
    0.1..1.0 decays over seconds."""
    # Table A.2 schema parameters and gains
    kickspot_offset: float = 0.03
    """move_to_kickspot's point "one-half of a robot radius behind the ball" (Table A.2 text),
    behind meaning on the side away from the goal the robot attacks."""
    mtb_kickspot_gain: float = 1.0
    avoid_teammates_gain: float = 0.8
    """Table A.2: 0.8 in RoboCup soccer; the simplified domain does not use the schema (gain 0
    whatever this says)."""
    avoid_teammates_sphere: float = 1.0
    avoid_teammates_margin: float = 0.1
    halfway_gain: float = 1.0
    swirl_gain: float = 1.2
    swirl_sphere: float = 0.5
    backfield_goal_gain: float = 1.2
    backfield_goal_controlled: float = 0.3
    backfield_goal_dead: float = 0.2
    backfield_kickspot_gain: float = 1.2
    # human-designed opponents (7.6); not in the thesis: chosen as the docstrings of BEHAVIOURS say
    guard_distance: float = 0.3
    support_distance: float = 0.3
    support_avoid_gain: float = 1.5
    ahead_distance: float = 0.5
    block_gap: float = 0.01
    centre_wait_offset: float = 0.09
    """Behind the centre spot: the waiter's kick spot (0.03 m behind the centre) is then within
    kick_reach of a ball put back on the centre and its body clear of it (0.08 m contact)."""
    centre_radius: float = 0.3
    waiter_delay_s: float = 50.0
    """Kechze's waiter leaves play this long after the shot clock restarted: at 0.3 m/s it can
    reach the centre from anywhere on the field (at most ~1.6 m) in the 10 s left."""
    # physics
    robot_mass: float = 1.0
    ball_mass: float = 0.01
    drive_force: float = 10.0
    """Bound (N) of every robot's drive joint: a 1 kg robot reaches 0.3 m/s in 0.03 s, so it
    follows its command within a cycle; the same bound for all robots makes pushes stall."""
    ground_friction: float = 2.0
    """Bound (N) of a second joint tying each robot to the floor at rest (pymunk's top-down
    friction). Without it two robots meeting head-on keep the momentum their contact shares
    (equal drive bounds cancel) and drift on together; with it the pusher's drive meets the
    other's drive plus both frictions, so a push from rest stalls and one in motion stops."""
    collision_slop: float = 0.002
    solver_iterations: int = 10

    @classmethod
    def from_overrides(cls, overrides: dict) -> SoccerParams:
        """Defaults with `overrides` applied (names must be fields; checked by the study)."""
        known = {f.name for f in fields(cls)}
        unknown = set(overrides) - known
        if unknown:
            raise KeyError(f"unknown soccer parameters: {sorted(unknown)}")
        return cls(**overrides)

    @property
    def gains(self) -> np.ndarray:
        """The gains table, behaviours x SCHEMAS (`gains_table`), from the gain fields above."""
        return gains_table(self)

    @property
    def simplified(self) -> bool:
        return self.domain == "simplified"

    @property
    def half_length(self) -> float:
        return self.field_length / 2

    @property
    def half_width(self) -> float:
        return self.field_width / 2

    @property
    def goal_half_width(self) -> float:
        """Half the goal's span on the end wall: the whole wall in the simplified domain."""
        return self.half_width if self.simplified else self.goal_width / 2


Params = SoccerParams
"""The task's parameters (the uniform task surface, `pipeline.tasks`)."""


def steps_params(steps: int) -> tuple[tuple[str, float], ...]:
    """Parameter overrides for RoboCup trials of `steps` control cycles (the bench)."""
    return (("trial_seconds", steps * SoccerParams.dt),)


def robots_per_world(team_size: int) -> int:
    """Both teams play in every world, the opponent as many as the experimental team."""
    return 2 * team_size


PERFORMANCE_LAST_TRIALS = None
"""A run's performance is the mean of all its games (7.4, 7.5)."""

MIXED_TEAM_SIZES = False
"""A batch's worlds hold teams of one size."""

BATCH_WORLDS = None
"""No limit on a batch's worlds: its cycle's fixed cost is shared by every game."""


def max_steps(p: SoccerParams) -> int:
    """Control cycles of a trial: RoboCup trial_seconds / dt; simplified the step cap."""
    if p.simplified:
        return int(p.step_cap)
    return int(round(p.trial_seconds / p.dt))


SECONDS_PER_SIMPLIFIED_GOAL = 23.0
"""Measured: control against control scores about 2.6 goals per simulated minute in the
simplified domain (a 10-goal game lasts about 4,600 cycles of 50 ms). For cost estimates
only."""

SIMPLIFIED_LEARNER_GAMES = 6.0
"""Measured: simplified games of learning teams last about six times the control team's
(their goals come slowly), and a batch waits for its longest. For cost estimates only."""


def expected_steps(p: SoccerParams) -> int:
    """Control cycles a trial typically lasts (planning estimates): a RoboCup trial its full
    length, a simplified game about SECONDS_PER_SIMPLIFIED_GOAL per goal."""
    if p.simplified:
        per_goal = SECONDS_PER_SIMPLIFIED_GOAL / p.dt
        return min(int(p.step_cap), int(round(p.goals_to_end * per_goal)))
    return max_steps(p)


def cycle_cost(p: SoccerParams, learning: bool) -> tuple[float, float, float]:
    """Core-seconds per 1000 planned cycles of a batch's trial, (per batch, per world, per
    robot, both teams counted), for planning, measured on this project's 2-core machine:
    learners add to a cycle's fixed cost (their queries and updates), and simplified
    learners' games last SIMPLIFIED_LEARNER_GAMES times the planned length."""
    if not learning:
        return (0.02, 0.0, 3.0e-3)
    games = SIMPLIFIED_LEARNER_GAMES if p.simplified else 1.0
    return (0.08 * games, 0.0, 1.8e-3 * games)


def gains_table(p: SoccerParams) -> np.ndarray:
    """Table A.2 (and the opponents' assemblages) as behaviours x SCHEMAS."""
    avoid = 0.0 if p.simplified else p.avoid_teammates_gain
    g = np.zeros((len(BEHAVIOURS), len(SCHEMAS)))
    g[MTB, S_KICKSPOT] = p.mtb_kickspot_gain
    g[MTB, S_AVOID] = avoid
    g[GBB, S_HALFWAY] = p.halfway_gain
    g[GBB, S_SWIRL] = p.swirl_gain
    g[GBB, S_AVOID] = avoid
    g[MTBF, S_DEFENDED] = p.backfield_goal_gain
    g[MTBF, S_KICKSPOT] = p.backfield_kickspot_gain
    g[GUARD, S_GUARD] = 1.0
    g[GUARD, S_AVOID] = avoid
    g[SUPPORT, S_SUPPORT] = 1.0
    g[SUPPORT, S_SWIRL] = p.swirl_gain
    g[SUPPORT, S_AVOID] = p.support_avoid_gain
    g[AHEAD, S_AHEAD] = 1.0
    g[AHEAD, S_AVOID] = avoid
    g[BLOCK, S_BLOCK] = 1.0
    g[WAIT, S_CENTRE] = 1.0
    return g


_POSITIVE = (
    "field_length",
    "field_width",
    "goal_width",
    "robot_radius",
    "top_speed",
    "turn_rate",
    "ball_radius",
    "ball_top_speed",
    "ball_deceleration",
    "kick_speed",
    "kick_reach",
    "shot_clock_s",
    "stall_threshold",
    "trial_seconds",
    "dt",
    "avoid_teammates_sphere",
    "swirl_sphere",
    "robot_mass",
    "ball_mass",
    "drive_force",
    "collision_slop",
    "centre_radius",
)
_NON_NEGATIVE = (
    "ground_friction",
    "deflection_deg",
    "touch_gamma",
    "kickspot_offset",
    "mtb_kickspot_gain",
    "avoid_teammates_gain",
    "avoid_teammates_margin",
    "halfway_gain",
    "swirl_gain",
    "backfield_goal_gain",
    "backfield_goal_controlled",
    "backfield_goal_dead",
    "backfield_kickspot_gain",
    "guard_distance",
    "support_distance",
    "support_avoid_gain",
    "ahead_distance",
    "block_gap",
    "centre_wait_offset",
    "waiter_delay_s",
)
_AT_LEAST_ONE = ("goals_to_end", "step_cap", "physics_substeps", "solver_iterations")


def parameter_problems(values: dict) -> list[tuple[str, str, str]]:
    """(name, what is wrong, the fix) for each impossible soccer parameter value.

    values: every field of SoccerParams (defaults filled in).
    """
    out = choice_problems(values, {"domain": DOMAINS, "opponent": OPPONENTS,
                                   "touch_time_unit": TIME_UNITS, "push_rule": PUSH_RULES,
                                   "kick_rule": KICK_RULES,
                                   "deflection_sides": DEFLECTION_SIDES,
                                   "ball_contact": BALL_CONTACTS, "move_rule": MOVE_RULES})
    out += bound_problems(values, _POSITIVE, _NON_NEGATIVE, _AT_LEAST_ONE)
    if values["touch_gamma"] > 1:
        out.append(
            (
                "touch_gamma",
                f"must be at most 1, got {values['touch_gamma']!r}",
                "use a value in [0, 1]",
            )
        )
    if not 0 <= values["stall_decay"] < 1:
        out.append(
            (
                "stall_decay",
                f"must be in [0, 1), got {values['stall_decay']!r}",
                "use a value such as 0.9",
            )
        )
    if values["deflection_deg"] > 180:
        out.append(("deflection_deg", "is more than half a turn", "use at most 180"))
    if values["goal_width"] > values["field_width"]:
        out.append(("goal_width", "is wider than the field", "make goal_width <= field_width"))
    if values["avoid_teammates_margin"] >= values["avoid_teammates_sphere"]:
        out.append(
            (
                "avoid_teammates_margin",
                "must be smaller than avoid_teammates_sphere",
                "lower avoid_teammates_margin",
            )
        )
    if values["backfield_goal_dead"] > values["backfield_goal_controlled"]:
        out.append(
            (
                "backfield_goal_dead",
                "must not exceed backfield_goal_controlled",
                "make backfield_goal_dead <= backfield_goal_controlled",
            )
        )
    if values["ball_top_speed"] < values["kick_speed"]:
        out.append(("kick_speed", "exceeds ball_top_speed", "make kick_speed <= ball_top_speed"))
    if values["robot_radius"] * 2 > values["field_width"]:
        out.append(("robot_radius", "robots do not fit on the field", "use a smaller radius"))
    return out


def classification(p: SoccerParams):
    """The taxonomy entry (Table 4.1 tags, Table 9.2) of the domain."""
    return TASKS["soccer_simplified" if p.simplified else "soccer_robocup"]


@dataclass
class Layout:
    """One world's fixed layout: the kick-off geometry of docs/model.md section 4 (SoccerBots).

    team: (N,) 0 west (the experimental team) / 1 east; player: (N,) SoccerBots player number;
    kick_off, receive: (N, 2) each robot's position when its team kicks off / receives;
    starts: (N, 2) the positions at the start of a trial (west kicks off first).
    Soccer's layout is fixed by the rules: nothing in it is random (the world and start
    generators are accepted for the common task interface and not drawn from).
    """

    team: np.ndarray
    player: np.ndarray
    kick_off: np.ndarray
    receive: np.ndarray
    starts: np.ndarray


def make_layout(
    p: SoccerParams,
    world_rng: np.random.Generator,
    start_rng: np.random.Generator,
    n_team: int,
    n_opponent: int | None = None,
) -> Layout:
    """Kick-off positions of docs/model.md section 4 for both teams (at most 5 a side, SoccerBots'
    players); the opponent has as many players as the experimental team unless `n_opponent` says
    otherwise."""
    n_opponent = n_team if n_opponent is None else n_opponent
    if not (1 <= n_team <= 5 and 1 <= n_opponent <= 5):
        raise ValueError(f"soccer teams have 1 to 5 players, got {n_team} and {n_opponent}")
    team = np.repeat([0, 1], [n_team, n_opponent])
    player = np.concatenate((np.arange(n_team), np.arange(n_opponent)))
    mirror = np.stack((np.where(team == 0, -1.0, 1.0), np.ones(len(team))), axis=1)
    kick_off = KICK_OFF[player] * mirror
    receive = RECEIVE[player] * mirror
    starts = np.where((team == 0)[:, None], kick_off, receive)
    return Layout(team, player, kick_off, receive, starts)


def scene_dict(p: SoccerParams, layout: Layout) -> dict:
    """The replay scene: the field, the two goals as thin rectangles just outside the end walls
    (obstacles), the goal mouths and the centre spot as zones, robot and ball radii."""
    hl, hw, g = p.half_length, p.half_width, p.goal_half_width
    depth = 0.04
    goals = np.array([[-hl - depth, -g, -hl, g], [hl, -g, hl + depth, g]], dtype=np.float64)
    return {
        "arena": (p.field_length, p.field_width),
        "origin": (-hl, -hw),
        "obstacles": goals,
        "zones": [
            {"name": "west_goal", "x": -hl, "y": 0.0, "radius": g, "color": (0.2, 0.4, 1.0, 0.5)},
            {"name": "east_goal", "x": hl, "y": 0.0, "radius": g, "color": (1.0, 0.3, 0.2, 0.5)},
            {
                "name": "centre",
                "x": 0.0,
                "y": 0.0,
                "radius": p.centre_radius,
                "color": (1.0, 1.0, 1.0, 0.15),
            },
        ],
        "robot_radius": p.robot_radius,
        "object_radius": p.ball_radius,
        "object_kind_names": ["ball"],
    }


def scene(p: SoccerParams, layout: Layout) -> dict:
    """The replay scene (`scene_dict`) with each robot's team: the experimental team west, the
    opponent east."""
    return {**scene_dict(p, layout), "robot_teams": [int(t) for t in layout.team],
            "team_names": ["west", f"east ({p.opponent})"]}


@dataclass
class SoccerEvents:
    """One control cycle's events. B worlds, N robots (both teams).

    scored: (B,) int8 +1 the experimental (west) team scored, -1 it conceded, 0 neither (own
    goals included, as scoring counts them); own_goal: (B,) the goal was scored by the
    conceding side's own last touch (trial_metrics: own_goals_for are the opponent's own goals,
    counted in goals_for; own_goals_against the experimental team's, in goals_against);
    closest: (B,) the experimental-team robot closest to the
    ball at that goal (-1 when no goal); touched: (B, N) the robot bumped, kicked or was in
    contact with the ball this cycle; since_touch_s: (B, N) seconds since each robot last touched
    the ball at the end of this cycle (0 if it touched it this cycle, inf if never this trial);
    kicked: (B, N); shot_clock_reset, stall_reset: (B,) the ball was put back on the centre by
    the 60 s rule / the stall rule; bumped: (B, N) the robot bumped the ball (an approach, not a
    resting contact) this cycle: with the kicks, what `touches` counts and the `touch` events.
    """

    scored: np.ndarray
    own_goal: np.ndarray
    closest: np.ndarray
    touched: np.ndarray
    since_touch_s: np.ndarray
    kicked: np.ndarray
    shot_clock_reset: np.ndarray
    stall_reset: np.ndarray
    bumped: np.ndarray


class _Deflections:
    """Every world's stream of deflection angles (radians), drawn in blocks of BLOCK from its
    Generator and consumed in event order (kicks in `_kick_kernel`, bumps in
    `_bump_pre_solve`): the same draws whatever the batch.

    buf: (B, 2 * BLOCK) angles; world b's unread ones are buf[b, cursor:filled], its cursor in
    its callback row (`_ROW_CURSOR`), so that compiled code consumes them. `top_up`
    draws a world's next block before a cycle in which it could run out (a block is drawn
    earlier than a draw-on-demand stream would, never differently)."""

    BLOCK = 256

    def __init__(self, rngs: list[np.random.Generator], max_rad: float, rows: np.ndarray,
                 one_sided: bool = False):
        self.rngs = rngs
        self.max = max_rad
        self.low = 0.0 if one_sided else -max_rad
        self.rows = rows
        self.buf = np.zeros((len(rngs), 2 * self.BLOCK))
        self.filled = np.zeros(len(rngs), dtype=np.int64)
        for b in range(len(rngs)):
            rows[b, _ROW_DEFLECTIONS] = self.buf[b].ctypes.data

    def top_up(self, need: int) -> None:
        """At least `need` (<= BLOCK) unread angles in every world."""
        cursor = self.rows[:, _ROW_CURSOR]
        for b in np.nonzero(self.filled - cursor < need)[0]:
            left = self.buf[b, cursor[b] : self.filled[b]].copy()
            self.buf[b, : len(left)] = left
            self.buf[b, len(left) : len(left) + self.BLOCK] = self.rngs[b].uniform(
                self.low, self.max, size=self.BLOCK)
            self.filled[b] = len(left) + self.BLOCK
            cursor[b] = 0

    def restart(self, b: int, rng: np.random.Generator) -> None:
        """World b's stream starts again from `rng` (a new trial), as a fresh one would."""
        self.rngs[b] = rng
        self.buf[b] = 0.0
        self.filled[b] = 0
        self.rows[b, _ROW_CURSOR] = 0
        self.rows[b, _ROW_DEFLECTIONS] = self.buf[b].ctypes.data


_ROW_BALL, _ROW_DEFLECTIONS, _ROW_CURSOR, _ROW_LAST, _ROW_PUSH, _ROW_N, _ROW_ROBOTS = range(7)
"""A world's callback row (int64, read and written by `_bump_pre_solve`): its ball's cpBody
address, its deflection buffer's address and cursor, the last robot to touch the ball (-1: none),
the push rule (its index in PUSH_RULES), N, then N robot cpBody addresses, N touch flags and N
bump counts of the current cycle."""


@cfunc(chipmunk.PRE_SOLVE_FUNC, cache=True)
def _bump_pre_solve(arbiter, space, row):
    """Robot-ball contact (every physics step it lasts): the bump rule of docs/model.md section 4
    (module docstring), compiled, on the world's callback row (`_ROW_BALL` ...)."""
    n = row[_ROW_N]
    first, second = arbiter[chipmunk.ARBITER_BODIES], arbiter[chipmunk.ARBITER_BODIES + 1]
    robot = second if first == row[_ROW_BALL] else first
    i = 0
    while row[_ROW_ROBOTS + i] != robot:
        i += 1
    row[_ROW_ROBOTS + n + i] = 1  # touched
    rb = chipmunk.doubles_at(robot)
    bb = chipmunk.doubles_at(row[_ROW_BALL])
    P, V = chipmunk.BODY_P, chipmunk.BODY_V
    nx, ny = bb[P] - rb[P], bb[P + 1] - rb[P + 1]
    d = (nx * nx + ny * ny) ** 0.5
    if d <= 0.0:
        return
    nx, ny = nx / d, ny / d
    vbx, vby = bb[V], bb[V + 1]
    vrx, vry = rb[V], rb[V + 1]
    if (vbx - vrx) * nx + (vby - vry) * ny >= -1e-9:
        return  # not approaching: a resting contact or the ball already leaving
    sb = (vbx * vbx + vby * vby) ** 0.5
    sr = (vrx * vrx + vry * vry) ** 0.5
    rule = row[_ROW_PUSH]
    if rule == 0 and vrx * nx + vry * ny <= 0.0:  # soccerbots: not advancing, a bounce
        dot = vbx * nx + vby * ny
        bb[V] = vbx - 2 * dot * nx
        bb[V + 1] = vby - 2 * dot * ny
        row[_ROW_ROBOTS + 2 * n + i] += 1  # bumped
        row[_ROW_LAST] = i
        return
    if rule != 2:  # soccerbots (advancing), robot_speed: the robot's speed away from it
        ux, uy, s = nx, ny, sr
    elif sb >= sr:
        dot = vbx * nx + vby * ny
        if dot < 0.0:
            ux, uy = vbx - 2 * dot * nx, vby - 2 * dot * ny
        else:
            ux, uy = vbx, vby
        s = sb
        if ux * nx + uy * ny <= 0.0:
            ux, uy = nx, ny
    else:
        ux, uy, s = nx, ny, sr
    norm = (ux * ux + uy * uy) ** 0.5
    if norm <= 0.0:
        norm = 1.0
    angles = chipmunk.doubles_at(row[_ROW_DEFLECTIONS])
    a = angles[row[_ROW_CURSOR]]
    row[_ROW_CURSOR] += 1
    c, sn = math.cos(a), math.sin(a)
    k = s / norm
    bb[V] = k * (ux * c - uy * sn)
    bb[V + 1] = k * (ux * sn + uy * c)
    row[_ROW_ROBOTS + 2 * n + i] += 1  # bumped
    row[_ROW_LAST] = i


@functools.cache
def _rolling(deceleration: float, top_speed: float):
    """The ball's compiled velocity function: rolling friction as a constant deceleration
    (7.1) and the top speed (replaces Chipmunk's integration: no gravity, no damping)."""

    @cfunc(chipmunk.VELOCITY_FUNC)
    def roll(body, gx, gy, damping, dt):
        vx, vy = body[chipmunk.BODY_V], body[chipmunk.BODY_V + 1]
        s = (vx * vx + vy * vy) ** 0.5
        if s > 0.0:
            k = min(max(s - deceleration * dt, 0.0), top_speed) / s
            body[chipmunk.BODY_V] = vx * k
            body[chipmunk.BODY_V + 1] = vy * k

    return roll


class SoccerWorlds:
    """B soccer worlds in lockstep for one trial (a game), reset to their layouts.

    State (positions complex x + iy): pos (B, N), heading (B, N) radians, ball (B,),
    ball_vel (B,), goals_for / goals_against (B,), steps (B,) cycles played, done (B,).
    rngs: one Generator per world for this trial's deflections.
    """

    n_objects = 1

    def __init__(
        self,
        p: SoccerParams,
        layouts: list[Layout],
        rngs: list[np.random.Generator],
        n_team: int,
        n_opponent: int,
    ):
        self.p = p
        self.B = B = len(layouts)
        self.n_team, self.n_opponent = n_team, n_opponent
        self.n_robots = N = n_team + n_opponent
        lay = layouts[0]
        if len(lay.team) != N:
            raise ValueError("layouts do not match the team sizes")
        self.team = np.asarray(lay.team)
        self._att = np.where(self.team == 0, 1.0, -1.0)  # +1 attacks +x (west)
        self._kick_off = np.stack([lyt.kick_off[:, 0] + 1j * lyt.kick_off[:, 1] for lyt in layouts])
        self._receive = np.stack([lyt.receive[:, 0] + 1j * lyt.receive[:, 1] for lyt in layouts])
        starts = np.stack([lyt.starts for lyt in layouts])
        self._gains = gains_table(p)
        self._geometry = _Geometry.of(p)
        self._command = np.zeros((B, N), dtype=np.complex128)  # kernel outputs, per cycle
        self._drive = np.zeros((B, N), dtype=np.complex128)
        self._gap = np.zeros((B, N))
        self._can = np.zeros((B, N), dtype=bool)
        self._max_steps = max_steps(p)

        # callback rows (_ROW_BALL ...), written by world b's compiled bump pre-solve, and the
        # goal flag its (rare) goal callbacks set
        self._cb_rows = np.zeros((B, _ROW_ROBOTS + 3 * N), dtype=np.int64)
        self._cb_rows[:, _ROW_N] = N
        self._cb_touch = self._cb_rows[:, _ROW_ROBOTS + N : _ROW_ROBOTS + 2 * N]
        self._cb_bumps = self._cb_rows[:, _ROW_ROBOTS + 2 * N :]
        self._cb_goal = np.zeros(B, dtype=np.int8)  # +1 ball at the east goal, -1 west
        self.last_toucher = self._cb_rows[:, _ROW_LAST]
        self.last_toucher[:] = -1
        self._cb_rows[:, _ROW_PUSH] = PUSH_RULES.index(p.push_rule)
        self._defl = _Deflections(rngs, np.deg2rad(p.deflection_deg), self._cb_rows,
                                  p.deflection_sides == "counter_clockwise")
        self._kicks = KICKS if p.kick_rule == "assemblage" else np.ones_like(KICKS)
        self._most_draws = 1 + N * p.physics_substeps  # a kick, then a bump per robot per step

        self.spaces: list[pymunk.Space] = []
        self._robots: list[list[pymunk.Body]] = []
        self._balls: list[pymunk.Body] = []
        for b in range(B):
            self._build(b, starts[b])
        self.io = SpaceIO(self.spaces)
        self._rows, self._out = self.io.rows, self.io.out
        self.pos = self._rows[:, :N, 0] + 1j * self._rows[:, :N, 1]
        self.vel = np.zeros((B, N), dtype=np.complex128)
        self.ball = np.zeros(B, dtype=np.complex128)
        self.ball_vel = np.zeros(B, dtype=np.complex128)
        self.heading = np.broadcast_to(np.where(self.team == 0, 0.0, np.pi), (B, N)).copy()
        self.steps = np.zeros(B, dtype=np.int64)
        self.done = np.zeros(B, dtype=bool)
        self.goals_for = np.zeros(B, dtype=np.int64)
        self.goals_against = np.zeros(B, dtype=np.int64)
        self.own_goals_for = np.zeros(B, dtype=np.int64)
        self.own_goals_against = np.zeros(B, dtype=np.int64)
        self.shot_clock_resets = np.zeros(B, dtype=np.int64)
        self.stall_resets = np.zeros(B, dtype=np.int64)
        self.shot_clock = np.zeros(B)  # seconds since the clock last restarted
        self._stall_sum = np.zeros(B)
        self.since_touch = np.full((B, N), np.inf)
        self._touches = np.zeros((B, N), dtype=np.int64)

    # --- construction -----------------------------------------------------------------------

    def _build(self, b: int, starts: np.ndarray) -> None:
        p = self.p
        space = pymunk.Space()
        space.collision_slop = p.collision_slop
        space.iterations = p.solver_iterations
        sb = space.static_body
        hl, hw, g, t = p.half_length, p.half_width, p.goal_half_width, _WALL_THICKNESS
        xo, yo = hl + t, hw + t
        segs = [
            ((-xo, -yo), (xo, -yo), 0),
            ((-xo, yo), (xo, yo), 0),
        ]
        for sign, kind in ((-1.0, _GOAL_WEST), (1.0, _GOAL_EAST)):
            x = sign * xo
            if g < hw:
                segs.append(((x, -yo), (x, -g), 0))
                segs.append(((x, g), (x, yo), 0))
                segs.append(((x, -g), (x, g), kind))
            else:
                segs.append(((x, -yo), (x, yo), kind))
        shapes = []
        for a, c, kind in segs:
            s = pymunk.Segment(sb, a, c, t)
            s.elasticity = 1.0
            s.friction = 0.0
            s.collision_type = kind
            s.filter = pymunk.ShapeFilter(categories=_CAT_WALL)
            shapes.append(s)
        space.add(*shapes)
        robots = []
        for i, (x, y) in enumerate(starts):
            body = pymunk.Body(p.robot_mass, float("inf"))
            body.position = (float(x), float(y))
            shape = pymunk.Circle(body, p.robot_radius)
            shape.friction = 0.0
            shape.elasticity = 0.0
            shape.collision_type = _ROBOT
            shape.filter = pymunk.ShapeFilter(categories=_CAT_ROBOT)
            shape.robot_index = i
            space.add(body, shape)
            robots.append(body)
        ball = pymunk.Body(p.ball_mass, float("inf"))
        ball.position = (0.0, 0.0)
        space.add(ball)
        contact = p.ball_radius if p.ball_contact == "surface" else 0.0
        for radius, kind, meets in ((p.ball_radius, _BALL_WALLS, _CAT_WALL),
                                    (contact, _BALL, _CAT_ROBOT)):
            bshape = pymunk.Circle(ball, radius)
            bshape.friction = 0.0
            bshape.elasticity = 1.0
            bshape.collision_type = kind
            bshape.filter = pymunk.ShapeFilter(categories=_CAT_BALL, mask=meets)
            space.add(bshape)
        chipmunk.set_velocity_func(ball, _rolling(p.ball_deceleration, p.ball_top_speed))
        forces = p.move_rule == "forces"  # blocked: each robot makes its step exactly
        for body in robots:
            control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            control.position = body.position
            joint = pymunk.PivotJoint(control, body, (0.0, 0.0), (0.0, 0.0))
            joint.max_bias = 0.0
            joint.max_force = p.drive_force if forces else float("inf")
            space.add(control, joint)
            if forces and p.ground_friction > 0.0:
                floor = pymunk.PivotJoint(sb, body, (0.0, 0.0), (0.0, 0.0))
                floor.max_bias = 0.0
                floor.max_force = p.ground_friction
                space.add(floor)
        row = self._cb_rows[b]
        row[_ROW_BALL] = chipmunk.address(ball)
        row[_ROW_ROBOTS : _ROW_ROBOTS + len(robots)] = [chipmunk.address(r) for r in robots]
        chipmunk.set_pre_solve(space, _ROBOT, _BALL, _bump_pre_solve, row)
        space.on_collision(_BALL_WALLS, _GOAL_EAST, begin=self._goal, data=(b, 1))
        space.on_collision(_BALL_WALLS, _GOAL_WEST, begin=self._goal, data=(b, -1))
        if b < len(self.spaces):  # a world starting its next trial (`restart`)
            self.spaces[b], self._robots[b], self._balls[b] = space, robots, ball
        else:
            self.spaces.append(space)
            self._robots.append(robots)
            self._balls.append(ball)

    def restart(self, b: int, layout: Layout, rng: np.random.Generator) -> None:
        """World b starts a new game in `layout` with the trial's own draws (`rng`: its
        deflections), as it would in a fresh batch (the engine's slots: a simplified game that
        reached its last goal gives way to the run's next while the others play on)."""
        N = self.n_robots
        self._kick_off[b] = layout.kick_off[:, 0] + 1j * layout.kick_off[:, 1]
        self._receive[b] = layout.receive[:, 0] + 1j * layout.receive[:, 1]
        self._cb_rows[b] = 0
        self._cb_rows[b, _ROW_N] = N
        self._cb_rows[b, _ROW_PUSH] = PUSH_RULES.index(self.p.push_rule)
        self.last_toucher[b] = -1
        self._cb_goal[b] = 0
        self._defl.restart(b, rng)
        self._build(b, np.asarray(layout.starts))
        self.io.replace(b, self.spaces[b])
        self.pos[b] = self._rows[b, :N, 0] + 1j * self._rows[b, :N, 1]
        for name in ("vel", "ball", "ball_vel", "steps", "goals_for", "goals_against",
                     "own_goals_for", "own_goals_against", "shot_clock_resets", "stall_resets",
                     "shot_clock", "_stall_sum", "_touches", "_command", "_drive", "_gap"):
            getattr(self, name)[b] = 0
        self._can[b] = False
        self.done[b] = False
        self.heading[b] = np.where(self.team == 0, 0.0, np.pi)
        self.since_touch[b] = np.inf

    def _goal(self, arb: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        b, side = data
        y = arb.shapes[0].body.position.y
        if self._cb_goal[b] == 0 and abs(y) < self.p.goal_half_width:
            self._cb_goal[b] = side

    # --- pymunk I/O -------------------------------------------------------------------------

    def _place_ball(self, b: int) -> None:
        """The ball back on the centre spot at rest (goal, shot clock, stall)."""
        ball = self._balls[b]
        ball.position = (0.0, 0.0)
        ball.velocity = (0.0, 0.0)
        self._rows[b, self.n_robots] = 0.0
        self.ball[b] = 0.0
        self.ball_vel[b] = 0.0
        self.last_toucher[b] = -1

    def _kick_off_positions(self, b: int, east_kicks: bool) -> None:
        """Players to their kick-off positions; the side kicking off uses kick_off."""
        kicks = (self.team == 1) if east_kicks else (self.team == 0)
        target = np.where(kicks, self._kick_off[b], self._receive[b])
        for i, body in enumerate(self._robots[b]):
            body.position = (float(target[i].real), float(target[i].imag))
            body.velocity = (0.0, 0.0)
        self.pos[b] = target
        self.vel[b] = 0.0
        n = self.n_robots
        self._rows[b, :n, 0] = target.real
        self._rows[b, :n, 1] = target.imag
        self._rows[b, :n, 2:4] = 0.0
        self.heading[b] = np.where(self.team == 0, 0.0, np.pi)

    # --- perception -------------------------------------------------------------------------

    def observe(self) -> np.ndarray:
        """Packed perceptual states (B, N) int64, each robot relative to the goal it attacks."""
        late = self.shot_clock >= self.p.waiter_delay_s - 1e-9
        out = np.empty((self.B, self.n_robots), dtype=np.int64)
        _observe_kernel(self.pos, self.ball, self.team, self._att, self.p.centre_radius, late, out)
        return out

    # --- one control cycle ------------------------------------------------------------------

    def place(
        self,
        b: int,
        robots: np.ndarray | None = None,
        ball: complex | None = None,
        ball_velocity: complex = 0.0,
        heading: np.ndarray | None = None,
    ) -> None:
        """Put world b's robots (N,) complex, ball and headings (N,) where given (scripted
        scenes and tests; robots at rest)."""
        n = self.n_robots
        if robots is not None:
            robots = np.asarray(robots, dtype=np.complex128)
            for i, body in enumerate(self._robots[b]):
                body.position = (float(robots[i].real), float(robots[i].imag))
                body.velocity = (0.0, 0.0)
            self.pos[b] = robots
            self.vel[b] = 0.0
            self._rows[b, :n, 0] = robots.real
            self._rows[b, :n, 1] = robots.imag
            self._rows[b, :n, 2:4] = 0.0
        if ball is not None:
            body = self._balls[b]
            body.position = (float(np.real(ball)), float(np.imag(ball)))
            body.velocity = (float(np.real(ball_velocity)), float(np.imag(ball_velocity)))
            self.ball[b] = ball
            self.ball_vel[b] = ball_velocity
            self._rows[b, n] = (
                np.real(ball),
                np.imag(ball),
                np.real(ball_velocity),
                np.imag(ball_velocity),
            )
        if heading is not None:
            self.heading[b] = heading

    def step(self, behaviour: np.ndarray, command: np.ndarray | None = None) -> SoccerEvents:
        """One control cycle with the selected behaviours (B, N) (indices into BEHAVIOURS).

        command: optional (B, N) complex velocities replacing the assemblages' outputs
        (scripted scenes and tests); steering, kicks (by behaviour) and rules are unchanged.
        """
        p = self.p
        B, N = self.B, self.n_robots
        scored = np.zeros(B, dtype=np.int8)
        own = np.zeros(B, dtype=bool)
        closest = np.full(B, -1, dtype=np.int64)
        kicked = np.zeros((B, N), dtype=bool)
        clock_reset = np.zeros(B, dtype=bool)
        stall_reset = np.zeros(B, dtype=bool)
        active = np.nonzero(~self.done)[0]
        if len(active) == 0:
            return SoccerEvents(
                scored,
                own,
                closest,
                np.zeros((B, N), bool),
                self.since_touch.copy(),
                kicked,
                clock_reset,
                stall_reset,
                np.zeros((B, N), bool),
            )
        beh = np.asarray(behaviour, dtype=np.int64)
        given = command is not None
        command = np.array(command, dtype=np.complex128) if given else self._command
        drive, gap, can = self._drive, self._gap, self._can
        _steer_kernel(active, beh, command, given, self.pos, self.ball, self.heading, self.team,
                      self._att, self._gains, self._kicks, self._geometry, drive, gap, can)
        if p.move_rule == "blocked":
            _block_kernel(active, self.pos, drive, p.dt, p.robot_radius, p.half_length,
                          p.half_width)

        # kicks
        start_ball = self.ball.copy()
        ball_v = self.ball_vel.copy()
        self._defl.top_up(self._most_draws)
        _kick_kernel(active, can, gap, self.heading, self._cb_rows, self._defl.buf,
                     p.kick_speed, ball_v, kicked)

        # physics
        rows = self._rows
        _before_physics_kernel(active, rows, self._out, drive, ball_v, self._cb_touch,
                               self._cb_bumps, self._cb_goal, p.move_rule == "blocked")
        self.io.step(p.dt, p.physics_substeps, None, active)
        self.io.read(active)
        touched = np.zeros((B, N), dtype=bool)
        bumped = np.zeros((B, N), dtype=bool)
        goal = np.zeros(B, dtype=np.int8)
        expired = np.zeros(B, dtype=bool)
        restarts = _after_physics_kernel(
            active, rows, self.pos, self.vel, self.ball, self.ball_vel, self._cb_touch,
            self._cb_bumps, self._cb_goal, kicked, self._touches, self.shot_clock, p.dt,
            p.shot_clock_s - 1e-9, touched, bumped, goal, expired)

        if restarts:  # goals, and shot clocks run out (players stay)
            for b in np.nonzero(goal)[0]:
                west_scored = goal[b] == 1  # the ball reached the east goal
                scored[b] = 1 if west_scored else -1
                lt = self.last_toucher[b]
                conceding_team = 1 if west_scored else 0
                own[b] = lt >= 0 and self.team[lt] == conceding_team
                team_d = np.abs(self.ball[b] - self.pos[b, : self.n_team])
                closest[b] = int(team_d.argmin())
                if west_scored:
                    self.goals_for[b] += 1
                    self.own_goals_for[b] += own[b]
                else:
                    self.goals_against[b] += 1
                    self.own_goals_against[b] += own[b]
                self._place_ball(b)
                self.shot_clock[b] = 0.0
                if not p.simplified:
                    self._kick_off_positions(b, east_kicks=west_scored)
            for b in np.nonzero(expired)[0]:
                self._place_ball(b)
                self.shot_clock[b] = 0.0
                clock_reset[b] = True
                self.shot_clock_resets[b] += 1

        # stall (GolfBallSim): decayed sum of the ball's movement; touch clocks; cycle count
        stalled = np.zeros(B, dtype=bool)
        moved = np.abs(self.ball - start_ball)  # numpy's |z| (a compiled one differs in bits)
        if _end_of_cycle_kernel(
                active, moved, self.ball, self._stall_sum, p.stall_decay,
                p.stall_threshold, p.stall_reset, self.shot_clock, stalled, self.since_touch,
                touched, p.dt, self.steps, self._max_steps, p.simplified, self.goals_for,
                self.goals_against, p.goals_to_end, self.done):
            for b in np.nonzero(stalled & (np.abs(self.ball) > p.ball_radius))[0]:
                self._place_ball(b)
                stall_reset[b] = True
                self.stall_resets[b] += 1
        return SoccerEvents(
            scored, own, closest, touched, self.since_touch.copy(), kicked, clock_reset,
            stall_reset, bumped,
        )

    # --- results and traces -----------------------------------------------------------------

    def performance(self) -> np.ndarray:
        """Goals for minus goals against so far (eq. 7.1), (B,) float."""
        return (self.goals_for - self.goals_against).astype(np.float64)

    def touches(self) -> np.ndarray:
        """Ball touches (bumps and kicks) per robot so far, (B, N) int64."""
        return self._touches.copy()

    def trial_metrics(self) -> list[dict[str, float]]:
        """Per world: goals, own goals, cycles played, resets, and whether the game was capped."""
        total = self.goals_for + self.goals_against
        capped = self.p.simplified & (total < self.p.goals_to_end) & (self.steps >= self._max_steps)
        return [
            {
                "goals_for": float(self.goals_for[b]),
                "goals_against": float(self.goals_against[b]),
                "own_goals_for": float(self.own_goals_for[b]),
                "own_goals_against": float(self.own_goals_against[b]),
                "steps": float(self.steps[b]),
                "shot_clock_resets": float(self.shot_clock_resets[b]),
                "stall_resets": float(self.stall_resets[b]),
                "capped": float(capped[b]),
            }
            for b in range(self.B)
        ]

    def robot_metrics(self) -> list[dict[str, np.ndarray]]:
        """Per world, ball touches per robot this trial (both teams)."""
        return [{"touches": self._touches[b].copy()} for b in range(self.B)]

    def step_events(self, ev: SoccerEvents) -> list[tuple[str, np.ndarray, np.ndarray,
                                                          np.ndarray, np.ndarray]]:
        """The cycle's discrete events as (kind, world, robot, a, b) arrays
        (`pipeline.contract.EVENT_KINDS`): goals and own goals (robot: the experimental team's
        robot closest to the ball, a: +1 scored / -1 conceded), kicks, and the shot-clock and
        stall resets (robot -1). Bumps, dozens per robot per game while it dribbles, are counted
        per robot in `robot_metrics` instead of logged one by one."""
        out = []
        for kind, mask in (("goal", (ev.scored != 0) & ~ev.own_goal),
                           ("own_goal", (ev.scored != 0) & ev.own_goal)):
            if mask.any():
                bi = np.nonzero(mask)[0]
                out.append((kind, bi, ev.closest[bi], ev.scored[bi].astype(np.int64),
                            np.zeros(len(bi), np.int64)))
        if ev.kicked.any():
            bi, ni = np.nonzero(ev.kicked)
            out.append(("kick", bi, ni, 0 * bi, 0 * bi))
        for kind, mask in (("shot_clock_reset", ev.shot_clock_reset),
                           ("stall_reset", ev.stall_reset)):
            if mask.any():
                bi = np.nonzero(mask)[0]
                none = np.full(len(bi), -1, np.int64)
                out.append((kind, bi, none, 0 * bi, 0 * bi))
        return out

    def object_kinds(self) -> np.ndarray:
        """(B, 1) int: one object of kind 0, the ball."""
        return np.zeros((self.B, 1), dtype=np.int64)

    def trace_raw(self) -> tuple[np.ndarray, ...]:
        """What a traced step records, as it is (the engine copies it): robot positions (B, R)
        complex, headings (B, R) radians, the ball's position (B,) complex."""
        return self.pos, self.heading, self.ball

    @staticmethod
    def trace_decode(raw: tuple[np.ndarray, ...]) -> dict[str, np.ndarray | None]:
        """One world's recorded steps (`trace_raw`'s arrays, each (T, ...)) as a trace's
        columns: robot_xy (T, R, 2), robot_heading (T, R), object_xy (T, 1, 2) the ball,
        object_active (T, 1) (always in play); no robot_target."""
        pos, heading, ball = raw
        return {"robot_xy": schemas.as_xy(pos), "robot_heading": np.array(heading),
                "object_xy": schemas.as_xy(ball[:, None]),
                "object_active": np.ones((len(ball), 1), dtype=bool), "robot_target": None}


Worlds = SoccerWorlds
"""The task's batched worlds (the uniform task surface, `pipeline.tasks`)."""


# --- compiled kernels (one call per cycle for the whole batch) --------------------------------


class _Geometry(NamedTuple):
    """The soccer parameters the kernels read (SoccerParams; lengths in metres)."""

    half_length: float
    robot_radius: float
    kickspot_offset: float
    avoid_sphere: float
    avoid_margin: float
    swirl_sphere: float
    backfield_controlled: float
    backfield_dead: float
    guard_distance: float
    point_limit: float  # support and ahead points stay within +-point_limit of the centre
    support_distance: float
    ahead_distance: float
    block_reach: float  # a block point's distance from the goalie it blocks
    centre_wait_offset: float
    top_speed: float
    turn_limit: float  # turn_rate * dt
    kick_reach: float

    @classmethod
    def of(cls, p: SoccerParams) -> _Geometry:
        return cls(
            p.half_length, p.robot_radius, p.kickspot_offset, p.avoid_teammates_sphere,
            p.avoid_teammates_margin, p.swirl_sphere, p.backfield_goal_controlled,
            p.backfield_goal_dead, p.guard_distance, p.half_length - p.robot_radius - 0.05,
            p.support_distance, p.ahead_distance, 2 * p.robot_radius + p.block_gap,
            p.centre_wait_offset, p.top_speed, p.turn_rate * p.dt, p.kick_reach,
        )


@njit(cache=True)
def _schema_one(k, b, i, pos, ball, team, att, g):
    """Schema k of SCHEMAS for robot i of world b: its motion vector (complex).

    pos (B, N) complex, ball (B,) complex, team (N,) 0 / 1, att (N,) +1 / -1 (the direction
    robot i attacks along x), g: _Geometry. Distances compared or scaled here are
    math.hypot, as numpy's abs of a complex; the schemas' own lengths are theirs."""
    here, bl = pos[b, i], ball[b]
    g_att = complex(att[i] * g.half_length, 0.0)  # centre of the attacked goal
    g_def = -g_att
    if k == S_KICKSPOT:
        spot = bl + schemas.scale_one(schemas.unit_one(bl - g_att, schemas.length_one(bl - g_att)),
                                      g.kickspot_offset)
        return schemas.attract_one(spot - here, 0.0, 0.0)
    if k == S_AVOID:
        total, largest = 0j, 0.0
        for j in range(pos.shape[1]):
            if j == i or team[j] != team[i]:
                continue
            between = here - pos[b, j]  # from robot j to robot i
            r = math.hypot(between.real, between.imag) - g.robot_radius
            total, largest = schemas.avoid_term_one(
                total, largest, between, schemas.length_one(between),
                schemas.avoid_magnitude_one(r, g.avoid_sphere, g.avoid_margin))
        return schemas.clip_sum_one(total, largest)
    if k == S_HALFWAY:
        return schemas.attract_one((bl + g_def) / 2 - here, 0.0, 0.0)
    if k == S_SWIRL:
        to_ball = bl - here
        r = math.hypot(to_ball.real, to_ball.imag)
        u = schemas.unit_one(to_ball, r)
        if att[i] * to_ball.real < 0.0 or r > g.swirl_sphere:
            return 0j  # already between the ball and its goal, or too far
        rim = g_def - bl
        turned = complex(-u.imag, u.real)  # u turned a quarter left
        if u.real * rim.imag - u.imag * rim.real < 0.0:
            turned = complex(u.imag, -u.real)
        return schemas.scale_one(turned, (g.swirl_sphere - r) / g.swirl_sphere)
    if k == S_DEFENDED:
        return schemas.attract_one(g_def - here, g.backfield_controlled, g.backfield_dead)
    if k == S_GUARD:
        from_goal = bl - g_def
        length = math.hypot(from_goal.real, from_goal.imag)
        d = min(g.guard_distance, length / 2)
        point = g_def + schemas.scale_one(
            schemas.unit_one(from_goal, schemas.length_one(from_goal)), d)
        return schemas.attract_one(point - here, 0.0, 0.0)
    if k == S_SUPPORT or k == S_AHEAD:
        dist = -g.support_distance if k == S_SUPPORT else g.ahead_distance
        x = min(max(bl.real + att[i] * dist, -g.point_limit), g.point_limit)
        return schemas.attract_one(complex(x, bl.imag) - here, 0.0, 0.0)
    if k == S_BLOCK:
        goalie, nearest = 0j, np.inf  # the opponent nearest the goal robot i attacks
        for j in range(pos.shape[1]):
            if team[j] != team[i]:
                d = math.hypot(pos[b, j].real - g_att.real, pos[b, j].imag - g_att.imag)
                if d < nearest:
                    goalie, nearest = pos[b, j], d
        spot = goalie + schemas.scale_one(
            schemas.unit_one(bl - goalie, schemas.length_one(bl - goalie)), g.block_reach)
        return schemas.attract_one(spot - here, 0.0, 0.0)
    # S_CENTRE
    spot = complex(-att[i] * g.centre_wait_offset, 0.0)
    return schemas.attract_one(spot - here, 0.05, 0.0)


@njit(cache=True)
def _complex_of(x: float, y: float) -> complex:
    """x + 1j * y as numpy computes it for float arrays x, y: 1j * y is the complex product
    (0, 1) * (y, 0) = (0 * y - 0, 0 + y), then added to (x, 0), so that the signs of zeros
    come out as numpy's do."""
    return complex(x + (0.0 * y - 0.0), 0.0 + (0.0 + y))


@njit(cache=True)
def _before_physics_kernel(active, rows, out, drive, ball_v, cb_touch, cb_bumps, cb_goal,
                           exact):
    """The physics input of the worlds `active` (A,): out (B, K, 2) the velocities of rows
    (B, K, 4) as they are, then the robots' drives (rows N + 1 ... 2N: drive (B, N) complex;
    where `exact`, the robots' own velocities too, so each makes its step from the first
    physics step on) and the ball's velocity after the kicks (row N: ball_v (B,) complex); the
    callbacks' touch, bump and goal counts back to 0."""
    n = drive.shape[1]
    for b in active:
        for j in range(rows.shape[1]):
            out[b, j, 0] = rows[b, j, 2]
            out[b, j, 1] = rows[b, j, 3]
        for i in range(n):
            out[b, n + 1 + i, 0] = drive[b, i].real
            out[b, n + 1 + i, 1] = drive[b, i].imag
            if exact:
                out[b, i, 0] = drive[b, i].real
                out[b, i, 1] = drive[b, i].imag
            cb_touch[b, i] = 0
            cb_bumps[b, i] = 0
        out[b, n, 0] = ball_v[b].real
        out[b, n, 1] = ball_v[b].imag
        cb_goal[b] = 0


@njit(cache=True)
def _after_physics_kernel(active, rows, pos, vel, ball, ball_vel, cb_touch, cb_bumps, cb_goal,
                          kicked, touches, shot_clock, dt, shot_clock_limit, touched, bumped,
                          goal, expired):
    """The worlds `active` (A,) after their physics step: the robots' and ball's state read back
    from the physics rows (B, N + 1, 4: x, y, vx, vy), the cycle's touches (bumps and kicks)
    and bumps, the shot clock one cycle on, the goal the callbacks flagged and the shot clocks
    run out (>= shot_clock_limit) without one. pos, vel (B, N), ball, ball_vel (B,) complex;
    cb_touch, cb_bumps, kicked, touches (B, N); writes touched, bumped (B, N) bool, goal (B,)
    int8 and expired (B,) bool of the active worlds. Returns the worlds with a goal or an
    expired clock (their restarts are the caller's)."""
    n = pos.shape[1]
    restarts = 0
    for b in active:
        for i in range(n):
            pos[b, i] = _complex_of(rows[b, i, 0], rows[b, i, 1])
            vel[b, i] = _complex_of(rows[b, i, 2], rows[b, i, 3])
            touched[b, i] = cb_touch[b, i] != 0 or kicked[b, i]
            bumped[b, i] = cb_bumps[b, i] > 0
            touches[b, i] += cb_bumps[b, i] + (1 if kicked[b, i] else 0)
        ball[b] = _complex_of(rows[b, n, 0], rows[b, n, 1])
        ball_vel[b] = _complex_of(rows[b, n, 2], rows[b, n, 3])
        shot_clock[b] += dt
        goal[b] = cb_goal[b]
        expired[b] = goal[b] == 0 and shot_clock[b] >= shot_clock_limit
        if goal[b] != 0 or expired[b]:
            restarts += 1
    return restarts


@njit(cache=True)
def _end_of_cycle_kernel(active, moved, ball, stall_sum, stall_decay, stall_threshold,
                         stall_reset, shot_clock, stalled, since_touch, touched, dt, steps,
                         max_steps, simplified, goals_for, goals_against, goals_to_end, done):
    """The end of the worlds' `active` (A,) cycle: the stall sum (decayed, plus how far the ball
    moved, `moved` (B,): from where it was to where the goals and clocks left it), with
    stall_reset the stalled worlds (sum below stall_threshold: shot clock back to 0, `stalled`
    (B,) set), each robot's time since its last touch (0 where it touched the ball this
    cycle), the cycle count, and `done` (max_steps cycles; simplified: goals_to_end goals).
    Returns the stalled worlds whose ball (B,) complex is off the centre spot (their ball's
    return, where it lies beyond its radius, is the caller's)."""
    count = 0
    for b in active:
        stall_sum[b] = stall_sum[b] * stall_decay + moved[b]
        if stall_reset and stall_sum[b] < stall_threshold:
            shot_clock[b] = 0.0
            stalled[b] = True
            if ball[b] != 0:
                count += 1
        for i in range(since_touch.shape[1]):
            since_touch[b, i] = 0.0 if touched[b, i] else since_touch[b, i] + dt
        steps[b] += 1
        if steps[b] >= max_steps or (simplified and
                                     goals_for[b] + goals_against[b] >= goals_to_end):
            done[b] = True
    return count


@njit(cache=True)
def _steer_kernel(active, beh, command, given, pos, ball, heading, team, att, gains, kicks, g,
                  drive, gap, can):
    """Steering and kick reach of the worlds `active` (A,) int64 for one cycle.

    beh (B, N) behaviours; command (B, N) complex: the given velocities where `given`, else
    written with each robot's assemblage output (`_schema_one` for the schemas its behaviour's
    gains row (gains: (behaviours, K)) uses, summed and clipped as Clay's); heading (B, N)
    radians, turned towards the command by at most g.turn_limit; drive (B, N) complex velocity
    along the new heading; gap (B, N) ball centre to kick spot; can (B, N) bool: kicks[beh] and
    the ball within g.kick_reach."""
    n_robots = pos.shape[1]
    vectors = np.zeros(gains.shape[1], dtype=np.complex128)
    for b in active:
        for i in range(n_robots):
            row = gains[beh[b, i]]
            if given:
                c = command[b, i]
                length = math.hypot(c.real, c.imag)
                c = c * (g.top_speed / max(length, g.top_speed))
            else:
                for k in range(len(row)):
                    vectors[k] = _schema_one(k, b, i, pos, ball, team, att, g) \
                        if row[k] != 0.0 else 0j
                c = schemas.assemblage_one(vectors, row, g.top_speed, schemas.CLIP)
            command[b, i] = c
            speed = math.hypot(c.real, c.imag)
            head = heading[b, i]
            if speed > 0.0:
                want = math.atan2(c.imag, c.real)
                turn = math.atan2(math.sin(want - head), math.cos(want - head))
                head = head + min(max(turn, -g.turn_limit), g.turn_limit)
            head = math.atan2(math.sin(head), math.cos(head))
            heading[b, i] = head
            drive[b, i] = complex(speed * math.cos(head), speed * math.sin(head))
            spot = pos[b, i] + complex(g.robot_radius * math.cos(head),
                                       g.robot_radius * math.sin(head))
            gap[b, i] = math.hypot(ball[b].real - spot.real, ball[b].imag - spot.imag)
            can[b, i] = kicks[beh[b, i]] and gap[b, i] <= g.kick_reach


@njit(cache=True)
def _block_kernel(active, pos, drive, dt, radius, half_length, half_width):
    """SocSmallSim's moves (227-261) on the drives (B, N) complex of the worlds `active`: an
    axis whose step would take the robot past a wall is dropped, and a robot whose step would
    bring it within 2 radius of another robot stands still; robots in index order, each
    against the others' positions after the moves decided before it (pos (B, N) complex)."""
    n = pos.shape[1]
    after = np.empty(n, dtype=np.complex128)
    for b in active:
        for i in range(n):
            after[i] = pos[b, i]
        for i in range(n):
            vx, vy = drive[b, i].real, drive[b, i].imag
            x, y = pos[b, i].real + vx * dt, pos[b, i].imag + vy * dt
            if x + radius > half_length or x - radius < -half_length:
                vx = 0.0
            if y + radius > half_width or y - radius < -half_width:
                vy = 0.0
            x, y = pos[b, i].real + vx * dt, pos[b, i].imag + vy * dt
            ok = True
            for j in range(n):
                if j != i and math.hypot(after[j].real - x, after[j].imag - y) < 2 * radius:
                    ok = False
                    break
            if ok:
                drive[b, i] = complex(vx, vy)
                after[i] = complex(x, y)
            else:
                drive[b, i] = 0j


@njit(cache=True)
def _kick_kernel(active, can, gap, heading, cb_rows, deflections, kick_speed, ball_v, kicked):
    """The kicks of the active worlds (indices): where robots can kick (can (B, N), from
    `_steer_kernel`), the one nearest the ball (gap (B, N); ties to the lower index) kicks it at
    kick_speed along its heading (B, N) radians turned by the world's next deflection
    (deflections (B, 2 * BLOCK) at its callback row's cursor, as `_Deflections.next`); sets
    ball_v (B,), kicked (B, N) and the world's last toucher."""
    for b in active:
        best = -1
        low = np.inf
        for i in range(can.shape[1]):
            if can[b, i] and (best < 0 or gap[b, i] < low):
                best = i
                low = gap[b, i]
        if best < 0:
            continue
        cursor = cb_rows[b, _ROW_CURSOR]
        cb_rows[b, _ROW_CURSOR] = cursor + 1
        angle = heading[b, best] + deflections[b, cursor]
        ball_v[b] = complex(kick_speed * np.cos(angle), kick_speed * np.sin(angle))
        kicked[b, best] = True
        cb_rows[b, _ROW_LAST] = best


@njit(cache=True)
def _observe_kernel(pos, ball, team, att, centre_radius, late, out):
    """Packed perceptual states (FEATURES, first the most significant bit) into out (B, N)
    int64: behind the ball (relative to the goal it attacks), closest of its team to the ball
    (the first of equals), the ball within centre_radius of the centre, late[b] (the shot clock
    at waiter_delay_s)."""
    n_robots = pos.shape[1]
    for b in range(pos.shape[0]):
        near = math.hypot(ball[b].real, ball[b].imag) <= centre_radius
        best = np.full(2, np.inf)
        first = np.zeros(2, dtype=np.int64)
        for i in range(n_robots):
            rel = ball[b] - pos[b, i]
            d = math.hypot(rel.real, rel.imag)
            if d < best[team[i]]:
                best[team[i]], first[team[i]] = d, i
            out[b, i] = _BEHIND * (att[i] * rel.real > 0.0) + _NEAR * near + _LATE * late[b]
        for t in range(2):
            if best[t] < np.inf:
                out[b, first[t]] += _CLOSEST
