"""Batched rigid-body physics: B pymunk Spaces stepped in lockstep (docs/architecture.md, core).

Each world keeps its own `pymunk.Space`, so a world's results do not depend on which batch it is
in. Robots are dynamic circles with infinite moment, each dragged by a kinematic control body
through a `PivotJoint` with max_bias 0 and bounded max_force (docs/model.md section 1): the control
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

import numpy as np
import pymunk
import pymunk.batch as pb
from numba import njit

from sim import chipmunk, schemas

POS_VEL = pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
VEL = pb.BodyFields.VELOCITY
_SPARE_FLOATS = 64
"""Room left after a world's rows in its get buffer (pymunk's array grows before it is full)."""
GET_ITERATOR = pb.ffi.addressof(pb.lib, "pmSpaceBodyGetIteratorFuncBatched")
SET_ITERATOR = pb.ffi.addressof(pb.lib, "pmSpaceBodySetIteratorFuncBatched")
"""pymunk.batch's body fields and C iterators, for worlds that drive `cpSpaceEachBody` with a
request block of `batched_request` (here and in sim.tasks.soccer)."""


def batched_request(buf: pb.Buffer, fields: pb.BodyFields):
    """The request block `pymunk.batch.get/set_space_bodies` build on every call, built once per
    world and buffer (the same C structure through pymunk.batch's own ffi)."""
    data = pb.ffi.new("pmBatchedData *")
    data.fields = fields.value
    data.floatArray = buf._float_arr
    data.intArray = buf._int_arr
    return data


class SpaceIO:
    """Body state in and out of B pymunk Spaces, and their physics steps, in compiled loops.

    rows: (B, R, 4) float64, each world's rows of a get (x, y, vx, vy, in pymunk.batch's row
    order) as the last `read` left them; R is the most rows a world has (`row_counts` (B,):
    each world's own, worlds of different team sizes sharing a batch), rows past a world's
    own are unused. Each world's pymunk.batch get buffer is its row of
    this array (with room to spare, so that pymunk's array never grows into new memory; checked
    once), so a read writes in place. out: (B, R, 2) the velocities `step` sets first, row for
    row (a set needs a row for every row a get returns).

    The loops over worlds (`_read_kernel`, `_step_kernel`) call Chipmunk directly
    (`sim.chipmunk.each_body`, `step_space`): cpSpaceEachBody with pymunk.batch's own C
    iterators and request blocks, as `pymunk.batch.get/set_space_bodies` do, and cpSpaceStep.
    pymunk's Space.step checks newly added bodies' masses, then wraps cpSpaceStep with
    bookkeeping (adds, removes and post-step callbacks queued during a step) that these worlds
    never use: the check runs here once per space, through a zero step (which Chipmunk skips);
    collision handlers and velocity functions run inside cpSpaceStep either way.
    """

    def __init__(self, spaces: list[pymunk.Space]) -> None:
        self.spaces = spaces
        self.row_counts = np.array([self.count_rows(space) for space in spaces], np.int64)
        B, R = len(spaces), int(self.row_counts.max())
        self._get_store = np.zeros((B, R * 4 + _SPARE_FLOATS))
        self.rows = self._get_store[:, : R * 4].reshape(B, R, 4)  # a view
        self.out = np.zeros((B, R, 2))
        self._keep: list[list] = []  # per world: the pymunk.batch buffers and request
        # blocks its pointers point into
        self._spaces, self._gets, self._get_arrays, self._sets, self._set_arrays = (
            np.zeros(B, dtype=np.int64) for _ in range(5))
        for b, space in enumerate(spaces):
            self._attach(b, space)  # reads the world's rows too
        self._every = np.arange(B)

    def _attach(self, b: int, space: pymunk.Space) -> None:
        """World b's rows are those of `space`: pymunk.batch buffers over row b of the get and
        set arrays, their request blocks, and the space's pointer for the compiled loops."""
        R = int(self.row_counts[b])
        space.step(0.0)
        get, put = pb.Buffer(), pb.Buffer()
        get.set_float_buf(self._get_store[b])
        put.set_float_buf(self.out[b].reshape(-1))
        get_data, put_data = batched_request(get, POS_VEL), batched_request(put, VEL)
        if b < len(self._keep):
            self._keep[b] = [get, put, get_data, put_data]
        else:
            self._keep.append([get, put, get_data, put_data])
        for table, cdata in ((self._spaces, space._space), (self._gets, get_data),
                             (self._get_arrays, get._float_arr), (self._sets, put_data),
                             (self._set_arrays, put._float_arr)):
            table[b] = chipmunk.pointer(cdata)
        self.read(np.array([b]))
        moved = chipmunk.pointer(get._float_arr.arr) != self._get_store[b].ctypes.data
        if moved or get._float_arr.num != R * 4:
            raise RuntimeError("pymunk.batch wrote its rows outside the buffer it was given")

    def replace(self, b: int, space: pymunk.Space) -> None:
        """World b is now `space` (a world starting its next trial alone): same rows, read."""
        if self.count_rows(space) != self.row_counts[b]:
            raise ValueError("a replacing space must have the rows of the one it replaces")
        self.spaces[b] = space
        self._attach(b, space)

    @staticmethod
    def count_rows(space: pymunk.Space) -> int:
        """Rows a get of this space returns (pymunk.batch's own get, once)."""
        buf = pb.Buffer()
        pb.get_space_bodies(space, POS_VEL, buf)
        return len(np.frombuffer(buf.float_buf(), dtype=np.float64)) // 4

    def addresses(self) -> tuple:
        """What `drive_read_kernel` takes after its arrays, for a task's compiled step: every
        world's indices, then the spaces', set and get blocks' and arrays' addresses, and
        Chipmunk's cpSpaceEachBody, cpSpaceStep and pymunk.batch's set and get iterators (passed,
        not baked into cached code: they differ from process to process)."""
        return (self._every, self._spaces, self._sets, self._set_arrays, self._gets,
                self._get_arrays, _EACH_BODY, _STEP, _SET_ITERATOR, _GET_ITERATOR)

    def read(self, worlds: np.ndarray | None = None) -> None:
        """The worlds' (indices, None: all) rows into `rows`."""
        _read_kernel(self._every if worlds is None else worlds, self._spaces, self._gets,
                     self._get_arrays, _EACH_BODY, _GET_ITERATOR)

    def step(self, dt: float, substeps: int, fine: np.ndarray | None = None,
             worlds: np.ndarray | None = None) -> None:
        """Set `out`'s velocities in the worlds (indices, None: all), then step each dt seconds:
        in `substeps` steps where fine[b] (None: everywhere), else in one."""
        _step_kernel(self._every if worlds is None else worlds, self._spaces, self._sets,
                     self._set_arrays, fine is None, fine if fine is not None else _NO_MASK, dt,
                     substeps, _EACH_BODY, _STEP, _SET_ITERATOR)


_NO_MASK = np.zeros(0, dtype=bool)
_EACH_BODY = chipmunk.function_address("cpSpaceEachBody")
_STEP = chipmunk.function_address("cpSpaceStep")
_GET_ITERATOR = chipmunk.pointer(GET_ITERATOR)
_SET_ITERATOR = chipmunk.pointer(SET_ITERATOR)


@njit(cache=True)
def _read_kernel(worlds, spaces, gets, get_arrays, each_body, iterator):
    """A pymunk.batch get of each world b of `worlds`: its float array emptied (num = 0), then
    filled by cpSpaceEachBody with the get iterator (addresses: int64, (B,) arrays)."""
    for b in worlds:
        chipmunk.int32s_at(get_arrays[b])[0] = 0  # pmFloatArray.num
        chipmunk.each_body(each_body, spaces[b], iterator, gets[b])


@njit(cache=True)
def _step_kernel(worlds, spaces, sets, set_arrays, all_fine, fine, dt, substeps, each_body,
                 step, iterator):
    """For each world b of `worlds`: a pymunk.batch set from row 0 (num = 0, restored after, as
    pymunk.batch.set_space_bodies does), then cpSpaceStep: `substeps` steps of dt / substeps
    where all_fine or fine[b], else one step of dt."""
    for b in worlds:
        num = chipmunk.int32s_at(set_arrays[b])
        full = num[0]
        num[0] = 0
        chipmunk.each_body(each_body, spaces[b], iterator, sets[b])
        num[0] = full
        if all_fine or fine[b]:
            for _ in range(substeps):
                chipmunk.step_space(step, spaces[b], dt / substeps)
        else:
            chipmunk.step_space(step, spaces[b], dt)


@njit(cache=True)
def drive_read_kernel(rows, out, velocity, pos, robots, all_fine, fine, dt, substeps, worlds,
                      spaces, sets, set_arrays, gets, get_arrays, each_body, step, set_iterator,
                      get_iterator):
    """`PhysicsBatch.drive` then `read`, compiled (for tasks' step kernels too): every row's
    velocity as the last read left it, world b's robots[b] control rows' the commands velocity
    (B, N) complex; the step (`_step_kernel`: `substeps` steps where all_fine or fine[b]); the
    read; the robots' positions into pos (B, N) complex (a world's first robots[b] columns).
    rows (B, R, 4), out (B, R, 2), robots (B,) int."""
    B, R = rows.shape[0], rows.shape[1]
    for b in range(B):
        n = robots[b]
        for r in range(R):
            out[b, r, 0] = rows[b, r, 2]
            out[b, r, 1] = rows[b, r, 3]
        for i in range(n):
            out[b, n + i, 0] = velocity[b, i].real
            out[b, n + i, 1] = velocity[b, i].imag
    _step_kernel(worlds, spaces, sets, set_arrays, all_fine, fine, dt, substeps, each_body, step,
                 set_iterator)
    _read_kernel(worlds, spaces, gets, get_arrays, each_body, get_iterator)
    for b in range(B):
        for i in range(robots[b]):
            pos[b, i] = complex(rows[b, i, 0], rows[b, i, 1])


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
    """B independent worlds of up to N robots each.

    arena: (width, height) of the walled arena (same for all worlds);
    obstacles: per world a (K, 3) array of discs (centre x, y, radius), as foraging's obstacles
    are (thesis Figure 6.1), or a (K, 4) array of axis-aligned rectangles x0, y0, x1, y1;
    starts: (B, N, 2) robot start positions, or per world an (N_b, 2) array (worlds of
    different team sizes: N is the largest, `robots` (B,) each world's own; a world's robot
    arrays are its first N_b columns, the rest unused).
    """

    def __init__(
        self,
        arena: tuple[float, float],
        obstacles: list[np.ndarray],
        starts: np.ndarray | list[np.ndarray],
        params: PhysicsParams,
    ) -> None:
        self.params = params
        self.n_worlds = len(starts)
        self.robots = np.array([len(s) for s in starts], dtype=np.int64)  # (B,)
        self.n_robots = int(self.robots.max())
        self.spaces = [self._build(arena, obstacles[b], starts[b]) for b in range(self.n_worlds)]
        self.io = SpaceIO(self.spaces)
        self._rows = self.io.rows

    def replace(self, b: int, other: PhysicsBatch, k: int = 0) -> None:
        """World b becomes world k of `other` (built from a world's layout alone: a world
        starting its next trial while the rest of the batch plays on)."""
        self.io.replace(b, other.spaces[k])  # self.spaces is the io's list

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

    def read(self) -> np.ndarray:
        """Positions of every robot as complex x + iy: (B, N). Keeps the rows for `drive`."""
        self.io.read()
        xy = np.ascontiguousarray(self._rows[:, : self.n_robots, :2])  # x, y pairs: one copy
        pos = xy.view(np.complex128)[..., 0]
        pos[np.arange(self.n_robots) >= self.robots[:, None]] = 0j  # no robot there
        return pos

    def drive_read(self, velocity: np.ndarray, dt: float, fine: np.ndarray | None = None,
                   pos: np.ndarray | None = None) -> np.ndarray:
        """`drive` then `read` in one compiled call (`drive_read_kernel`): the robots' new
        positions (B, N) complex, written into `pos` where given."""
        pos = np.zeros((self.n_worlds, self.n_robots), np.complex128) if pos is None else pos
        drive_read_kernel(self._rows, self.io.out, np.ascontiguousarray(velocity, np.complex128),
                          pos, self.robots, fine is None,
                          fine if fine is not None else _NO_MASK, dt, self.params.substeps,
                          *self.io.addresses())
        return pos

    def drive(self, velocity: np.ndarray, dt: float, fine: np.ndarray | None = None) -> None:
        """Command each robot's velocity (B, N) complex through its control body; step dt seconds.

        Robot rows keep the velocity the solver left them with; control rows get the command.
        fine: (B,) bool, the worlds to step in `substeps` physics steps (the others take one);
        None steps every world finely. Callers pass the worlds where a contact may begin this
        cycle: away from any contact one step and several give the same free motion. (The
        rows are read back too: `drive_read`.)
        """
        self.drive_read(velocity, dt, fine)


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
