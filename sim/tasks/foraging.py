"""Multi-foraging (thesis chapter 6, Table A.1; docs/model.md section 3).

Robots find red and blue attractors, grasp them and deliver each to the bin of its colour.
Performance is the number of attractors delivered in a trial (thesis 6.1.2).

Choices where the thesis and the spec are silent (each a parameter):
- Attractors are not physical bodies: robots pass over attractors lying on the floor. A carried
  attractor sits at the gripper, one robot radius plus one attractor radius ahead of the robot
  along its turret, and is dropped there when the gripper opens.
- The robot's body (docs/model.md section 3, TeamBots SimpleN150): the wheels turn at most
  max_steer and the robot drives along them; the turret, on which vision and the gripper sit,
  turns at most max_turret towards its target (thesis 6.6.1; `turret`).
- The gripper opens at the moment wander or stay_near_home becomes active, before the robot moves
  that cycle; captures are checked after the move. Two robots reaching one attractor in the same
  cycle: the lower-numbered robot gets it.
- Distances of the avoid schemas are as Appendix A defines them: "r is the distance from the
  center of the robot to closest point on the obstacle" (avoid_static_obstacles; avoid_robots is
  "the same", the closest point being on the other robot's body). With a robot radius of 0.247 m
  the infinite zone (r <= M = 0.1 m) is never reached, as a robot's centre cannot come that close
  to anything; repulsion starts 1.5 m from the robot's centre, so 1.75 m between two robots'
  centres. Walls count as static obstacles. Vision is not occluded by obstacles.
- Shapes of Figure 6.1: "obstacles are drawn as gray circles", the "color-coded squares
  representing delivery areas". Obstacles are discs of 1 m^2 (6.3: "five randomly placed 1 m^2
  obstacles for 5% obstacle coverage"), delivery areas squares of side `bin_side`. Obstacles are
  placed uniformly without overlapping each other or the 1.5 m disc around the homebase (the
  bins must stay reachable); attractors and robot starts uniformly where free.
- Territorial robots (6.2.2: the outside-zone features "allow territorial agents to search for
  attractors inside or outside the zone while ignoring the others"): by default
  (`territorial_scope` "percept") a roamer does not see attractors within `blind_within` of the
  homebase (the home zone plus roamer_margin, Balch's Clay capture node), so it does not
  re-grab what it has just handed off on the zone's boundary. In the "gripper" reading a robot
  flagged `outside_only` (a roamer) steers to and captures only attractors outside the home
  zone, one flagged `inside_only` (the sorter, "responsible for collecting attractors within a
  three meter circle", 6.2) only attractors inside it. The perceptual features stay those of
  Table 6.2.

Array shapes: B worlds, N robots, M attractors, K obstacles (plus 4 walls).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from analysis.taxonomy import TASKS
from sim import schemas
from sim.params import bound_problems, choice_problems
from sim.physics import PhysicsBatch, PhysicsParams, boundary_away_one, drive_read_kernel

NAME = "foraging"
CLASSIFICATION = TASKS[NAME]

BEHAVIOURS = (
    "wander",
    "stay_near_home",
    "acquire_red",
    "acquire_blue",
    "deliver_red",
    "deliver_blue",
)
WANDER, STAY_NEAR_HOME, ACQUIRE_RED, ACQUIRE_BLUE, DELIVER_RED, DELIVER_BLUE = range(6)

SCHEMAS = (
    "noise",
    "avoid_static_obstacles",
    "avoid_robots",
    "avoid_home_zone",
    "stay_near_homebase",
    "avoid_delivered_attractors",
    "move_to_red_attractor",
    "move_to_blue_attractor",
    "move_to_red_bin",
    "move_to_blue_bin",
)

GAINS = np.array(
    [
        # noise avoid_obs avoid_rob avoid_home stay_home avoid_deliv mt_red mt_blue bin_r bin_b
        [1.0, 1.0, 1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # wander
        [1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0],  # stay_near_home
        [0.2, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0],  # acquire_red
        [0.2, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0],  # acquire_blue
        [0.2, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0],  # deliver_red
        [0.2, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],  # deliver_blue
    ]
)
"""Table A.1 as behaviours x schemas: row b is assemblage b's gain for each schema."""

FEATURES = (
    "red_visible",
    "blue_visible",
    "red_visible_outside_homezone",
    "blue_visible_outside_homezone",
    "red_in_gripper",
    "blue_in_gripper",
    "close_to_homezone",
    "close_to_red_bin",
    "close_to_blue_bin",
)
"""Table 6.2, first = most significant bit of the 9-bit perceptual state."""
N_STATES = 1 << len(FEATURES)
FEATURE_BIT = {name: len(FEATURES) - 1 - i for i, name in enumerate(FEATURES)}
_BIT_WEIGHTS = 1 << np.arange(len(FEATURES) - 1, -1, -1, dtype=np.int64)

RED, BLUE = 0, 1
COLOURS = ("red", "blue")

ON_FLOOR, CARRIED, DELIVERED = 0, 1, 2

EVENTS = ("pickup", "drop", "delivery")
"""The kinds of the task's events (`ForagingWorlds.step_events`), in the order a cycle lists
them."""


CAPTURES = ("gripper_point", "disc")
TURRETS = ("target", "wheels")
TERRITORIAL_SCOPES = ("percept", "gripper")


@dataclass(frozen=True)
class ForagingParams:
    """Task parameters (docs/model.md section 3, Table A.1). Units: m, s, rad."""

    arena_width: float = 10.0
    arena_height: float = 10.0
    obstacles: int = 5
    obstacle_radius: float = 0.564
    """Radius (m) of the disc obstacles: 1 m^2 each (pi 0.564^2 = 0.9993), five of them 5 % of
    the 10 x 10 m arena (thesis 6.3); discs because Figure 6.1 draws them as gray circles."""
    obstacle_clear_of_home: float = 1.5
    attractors_per_colour: int = 20
    attractor_radius: float = 0.076
    robot_radius: float = 0.247
    speed: float = 0.1
    dt: float = 0.2
    trial_steps: int = 3000
    vision_range: float = 3.0
    field_of_view: float = np.pi / 2
    sonar_range: float = 9.0
    home_zone_radius: float = 3.0
    bin_offset: float = 0.75
    bin_side: float = 1.0
    """Side (m) of the square delivery areas (Figure 6.1's "color-coded squares"; the thesis
    gives no size). An attractor is delivered when its centre lies in the square. 1 m keeps the
    two squares, centred bin_offset either side of the homebase, 0.5 m apart, and holds every
    drop of a robot that opens its gripper at close_to_bin driving at the centre: the attractor
    then lies at most close_to_bin - (robot_radius + attractor_radius) = 0.43 m from the centre,
    inside the half side of 0.5 m."""
    close_to_bin: float = 0.75
    grip_reach: float = 0.1
    """Capture disc (capture = "disc"): an attractor within robot_radius + grip_reach of the
    robot's centre, in any direction."""
    capture: str = "gripper_point"
    """Where the gripper captures: "gripper_point", an attractor whose centre lies within
    gripper_capture_radius of the point one robot radius ahead along the turret (TeamBots
    MultiForageN150 GRIPPER_CAPTURE_RADIUS, SimpleN150Sim's gpos = (RADIUS, 0)); "disc", the
    grip_reach disc round the centre."""
    gripper_capture_radius: float = 0.06
    max_steer: float = 0.7854
    """The wheels' turn rate (rad/s; TeamBots SimpleN150 MAX_STEER): the heading turns towards
    the command at most this fast and the robot drives along its heading; 0: instant turns."""
    turret: str = "target"
    """Thesis 6.6.1: the turret was decoupled from the wheels, "delivery behaviors keep the
    turret pointed towards the delivery door, acquire behaviors keep it facing the attractor",
    "folded back into the behaviors for the simulation results": "target" aims it at the
    acquired attractor / the bin (along the wheels otherwise); "wheels": it is the heading.
    Vision and the gripper look along the turret."""
    max_turret: float = 0.7854
    """The turret's turn rate (rad/s; TeamBots SimpleN150 MAX_TURRET); 0: instant turns."""
    territorial_scope: str = "percept"
    """Where the territorial team's zone scope sits (thesis 6.2.3, Balch's Clay capture node):
    "percept", the roamers do not see attractors within home_zone_radius + roamer_margin of the
    homebase and the sorter runs the homogeneous FSA with stay_near_home ("the sorting agent
    utilizes a stay_near_home behavior rather than wander"), grippers unscoped; "gripper", the
    roamers steer to and capture only attractors outside the zone, the sorter only inside."""
    roamer_margin: float = 0.5
    noise_persistence: float = 5.0
    avoid_sphere: float = 1.5
    avoid_margin: float = 0.1
    avoid_home_sphere: float = 4.0
    home_controlled: float = 4.0
    home_dead: float = 3.0
    avoid_delivered_sphere: float = 1.0
    attractor_controlled: float = 0.4
    attractor_dead: float = 0.0
    bin_controlled: float = 0.4
    bin_dead: float = 0.0
    collision_slop: float = 0.002
    physics_substeps: int = 3
    drive_force: float = 2.0
    vector_sum: str = "clip"
    """How the active assemblage's summed vector becomes a command (`sim.schemas.VECTOR_SUMS`):
    "clip" as docs/model.md section 2 and Clay's code, "normalise" as chapter 2's words."""

    @classmethod
    def from_overrides(cls, overrides: dict) -> ForagingParams:
        """Defaults with `overrides` applied (names must be fields; checked by the study)."""
        known = {f.name: f.type for f in fields(cls)}
        unknown = set(overrides) - set(known)
        if unknown:
            raise KeyError(f"unknown foraging parameters: {sorted(unknown)}")
        return cls(**overrides)

    @property
    def home(self) -> np.ndarray:
        """The homebase at the arena centre, (2,)."""
        return np.array([self.arena_width / 2, self.arena_height / 2])

    @property
    def bins(self) -> np.ndarray:
        """Centres of the red and blue delivery areas, (2, 2): left and right of the homebase."""
        return self.home + np.array([[-self.bin_offset, 0.0], [self.bin_offset, 0.0]])


_POSITIVE = (
    "arena_width",
    "arena_height",
    "obstacle_radius",
    "attractor_radius",
    "robot_radius",
    "speed",
    "dt",
    "vision_range",
    "field_of_view",
    "sonar_range",
    "home_zone_radius",
    "bin_side",
    "close_to_bin",
    "gripper_capture_radius",
    "noise_persistence",
    "avoid_sphere",
    "avoid_home_sphere",
    "avoid_delivered_sphere",
    "collision_slop",
    "drive_force",
)
_NON_NEGATIVE = (
    "obstacles",
    "attractors_per_colour",
    "obstacle_clear_of_home",
    "bin_offset",
    "grip_reach",
    "max_steer",
    "max_turret",
    "roamer_margin",
    "avoid_margin",
    "home_dead",
    "attractor_dead",
    "bin_dead",
    "home_controlled",
    "attractor_controlled",
    "bin_controlled",
)
_AT_LEAST_ONE = ("trial_steps", "physics_substeps")


def parameter_problems(values: dict) -> list[tuple[str, str, str]]:
    """(name, what is wrong, the fix) for each impossible foraging parameter value."""
    out = bound_problems(values, _POSITIVE, _NON_NEGATIVE, _AT_LEAST_ONE)
    out += choice_problems(values, {"vector_sum": schemas.VECTOR_SUMS, "capture": CAPTURES,
                                    "turret": TURRETS, "territorial_scope": TERRITORIAL_SCOPES})
    if values["field_of_view"] > 2 * np.pi:
        out.append(("field_of_view", "is more than a full turn (radians)", "use at most 6.2832"))
    if values["avoid_margin"] >= values["avoid_sphere"]:
        out.append(("avoid_margin", "must be smaller than avoid_sphere", "lower avoid_margin"))
    for zone in ("home", "attractor", "bin"):
        if values[f"{zone}_dead"] > values[f"{zone}_controlled"]:
            out.append(
                (
                    f"{zone}_dead",
                    f"must not exceed {zone}_controlled",
                    f"make {zone}_dead <= {zone}_controlled",
                )
            )
    return out


Params = ForagingParams
"""The task's parameters (the uniform task surface, `pipeline.tasks`)."""


def classification(p: ForagingParams):
    """Table 4.1 / 9.2 classification of the task (the same for every parameter value)."""
    return CLASSIFICATION


def max_steps(p: ForagingParams) -> int:
    """Control cycles of a trial: a foraging trial always runs its full length."""
    return p.trial_steps


def expected_steps(p: ForagingParams) -> int:
    """Control cycles a trial lasts (planning estimates): always its full length."""
    return p.trial_steps


def cycle_cost(p: ForagingParams, learning: bool) -> tuple[float, float, float]:
    """Core-seconds per 1000 planned cycles of a batch's trial, (per batch, per world, per
    robot), for planning, measured on this project's 2-core machine: every trial runs its
    full length; learners add a cycle's fixed cost (their queries and updates)."""
    return (0.02 if learning else 0.0, 0.0, 1.1e-3 if learning else 1.2e-3)


def steps_params(steps: int) -> tuple[tuple[str, int], ...]:
    """Parameter overrides for trials of `steps` control cycles."""
    return (("trial_steps", steps),)


def robots_per_world(team_size: int) -> int:
    """Every robot of a world is the team's."""
    return team_size


PERFORMANCE_LAST_TRIALS = None
"""A run's performance is the mean of all its trials (6.3)."""

MIXED_TEAM_SIZES = True
"""Learning teams of different sizes share a batch (`pipeline.tasks`): the worlds' robot arrays
are (B, N) for the largest team, each world's kernels loop over its own robots (`robots`)."""

BATCH_WORLDS = 40
"""The most worlds the planner puts in one batch (`pipeline.study.plan`). Measured on one core
here, one 3000-cycle trial of all 120 learning runs of full-study (3 rewards x 8 team sizes x 5
worlds): in batches of one team size (15 worlds) 3.06-3.35 s, of 20 mixed worlds 3.0 s, 30
2.4 s, 40 2.2-2.45 s, 60 2.4-2.8 s, all 120 in one 3.18 s: wider batches share a cycle's fixed
cost, but past ~40 worlds (~180 robots) the batch's state no longer stays in the caches."""


@dataclass
class Layout:
    """One world's fixed layout (thesis 3.7): drawn once from the world seed.

    discs: (K, 3) disc obstacles, centre x, y and radius (Figure 6.1's gray circles);
    attractors: (M, 2) positions; colours: (M,) RED or BLUE; starts: (N, 2) robot start positions.
    """

    discs: np.ndarray
    attractors: np.ndarray
    colours: np.ndarray
    starts: np.ndarray


def scene(p: ForagingParams, layout: Layout) -> dict:
    """The static scene of a world for replays (the fields of `pipeline.contract.Scene`): the
    arena, disc obstacles, the home zone (a disc) and the two delivery areas (squares of side
    bin_side, zone "shape": "square"; Figure 6.1's "color-coded squares")."""
    home, bins = p.home, p.bins
    zones = [
        {"name": "home_zone", "x": home[0], "y": home[1], "radius": p.home_zone_radius,
         "color": (0.6, 0.6, 0.6, 0.15)},
        {"name": "red_bin", "x": bins[0, 0], "y": bins[0, 1], "shape": "square",
         "side": p.bin_side, "color": (0.9, 0.1, 0.1, 0.4)},
        {"name": "blue_bin", "x": bins[1, 0], "y": bins[1, 1], "shape": "square",
         "side": p.bin_side, "color": (0.1, 0.2, 0.9, 0.4)},
    ]
    return {
        "arena": (p.arena_width, p.arena_height),
        "obstacles": np.asarray(layout.discs, dtype=np.float64).reshape(-1, 3).copy(),
        "zones": [{**z, "x": float(z["x"]), "y": float(z["y"])} for z in zones],
        "robot_radius": p.robot_radius,
        "object_radius": p.attractor_radius,
        "object_kind_names": list(COLOURS),
    }


def _free_point(
    rng: np.random.Generator,
    p: ForagingParams,
    discs: np.ndarray,
    clearance: float,
    taken: list[np.ndarray],
    spacing: float,
) -> np.ndarray:
    """A uniform point at least `clearance` from walls and obstacles and `spacing` from `taken`."""
    for _ in range(100_000):
        pt = rng.uniform(
            (clearance, clearance), (p.arena_width - clearance, p.arena_height - clearance)
        )
        if len(discs) and (np.hypot(*(discs[:, :2] - pt).T) - discs[:, 2] < clearance).any():
            continue
        if taken and (np.hypot(*(np.array(taken) - pt).T) < spacing).any():
            continue
        return pt
    raise ValueError("could not place an object: the arena is too crowded for these parameters")


def make_layout(
    p: ForagingParams, world_rng: np.random.Generator, start_rng: np.random.Generator, n_robots: int
) -> Layout:
    """Draw a world: obstacles and attractors from `world_rng`, robot starts from `start_rng`.

    Obstacles: discs of radius obstacle_radius, wholly inside the arena, not overlapping one
    another, their closest point at least obstacle_clear_of_home from the homebase.
    """
    placed: list[np.ndarray] = []
    r = p.obstacle_radius
    for _ in range(p.obstacles):
        for _attempt in range(100_000):
            c = world_rng.uniform((r, r), (p.arena_width - r, p.arena_height - r))
            clear_of_home = np.hypot(*(c - p.home)) - r >= p.obstacle_clear_of_home
            overlaps = any(np.hypot(*(c - o)) < 2 * r for o in placed)
            if clear_of_home and not overlaps:
                placed.append(c)
                break
        else:
            raise ValueError("could not place the obstacles: the arena is too small")
    discs = np.array([(x, y, r) for x, y in placed], dtype=np.float64).reshape(-1, 3)
    m = 2 * p.attractors_per_colour
    taken: list[np.ndarray] = []
    for _ in range(m):
        taken.append(_free_point(world_rng, p, discs, p.attractor_radius + 0.05, taken, 0.0))
    attractors = np.array(taken).reshape(m, 2)
    colours = np.repeat(np.array([RED, BLUE]), p.attractors_per_colour)
    starts: list[np.ndarray] = []
    for _ in range(n_robots):
        starts.append(
            _free_point(
                start_rng, p, discs, p.robot_radius + 0.05, starts, 2 * p.robot_radius + 0.1
            )
        )
    return Layout(discs, attractors, colours, np.array(starts).reshape(n_robots, 2))


@dataclass
class StepEvents:
    """What happened to each robot in one control cycle, (B, N) arrays.

    picked, dropped (outside its bin), delivered: bool; attractor: (B, N) index of the attractor
    concerned (-1 if none); progress: +1 / -1 / 0 when holding and moving towards / away from the
    matching bin (for R_shaped); count: the cycle's pickups, drops and deliveries. A world's
    step rewrites the same arrays every cycle.
    """

    picked: np.ndarray
    dropped: np.ndarray
    delivered: np.ndarray
    attractor: np.ndarray
    progress: np.ndarray
    count: int = -1  # pickups, drops and deliveries in all (-1: not counted)


class KernelInputs(NamedTuple):
    """A batch's arrays and parameters as its kernels take them (`ForagingWorlds.kernel_inputs`,
    for the engine's compiled trials): noise draws (draws, B, N) complex, one every
    noise_period cycles, the next at first_step // noise_period; `observe_kernel`'s arguments
    before its outputs (observe_args) and the nearest-attractor vectors it writes (to_red,
    to_blue (B, N)); `step_kernel`'s arguments after behaviour and noise (step_args), among
    them found (5, 3 B N), the step's events as it lists them, fine (B,) the worlds it stepped
    finely, and events, the cycle's (B, N) event arrays; fine_history (T, B) for the trial's
    record of fine steps."""

    noise_period: int
    noise: np.ndarray
    first_step: int
    observe_args: tuple
    to_red: np.ndarray
    to_blue: np.ndarray
    step_args: tuple
    found: np.ndarray
    fine: np.ndarray
    fine_history: np.ndarray
    events: StepEvents


class ForagingWorlds:
    """B foraging worlds in lockstep for one trial, reset to their layouts.

    The layouts may hold teams of different sizes (`MIXED_TEAM_SIZES`): N is the largest, robots
    (B,) each world's own, and a world's robots are the first robots[b] columns of every (B, N)
    array (the rest are never stepped, seen or counted).

    Positions are complex x + iy. State: pos (B, N) robots; heading (B, N) unit complex, the
    wheels' direction (turned towards each non-zero command, `max_steer`); turret (B, N) unit
    complex, the direction vision and the gripper look (`turret`); attractors (B, M)
    positions; status (B, M) ON_FLOOR / CARRIED / DELIVERED; holding (B, N) index of the
    carried attractor or -1; held_colour (B, N) its colour or -1.
    noise_rngs: one Generator per world, for the noise schema's directions this trial.
    outside_only, inside_only: optional (N,) bool (every world) or (B, N) bool (one row per world,
    when the worlds of a batch hold different teams), the robots that steer to and capture only
    attractors outside (territorial roamers) or inside (the sorter) the home zone, thesis 6.2.2;
    None: none of them. blind_within: optional (N,) or (B, N) float, each robot does not see
    attractors this close to the homebase (the "percept" scope's roamers); None: all see all.
    The compiled step and observe hold the state arrays: they change in place, never rebound.
    """

    def __init__(
        self,
        p: ForagingParams,
        layouts: list[Layout],
        noise_rngs: list[np.random.Generator],
        outside_only: np.ndarray | None = None,
        inside_only: np.ndarray | None = None,
        blind_within: np.ndarray | None = None,
    ):
        self.p = p
        self.B = B = len(layouts)
        # worlds of different team sizes may share a batch: N is the largest, robots (B,) each
        # world's own; robot arrays (B, N) use a world's first robots[b] columns
        self.robots = np.array([len(lay.starts) for lay in layouts], dtype=np.int64)
        self.N = N = int(self.robots.max())
        self.M = len(layouts[0].attractors)
        discs = np.stack([np.asarray(lay.discs, float).reshape(-1, 3) for lay in layouts])
        self._disc_centre = np.ascontiguousarray(discs[..., 0] + 1j * discs[..., 1])  # (B, K)
        self._disc_radius = np.ascontiguousarray(discs[..., 2])  # (B, K)
        none = np.zeros(N, dtype=bool)
        self.outside_only = np.ascontiguousarray(np.broadcast_to(
            np.asarray(none if outside_only is None else outside_only, bool), (B, N)))
        self.inside_only = np.ascontiguousarray(np.broadcast_to(
            np.asarray(none if inside_only is None else inside_only, bool), (B, N)))
        self.blind_within = np.ascontiguousarray(np.broadcast_to(np.asarray(
            -1.0 if blind_within is None else blind_within, np.float64), (B, N)))
        xy = np.stack([lay.attractors for lay in layouts])  # (B, M, 2)
        self.attractors = xy[..., 0] + 1j * xy[..., 1]
        self.colours = np.stack([lay.colours for lay in layouts])  # (B, M)
        self.status = np.full((B, self.M), ON_FLOOR, dtype=np.int8)
        self.holding = np.full((B, N), -1, dtype=np.int64)
        self.held_colour = np.full((B, N), -1, dtype=np.int64)
        self.physics = PhysicsBatch(
            (p.arena_width, p.arena_height),
            [lay.discs for lay in layouts],
            [lay.starts for lay in layouts],
            PhysicsParams(
                radius=p.robot_radius,
                max_force=p.drive_force,
                collision_slop=p.collision_slop,
                substeps=p.physics_substeps,
            ),
        )
        self.pos = self.physics.read()
        self.heading = np.ones((B, N), dtype=np.complex128)
        self.turret = np.ones((B, N), dtype=np.complex128)
        self.step_index = 0
        self._noise_period = max(1, int(round(p.noise_persistence / p.dt)))
        draws = p.trial_steps // self._noise_period + 1
        self._noise = schemas.noise_draws(noise_rngs, self.robots, draws, N)  # (draws, B, N)
        self._is_red = self.colours == RED  # (B, M)
        self._home = complex(*p.home)
        self._bins = p.bins[:, 0] + 1j * p.bins[:, 1]  # (2,) red, blue
        self._cos_half_fov = np.cos(p.field_of_view / 2)
        self._max_turn = p.max_steer * p.dt  # the wheels' turn per cycle (0: instant)
        self._last_bin_dist = np.zeros((B, N))
        self._counts = np.zeros((B, 3), dtype=np.int64)  # pickups, drops, deliveries
        # Worlds where some robot is this close to a wall, an obstacle or another robot step
        # their physics finely this cycle (two robots closing at full speed, with the one-cycle
        # lag of the drive joint, cover 4 * speed * dt).
        self._contact_horizon = 4 * p.speed * p.dt
        K = discs.shape[1]
        self._to_red = np.zeros((B, N), dtype=np.complex128)  # nearest visible attractors
        self._to_blue = np.zeros((B, N), dtype=np.complex128)
        self.vectors = np.zeros((B, N, len(SCHEMAS)), dtype=np.complex128)
        self.static_gap = np.zeros((B, N, 4 + K))
        self._fine = np.ones(B, dtype=bool)
        # (T, B): the worlds each cycle stepped finely, as a compiled trial records them (bench)
        self.fine_history = np.zeros((p.trial_steps, B), dtype=bool)
        self._velocity = np.zeros((B, N), dtype=np.complex128)
        self._no_behaviour = np.zeros((B, N), dtype=np.int64)
        self._grasp = np.zeros(N, dtype=np.int64)  # the grasp kernel's scratch row
        self._never_done = np.zeros(B, dtype=bool)
        # the step's events, (B, N) arrays rewritten by every step (`step_kernel`)
        self._events = StepEvents(np.zeros((B, N), bool), np.zeros((B, N), bool),
                                  np.zeros((B, N), bool), np.full((B, N), -1, dtype=np.int64),
                                  np.zeros((B, N), dtype=np.int8))
        ev = self._events
        self._found = np.empty((5, 3 * B * N), dtype=np.int64)  # the events (`_events_kernel`)
        # `step_kernel`'s arguments after behaviour and noise: arrays updated in place, and
        # the parameters
        self._step_args = (
            self.robots, self.holding, self.held_colour, self.attractors, self.colours, self.status,
            self._bins, p.bin_side / 2, ev.dropped, ev.delivered, ev.attractor, self._counts,
            self.pos, self._to_red, self._to_blue, self._disc_centre, self._disc_radius, GAINS,
            p.arena_width, p.arena_height, p.robot_radius, p.sonar_range, self._contact_horizon,
            p.avoid_sphere, p.avoid_margin, self._home, p.avoid_home_sphere, p.home_controlled,
            p.home_dead, p.avoid_delivered_sphere, p.attractor_controlled, p.attractor_dead,
            p.bin_controlled, p.bin_dead, p.speed, schemas.VECTOR_SUMS.index(p.vector_sum),
            self._max_turn, self.vectors, self.static_gap, self._fine, self._velocity,
            self.heading, self.physics._rows, self.physics.io.out, p.dt, p.physics_substeps,
            *self.physics.io.addresses(), self._last_bin_dist, self.outside_only,
            self.inside_only, p.home_zone_radius, p.robot_radius + p.attractor_radius,
            *self._grip(p), ev.picked, ev.progress, self._grasp, self.turret,
            p.turret == "target", p.max_turret * p.dt, self._found)
        self._observe_args = (
            self.robots, self.pos, self.turret, self.attractors, self.status, self._is_red,
            self.outside_only, self.inside_only, self.blind_within, self.held_colour,
            self._home, self._bins, p.vision_range, self._cos_half_fov, p.home_zone_radius,
            p.close_to_bin)

    @staticmethod
    def _grip(p: ForagingParams) -> tuple[float, float]:
        """(offset ahead along the turret, radius) of the gripper's capture region."""
        if p.capture == "gripper_point":
            return p.robot_radius, p.gripper_capture_radius
        return 0.0, p.robot_radius + p.grip_reach

    def kernel_inputs(self) -> KernelInputs:
        """What a compiled trial hands this batch's kernels cycle after cycle
        (`pipeline.simulate.compiled_trial`): the arrays `observe` and `step` use, updated in
        place. After such a trial, `advance` the worlds by its cycles."""
        return KernelInputs(self._noise_period, self._noise, self.step_index, self._observe_args,
                            self._to_red, self._to_blue, self._step_args, self._found, self._fine,
                            self.fine_history, self._events)

    def advance(self, cycles: int) -> None:
        """The worlds were stepped `cycles` cycles by a compiled trial (`kernel_inputs`): the
        noise draws move on, and the last cycle's events are no longer to be read
        (`step_events`: its log holds them)."""
        self.step_index += cycles
        self._events.count = -1

    # --- perception -------------------------------------------------------------------------

    def observe(self) -> np.ndarray:
        """Perceptual features packed into the 9-bit state of Table 6.2: (B, N) int64.

        Vision (thesis 3.5, 6.3): attractors on the floor within vision_range and within half the
        field of view of the turret (6.6.1), past each robot's `blind_within` of the homebase.
        Also keeps the nearest visible red and blue attractor for the move_to schemas of this
        cycle ("gripper" scope: territorial robots steer only to attractors on their side of the
        zone's boundary). One compiled pass over the batch (`observe_kernel`).
        """
        state = np.empty((self.B, self.N), dtype=np.int64)
        observe_kernel(*self._observe_args, state, self._to_red, self._to_blue)
        return state

    def _schemas(self, behaviour: np.ndarray | None) -> None:
        """Every motor schema of SCHEMAS for every robot into `vectors` (B, N, 10), the surface
        gaps to walls and obstacles into `static_gap` (B, N, 4 + K; np.inf beyond sonar range)
        and the worlds to step finely into `_fine` (B,); with behaviours (B, N), also the
        commanded velocities into `_velocity` and the headings (`_cycle_kernel`).

        The avoid schemas take r from the robot's centre to the closest point of the wall,
        obstacle or other robot (Appendix A); contact detection takes the surface gaps.
        """
        p = self.p
        steer = behaviour is not None
        _cycle_kernel(
            self.robots, self.pos, self._noise[self.step_index // self._noise_period], self._to_red,
            self._to_blue, self._disc_centre, self._disc_radius,
            behaviour if steer else self._no_behaviour, steer, GAINS, p.arena_width,
            p.arena_height, p.robot_radius, p.sonar_range, self._contact_horizon,
            p.avoid_sphere, p.avoid_margin, self._home, p.avoid_home_sphere, p.home_controlled,
            p.home_dead, self._bins, p.avoid_delivered_sphere, p.attractor_controlled,
            p.attractor_dead, p.bin_controlled, p.bin_dead, p.speed,
            schemas.VECTOR_SUMS.index(p.vector_sum), self._max_turn,
            self.vectors, self.static_gap, self._fine, self._velocity, self.heading)

    def schema_vectors(self) -> np.ndarray:
        """Every motor schema of SCHEMAS computed once for every robot: (B, N, 10) complex."""
        self._schemas(None)
        return self.vectors

    # --- rules ------------------------------------------------------------------------------

    def step(self, behaviour: np.ndarray) -> StepEvents:
        """One control cycle with the selected behaviours (B, N); returns the cycle's events.

        Order (docs/model.md section 3): the gripper opens for robots whose active behaviour is
        wander or stay_near_home (drop or delivery where the attractor then lies, a delivery when
        its centre is in the square delivery area of its colour); the assemblages drive the robots;
        carried attractors follow their grippers; robots acquiring a colour capture the nearest
        such attractor within robot radius + grip reach (outside_only / inside_only robots: the
        nearest one outside / inside the home zone). Two robots reaching one attractor in the
        same cycle: the lower-numbered robot gets it.
        """
        behaviour = np.ascontiguousarray(behaviour, dtype=np.int64)
        ev = self._events
        ev.count = step_kernel(behaviour, self._noise[self.step_index // self._noise_period],
                               *self._step_args)
        self.step_index += 1
        return ev

    # --- the uniform task surface (pipeline.tasks) -----------------------------------------

    @property
    def n_robots(self) -> int:
        """Robots per world (every robot belongs to the team)."""
        return self.N

    @property
    def stepped_finely(self) -> np.ndarray:
        """(B,) bool: the worlds the last step drove in `physics_substeps` physics steps (a
        robot near a wall, an obstacle or another robot); the others took one (bench)."""
        return self._fine

    @property
    def done(self) -> np.ndarray:
        """(B,) bool: worlds whose trial has ended early; a foraging trial never does (one
        all-False array, not to be written)."""
        return self._never_done

    def performance(self) -> np.ndarray:
        """(B,) float: attractors delivered (thesis 6.1.2)."""
        return self.delivered_count().astype(np.float64)

    def trial_metrics(self) -> list[dict[str, float]]:
        """Per world: pickups, drops (outside a bin) and deliveries so far this trial."""
        return [{"pickups": float(c[0]), "drops": float(c[1]), "deliveries": float(c[2])}
                for c in self._counts]

    def robot_metrics(self) -> list[dict[str, np.ndarray]]:
        """Per world, per-robot measures of the trial: none in foraging."""
        return [{} for _ in range(self.B)]

    def step_events(self, ev: StepEvents) -> list[tuple[Any, np.ndarray, np.ndarray,
                                                        np.ndarray, np.ndarray]]:
        """The cycle's discrete events, as the step kernel listed them: one block of (kind,
        world, robot, attractor, its colour) arrays, kind as (EVENTS, each event's index in it);
        pickups, then drops, then deliveries, each in (world, robot) order."""
        if ev.count == 0:
            return []
        b, n, m, colour, kind = self._found[:, : ev.count].copy()  # rewritten next cycle
        return [((EVENTS, kind), b, n, m, colour)]

    def trace_raw(self) -> tuple[np.ndarray, ...]:
        """What a traced step records, as it is (the engine copies it): robot positions, wheel
        headings and turret headings (B, N) complex, attractor positions (B, M) complex, their
        status (B, M)."""
        return self.pos, self.heading, self.turret, self.attractors, self.status

    @staticmethod
    def trace_decode(raw: tuple[np.ndarray, ...]) -> dict[str, np.ndarray | None]:
        """One world's recorded steps (`trace_raw`'s arrays, each (T, ...)) as a trace's
        columns: robot_xy (T, N, 2), robot_heading and robot_turret (T, N) radians, object_xy
        (T, M, 2), object_active (T, M) (not delivered); no robot_target."""
        pos, heading, turret, attractors, status = raw
        return {"robot_xy": schemas.as_xy(pos), "robot_heading": np.angle(heading),
                "robot_turret": np.angle(turret),
                "object_xy": schemas.as_xy(attractors), "object_active": status != DELIVERED,
                "robot_target": None}

    def object_kinds(self) -> np.ndarray:
        """(B, M) int: each attractor's colour, an index into COLOURS."""
        return self.colours

    def delivered_count(self) -> np.ndarray:
        """Performance so far: attractors delivered in each world, (B,) int."""
        return (self.status == DELIVERED).sum(-1)


Worlds = ForagingWorlds
"""The task's batched worlds (the uniform task surface, `pipeline.tasks`)."""


# --- kernels (numba, compiled once and cached on disk; sim.schemas has the scalar schemas) -----


@njit(cache=True)
def _in_scope_one(outside_only: bool, inside_only: bool, outside: bool) -> bool:
    """Whether a robot may go for an attractor outside (or inside) the home zone: a roamer
    (outside_only) only for those outside, the sorter (inside_only) only for those inside
    (thesis 6.2.2)."""
    return not ((outside_only and not outside) or (inside_only and outside))


@njit(cache=True)
def observe_kernel(robots, pos, heading, attractors, status, is_red, outside_only, inside_only,
                   blind_within, held_colour, home, bins, vision_range, cos_half_fov,
                   home_zone_radius, close_to_bin, state, to_red, to_blue):
    """`ForagingWorlds.observe` for the whole batch.

    robots (B,) each world's robots (state 0 past them); pos (B, N) complex; heading (B, N)
    the unit direction vision looks along (the turret); attractors (B, M) complex; status
    (B, M) int8; is_red (B, M) bool; outside_only, inside_only (B, N) bool; blind_within (B, N)
    each robot does not see attractors this close to the homebase (negative: sees all);
    held_colour (B, N). Writes state (B, N) (Table 6.2's bits) and to_red, to_blue (B, N), the
    vectors to the nearest visible attractor of each colour the robot may go for (zero where
    none; ties go to the lower index).
    """
    B, N = pos.shape
    M = attractors.shape[1]
    beyond = (vision_range * (1.0 + 1e-9)) ** 2  # surely out of sight: skip the exact test
    outside = np.zeros(M, dtype=np.bool_)  # a world's attractors outside the home zone
    from_home = np.zeros(M)  # and their distances from the homebase
    for b in range(B):
        for m in range(M):
            if status[b, m] == ON_FLOOR:  # (the others are not seen)
                from_home[m] = schemas.length_one(attractors[b, m] - home)
                outside[m] = from_home[m] > home_zone_radius
        for n in range(robots[b], N):
            state[b, n] = 0
        for n in range(robots[b]):
            here = pos[b, n]
            h = heading[b, n]
            seen_red = seen_blue = red_outside = blue_outside = False
            best_red = best_blue = np.inf
            vec_red = vec_blue = 0j
            for m in range(M):
                if status[b, m] != ON_FLOOR or from_home[m] <= blind_within[b, n]:
                    continue
                rel = attractors[b, m] - here
                if rel.real * rel.real + rel.imag * rel.imag > beyond:
                    continue
                dist = schemas.length_one(rel)
                ahead = rel.real * h.real + rel.imag * h.imag  # along the heading
                if dist > vision_range or ahead < dist * cos_half_fov:
                    continue
                out = outside[m]
                target = _in_scope_one(outside_only[b, n], inside_only[b, n], out)
                if is_red[b, m]:
                    seen_red = True
                    red_outside |= out
                    if target and dist < best_red:
                        best_red, vec_red = dist, rel
                else:
                    seen_blue = True
                    blue_outside |= out
                    if target and dist < best_blue:
                        best_blue, vec_blue = dist, rel
            held = held_colour[b, n]
            bits = (seen_red, seen_blue, red_outside, blue_outside, held == RED, held == BLUE,
                    schemas.length_one(here - home) <= home_zone_radius,
                    schemas.length_one(here - bins[0]) <= close_to_bin,
                    schemas.length_one(here - bins[1]) <= close_to_bin)
            s = 0
            for bit in bits:
                s = 2 * s + (1 if bit else 0)
            state[b, n] = s
            to_red[b, n] = vec_red
            to_blue[b, n] = vec_blue


@njit(cache=True)
def _cycle_kernel(robots, pos, noise, to_red, to_blue, disc_centre, disc_radius, behaviour, steer,
                  gains, width, height, radius, sonar_range, horizon, avoid_sphere, avoid_margin,
                  home, home_sphere, home_controlled, home_dead, bins, delivered_sphere,
                  attractor_controlled, attractor_dead, bin_controlled, bin_dead, speed,
                  vector_sum, max_turn, vectors, static_gap, fine, velocity, heading):
    """The schemas (Table A.1's columns, `SCHEMAS` order) and, with `steer`, the active
    assemblage's command for every robot of the batch.

    robots (B,) each world's robots (its first columns); pos, noise, to_red, to_blue (B, N)
    complex; disc_centre (B, K) complex, disc_radius (B, K); behaviour (B, N) int; gains (6, 10).
    Writes vectors (B, N, 10) (with steer, the schemas the active assemblage gives no gain are
    0j), static_gap (B, N, 4 + K) (robot surface to each wall and disc, np.inf beyond sonar
    range) and fine (B,) (worlds where a robot is within `horizon` of a wall, disc or robot);
    with steer, velocity (B, N) and the headings (B, N) of robots that move: with max_turn > 0
    (radians per cycle) the heading turns at most that far towards the command and the robot
    drives along it at the command's speed (TeamBots SimpleN150), else it is the command's.
    """
    B = pos.shape[0]
    K = disc_centre.shape[1]
    # another robot's centre farther than this neither repels (r > avoid_sphere) nor is a
    # contact within `horizon`: surely so past it squared (the margin outweighs rounding)
    apart = (max(avoid_sphere + radius, 2 * radius + horizon) * (1.0 + 1e-9)) ** 2
    for b in range(B):
        fine[b] = False
        N = robots[b]
        for n in range(N):
            here = pos[b, n]
            # avoid_static_obstacles: walls, then discs
            total = 0j
            largest = 0.0
            for k in range(4 + K):
                away = boundary_away_one(here, k, disc_centre[b], disc_radius[b], width, height)
                length = schemas.length_one(away)
                gap = length - radius
                if gap > sonar_range:
                    gap = np.inf
                if gap < horizon:
                    fine[b] = True
                static_gap[b, n, k] = gap
                mag = schemas.avoid_magnitude_one(length, avoid_sphere, avoid_margin) \
                    if gap < np.inf else 0.0
                total, largest = schemas.avoid_term_one(total, largest, away, length, mag)
            vectors[b, n, 1] = schemas.clip_sum_one(total, largest)
            # avoid_robots: r from the centre to the closest point of the other's body
            total = 0j
            largest = 0.0
            for j in range(N):
                if j == n:
                    continue
                between = here - pos[b, j]
                if between.real * between.real + between.imag * between.imag > apart:
                    continue
                centres = schemas.length_one(between)
                if centres - 2 * radius < horizon:
                    fine[b] = True
                mag = schemas.avoid_magnitude_one(centres - radius, avoid_sphere, avoid_margin)
                total, largest = schemas.avoid_term_one(total, largest, between, centres, mag)
            vectors[b, n, 2] = schemas.clip_sum_one(total, largest)
            vectors[b, n, 0] = noise[b, n]
            # steering, the schemas the active assemblage gives no gain are left at 0j (a zero
            # gain's term adds a signed zero to the command, which changes nothing)
            for k in range(3, 10):
                if not steer or gains[behaviour[b, n], k] != 0.0:
                    vectors[b, n, k] = _schema_one(k, here, to_red[b, n], to_blue[b, n], home,
                                                   bins, home_sphere, home_controlled,
                                                   home_dead, delivered_sphere,
                                                   attractor_controlled, attractor_dead,
                                                   bin_controlled, bin_dead)
                else:
                    vectors[b, n, k] = 0j
            if steer:
                v = schemas.assemblage_one(vectors[b, n], gains[behaviour[b, n]], speed,
                                           vector_sum)
                velocity[b, n] = v
                moving = schemas.length_one(v)
                if moving > 0.0:
                    want = schemas.unit_one(v, moving)
                    if max_turn > 0.0:
                        want = turn_towards_one(heading[b, n], want, max_turn)
                        velocity[b, n] = moving * want
                    heading[b, n] = want


@njit(cache=True)
def _schema_one(k, here, to_red, to_blue, home, bins, home_sphere, home_controlled, home_dead,
                delivered_sphere, attractor_controlled, attractor_dead, bin_controlled,
                bin_dead) -> complex:
    """Schema k (3 to 9 of SCHEMAS: the zone, homebase, attractor and bin schemas of Table A.1)
    for a robot at `here`; to_red, to_blue: its vectors to the nearest visible attractors (0j:
    none)."""
    if k == 3:
        return schemas.repel_one(here - home, home_sphere)
    if k == 4:
        return schemas.attract_one(home - here, home_controlled, home_dead)
    if k == 5:
        return schemas.repel_one(here - bins[0], delivered_sphere) + \
            schemas.repel_one(here - bins[1], delivered_sphere)
    if k == 6:
        return schemas.attract_one(to_red, attractor_controlled, attractor_dead)
    if k == 7:
        return schemas.attract_one(to_blue, attractor_controlled, attractor_dead)
    if k == 8:
        return schemas.attract_one(bins[0] - here, bin_controlled, bin_dead)
    return schemas.attract_one(bins[1] - here, bin_controlled, bin_dead)


@njit(cache=True)
def step_kernel(behaviour, noise, robots, holding, held_colour, attractors, colours, status, bins,
                half_side, dropped, delivered, attractor, counts, pos, to_red, to_blue,
                disc_centre, disc_radius, gains, width, height, radius, sonar_range, horizon,
                avoid_sphere, avoid_margin, home, home_sphere, home_controlled, home_dead,
                delivered_sphere, attractor_controlled, attractor_dead, bin_controlled,
                bin_dead, speed, vector_sum, max_turn, vectors, static_gap, fine, velocity,
                heading, rows, out, dt, substeps, worlds, spaces, sets, set_arrays, gets,
                get_arrays, each_body, step, set_iterator, get_iterator, last_bin_dist,
                outside_only, inside_only, home_zone_radius, reach, grip_offset, grasp_range,
                picked, progress, claim, turret, aim, max_turret_turn, found):
    """`ForagingWorlds.step` in one compiled call: grippers open (`_open_grippers_kernel`),
    schemas and commands (`_cycle_kernel`), the turrets (`_aim_turrets_kernel`), the physics
    (`sim.physics.drive_read_kernel`, the new positions into pos), carrying and grasping
    (`_carry_and_grasp_kernel`), with the cycle's events (dropped, delivered, picked,
    attractor, progress (B, N)) reset first; then the events as columns of found
    (`_events_kernel`). Returns the cycle's pickups, drops and deliveries in all (the columns
    written)."""
    dropped[:] = False
    delivered[:] = False
    picked[:] = False
    attractor[:] = -1
    progress[:] = 0
    before = 0
    for b in range(counts.shape[0]):
        before += counts[b, 0] + counts[b, 1] + counts[b, 2]
    _open_grippers_kernel(robots, behaviour, holding, held_colour, attractors, colours, status,
                          bins, half_side, dropped, delivered, attractor, counts)
    _cycle_kernel(robots, pos, noise, to_red, to_blue, disc_centre, disc_radius, behaviour, True,
                  gains, width, height, radius, sonar_range, horizon, avoid_sphere, avoid_margin,
                  home, home_sphere, home_controlled, home_dead, bins, delivered_sphere,
                  attractor_controlled, attractor_dead, bin_controlled, bin_dead, speed, vector_sum,
                  max_turn, vectors, static_gap, fine, velocity, heading)
    _aim_turrets_kernel(robots, behaviour, pos, heading, turret, to_red, to_blue, bins, aim,
                        max_turret_turn)
    # np.bool_(False), not the literal False: one compile of the physics loop for every caller
    drive_read_kernel(rows, out, velocity, pos, robots, np.bool_(False), fine, dt, substeps,
                      worlds, spaces, sets, set_arrays, gets, get_arrays, each_body, step,
                      set_iterator, get_iterator)
    _carry_and_grasp_kernel(robots, behaviour, pos, turret, holding, held_colour, attractors,
                            colours, status, bins, last_bin_dist, outside_only, inside_only, home,
                            home_zone_radius, reach, grip_offset, grasp_range, picked, attractor,
                            progress, claim, counts)
    after = 0
    for b in range(counts.shape[0]):
        after += counts[b, 0] + counts[b, 1] + counts[b, 2]
    if after == before:
        return 0
    return _events_kernel(picked, dropped, delivered, attractor, colours, robots, found)


@njit(cache=True)
def _events_kernel(picked, dropped, delivered, attractor, colours, robots, found) -> int:
    """The cycle's pickups, then drops, then deliveries (masks (B, N)), each in (world, robot)
    order (as np.nonzero gives them): world, robot, attractor (attractor (B, N)), its colour
    (colours (B, M)) and the kind (its index in EVENTS) into the columns of found (5, >= 3 B N);
    returns how many. robots (B,): each world's robots (its first columns)."""
    k = 0
    for kind in range(3):
        mask = picked if kind == 0 else (dropped if kind == 1 else delivered)
        for b in range(mask.shape[0]):
            for n in range(robots[b]):
                if mask[b, n]:
                    m = attractor[b, n]
                    found[0, k] = b
                    found[1, k] = n
                    found[2, k] = m
                    found[3, k] = colours[b, m]
                    found[4, k] = kind
                    k += 1
    return k


@njit(cache=True)
def _open_grippers_kernel(robots, behaviour, holding, held_colour, attractors, colours, status,
                          bins, half_side, dropped, delivered, attractor, counts):
    """Robots holding an attractor whose behaviour is wander or stay_near_home let it go: a
    delivery where its centre lies in the square of its colour (half side `half_side`), else a
    drop. behaviour, holding, held_colour (B, N); attractors, colours, status (B, M); bins (2,).
    Writes dropped, delivered (B, N) bool and attractor (B, N); counts (B, 3) pickups, drops,
    deliveries. robots (B,): each world's robots (its first columns)."""
    for b in range(behaviour.shape[0]):
        for n in range(robots[b]):
            k = holding[b, n]
            if k < 0 or (behaviour[b, n] != WANDER and behaviour[b, n] != STAY_NEAR_HOME):
                continue
            off = attractors[b, k] - bins[colours[b, k]]
            inside = abs(off.real) <= half_side and abs(off.imag) <= half_side
            status[b, k] = DELIVERED if inside else ON_FLOOR
            delivered[b, n] = inside
            dropped[b, n] = not inside
            counts[b, 2 if inside else 1] += 1
            attractor[b, n] = k
            holding[b, n] = -1
            held_colour[b, n] = -1


@njit(cache=True)
def _carry_and_grasp_kernel(robots, behaviour, pos, turret, holding, held_colour, attractors,
                            colours, status, bins, last_bin_dist, outside_only, inside_only, home,
                            home_zone_radius, reach, grip_offset, grasp_range, picked, attractor,
                            progress, claim, counts):
    """After the move: carried attractors follow their grippers (`reach` ahead of the robot
    along its turret) and progress (B, N) is +1 / -1 / 0 as the carrier moved towards / away
    from the matching bin; then robots acquiring a colour capture the nearest attractor of it
    on the floor within `grasp_range` of the capture point, `grip_offset` ahead along the turret
    (outside_only / inside_only robots only outside / inside the home zone). Every robot
    chooses from the same floor; where two choose one attractor the lower-numbered robot gets
    it. claim: (N,) scratch. Writes picked (B, N), attractor (B, N) of the captures, the
    holdings and counts[:, 0] (pickups). robots (B,): each world's robots (its first columns)."""
    B = behaviour.shape[0]
    M = attractors.shape[1]
    for b in range(B):
        N = robots[b]
        for n in range(N):
            k = holding[b, n]
            if k >= 0:
                attractors[b, k] = pos[b, n] + reach * turret[b, n]
                d_now = schemas.length_one(pos[b, n] - bins[colours[b, k]])
                progress[b, n] = np.sign(last_bin_dist[b, n] - d_now)
                last_bin_dist[b, n] = d_now
        for n in range(N):
            claim[n] = -1
            beh = behaviour[b, n]
            wants = RED if beh == ACQUIRE_RED else (BLUE if beh == ACQUIRE_BLUE else -1)
            if wants < 0 or holding[b, n] >= 0:
                continue
            best = np.inf
            point = pos[b, n] + grip_offset * turret[b, n]
            for m in range(M):
                if status[b, m] != ON_FLOOR or colours[b, m] != wants:
                    continue
                d = schemas.length_one(attractors[b, m] - point)
                if d > grasp_range or d >= best:
                    continue
                if outside_only[b, n] or inside_only[b, n]:
                    out = schemas.length_one(attractors[b, m] - home) > home_zone_radius
                    if not _in_scope_one(outside_only[b, n], inside_only[b, n], out):
                        continue
                best = d
                claim[n] = m
        for n in range(N):
            k = claim[n]
            if k < 0 or status[b, k] != ON_FLOOR:  # taken by a lower-numbered robot
                continue
            status[b, k] = CARRIED
            holding[b, n] = k
            held_colour[b, n] = colours[b, k]
            attractors[b, k] = pos[b, n] + reach * turret[b, n]
            last_bin_dist[b, n] = schemas.length_one(pos[b, n] - bins[colours[b, k]])
            picked[b, n] = True
            counts[b, 0] += 1
            attractor[b, n] = k


@njit(cache=True)
def turn_towards_one(h: complex, want: complex, max_turn: float) -> complex:
    """The unit direction h turned towards the unit direction want by at most max_turn radians
    (want itself when it is that close)."""
    angle = np.arctan2(h.real * want.imag - h.imag * want.real,
                       h.real * want.real + h.imag * want.imag)
    if abs(angle) <= max_turn:
        return want
    turn = max_turn if angle > 0 else -max_turn
    return h * complex(np.cos(turn), np.sin(turn))


@njit(cache=True)
def _aim_turrets_kernel(robots, behaviour, pos, heading, turret, to_red, to_blue, bins, aim,
                        max_turn):
    """Each robot's turret (B, N) unit complex, thesis 6.6.1: with aim, turned (at most max_turn
    radians per cycle; 0: at once) towards its target, the attractor it acquires (to_red,
    to_blue: the vectors to it, 0j if none in view) or the bin it delivers to, and towards the
    wheels' heading otherwise; without aim, the heading itself."""
    for b in range(behaviour.shape[0]):
        for n in range(robots[b]):
            want = heading[b, n]
            if aim:
                beh = behaviour[b, n]
                to = 0j
                if beh == ACQUIRE_RED:
                    to = to_red[b, n]
                elif beh == ACQUIRE_BLUE:
                    to = to_blue[b, n]
                elif beh == DELIVER_RED:
                    to = bins[0] - pos[b, n]
                elif beh == DELIVER_BLUE:
                    to = bins[1] - pos[b, n]
                length = schemas.length_one(to)
                if length > 0.0:
                    want = schemas.unit_one(to, length)
                if max_turn > 0.0:
                    want = turn_towards_one(turret[b, n], want, max_turn)
            turret[b, n] = want
