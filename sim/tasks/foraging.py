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
- Distances of the avoid schemas are surface to surface (robot edge to obstacle or wall, robot
  edge to robot edge), so the safety margin M = 0.1 m means 0.1 m of clearance. Walls count as
  static obstacles. Vision is not occluded by obstacles.
- Obstacles are placed uniformly without overlapping each other or the 1.5 m disc around the
  homebase (the bins must stay reachable); attractors and robot starts uniformly where free.

Array shapes: B worlds, N robots, M attractors, K obstacles (plus 4 walls).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from analysis.taxonomy import TASKS
from sim import schemas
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

RED, BLUE = 0, 1
COLOURS = ("red", "blue")

ON_FLOOR, CARRIED, DELIVERED = 0, 1, 2


@dataclass(frozen=True)
class ForagingParams:
    """Task parameters (SPEC.md section 3, Table A.1). Units: m, s, rad."""

    arena_width: float = 10.0
    arena_height: float = 10.0
    obstacles: int = 5
    obstacle_size: float = 1.0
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
    bin_radius: float = 0.5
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


@dataclass
class Layout:
    """One world's fixed layout (thesis 3.7): drawn once from the world seed.

    obstacles: (K, 4) rectangles; attractors: (M, 2) positions; colours: (M,) RED or BLUE;
    starts: (N, 2) robot start positions.
    """

    obstacles: np.ndarray
    attractors: np.ndarray
    colours: np.ndarray
    starts: np.ndarray


def _free_point(
    rng: np.random.Generator, p: ForagingParams, rects: np.ndarray, clearance: float,
    taken: list[np.ndarray], spacing: float,
) -> np.ndarray:
    """A uniform point at least `clearance` from walls and obstacles and `spacing` from `taken`."""
    for _ in range(100_000):
        pt = rng.uniform((clearance, clearance), (p.arena_width - clearance, p.arena_height - clearance))
        if len(rects):
            near = np.clip(pt, rects[:, :2], rects[:, 2:])
            if (np.hypot(*(near - pt).T) < clearance).any():
                continue
        if taken and (np.hypot(*(np.array(taken) - pt).T) < spacing).any():
            continue
        return pt
    raise ValueError("could not place an object: the arena is too crowded for these parameters")


def make_layout(
    p: ForagingParams, world_rng: np.random.Generator, start_rng: np.random.Generator, n_robots: int
) -> Layout:
    """Draw a world: obstacles and attractors from `world_rng`, robot starts from `start_rng`."""
    rects: list[np.ndarray] = []
    s = p.obstacle_size
    for _ in range(p.obstacles):
        for _attempt in range(100_000):
            x0, y0 = world_rng.uniform((0.0, 0.0), (p.arena_width - s, p.arena_height - s))
            box = np.array([x0, y0, x0 + s, y0 + s])
            centre_gap = np.hypot(*(np.clip(p.home, box[:2], box[2:]) - p.home))
            overlaps = any(
                box[0] < r[2] and r[0] < box[2] and box[1] < r[3] and r[1] < box[3] for r in rects
            )
            if centre_gap >= p.obstacle_clear_of_home and not overlaps:
                rects.append(box)
                break
        else:
            raise ValueError("could not place the obstacles: the arena is too small")
    obstacles = np.array(rects, dtype=np.float64).reshape(-1, 4)
    m = 2 * p.attractors_per_colour
    taken: list[np.ndarray] = []
    for _ in range(m):
        taken.append(_free_point(world_rng, p, obstacles, p.attractor_radius + 0.05, taken, 0.0))
    attractors = np.array(taken).reshape(m, 2)
    colours = np.repeat(np.array([RED, BLUE]), p.attractors_per_colour)
    starts: list[np.ndarray] = []
    for _ in range(n_robots):
        starts.append(
            _free_point(start_rng, p, obstacles, p.robot_radius + 0.05, starts, 2 * p.robot_radius + 0.1)
        )
    return Layout(obstacles, attractors, colours, np.array(starts).reshape(n_robots, 2))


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

    noise_rngs: one Generator per world, for the noise schema's directions this trial.
    """

    name = NAME
    behaviours = BEHAVIOURS
    n_states = N_STATES

    def __init__(self, p: ForagingParams, layouts: list[Layout], noise_rngs: list[np.random.Generator]):
        self.p = p
        self.B = len(layouts)
        self.N = len(layouts[0].starts)
        self.M = len(layouts[0].attractors)
        self.obstacles = np.stack([lay.obstacles for lay in layouts])  # (B, K, 4)
        self.attractors = np.stack([lay.attractors for lay in layouts]).copy()  # (B, M, 2)
        self.colours = np.stack([lay.colours for lay in layouts])  # (B, M)
        self.status = np.full((self.B, self.M), ON_FLOOR, dtype=np.int8)
        self.holding = np.full((self.B, self.N), -1, dtype=np.int64)  # attractor index or -1
        starts = np.stack([lay.starts for lay in layouts])
        self.physics = PhysicsBatch(
            (p.arena_width, p.arena_height),
            [lay.obstacles for lay in layouts],
            starts,
            PhysicsParams(radius=p.robot_radius, collision_slop=p.collision_slop),
        )
        self.pos = self.physics.read()
        self.heading = np.zeros((self.B, self.N))
        self.step_index = 0
        period = max(1, int(round(p.noise_persistence / p.dt)))
        self._noise_period = period
        draws = p.trial_steps // period + 1
        self._noise = np.stack(
            [rng.uniform(0.0, 2 * np.pi, size=(draws, self.N)) for rng in noise_rngs], axis=1
        )  # (draws, B, N)
        self._red = self.colours == RED
        self._bins = p.bins
        self._home = p.home
        self._cos_half_fov = np.cos(p.field_of_view / 2)
        self._bidx = np.arange(self.B)[:, None]
        self._nidx = np.arange(self.N)[None, :]
        self._robot_ids = np.broadcast_to(self._nidx, (self.B, self.N))
        self._last_bin_dist = np.zeros((self.B, self.N))

    # --- perception -------------------------------------------------------------------------

    def observe(self) -> np.ndarray:
        """Perceptual features packed into the 9-bit state of Table 6.2: (B, N) int64.

        Also caches the nearest visible red and blue attractor for the move_to schemas.
        """
        p = self.p
        rel = self.attractors[:, None, :, :] - self.pos[:, :, None, :]  # (B, N, M, 2)
        dist = schemas.norm(rel)
        hx, hy = np.cos(self.heading)[..., None], np.sin(self.heading)[..., None]
        ahead = rel[..., 0] * hx + rel[..., 1] * hy
        seen = (
            (self.status == ON_FLOOR)[:, None, :]
            & (dist <= p.vision_range)
            & (ahead >= dist * self._cos_half_fov)
        )
        outside = (schemas.norm(self.attractors - self._home) > p.home_zone_radius)[:, None, :]
        red = self._red[:, None, :]
        seen_red, seen_blue = seen & red, seen & ~red
        self._dist = dist
        self._rel = rel
        self._seen_red, self._seen_blue = seen_red, seen_blue
        held_colour = np.where(
            self.holding >= 0, np.take_along_axis(self.colours, np.maximum(self.holding, 0), 1), -1
        )
        d_home = schemas.norm(self.pos - self._home)
        d_bins = schemas.norm(self.pos[:, :, None, :] - self._bins)  # (B, N, 2)
        bits = (
            (seen_red.any(-1).astype(np.int64) << 8)
            | (seen_blue.any(-1).astype(np.int64) << 7)
            | ((seen_red & outside).any(-1).astype(np.int64) << 6)
            | ((seen_blue & outside).any(-1).astype(np.int64) << 5)
            | ((held_colour == RED).astype(np.int64) << 4)
            | ((held_colour == BLUE).astype(np.int64) << 3)
            | ((d_home <= p.home_zone_radius).astype(np.int64) << 2)
            | ((d_bins[..., 0] <= p.close_to_bin).astype(np.int64) << 1)
            | (d_bins[..., 1] <= p.close_to_bin).astype(np.int64)
        )
        return bits

    def _nearest(self, seen: np.ndarray) -> np.ndarray:
        """Vector to the nearest attractor in `seen` (B, N, M), zero where none: (B, N, 2)."""
        d = np.where(seen, self._dist, np.inf)
        k = d.argmin(-1)
        vec = np.take_along_axis(self._rel, k[..., None, None], axis=2)[:, :, 0, :]
        return np.where(seen.any(-1)[..., None], vec, 0.0)

    def _static_away(self) -> tuple[np.ndarray, np.ndarray]:
        """Vectors from walls and obstacles to each robot and surface gaps: (B,N,K+4,2), (B,N,K+4)."""
        p = self.p
        x, y = self.pos[..., 0], self.pos[..., 1]
        zero = np.zeros_like(x)
        walls = np.stack(
            (
                np.stack((zero, y), -1),
                np.stack((zero, y - p.arena_height), -1),
                np.stack((x, zero), -1),
                np.stack((x - p.arena_width, zero), -1),
            ),
            axis=2,
        )  # (B, N, 4, 2): from the closest wall point to the robot
        if self.obstacles.shape[1]:
            lo = self.obstacles[:, None, :, :2]
            hi = self.obstacles[:, None, :, 2:]
            pos = self.pos[:, :, None, :]
            boxes = pos - np.clip(pos, lo, hi)
            away = np.concatenate((walls, boxes), axis=2)
        else:
            away = walls
        gap = schemas.norm(away) - p.robot_radius
        return away, np.where(gap <= p.sonar_range, gap, np.inf)

    def schema_vectors(self) -> np.ndarray:
        """Every motor schema of SCHEMAS computed once for every robot: (B, N, 10, 2)."""
        p = self.p
        period = self._noise_period
        angle = self._noise[self.step_index // period]
        away, gap = self._static_away()
        between = self.pos[:, :, None, :] - self.pos[:, None, :, :]  # (B, N, N, 2) from j to i
        r_rob = schemas.norm(between) - 2 * p.robot_radius
        r_rob[:, np.arange(self.N), np.arange(self.N)] = np.inf
        home_away = (self.pos - self._home)[:, :, None, :]
        bins_away = self.pos[:, :, None, :] - self._bins
        to_bins = -bins_away
        return np.stack(
            (
                schemas.noise(angle),
                schemas.avoid(away, gap, p.avoid_sphere, p.avoid_margin),
                schemas.avoid(between, r_rob, p.avoid_sphere, p.avoid_margin),
                schemas.repel_zone(home_away, p.avoid_home_sphere),
                schemas.attract(-home_away[:, :, 0, :], p.home_controlled, p.home_dead),
                schemas.repel_zone(bins_away, p.avoid_delivered_sphere),
                schemas.attract(self._nearest(self._seen_red), p.attractor_controlled, p.attractor_dead),
                schemas.attract(self._nearest(self._seen_blue), p.attractor_controlled, p.attractor_dead),
                schemas.attract(to_bins[:, :, 0, :], p.bin_controlled, p.bin_dead),
                schemas.attract(to_bins[:, :, 1, :], p.bin_controlled, p.bin_dead),
            ),
            axis=2,
        )

    # --- rules ------------------------------------------------------------------------------

    def _gripper_point(self) -> np.ndarray:
        """Where a carried attractor sits: ahead of each robot along its heading, (B, N, 2)."""
        reach = self.p.robot_radius + self.p.attractor_radius
        return self.pos + reach * np.stack((np.cos(self.heading), np.sin(self.heading)), -1)

    def step(self, behaviour: np.ndarray) -> StepEvents:
        """One control cycle with the selected behaviours (B, N); returns the cycle's events.

        Order (SPEC.md 3): the gripper opens for robots whose active behaviour is wander or
        stay_near_home (drop or delivery where the attractor then lies); the assemblages drive the
        robots; carried attractors follow their grippers; robots acquiring a colour capture the
        nearest such attractor within robot radius + grip reach.
        """
        p = self.p
        B, N = self.B, self.N
        dropped = np.zeros((B, N), bool)
        delivered = np.zeros((B, N), bool)
        picked = np.zeros((B, N), bool)
        attractor = np.full((B, N), -1, dtype=np.int64)

        opening = (self.holding >= 0) & ((behaviour == WANDER) | (behaviour == STAY_NEAR_HOME))
        if opening.any():
            bi, ni = np.nonzero(opening)
            k = self.holding[bi, ni]
            spot = self.attractors[bi, k]
            own_bin = self._bins[self.colours[bi, k]]
            inside = schemas.norm(spot - own_bin) <= p.bin_radius
            self.status[bi, k] = np.where(inside, DELIVERED, ON_FLOOR)
            delivered[bi, ni] = inside
            dropped[bi, ni] = ~inside
            attractor[bi, ni] = k
            self.holding[bi, ni] = -1

        velocity = schemas.combine(self.schema_vectors(), GAINS[behaviour], p.speed)
        moving = (velocity[..., 0] != 0.0) | (velocity[..., 1] != 0.0)
        self.heading = np.where(moving, np.arctan2(velocity[..., 1], velocity[..., 0]), self.heading)
        self.physics.drive(velocity, p.dt)
        self.pos = self.physics.read()
        self.step_index += 1

        carrying = self.holding >= 0
        progress = np.zeros((B, N), dtype=np.int8)
        if carrying.any():
            bi, ni = np.nonzero(carrying)
            k = self.holding[bi, ni]
            self.attractors[bi, k] = self._gripper_point()[bi, ni]
            d_now = schemas.norm(self.pos[bi, ni] - self._bins[self.colours[bi, k]])
            progress[bi, ni] = np.sign(self._last_bin_dist[bi, ni] - d_now).astype(np.int8)
            self._last_bin_dist[bi, ni] = d_now

        wants = np.where(behaviour == ACQUIRE_RED, RED, np.where(behaviour == ACQUIRE_BLUE, BLUE, -1))
        grasping = (wants >= 0) & (self.holding < 0)
        if grasping.any():
            rel = self.attractors[:, None, :, :] - self.pos[:, :, None, :]
            near = schemas.norm(rel) <= p.robot_radius + p.grip_reach
            ok = near & (self.status == ON_FLOOR)[:, None, :] & (self.colours[:, None, :] == wants[..., None])
            ok &= grasping[..., None]
            d = np.where(ok, schemas.norm(rel), np.inf)
            k = d.argmin(-1)  # (B, N)
            has = ok.any(-1)
            owner = np.full((B, self.M), N, dtype=np.int64)
            bi, ni = np.nonzero(has)
            np.minimum.at(owner, (bi, k[bi, ni]), ni)
            win = has & (owner[self._bidx, k] == self._nidx)
            bi, ni = np.nonzero(win)
            kk = k[bi, ni]
            self.status[bi, kk] = CARRIED
            self.holding[bi, ni] = kk
            self.attractors[bi, kk] = self._gripper_point()[bi, ni]
            self._last_bin_dist[bi, ni] = schemas.norm(self.pos[bi, ni] - self._bins[self.colours[bi, kk]])
            picked[bi, ni] = True
            attractor[bi, ni] = kk
        return StepEvents(picked, dropped, delivered, attractor, progress)

    def delivered_count(self) -> np.ndarray:
        """Performance so far: attractors delivered in each world, (B,) int."""
        return (self.status == DELIVERED).sum(-1)

    def object_kind(self) -> np.ndarray:
        """(B, M) colour index of each attractor (for traces)."""
        return self.colours
