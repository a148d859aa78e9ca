"""Batched rigid-body physics: B pymunk Spaces stepped in lockstep (ARCHITECTURE.md, core).

Each world keeps its own `pymunk.Space`, so a world's results do not depend on which batch it is
in. Robots are dynamic circles with infinite moment, each dragged by a kinematic control body
through a `PivotJoint` with max_bias 0 and bounded max_force (SPEC.md section 1): the control
body carries the commanded velocity, the joint pulls the robot along, and contacts with walls,
obstacles and other robots win over the bounded joint, so robots never pass through anything.
`collision_slop` bounds the resting penetration (2 mm by default, under the 1 cm of the spec).

Body state moves in and out through `pymunk.batch` only (its request blocks are built once per
world rather than on every call, through pymunk.batch's own ffi; pymunk is pinned exactly). Its
rows are the dynamic bodies in insertion order (the N robots), then the kinematic ones (the N
control bodies), then the static body when the space has static shapes; a set needs a row for
every row a get returns.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
import pymunk
import pymunk.batch as pb
from numba import njit

from sim import schemas

POS_VEL = pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
VEL = pb.BodyFields.VELOCITY
_SPARE_FLOATS = 64
"""Room left after a world's rows in its get buffer (pymunk's array grows before it is full)."""
GET_ITERATOR = pb.ffi.addressof(pb.lib, "pmSpaceBodyGetIteratorFuncBatched")
SET_ITERATOR = pb.ffi.addressof(pb.lib, "pmSpaceBodySetIteratorFuncBatched")
"""pymunk.batch's body fields and C iterators, for worlds that drive `cpSpaceEachBody` with a
request block of `batched_request` (here and in sim.tasks.soccer)."""


def direct_step(space: pymunk.Space):
    """`cpSpaceStep` bound to the space, for worlds stepped many times a cycle.

    pymunk's Space.step checks newly added bodies' masses, then wraps cpSpaceStep with
    bookkeeping (adds, removes and post-step callbacks queued during a step) that these worlds
    never use: the check runs here once, through a zero step (which Chipmunk skips), and every
    later step goes straight to Chipmunk (collision handlers and velocity functions run inside
    cpSpaceStep either way)."""
    space.step(0.0)
    return partial(pb.lib.cpSpaceStep, space._space)


def batched_request(buf: pb.Buffer, fields: pb.BodyFields):
    """The request block `pymunk.batch.get/set_space_bodies` build on every call, built once per
    world and buffer (the same C structure through pymunk.batch's own ffi)."""
    data = pb.ffi.new("pmBatchedData *")
    data.fields = fields.value
    data.floatArray = buf._float_arr
    data.intArray = buf._int_arr
    return data


@dataclass(frozen=True)
class PhysicsParams:
    """Physical constants of the simulated robots and the solver.

    radius: robot radius (m); mass: robot mass (kg); max_force: bound of the drive joint (N);
    collision_slop: allowed penetration (m); iterations: solver iterations; substeps: physics
    steps per control cycle.

    Why these values: pymunk integrates positions before it detects collisions, so a robot
    arriving at a wall overshoots by up to its travel in one physics step before the contact
    pushes it out. Three substeps of a 0.2 s cycle keep that under 1 cm for two robots meeting
    head-on at 0.1 m/s each (measured: 4 mm against a wall, 8 mm robot to robot; one substep
    gives 19 mm and 38 mm). A drive bound of 2 N (a 1 kg robot reaches 0.1 m/s in 0.05 s) lets
    the contacts win within the solver's iterations; 50 N fought them and let robots sink 3 cm.
    """

    radius: float
    mass: float = 1.0
    max_force: float = 2.0
    collision_slop: float = 0.002
    iterations: int = 10
    substeps: int = 3


class PhysicsBatch:
    """B independent worlds with N robots each.

    arena: (width, height) of the walled arena (same for all worlds);
    obstacles: per world a (K, 3) array of discs (centre x, y, radius), as foraging's obstacles
    are (thesis Figure 6.1), or a (K, 4) array of axis-aligned rectangles x0, y0, x1, y1;
    starts: (B, N, 2) robot start positions.
    """

    def __init__(
        self,
        arena: tuple[float, float],
        obstacles: list[np.ndarray],
        starts: np.ndarray,
        params: PhysicsParams,
    ) -> None:
        self.params = params
        self.n_worlds, self.n_robots = starts.shape[:2]
        self.spaces = [self._build(arena, obstacles[b], starts[b]) for b in range(self.n_worlds)]
        self._space_ptrs = [space._space for space in self.spaces]
        # Persistent get buffers: each world's pymunk buffer is its row of _rows (with room to
        # spare, so that pymunk's array never grows into new memory), so a read writes positions
        # and velocities in place instead of copying them out of pymunk.
        rows = self._count_rows(self.spaces[0])
        self._get_store = np.zeros((self.n_worlds, rows * 4 + _SPARE_FLOATS))
        self._rows = self._get_store[:, : rows * 4].reshape(self.n_worlds, rows, 4)  # a view
        self._get = [pb.Buffer() for _ in self.spaces]
        self._get_data = []
        for b, buf in enumerate(self._get):
            buf.set_float_buf(self._get_store[b])
            self._get_data.append(batched_request(buf, POS_VEL))
        self._fill_rows()
        for b, buf in enumerate(self._get):
            moved = int(pb.ffi.cast("uintptr_t", buf._float_arr.arr)) != \
                self._get_store[b].ctypes.data
            if moved or buf._float_arr.num != rows * 4:
                raise RuntimeError("pymunk.batch wrote its rows outside the buffer it was given")
        self._steps = [direct_step(space) for space in self.spaces]
        self.read()
        # Persistent set buffers: each world's pymunk buffer points at its row of _out, so a step
        # writes velocities in place instead of handing pymunk a new buffer.
        self._out = np.zeros_like(self._rows[:, :, 2:4])
        self._set = []
        self._set_data = []
        for b in range(self.n_worlds):
            buf = pb.Buffer()
            buf.set_float_buf(self._out[b].reshape(-1))
            self._set.append(buf)
            self._set_data.append(batched_request(buf, VEL))

    def _build(
        self, arena: tuple[float, float], rects: np.ndarray, starts: np.ndarray
    ) -> pymunk.Space:
        p = self.params
        space = pymunk.Space()
        space.collision_slop = p.collision_slop
        space.iterations = p.iterations
        w, h = arena
        sb = space.static_body
        corners = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)]
        walls = [pymunk.Segment(sb, corners[i], corners[(i + 1) % 4], 0.0) for i in range(4)]
        rects = np.asarray(rects, dtype=float)
        if rects.ndim == 2 and rects.shape[1] == 3:
            boxes = [pymunk.Circle(sb, float(r), (float(x), float(y))) for x, y, r in rects]
        else:
            boxes = [
                pymunk.Poly(sb, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
                for x0, y0, x1, y1 in rects.reshape(-1, 4)
            ]
        for shape in walls + boxes:
            shape.friction = 0.0
        space.add(*walls, *boxes)
        robots = []
        for x, y in starts:
            body = pymunk.Body(p.mass, float("inf"))
            body.position = (float(x), float(y))
            shape = pymunk.Circle(body, p.radius)
            shape.friction = 0.0
            space.add(body, shape)
            robots.append(body)
        for body in robots:
            control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            control.position = body.position
            joint = pymunk.PivotJoint(control, body, (0.0, 0.0), (0.0, 0.0))
            joint.max_bias = 0.0
            joint.max_force = p.max_force
            space.add(control, joint)
        return space

    @staticmethod
    def _count_rows(space: pymunk.Space) -> int:
        """Rows a get of this space returns (pymunk.batch's own get, once)."""
        buf = pb.Buffer()
        pb.get_space_bodies(space, POS_VEL, buf)
        return len(np.frombuffer(buf.float_buf(), dtype=np.float64)) // 4

    def _fill_rows(self) -> None:
        for space, data in zip(self._space_ptrs, self._get_data, strict=True):
            data.floatArray.num = 0
            pb.lib.cpSpaceEachBody(space, GET_ITERATOR, data)

    def read(self) -> np.ndarray:
        """Positions of every robot as complex x + iy: (B, N). Keeps the rows for `drive`."""
        self._fill_rows()
        xy = self._rows[:, : self.n_robots, :2]
        return xy[..., 0] + 1j * xy[..., 1]

    def drive(self, velocity: np.ndarray, dt: float, fine: np.ndarray | None = None) -> None:
        """Command each robot's velocity (B, N) complex through its control body; step dt seconds.

        Robot rows keep the velocity the solver left them with; control rows get the command.
        fine: (B,) bool, the worlds to step in `substeps` physics steps (the others take one);
        None steps every world finely. Callers pass the worlds where a contact may begin this
        cycle: away from any contact one step and several give the same free motion.
        """
        n = self.n_robots
        out = self._out
        out[...] = self._rows[:, :, 2:4]
        out[:, n : 2 * n, 0] = velocity.real
        out[:, n : 2 * n, 1] = velocity.imag
        k = self.params.substeps
        for b, (space, step, buf, data) in enumerate(
            zip(self._space_ptrs, self._steps, self._set, self._set_data, strict=True)
        ):
            # What pymunk.batch.set_space_bodies does: iterate from row 0, then restore num.
            full = buf._float_arr.num
            buf._float_arr.num = 0
            pb.lib.cpSpaceEachBody(space, SET_ITERATOR, data)
            buf._float_arr.num = full
            if fine is None or fine[b]:
                for _ in range(k):
                    step(dt / k)
            else:
                step(dt)


@njit(cache=True)
def boundary_away_one(here: complex, k: int, centre: np.ndarray, radius: np.ndarray,
                      width: float, height: float) -> complex:
    """The vector from the closest point of the arena's wall k (k < 4: x = 0, x = width, y = 0,
    y = height) or of disc k - 4 (centre (K,) complex, radius (K,)) to a robot at `here`: one
    radius out from the disc's centre towards the robot; 1e9 for a padding disc at infinity.
    Compiled (numba), for the tasks' kernels."""
    if k == 0:
        return complex(here.real, 0.0)
    if k == 1:
        return complex(here.real - width, 0.0)
    if k == 2:
        return complex(0.0, here.imag)
    if k == 3:
        return complex(0.0, here.imag - height)
    c = centre[k - 4]
    if not np.isfinite(c.real):
        return complex(1e9, 0.0)
    from_centre = here - c
    d = schemas.length_one(from_centre)
    edge = d - radius[k - 4]
    return schemas.scale_one(from_centre, edge / d if d > 0.0 else edge)
