"""Multi-foraging (thesis chapter 6, Table A.1; SPEC.md section 3).

Robots find red and blue attractors, grasp them and deliver each to the bin of its colour.
Performance is the number of attractors delivered in a trial (thesis 6.1.2).

Choices where the thesis and the spec are silent (each a parameter):
- Attractors are not physical bodies: robots pass over attractors lying on the floor. A carried
  attractor sits at the gripper, one robot radius plus one attractor radius ahead of the robot
  along its heading, and is dropped there when the gripper opens.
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
  attractors inside or outside the zone while ignoring the others"): a robot flagged
  `outside_only` (a roamer) steers to and captures only attractors outside the home zone, so it
  does not re-grab what it has just handed off on the zone's boundary; one flagged
  `inside_only` (the sorter, "responsible for collecting attractors within a three meter
  circle", 6.2) only attractors inside it. The perceptual features stay those of Table 6.2.

Array shapes: B worlds, N robots, M attractors, K obstacles (plus 4 walls).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from analysis.taxonomy import TASKS
from sim import schemas
from sim.params import bound_problems, choice_problems
from sim.physics import PhysicsBatch, PhysicsParams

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


@dataclass(frozen=True)
class ForagingParams:
    """Task parameters (SPEC.md section 3, Table A.1). Units: m, s, rad."""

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
    "clip" as SPEC.md section 2 and Clay's code, "normalise" as chapter 2's words."""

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
    out += choice_problems(values, {"vector_sum": schemas.VECTOR_SUMS})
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


def steps_params(steps: int) -> tuple[tuple[str, int], ...]:
    """Parameter overrides for trials of `steps` control cycles."""
    return (("trial_steps", steps),)


def robots_per_world(team_size: int) -> int:
    """Every robot of a world is the team's."""
    return team_size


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
    matching bin (for R_shaped).
    """

    picked: np.ndarray
    dropped: np.ndarray
    delivered: np.ndarray
    attractor: np.ndarray
    progress: np.ndarray


class ForagingWorlds:
    """B foraging worlds in lockstep for one trial, reset to their layouts.

    Positions are complex x + iy. State: pos (B, N) robots; heading (B, N) unit complex, the
    direction of each robot's last non-zero command; attractors (B, M) positions; status (B, M)
    ON_FLOOR / CARRIED / DELIVERED; holding (B, N) index of the carried attractor or -1;
    held_colour (B, N) its colour or -1.
    noise_rngs: one Generator per world, for the noise schema's directions this trial.
    outside_only, inside_only: optional (N,) bool (every world) or (B, N) bool (one row per world,
    when the worlds of a batch hold different teams), the robots that steer to and capture only
    attractors outside (territorial roamers) or inside (the sorter) the home zone, thesis 6.2.2;
    None: none of them.
    """

    def __init__(
        self,
        p: ForagingParams,
        layouts: list[Layout],
        noise_rngs: list[np.random.Generator],
        outside_only: np.ndarray | None = None,
        inside_only: np.ndarray | None = None,
    ):
        self.p = p
        self.B = B = len(layouts)
        self.N = N = len(layouts[0].starts)
        self.M = len(layouts[0].attractors)
        discs = np.stack([np.asarray(lay.discs, float).reshape(-1, 3) for lay in layouts])
        self._disc_centre = (discs[..., 0] + 1j * discs[..., 1])[:, None, :]  # (B, 1, K)
        self._disc_radius = discs[:, None, :, 2]  # (B, 1, K)
        none = np.zeros(N, dtype=bool)
        self.outside_only = np.broadcast_to(
            np.asarray(none if outside_only is None else outside_only, bool), (B, N))
        self.inside_only = np.broadcast_to(
            np.asarray(none if inside_only is None else inside_only, bool), (B, N))
        self._scoped = bool((self.outside_only | self.inside_only).any())
        xy = np.stack([lay.attractors for lay in layouts])  # (B, M, 2)
        self.attractors = xy[..., 0] + 1j * xy[..., 1]
        self.colours = np.stack([lay.colours for lay in layouts])  # (B, M)
        self.status = np.full((B, self.M), ON_FLOOR, dtype=np.int8)
        self.holding = np.full((B, N), -1, dtype=np.int64)
        self.held_colour = np.full((B, N), -1, dtype=np.int64)
        self.physics = PhysicsBatch(
            (p.arena_width, p.arena_height),
            [lay.discs for lay in layouts],
            np.stack([lay.starts for lay in layouts]),
            PhysicsParams(
                radius=p.robot_radius,
                max_force=p.drive_force,
                collision_slop=p.collision_slop,
                substeps=p.physics_substeps,
            ),
        )
        self.pos = self.physics.read()
        self.heading = np.ones((B, N), dtype=np.complex128)
        self.step_index = 0
        self._noise_period = max(1, int(round(p.noise_persistence / p.dt)))
        draws = p.trial_steps // self._noise_period + 1
        angles = np.stack([rng.uniform(0.0, 2 * np.pi, size=(draws, N)) for rng in noise_rngs], 1)
        self._noise = schemas.noise(angles)  # (draws, B, N)
        self._red = (self.colours == RED)[:, None, :]
        self._home = complex(*p.home)
        self._bins = p.bins[:, 0] + 1j * p.bins[:, 1]  # (2,) red, blue
        self._cos_half_fov = np.cos(p.field_of_view / 2)
        self._bidx = np.arange(B)[:, None]
        self._nidx = np.arange(N)[None, :]
        self._eye = np.eye(N, dtype=bool)
        self._last_bin_dist = np.zeros((B, N))
        self._counts = np.zeros((B, 3), dtype=np.int64)  # pickups, drops, deliveries
        # Worlds where some robot is this close to a wall, an obstacle or another robot step
        # their physics finely this cycle (two robots closing at full speed, with the one-cycle
        # lag of the drive joint, cover 4 * speed * dt).
        self._contact_horizon = 4 * p.speed * p.dt

    # --- perception -------------------------------------------------------------------------

    def observe(self) -> np.ndarray:
        """Perceptual features packed into the 9-bit state of Table 6.2: (B, N) int64.

        Vision (thesis 3.5, 6.3): attractors on the floor within vision_range and within half the
        field of view of the heading. Also keeps the nearest visible red and blue attractor for
        the move_to schemas of this cycle.
        """
        p = self.p
        rel = self.attractors[:, None, :] - self.pos[:, :, None]  # (B, N, M)
        dist = np.abs(rel)
        ahead = (rel * self.heading[..., None].conj()).real
        seen = (
            (self.status == ON_FLOOR)[:, None, :]
            & (dist <= p.vision_range)
            & (ahead >= dist * self._cos_half_fov)
        )
        outside = (np.abs(self.attractors - self._home) > p.home_zone_radius)[:, None, :]
        seen_red, seen_blue = seen & self._red, seen & ~self._red
        # Territorial robots steer only to attractors on their side of the zone's boundary.
        targets = self._in_scope(outside) if self._scoped else seen
        self._to_red = self._nearest(rel, dist, seen_red & targets)
        self._to_blue = self._nearest(rel, dist, seen_blue & targets)
        held = self.held_colour
        d_bins = np.abs(self.pos[..., None] - self._bins)  # (B, N, 2)
        bits = np.stack(
            (
                seen_red.any(-1),
                seen_blue.any(-1),
                (seen_red & outside).any(-1),
                (seen_blue & outside).any(-1),
                held == RED,
                held == BLUE,
                np.abs(self.pos - self._home) <= p.home_zone_radius,
                d_bins[..., 0] <= p.close_to_bin,
                d_bins[..., 1] <= p.close_to_bin,
            ),
            axis=-1,
        )
        return bits @ _BIT_WEIGHTS

    def _in_scope(self, outside: np.ndarray,
                  robots: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Which attractors robots may go for. outside: (B, 1, M) with every robot, or (G, M)
        with robots = (worlds, robots) (G,) indices, True for attractors outside the zone.
        Returns (B, N, M) or (G, M): False where a roamer meets an inside one or the sorter an
        outside one."""
        if robots is None:
            roamer, sorter = self.outside_only[:, :, None], self.inside_only[:, :, None]
        else:
            roamer, sorter = self.outside_only[robots][:, None], self.inside_only[robots][:, None]
        return ~(roamer & ~outside) & ~(sorter & outside)

    def _nearest(self, rel: np.ndarray, dist: np.ndarray, seen: np.ndarray) -> np.ndarray:
        """Vector to the nearest attractor in `seen` (B, N, M), zero where none: (B, N)."""
        if self.M == 0:
            return np.zeros(seen.shape[:2], dtype=np.complex128)
        k = np.where(seen, dist, np.inf).argmin(-1)
        vec = rel[self._bidx, self._nidx, k]
        return np.where(seen[self._bidx, self._nidx, k], vec, 0.0)

    def _static_away(self) -> tuple[np.ndarray, np.ndarray]:
        """Vectors from the closest point of each wall and obstacle to each robot, and the
        surface gaps (robot edge to wall or obstacle; np.inf beyond sonar range):
        (B, N, 4 + K) complex, (B, N, 4 + K)."""
        p = self.p
        x, y = self.pos.real[..., None], self.pos.imag[..., None]
        walls = np.concatenate((x + 0j, x - p.arena_width, 1j * y, 1j * (y - p.arena_height)), -1)
        # Closest point of each disc: on the line from its centre to the robot, one radius out.
        from_centre = self.pos[..., None] - self._disc_centre  # (B, N, K)
        d = np.abs(from_centre)
        discs = from_centre * ((d - self._disc_radius) / np.where(d > 0.0, d, 1.0))
        away = np.concatenate((walls, discs), axis=-1)
        gap = np.abs(away) - p.robot_radius
        return away, np.where(gap <= p.sonar_range, gap, np.inf)

    def schema_vectors(self) -> np.ndarray:
        """Every motor schema of SCHEMAS computed once for every robot: (B, N, 10) complex.

        The avoid schemas take r from the robot's centre to the closest point of the wall,
        obstacle or other robot (Appendix A); contact detection takes the surface gaps.
        """
        p = self.p
        away, gap = self._static_away()
        between = self.pos[:, :, None] - self.pos[:, None, :]  # (B, N, N) from robot j to i
        centres = np.where(self._eye, np.inf, np.abs(between))
        r_static = gap + p.robot_radius  # centre to closest point (np.inf stays np.inf)
        r_rob = centres - p.robot_radius  # centre to the closest point of the other's body
        horizon = self._contact_horizon
        self._fine = (gap < horizon).any(axis=(1, 2)) | (
            centres - 2 * p.robot_radius < horizon
        ).any(axis=(1, 2))
        from_home = self.pos - self._home
        from_bins = self.pos[..., None] - self._bins  # (B, N, 2)
        return np.stack(
            (
                self._noise[self.step_index // self._noise_period],
                schemas.avoid(away, r_static, p.avoid_sphere, p.avoid_margin),
                schemas.avoid(between, r_rob, p.avoid_sphere, p.avoid_margin),
                schemas.repel_zone(from_home[..., None], p.avoid_home_sphere),
                schemas.attract(-from_home, p.home_controlled, p.home_dead),
                schemas.repel_zone(from_bins, p.avoid_delivered_sphere),
                schemas.attract(self._to_red, p.attractor_controlled, p.attractor_dead),
                schemas.attract(self._to_blue, p.attractor_controlled, p.attractor_dead),
                schemas.attract(-from_bins[..., 0], p.bin_controlled, p.bin_dead),
                schemas.attract(-from_bins[..., 1], p.bin_controlled, p.bin_dead),
            ),
            axis=-1,
        )

    # --- rules ------------------------------------------------------------------------------

    def _gripper(self, bi: np.ndarray, ni: np.ndarray) -> np.ndarray:
        """Where a carried attractor sits: ahead of robots (bi, ni) along their headings."""
        reach = self.p.robot_radius + self.p.attractor_radius
        return self.pos[bi, ni] + reach * self.heading[bi, ni]

    def step(self, behaviour: np.ndarray) -> StepEvents:
        """One control cycle with the selected behaviours (B, N); returns the cycle's events.

        Order (SPEC.md 3): the gripper opens for robots whose active behaviour is wander or
        stay_near_home (drop or delivery where the attractor then lies, a delivery when its
        centre is in the square delivery area of its colour); the assemblages drive the robots;
        carried attractors follow their grippers; robots acquiring a colour capture the nearest
        such attractor within robot radius + grip reach (outside_only / inside_only robots: the
        nearest one outside / inside the home zone).
        """
        p = self.p
        B, N = self.B, self.N
        dropped = np.zeros((B, N), bool)
        delivered = np.zeros((B, N), bool)
        picked = np.zeros((B, N), bool)
        attractor = np.full((B, N), -1, dtype=np.int64)
        progress = np.zeros((B, N), dtype=np.int8)

        opening = (self.holding >= 0) & ((behaviour == WANDER) | (behaviour == STAY_NEAR_HOME))
        if opening.any():
            bi, ni = np.nonzero(opening)
            k = self.holding[bi, ni]
            off = self.attractors[bi, k] - self._bins[self.colours[bi, k]]
            half = p.bin_side / 2
            inside = (np.abs(off.real) <= half) & (np.abs(off.imag) <= half)
            self.status[bi, k] = np.where(inside, DELIVERED, ON_FLOOR)
            delivered[bi, ni] = inside
            dropped[bi, ni] = ~inside
            attractor[bi, ni] = k
            self.holding[bi, ni] = -1
            self.held_colour[bi, ni] = -1

        velocity = schemas.combine(self.schema_vectors(), GAINS[behaviour], p.speed, p.vector_sum)
        speed = np.abs(velocity)
        self.heading = np.where(
            speed > 0.0, velocity / np.where(speed > 0.0, speed, 1.0), self.heading
        )
        self.physics.drive(velocity, p.dt, self._fine)
        self.pos = self.physics.read()
        self.step_index += 1

        carrying = self.holding >= 0
        if carrying.any():
            bi, ni = np.nonzero(carrying)
            k = self.holding[bi, ni]
            self.attractors[bi, k] = self._gripper(bi, ni)
            d_now = np.abs(self.pos[bi, ni] - self._bins[self.colours[bi, k]])
            progress[bi, ni] = np.sign(self._last_bin_dist[bi, ni] - d_now).astype(np.int8)
            self._last_bin_dist[bi, ni] = d_now

        wants = np.where(
            behaviour == ACQUIRE_RED, RED, np.where(behaviour == ACQUIRE_BLUE, BLUE, -1)
        )
        grasping = (wants >= 0) & (self.holding < 0)
        if grasping.any():
            gb, gn = np.nonzero(grasping)
            d = np.abs(self.attractors[gb] - self.pos[gb, gn][:, None])  # (G, M)
            ok = (
                (d <= p.robot_radius + p.grip_reach)
                & (self.status[gb] == ON_FLOOR)
                & (self.colours[gb] == wants[gb, gn][:, None])
            )
            if self._scoped:
                outside = np.abs(self.attractors[gb] - self._home) > p.home_zone_radius
                ok &= self._in_scope(outside, (gb, gn))
            k = np.where(ok, d, np.inf).argmin(-1)
            has = ok[np.arange(len(gb)), k]
            gb, gn, k = gb[has], gn[has], k[has]
            if len(gb):
                # Two robots at one attractor: the lower-numbered robot gets it (gn is ascending
                # within each world, so the first occurrence of each (world, attractor) wins).
                _, first = np.unique(gb * self.M + k, return_index=True)
                gb, gn, k = gb[first], gn[first], k[first]
                self.status[gb, k] = CARRIED
                self.holding[gb, gn] = k
                self.held_colour[gb, gn] = self.colours[gb, k]
                self.attractors[gb, k] = self._gripper(gb, gn)
                self._last_bin_dist[gb, gn] = np.abs(
                    self.pos[gb, gn] - self._bins[self.colours[gb, k]]
                )
                picked[gb, gn] = True
                attractor[gb, gn] = k
        self._counts += np.stack((picked.sum(-1), dropped.sum(-1), delivered.sum(-1)), -1)
        return StepEvents(picked, dropped, delivered, attractor, progress)

    # --- the uniform task surface (pipeline.tasks) -----------------------------------------

    @property
    def n_robots(self) -> int:
        """Robots per world (every robot belongs to the team)."""
        return self.N

    @property
    def done(self) -> np.ndarray:
        """(B,) bool: worlds whose trial has ended early; a foraging trial never does."""
        return np.zeros(self.B, dtype=bool)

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

    def step_events(self, ev: StepEvents) -> list[tuple[str, np.ndarray, np.ndarray,
                                                        np.ndarray, np.ndarray]]:
        """The cycle's discrete events as (kind, world, robot, attractor, its colour) arrays."""
        out = []
        for kind, mask in (("pickup", ev.picked), ("drop", ev.dropped),
                           ("delivery", ev.delivered)):
            if mask.any():
                bi, ni = np.nonzero(mask)
                k = ev.attractor[bi, ni]
                out.append((kind, bi, ni, k, self.colours[bi, k]))
        return out

    def object_xy(self) -> np.ndarray:
        """(B, M, 2) attractor positions."""
        return self.attractor_xy()

    def object_active(self) -> np.ndarray:
        """(B, M) bool: attractors still in play (not delivered)."""
        return self.status != DELIVERED

    def object_kinds(self) -> np.ndarray:
        """(B, M) int: each attractor's colour, an index into COLOURS."""
        return self.colours

    def delivered_count(self) -> np.ndarray:
        """Performance so far: attractors delivered in each world, (B,) int."""
        return (self.status == DELIVERED).sum(-1)

    def heading_angle(self) -> np.ndarray:
        """Headings in radians, (B, N)."""
        return np.angle(self.heading)

    def attractor_xy(self) -> np.ndarray:
        """Attractor positions as (B, M, 2) floats."""
        return np.stack((self.attractors.real, self.attractors.imag), -1)

    def robot_xy(self) -> np.ndarray:
        """Robot positions as (B, N, 2) floats."""
        return np.stack((self.pos.real, self.pos.imag), -1)


Worlds = ForagingWorlds
"""The task's batched worlds (the uniform task surface, `pipeline.tasks`)."""
