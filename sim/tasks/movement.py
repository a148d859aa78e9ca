"""Cooperative movement (thesis chapter 8, Table A.3; docs/model.md section 5).

A team crosses a 60 x 20 m field, through 30 obstacles of 1 m^2 in the zone 20 m to 50 m from the
start, to the finish line. Performance is -(time for the whole team to cross) in milliseconds
(eq. 8.1); the trial ends when the last robot crosses, or at the cap of 10 simulated minutes
(a timeout, whose team time is the cap).

Behaviours are the four assemblages of Table A.3, diamond, line, column and no_formation: the
same schemas and gains, the formations differing only in detect_formation_position (8.3), and
no_formation without maintain_formation. detect_formation_position: every other robot within
sensor range offers attachment sites at the formation spacing (column: ahead and behind along
the direction of travel; line: left and right; diamond: the four diagonals at 45 deg); the robot
is drawn (maintain_formation, a linear attraction with C = 1 m, D = 0) to the nearest site that no
other robot occupies (near ties: `site_rank`).

Choices where the thesis and the spec are silent (each a parameter):
- Coordinates: x along the field. Robot centres start on the start line at x = start_x (1 m from
  the back wall), line abreast `start_spacing` apart centred on the field's width, facing +x;
  the finish line is at start_x + field_length. A robot crosses when its centre passes the
  finish line; its crossing time is interpolated within the control cycle and recorded once.
- The field goes on `overrun` (20 m) past the finish line before its end wall: a robot that
  has crossed keeps driving to the goal 1000 m beyond (A.3: "the robots never actually reach
  the goal ... because each trial terminates when the robots cross the finish line") and stays
  visible to its teammates, so a straggler keeps being drawn by its leaders' sites.
- Obstacles are discs of 1 m^2 (radius 0.564 m), as the JavaBots obstacles and foraging's are,
  centres uniform in the zone (each disc wholly inside it and the field's width), not
  overlapping one another.
- The field's edges (`field_edges`): "clamped" (default; docs/model.md section 5: "The
  field's sides and back are not walls: the thesis names none, and TeamBots' robot is only
  clamped to the display bounds"): the physics stops a robot at the edges (frictionless,
  inelastic), no schema repels it; or "walls": the side, back and end walls are static
  obstacles avoid_static_obstacles repels.
- Which free attachment site a robot steers to (`site_rank`): "ahead" (default) takes, among
  the sites that tie with the nearest, the one farthest toward the finish line, so sites
  the thesis's picture (8.6, Figure 8.12: the "carrot on a stick" pair driven forward) has
  equally near are not split by the goal frame's tilt; "nearest" takes the nearest (8.3: "an
  attractive vector is generated towards the closest site"). The tie is the most the frame's
  tilt can make of it (`_site_tie`).
- Where the avoid schemas' safety margin M is measured from (`avoid_margin_from`): "surface"
  (default), infinite repulsion where the object's surface is within robot_radius + M of the
  robot's centre, as Clay's domains build it (TeamBots Domains/Forage/forage.java:
  `new v_Avoid_va(1.5, abstract_robot.RADIUS + 0.1, PS_OBS)`); or "centre", within M of the
  centre (docs/model.md section 2 read literally, a margin a robot of radius 0.25 m never reaches).
- The direction of travel that orients the attachment sites (`site_frame`): "goal" (default),
  the observing robot's direction to its goal, the same for every site it computes; or
  "heading", each offering robot's heading (the direction of its last command). The goal frame
  is what a robot knows from its own sensors and does not swing with the noise schema.
- A site is occupied when another robot's centre is within `site_occupied` (0.5 m) of it. A
  robot with no other robot in sensor range, or all sites occupied, gets no formation vector.
- move_to_unit_center attracts to the centroid of the robot and every teammate within sensor
  range (with no teammate in range, the robot itself: no vector).
- Collisions (a trial metric) count contact onsets: a robot comes within `contact_gap` (1 cm)
  of an obstacle's surface, having not been that close the cycle before.
- `rerandomize_worlds` (8.6's proposal, not run in the thesis): obstacles drawn anew every
  trial from the trial's random stream; the starts stay. Replays show the world seed's layout.
- Physics: speed 1 m/s is ten times foraging's, so the drive joint is stiffer (20 N) and
  worlds near a contact step in `physics_substeps` (10) physics steps, keeping robots less
  than 1.5 cm inside obstacles and each other (measured: 12 mm, a robot 0.37 m from a disc
  driven in by its formation within one 0.2 m cycle; tests/test_movement_sim.py).

Array shapes: B worlds, N robots, K obstacles (plus 4 walls, the field's edges).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from analysis.taxonomy import TASKS
from sim import schemas
from sim.params import bound_problems, choice_problems
from sim.physics import PhysicsBatch, PhysicsParams, boundary_away_one

NAME = "movement"

PERFORMANCE_LAST_TRIALS = 50
"""A run's performance is the mean of its last 50 trials (8.5.2, docs/model.md section 5)."""
CLASSIFICATION = TASKS[NAME]

BEHAVIOURS = ("diamond", "line", "column", "no_formation")
DIAMOND, LINE, COLUMN, NO_FORMATION = range(4)

FEATURES: tuple[str, ...] = ()
"""No perceptual features: one state (8.5: "a sequential task with one step")."""
N_STATES = 1

SCHEMAS = (
    "avoid_static_obstacles",
    "avoid_robots",
    "move_to_goal",
    "maintain_formation",
    "move_to_unit_center",
    "noise",
)

GAINS = np.array(
    [
        # avoid_obs avoid_rob goal formation unit_center noise
        [1.1, 1.1, 0.7, 1.3, 0.6, 0.1],  # diamond
        [1.1, 1.1, 0.7, 1.3, 0.6, 0.1],  # line
        [1.1, 1.1, 0.7, 1.3, 0.6, 0.1],  # column
        [1.1, 1.1, 0.7, 0.0, 0.6, 0.1],  # no_formation
    ]
)
"""Table A.3 as behaviours x schemas."""

SITE_ANGLES = {
    DIAMOND: np.deg2rad([45.0, 135.0, -135.0, -45.0]),
    LINE: np.deg2rad([90.0, -90.0]),
    COLUMN: np.deg2rad([0.0, 180.0]),
}
"""Directions of the attachment sites relative to the direction of travel (Figure 8.6)."""
_SITE_ROTATIONS = np.stack([np.exp(1j * np.resize(SITE_ANGLES[f], 4))
                            for f in (DIAMOND, LINE, COLUMN)])
"""(3, 4) unit rotations of the site slots per formation; line and column repeat their two
sites (a duplicate changes no nearest site)."""


@dataclass(frozen=True)
class MovementParams:
    """Task parameters (docs/model.md section 5, Table A.3). Units: m, s, rad."""

    field_length: float = 60.0
    field_width: float = 20.0
    start_x: float = 2.0
    overrun: float = 20.0
    obstacles: int = 30
    obstacle_radius: float = 0.564
    obstacle_zone_start: float = 20.0
    obstacle_zone_end: float = 50.0
    rerandomize_worlds: bool = False
    robot_radius: float = 0.25
    speed: float = 1.0
    dt: float = 0.2
    cap_s: float = 600.0
    start_spacing: float = 2.0
    sensor_range: float = 10.0
    formation_spacing: float = 2.0
    site_occupied: float = 0.5
    site_frame: str = "goal"
    site_rank: str = "ahead"
    field_edges: str = "clamped"
    avoid_margin_from: str = "surface"
    goal_beyond: float = 1000.0
    avoid_obstacle_sphere: float = 2.0
    avoid_obstacle_margin: float = 0.1
    avoid_robot_sphere: float = 2.0
    avoid_robot_margin: float = 0.1
    goal_controlled: float = 0.0
    goal_dead: float = 0.0
    formation_controlled: float = 1.0
    formation_dead: float = 0.0
    unit_controlled: float = 3.0
    unit_dead: float = 2.0
    noise_persistence: float = 5.0
    contact_gap: float = 0.01
    collision_slop: float = 0.002
    physics_substeps: int = 10
    drive_force: float = 20.0

    @property
    def finish_x(self) -> float:
        return self.start_x + self.field_length

    @property
    def arena(self) -> tuple[float, float]:
        return (self.finish_x + self.overrun, self.field_width)

    def margins(self) -> tuple[float, float]:
        """The obstacle and robot safety margins as distances from the robot's centre to the
        object's surface (`avoid_margin_from`)."""
        extra = self.robot_radius if self.avoid_margin_from == "surface" else 0.0
        return self.avoid_obstacle_margin + extra, self.avoid_robot_margin + extra


Params = MovementParams
"""The task's parameters (the uniform task surface, `pipeline.tasks`)."""

_POSITIVE = (
    "field_length", "field_width", "start_x", "overrun", "obstacle_radius", "robot_radius",
    "speed", "dt", "cap_s", "start_spacing", "sensor_range", "formation_spacing", "goal_beyond",
    "avoid_obstacle_sphere", "avoid_robot_sphere", "noise_persistence", "collision_slop",
    "drive_force",
)
_NON_NEGATIVE = (
    "obstacles", "obstacle_zone_start", "site_occupied", "avoid_obstacle_margin",
    "avoid_robot_margin", "goal_controlled", "goal_dead", "formation_controlled",
    "formation_dead", "unit_controlled", "unit_dead", "contact_gap",
)


def parameter_problems(values: dict) -> list[tuple[str, str, str]]:
    """(name, what is wrong, the fix) for each impossible movement parameter value."""
    out = bound_problems(values, _POSITIVE, _NON_NEGATIVE, ("physics_substeps",))
    out += choice_problems(values, {"site_frame": ("goal", "heading"),
                                    "site_rank": ("ahead", "nearest"),
                                    "field_edges": ("clamped", "walls"),
                                    "avoid_margin_from": ("surface", "centre")})
    if not isinstance(values["rerandomize_worlds"], bool):
        out.append(("rerandomize_worlds", "must be true or false", "use true or false"))
    if values["obstacle_zone_end"] > values["field_length"]:
        out.append(("obstacle_zone_end", "lies past the finish line",
                    "make it at most field_length"))
    if values["obstacle_zone_end"] - values["obstacle_zone_start"] < 2 * values["obstacle_radius"]:
        out.append(("obstacle_zone_end", "leaves no room for an obstacle after obstacle_zone_start",
                    "make the zone longer than one obstacle"))
    extra = values["robot_radius"] if values["avoid_margin_from"] == "surface" else 0.0
    for a, b in (("avoid_obstacle_margin", "avoid_obstacle_sphere"),
                 ("avoid_robot_margin", "avoid_robot_sphere")):
        if values[a] + extra >= values[b]:
            what = "robot_radius plus it" if extra else "it"
            out.append((a, f"{what} must be smaller than {b}", f"lower {a}"))
    for zone in ("goal", "formation", "unit"):
        if values[f"{zone}_dead"] > values[f"{zone}_controlled"]:
            out.append((f"{zone}_dead", f"must not exceed {zone}_controlled",
                        f"make {zone}_dead <= {zone}_controlled"))
    return out


def classification(p: MovementParams):
    """Table 4.1 / 9.2 classification of the task (8.2)."""
    return CLASSIFICATION


def max_steps(p: MovementParams) -> int:
    """Control cycles a trial may last: the 10-minute cap."""
    return int(round(p.cap_s / p.dt))


def expected_steps(p: MovementParams) -> int:
    """Typical trial length for cost estimates: the field at 2/3 of full speed."""
    return min(max_steps(p), int(round(1.5 * p.field_length / p.speed / p.dt)))


def cycle_cost(p: MovementParams, learning: bool) -> tuple[float, float, float]:
    """Core-seconds per 1000 planned cycles of a batch's trial, (per batch, per world, per
    robot), for planning, measured on this project's 2-core machine: a trial lasts until its
    slowest world is done (a jam, a timeout), so a robot-step costs several times its
    engine rate; learning adds each robot's queries and updates."""
    if learning:
        return (0.15, 0.0, 15e-3)
    return (0.08, 0.0, 5e-3)


def steps_params(steps: int) -> tuple[tuple[str, float], ...]:
    """Overrides giving trials of `steps` cycles (bench): a field one never crosses in time,
    capped after `steps` cycles."""
    return (("cap_s", steps * 0.2), ("field_length", 1000.0), ("obstacle_zone_end", 50.0),
            ("overrun", 1.0))


def robots_per_world(team_size: int) -> int:
    """Every robot of a world is the team's."""
    return team_size


MIXED_TEAM_SIZES = True
"""Learning teams of different sizes share a batch (`pipeline.tasks`): the worlds' robot arrays
are (B, N) for the largest team, each world's kernels loop over its own robots (`robots`)."""

BATCH_WORLDS = 40
"""The most worlds the planner puts in one batch (`pipeline.study.plan`). Measured on one core
here, 3 trials of all 80 learning runs of full-study (2 rewards x 8 team sizes x 5 worlds,
their worlds restarting one by one): in batches of one team size (10 worlds) 7.2-7.8 s, of 20
mixed worlds 6.5 s, 40 5.8-6.4 s, all 80 in one 6.3 s."""


@dataclass
class Layout:
    """One world's fixed layout (thesis 8.6): discs (K, 3) x, y, radius; starts (N, 2)."""

    discs: np.ndarray
    starts: np.ndarray


def draw_obstacles(p: MovementParams, rng: np.random.Generator) -> np.ndarray:
    """`p.obstacles` non-overlapping discs, uniform in the obstacle zone: (K, 3)."""
    r = p.obstacle_radius
    lo = (p.start_x + p.obstacle_zone_start + r, r)
    hi = (p.start_x + p.obstacle_zone_end - r, p.field_width - r)
    placed: list[np.ndarray] = []
    for _ in range(p.obstacles):
        for _attempt in range(100_000):
            c = rng.uniform(lo, hi)
            if not placed or (np.hypot(*(np.array(placed) - c).T) >= 2 * r).all():
                placed.append(c)
                break
        else:
            raise ValueError("could not place the obstacles: the obstacle zone is too small")
    return np.array([(x, y, r) for x, y in placed], dtype=np.float64).reshape(-1, 3)


def start_positions(p: MovementParams, team_size: int) -> np.ndarray:
    """Line abreast on the start line, start_spacing apart, centred on the width: (N, 2)."""
    y = p.field_width / 2 + p.start_spacing * (np.arange(team_size) - (team_size - 1) / 2)
    return np.stack((np.full(team_size, p.start_x), y), -1)


def make_layout(p: MovementParams, world_rng: np.random.Generator,
                start_rng: np.random.Generator, team_size: int) -> Layout:
    """A world: the obstacles from `world_rng`; the starts are fixed (line abreast, 8.2)."""
    return Layout(draw_obstacles(p, world_rng), start_positions(p, team_size))


def _dashes(name: str, x: float, width: float, colour) -> list[dict]:
    """A line across the field as small squares (zones are discs or squares)."""
    return [{"name": name, "x": float(x), "y": float(y), "shape": "square", "side": 0.3,
             "color": colour} for y in np.arange(0.5, width, 1.0)]


def scene(p: MovementParams, layout: Layout) -> dict:
    """The static scene: the walled field (with its overrun), disc obstacles, and the start and
    finish lines drawn as dashes of 0.3 m squares (zones "start_line", "finish_line")."""
    return {
        "arena": p.arena,
        "obstacles": np.asarray(layout.discs, dtype=np.float64).reshape(-1, 3).copy(),
        "zones": _dashes("start_line", p.start_x, p.field_width, (0.2, 0.7, 0.2, 0.6))
        + _dashes("finish_line", p.finish_x, p.field_width, (0.9, 0.1, 0.1, 0.6)),
        "robot_radius": p.robot_radius,
        "object_radius": 0.0,
        "object_kind_names": [],
    }


def attachment_sites(pos: np.ndarray, frame: np.ndarray, formation: int,
                     spacing: float) -> np.ndarray:
    """The attachment sites robots at `pos` (...) offer, for a direction of travel `frame`
    (... unit complex): (..., S) complex, S = 4 (diamond) or 2 (line, column)."""
    rot = np.exp(1j * SITE_ANGLES[formation])
    return pos[..., None] + spacing * frame[..., None] * rot


@dataclass
class StepEvents:
    """One control cycle, per world and robot.

    crossed: (B, N) bool, robots that crossed the finish line this cycle; crossing_ms: (B, N)
    every robot's crossing time so far (ms, np.inf before it crosses); ended: (B,) bool, worlds
    whose trial ended this cycle; team_ms: (B,) the team time of those worlds (the last
    crossing, or the cap on a timeout), np.inf elsewhere; own_ms: (B, N) each robot's time for
    the terminal reward (its crossing time, or the cap where it did not cross).
    """

    crossed: np.ndarray
    crossing_ms: np.ndarray
    ended: np.ndarray
    team_ms: np.ndarray
    own_ms: np.ndarray


class MovementWorlds:
    """B movement worlds in lockstep for one trial.

    pos (B, N) complex positions; heading (B, N) unit complex; crossing_ms (B, N) (np.inf until
    a robot crosses); done (B,) bool. The layouts may hold teams of different sizes
    (`MIXED_TEAM_SIZES`): N is the largest (or `width`, where larger), robots (B,) each world's
    own, and a world's robots are the first robots[b] columns of every (B, N) array (the rest
    are never stepped, seen or counted).
    """

    def __init__(self, p: MovementParams, layouts: list[Layout],
                 noise_rngs: list[np.random.Generator], width: int = 0) -> None:
        self.p = p
        self.B = B = len(layouts)
        self.robots = np.array([len(lay.starts) for lay in layouts], dtype=np.int64)
        self.N = N = max(int(self.robots.max()), width)
        if p.rerandomize_worlds:
            discs = [draw_obstacles(p, rng) for rng in noise_rngs]
        else:
            discs = [lay.discs for lay in layouts]
        self.discs = discs
        k = max((len(d) for d in discs), default=0)
        self._centre = np.full((B, k), np.inf + 0j)  # padded with discs at infinity
        self._radius = np.zeros((B, k))
        for b, d in enumerate(discs):
            self._centre[b, : len(d)] = d[:, 0] + 1j * d[:, 1]
            self._radius[b, : len(d)] = d[:, 2]
        self.physics = PhysicsBatch(
            p.arena, discs, [lay.starts for lay in layouts],
            PhysicsParams(radius=p.robot_radius, max_force=p.drive_force,
                          collision_slop=p.collision_slop, substeps=p.physics_substeps),
        )
        self.pos = np.zeros((B, N), dtype=np.complex128)
        self.pos[:, : self.physics.n_robots] = self.physics.read()
        self.heading = np.ones((B, N), dtype=np.complex128)
        self.behaviour = np.full((B, N), -1, dtype=np.int64)
        self.step_index = np.zeros(B, dtype=np.int64)
        self.crossing_ms = np.full((B, N), np.inf)
        self.done = np.zeros(B, dtype=bool)
        self.timed_out = np.zeros(B, dtype=bool)
        self.collisions = np.zeros(B, dtype=np.int64)
        self._touching = np.zeros((B, N, k), dtype=bool)
        self._max_steps = max_steps(p)
        self._noise_period = max(1, int(round(p.noise_persistence / p.dt)))
        draws = self._max_steps // self._noise_period + 1
        self._noise = schemas.noise_draws(noise_rngs, self.robots, draws, N)  # (draws, B, N)
        self._goal = complex(p.finish_x + p.goal_beyond, p.field_width / 2)
        self._horizon = 4 * p.speed * p.dt
        self._everyone = np.ones(B, dtype=bool)
        self._vectors = np.zeros((B, N, len(SCHEMAS)), dtype=np.complex128)
        self._targets = np.full((B, N), np.nan + 1j * np.nan)
        self._fine = np.ones(B, dtype=bool)
        self.stepped_finely = np.ones(B, dtype=bool)  # the worlds the last step drove finely
        self._velocity = np.zeros((B, N), dtype=np.complex128)
        self._site = np.zeros((B, N), dtype=np.complex128)  # the cycle kernel's scratch
        self._has = np.zeros((B, N), dtype=bool)
        self._cap_ms = p.cap_s * 1000.0

    _PER_WORLD = ("pos", "heading", "behaviour", "step_index", "crossing_ms", "done",
                  "timed_out", "collisions", "_vectors", "_targets", "_fine", "_velocity",
                  "_site", "_has")
    """Arrays with one row per world (B, ...), all of a world's trial state but its discs,
    noise and physics."""

    def restart(self, b: int, layout: Layout, noise_rng: np.random.Generator) -> None:
        """World b starts a new trial in `layout` with the trial's own draws (`noise_rng`), as
        it would in a fresh batch (the engine's slots: a world that has crossed starts its
        next trial while the others play on). Builds that world alone and takes its state."""
        fresh = MovementWorlds(self.p, [layout], [noise_rng], width=self.N)
        if fresh.robots[0] != self.robots[b]:
            raise ValueError("a restarted world must keep its team size")
        for name in self._PER_WORLD:
            getattr(self, name)[b] = getattr(fresh, name)[0]
        self._noise[:, b] = fresh._noise[:, 0]
        self.discs[b] = fresh.discs[0]
        k, fresh_k = self._centre.shape[1], fresh._centre.shape[1]
        if fresh_k > k:  # more discs than any world so far (rerandomize_worlds): pad wider
            pad = fresh_k - k
            self._centre = np.pad(self._centre, ((0, 0), (0, pad)), constant_values=np.inf)
            self._radius = np.pad(self._radius, ((0, 0), (0, pad)))
            self._touching = np.pad(self._touching, ((0, 0), (0, 0), (0, pad)))
        self._centre[b] = np.inf + 0j
        self._radius[b] = 0.0
        self._touching[b] = False
        self._centre[b, :fresh_k] = fresh._centre[0]
        self._radius[b, :fresh_k] = fresh._radius[0]
        self.physics.replace(b, fresh.physics)

    # --- perception -------------------------------------------------------------------------

    def observe(self) -> np.ndarray:
        """(B, N) states: all 0 (one state)."""
        return np.zeros((self.B, self.N), dtype=np.int64)

    def formation_targets(self, behaviour: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """detect_formation_position (8.3): the free attachment site each robot steers to
        (the nearest, or with `site_rank` "ahead" the one farthest ahead among near ties).

        Returns (site (B, N) complex, has (B, N) bool); robots in no_formation, or with no
        free site of another robot in sensor range, have has = False (and site = their own
        position). `_formation_kernel`.
        """
        p = self.p
        site = np.zeros((self.B, self.N), dtype=np.complex128)
        has = np.zeros((self.B, self.N), dtype=bool)
        _formation_kernel(self.robots, self.pos, self.heading,
                          np.ascontiguousarray(behaviour, np.int64),
                          self._goal, p.site_frame == "heading", _SITE_ROTATIONS,
                          p.formation_spacing, p.sensor_range, p.site_occupied,
                          p.site_rank == "ahead", site, has)
        return site, has

    def site_error(self, behaviour: np.ndarray) -> np.ndarray:
        """(B, N) distance from each robot to the nearest site offered by another robot in
        range, counting the robot itself as not occupying it (0 when it sits on one)."""
        site, has = self.formation_targets(behaviour)
        return np.where(has, np.abs(site - self.pos), np.nan)

    def static_gaps(self) -> np.ndarray:
        """Surface gaps from every robot to the four walls and each obstacle: (B, N, 4 + K)
        (1e9 for the padding of worlds with fewer obstacles)."""
        gap = np.zeros((self.B, self.N, 4 + self._centre.shape[1]))
        _static_gaps_kernel(self.robots, self.pos, self._centre, self._radius, *self.p.arena,
                            self.p.robot_radius, gap)
        return gap

    def schema_vectors(self, behaviour: np.ndarray) -> np.ndarray:
        """Every schema of SCHEMAS for every robot: (B, N, 6) complex (`_cycle_kernel`)."""
        self._cycle(np.maximum(behaviour, 0), None)
        return self._vectors

    def _cycle(self, behaviour: np.ndarray, live: np.ndarray | None) -> None:
        """The schemas of behaviours (B, N) (>= 0) into `_vectors`, the attachment site each
        robot steers to into `_targets` (NaN where none) and the worlds to step finely into
        `_fine`; with live (B,) bool, also the commands of live worlds' robots into `_velocity`
        (zero in the others) and the headings of robots that move."""
        p = self.p
        noise_k = np.minimum(self.step_index // self._noise_period, len(self._noise) - 1)
        obstacle_margin, robot_margin = p.margins()
        _cycle_kernel(
            self.robots, self.pos, self.heading, behaviour, self._noise[noise_k, np.arange(self.B)],
            self._centre, self._radius, *p.arena, p.robot_radius, self._horizon,
            p.avoid_obstacle_sphere, obstacle_margin, p.avoid_robot_sphere, robot_margin,
            self._goal, p.goal_controlled, p.goal_dead,
            p.formation_controlled, p.formation_dead, p.unit_controlled, p.unit_dead,
            p.sensor_range, p.site_frame == "heading", _SITE_ROTATIONS, p.formation_spacing,
            p.site_occupied, p.site_rank == "ahead", p.field_edges == "walls",
            GAINS, p.speed, live is not None,
            self._everyone if live is None else live,
            self._vectors, self._targets, self._fine, self._velocity, self._site, self._has)

    # --- one cycle --------------------------------------------------------------------------

    def step(self, behaviour: np.ndarray) -> StepEvents:
        """One control cycle with the behaviours (B, N); worlds already done stand still."""
        p = self.p
        live = ~self.done
        behaviour = np.where(live[:, None], behaviour, self.behaviour)
        self.behaviour = behaviour.copy()
        self._cycle(np.maximum(behaviour, 0), live)
        before = self.pos
        self.stepped_finely = self._fine & live
        after = self.physics.drive_read(self._velocity, p.dt, self.stepped_finely)
        crossed = np.zeros((self.B, self.N), dtype=bool)
        ended = np.zeros(self.B, dtype=bool)
        team = np.full(self.B, np.inf)
        _rules_kernel(self.robots, live, before, after, self.step_index, p.dt, self._centre,
                      self._radius, *p.arena, p.robot_radius, p.contact_gap, self._touching,
                      self.collisions, p.finish_x, self.crossing_ms, self._max_steps, self._cap_ms,
                      self.timed_out, self.done, crossed, ended, team)
        self.pos = after  # the worlds that played moved; the others kept `before`
        own = np.minimum(self.crossing_ms, self._cap_ms)
        return StepEvents(crossed, self.crossing_ms.copy(), ended, team, own)

    def team_ms(self) -> np.ndarray:
        """(B,) the team time so far: the last crossing, the cap where some robot has not."""
        own = np.arange(self.N) < self.robots[:, None]  # (B, N) each world's own robots
        crossing = np.where(own, self.crossing_ms, -np.inf)
        return np.where((np.isfinite(self.crossing_ms) | ~own).all(-1), crossing.max(-1),
                        self._cap_ms)

    # --- the uniform task surface (pipeline.tasks) -----------------------------------------

    @property
    def n_robots(self) -> int:
        return self.N

    def performance(self) -> np.ndarray:
        """(B,) -(team time) in ms (eq. 8.1); a timeout's team time is the cap."""
        return -self.team_ms()

    def trial_metrics(self) -> list[dict[str, float]]:
        """Per world: team time (ms), timeout (0/1), obstacle collisions, robots that crossed."""
        team = self.team_ms()
        crossed = np.isfinite(self.crossing_ms).sum(-1)
        return [{"team_time_ms": float(team[b]), "timeouts": float(self.timed_out[b]),
                 "collisions": float(self.collisions[b]), "crossed": float(crossed[b])}
                for b in range(self.B)]

    def robot_metrics(self) -> list[dict[str, np.ndarray]]:
        """Per world: each robot's crossing time in ms (-1: did not cross) and the formation it
        used (index into BEHAVIOURS; the learners' choices)."""
        ms = np.where(np.isfinite(self.crossing_ms), self.crossing_ms, -1.0)
        return [{"crossing_ms": ms[b, :n].copy(), "formation": self.behaviour[b, :n].copy()}
                for b, n in enumerate(self.robots)]

    def step_events(self, ev: StepEvents) -> list[tuple[str, np.ndarray, np.ndarray,
                                                        np.ndarray, np.ndarray]]:
        """Crossings as ("crossing", world, robot, time in ms (rounded), place (0 = first))."""
        if not ev.crossed.any():
            return []
        bi, ni = np.nonzero(ev.crossed)
        ms = ev.crossing_ms[bi, ni]
        # Place: robots of the world that crossed before, or earlier within this cycle.
        before = (ev.crossing_ms[bi] < ms[:, None]).sum(-1)
        ties = (ev.crossed[bi] & (ev.crossing_ms[bi] == ms[:, None])
                & (np.arange(self.N)[None, :] < ni[:, None])).sum(-1)
        return [("crossing", bi, ni, np.rint(ms).astype(np.int64), before + ties)]

    def trace_raw(self) -> tuple[np.ndarray, ...]:
        """What a traced step records, as it is (the engine copies it): robot positions,
        headings and the attachment site each robot steered to this cycle (NaN where none: in
        no_formation, or no free site in range; 8.3), each (B, N) complex."""
        return self.pos, self.heading, self._targets

    @staticmethod
    def trace_decode(raw: tuple[np.ndarray, ...]) -> dict[str, np.ndarray | None]:
        """One world's recorded steps (`trace_raw`'s arrays, each (T, N)) as a trace's columns:
        robot_xy (T, N, 2), robot_heading (T, N) radians, robot_target (T, N, 2); no objects."""
        pos, heading, targets = raw
        T = len(pos)
        return {"robot_xy": schemas.as_xy(pos), "robot_heading": np.angle(heading),
                "object_xy": np.zeros((T, 0, 2)), "object_active": np.zeros((T, 0), dtype=bool),
                "robot_target": schemas.as_xy(targets)}

    def object_kinds(self) -> np.ndarray:
        return np.zeros((self.B, 0), dtype=np.int64)


Worlds = MovementWorlds
"""The task's batched worlds (the uniform task surface, `pipeline.tasks`)."""


# --- kernels (numba, compiled once and cached on disk; sim.schemas has the scalar schemas) -----


@njit(cache=True)
def _static_gaps_kernel(robots, pos, centre, radius, width, height, robot_radius, gap):
    """Surface gaps (B, N, 4 + K) of every robot (world b's first robots[b]) to the walls and
    discs."""
    for b in range(pos.shape[0]):
        for n in range(robots[b]):
            for k in range(gap.shape[2]):
                away = boundary_away_one(pos[b, n], k, centre[b], radius[b], width, height)
                gap[b, n, k] = schemas.length_one(away) - robot_radius


@njit(cache=True)
def _rules_kernel(robots, live, before, pos, step_index, dt, centre, radius, width, height,
                  robot_radius, contact_gap, touching, collisions, finish_x, crossing_ms,
                  max_steps, cap_ms, timed_out, done, crossed, ended, team):
    """The rules after a cycle's physics, for the worlds that played (live (B,)): positions
    (pos (B, N) complex, the new ones; `before` kept where not live), the cycle counted
    (step_index (B,)), obstacle contact onsets (a robot's surface within contact_gap of a disc;
    touching (B, N, K), collisions (B,)), finish-line crossings at the interpolated time
    (crossing_ms (B, N), np.inf before; crossed (B, N) this cycle), and the trial's end when
    every robot has crossed or at max_steps (a timeout): ended, done, timed_out (B,), and the
    team time of the ended worlds (team (B,): the last crossing, or the cap). robots (B,):
    each world's robots (its first columns)."""
    B = pos.shape[0]
    K = touching.shape[2]
    for b in range(B):
        N = robots[b]
        if not live[b]:
            for n in range(N):
                pos[b, n] = before[b, n]
            continue
        t0 = step_index[b] * dt
        step_index[b] += 1
        for n in range(N):
            for k in range(K):
                away = boundary_away_one(pos[b, n], 4 + k, centre[b], radius[b], width, height)
                now = schemas.length_one(away) - robot_radius <= contact_gap
                if now and not touching[b, n, k]:
                    collisions[b] += 1
                touching[b, n, k] = now
        all_in = True
        last = -np.inf
        for n in range(N):
            x0, x1 = before[b, n].real, pos[b, n].real
            if not np.isfinite(crossing_ms[b, n]) and x1 >= finish_x:
                crossed[b, n] = True
                frac = (finish_x - x0) / (x1 - x0 if x1 > x0 else 1.0)
                frac = min(max(frac, 0.0), 1.0)
                crossing_ms[b, n] = (t0 + frac * dt) * 1000.0
            if np.isfinite(crossing_ms[b, n]):
                last = max(last, crossing_ms[b, n])
            else:
                all_in = False
        capped = not all_in and step_index[b] >= max_steps
        if all_in or capped:
            ended[b] = True
            done[b] = True
            timed_out[b] |= capped
            team[b] = last if all_in else cap_ms


@njit(cache=True)
def _formation_kernel(robots, pos, heading, behaviour, goal, by_heading, rotations, spacing,
                      sensor_range, site_occupied, ahead, site, has):
    """detect_formation_position (8.3) for every robot: the nearest attachment site, of the
    formation of the robot's behaviour (rotations (3, 4)), offered by another robot within
    sensor range and not occupied (no robot but the observer within site_occupied of it). Sites
    are oriented by the observer's direction to the goal, or by the offerer's heading
    (by_heading). With `ahead`, the site of largest x among those that tie with the nearest
    (`_site_tie`). Ties go to the nearer, then the lower (offerer, slot). Writes site (B, N)
    (the robot's own position where none) and has (B, N) (False also in no_formation).
    robots (B,): each world's robots (its first columns)."""
    slots = 4 * pos.shape[1]
    near = np.empty(slots)  # the free sites' distances and places, one robot at a time
    spots = np.empty(slots, dtype=np.complex128)
    for b in range(pos.shape[0]):
        N = robots[b]
        for i in range(N):
            here = pos[b, i]
            form = min(max(behaviour[b, i], 0), 2)
            to_goal = goal - here
            frame_i = schemas.unit_one(to_goal, schemas.length_one(to_goal))
            best = np.inf
            found = here
            free = 0
            for j in range(N):
                if j == i or schemas.length_one(pos[b, j] - here) > sensor_range:
                    continue
                frame = heading[b, j] if by_heading else frame_i
                for slot in range(4):
                    spot = pos[b, j] + spacing * frame * rotations[form, slot]
                    occupied = False
                    for k in range(N):
                        if k != i and schemas.length_one(spot - pos[b, k]) <= site_occupied:
                            occupied = True
                            break
                    if occupied:
                        continue
                    d = schemas.length_one(spot - here)
                    near[free] = d
                    spots[free] = spot
                    free += 1
                    if d < best:
                        best = d
                        found = spot
            if ahead:
                tie = _site_tie(frame_i, spacing)
                found = _ahead_of(near, spots, free, best, tie, found)
            has[b, i] = best < np.inf and behaviour[b, i] != NO_FORMATION
            site[b, i] = found if has[b, i] else here


@njit(cache=True)
def _site_tie(frame, spacing):
    """Distances to two sites this close tie: a frame (unit complex) at angle t from the field's
    axis moves each site at the formation spacing s by 2 s sin(t / 2) from where the field's
    axis puts it, so the difference of two sites' distances by at most 4 s sin(t / 2)."""
    return 4.0 * spacing * np.sqrt(max(1.0 - frame.real, 0.0) / 2.0)


@njit(cache=True)
def _ahead_of(near, spots, free, best, tie, nearest):
    """Of the first `free` sites (distances `near`, places `spots`), the one of largest x among
    those within `tie` of the nearest distance `best` (`nearest`, its place, where none is
    farther ahead)."""
    found = nearest
    for c in range(free):
        if near[c] <= best + tie and spots[c].real > found.real:
            found = spots[c]
    return found


@njit(cache=True)
def _cycle_kernel(robots, pos, heading, behaviour, noise, centre, radius, width, height,
                  robot_radius, horizon, obstacle_sphere, obstacle_margin, robot_sphere,
                  robot_margin, goal, goal_controlled, goal_dead, formation_controlled,
                  formation_dead, unit_controlled, unit_dead, sensor_range, by_heading,
                  rotations, spacing, site_occupied, ahead, walls, gains, speed, steer,
                  live, vectors, targets, fine, velocity, site, has):
    """The schemas of Table A.3 (`SCHEMAS` order) for every robot, and with `steer` the
    commands (zero in worlds not `live`) and headings.

    pos, heading, noise (B, N) complex; behaviour (B, N) int >= 0; centre (B, K) complex,
    radius (B, K) (padding: centre at infinity); gains (4, 6). The margins are distances from
    the robot's centre to the object's surface; the field's edges repel only with `walls`
    (`field_edges`). Writes vectors (B, N, 6),
    targets (B, N) (the attachment site steered to, NaN where none), fine (B,) (worlds with a
    robot within `horizon` of a wall, disc or robot) and, with steer, velocity (B, N) and
    headings; site, has (B, N) are scratch. robots (B,): each world's robots (its first
    columns).
    """
    B = pos.shape[0]
    _formation_kernel(robots, pos, heading, behaviour, goal, by_heading, rotations, spacing,
                      sensor_range, site_occupied, ahead, site, has)
    # a disc whose edge lies farther than `reach` (with a margin for rounding) neither repels
    # (its term is exactly +0: skipping it changes no bit) nor asks for fine steps
    reach = max(obstacle_sphere, horizon + robot_radius) * (1.0 + 1e-9) + 1e-9
    for b in range(B):
        fine[b] = False
        N = robots[b]
        for n in range(N):
            here = pos[b, n]
            total = 0j
            largest = 0.0
            for k in range(4 + centre.shape[1]):
                if k >= 4:  # the disc's edge is at least max(|dx|, |dy|) - radius away
                    c = centre[b, k - 4]
                    if max(abs(here.real - c.real), abs(here.imag - c.imag)) \
                            - radius[b, k - 4] > reach:
                        continue
                away = boundary_away_one(here, k, centre[b], radius[b], width, height)
                length = schemas.length_one(away)
                if length - robot_radius < horizon:
                    fine[b] = True
                if k < 4 and not walls:
                    continue
                mag = schemas.avoid_magnitude_one(length, obstacle_sphere, obstacle_margin)
                total, largest = schemas.avoid_term_one(total, largest, away, length, mag)
            vectors[b, n, 0] = schemas.clip_sum_one(total, largest)
            total = 0j
            largest = 0.0
            members = here
            count = 1
            for j in range(N):
                if j == n:
                    continue
                between = here - pos[b, j]
                centres = schemas.length_one(between)
                if centres - 2 * robot_radius < horizon:
                    fine[b] = True
                if centres <= sensor_range:
                    members += pos[b, j]
                    count += 1
                mag = schemas.avoid_magnitude_one(centres - robot_radius, robot_sphere,
                                                  robot_margin)
                total, largest = schemas.avoid_term_one(total, largest, between, centres, mag)
            vectors[b, n, 1] = schemas.clip_sum_one(total, largest)
            vectors[b, n, 2] = schemas.attract_one(goal - here, goal_controlled, goal_dead)
            if has[b, n]:
                vectors[b, n, 3] = schemas.attract_one(site[b, n] - here, formation_controlled,
                                                       formation_dead)
                targets[b, n] = site[b, n]
            else:
                vectors[b, n, 3] = 0j
                targets[b, n] = complex(np.nan, np.nan)
            centroid = schemas.scale_one(members, 1.0 / count)
            vectors[b, n, 4] = schemas.attract_one(centroid - here, unit_controlled, unit_dead)
            vectors[b, n, 5] = noise[b, n]
            if steer:
                v = 0j
                if live[b]:
                    v = schemas.assemblage_one(vectors[b, n], gains[behaviour[b, n]], speed,
                                               schemas.CLIP)
                velocity[b, n] = v
                moving = schemas.length_one(v)
                if moving > 0.0:
                    heading[b, n] = schemas.unit_one(v, moving)
