"""Compiled access to Chipmunk: pymunk velocity functions and collision pre-solves as numba
`cfunc`s that Chipmunk calls directly (no Python inside a physics step), and Chipmunk's own
functions called from compiled loops (`each_body`, `step_space`: no Python between worlds).

pymunk runs a Python velocity function or collision callback through cffi on every physics step
it applies (a few microseconds a call, and soccer makes about two calls per world per substep:
the ball's rolling friction and the robot-ball bump rule of docs/model.md section 4). A compiled
callback does the same arithmetic on the bodies' fields in Chipmunk's own structs:

- `cpBody` (chipmunk_structs.h, Chipmunk 7 as pymunk builds it): two function pointers, m, m_inv,
  i, i_inv, cog (2), p (2), v (2), ...: position at doubles BODY_P, BODY_P + 1 and velocity at
  BODY_V, BODY_V + 1;
- `cpArbiter`: e, u, surface_vr (2), data, shape a, shape b, body a, body b, ...: the two bodies
  at pointers ARBITER_BODIES, ARBITER_BODIES + 1 (in the arbiter's own order, not pymunk's
  `Arbiter.shapes` order; a callback tells them apart by address).

Writing a body's velocity field is what `cpBodySetVelocity` does, less its wake-up of a sleeping
body (these worlds never sleep: pymunk's default sleep threshold is infinite).

A velocity function takes the gravity cpVect by value. On the System V x86-64 and AAPCS64 calling
conventions (Linux and macOS on x86-64 and arm64) a struct of two doubles travels in two
floating-point registers, exactly as two double arguments do, so the compiled function declares
them as two doubles (VELOCITY_FUNC). `check_layout` verifies the offsets and this convention
against pymunk's own accessors and a real step, once per process, before any world installs a
callback (pymunk is pinned exactly; a different build fails loudly here, not silently later).
"""

from __future__ import annotations

import math

import pymunk
from llvmlite import ir
from numba import cfunc, types
from numba.extending import intrinsic
from pymunk._chipmunk import ffi, lib

BODY_P = 8
BODY_V = 10
"""Offsets (in doubles) of a cpBody's position p and velocity v."""

ARBITER_BODIES = 7
"""Offset (in pointers) of a cpArbiter's first body; the second follows it."""

VELOCITY_FUNC = types.void(types.CPointer(types.float64), types.float64, types.float64,
                           types.float64, types.float64)
"""cpBodyVelocityFunc(body, gravity.x, gravity.y, damping, dt), body as its doubles."""

PRE_SOLVE_FUNC = types.void(types.CPointer(types.int64), types.voidptr, types.CPointer(types.int64))
"""cpCollisionPreSolveFunc(arbiter as its pointers, space, user data as int64s) (pymunk 7's
pre-solve returns nothing: a collision is processed unless a callback says otherwise)."""


@intrinsic
def doubles_at(typingctx, address):
    """The doubles at a memory address (an int64, e.g. a cpBody's from an arbiter), for
    compiled callbacks: (address) -> float64 pointer."""
    sig = types.CPointer(types.float64)(types.int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen


@intrinsic
def int32s_at(typingctx, address):
    """The int32s at a memory address (e.g. a pymunk.batch array's `num`): (address) -> int32
    pointer."""
    sig = types.CPointer(types.int32)(types.int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen


_VOID_P = ir.IntType(8).as_pointer()


@intrinsic
def each_body(typingctx, function, space, iterator, data):
    """cpSpaceEachBody(space, iterator, data), every argument an int64 address (function: the
    address of cpSpaceEachBody itself, `function_address`)."""
    sig = types.void(types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        kind = ir.FunctionType(ir.VoidType(), [_VOID_P, _VOID_P, _VOID_P])
        call = builder.inttoptr(args[0], kind.as_pointer())
        builder.call(call, [builder.inttoptr(a, _VOID_P) for a in args[1:]])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def step_space(typingctx, function, space, dt):
    """cpSpaceStep(space, dt), function and space int64 addresses (`function_address`)."""
    sig = types.void(types.int64, types.int64, types.float64)

    def codegen(context, builder, signature, args):
        kind = ir.FunctionType(ir.VoidType(), [_VOID_P, ir.DoubleType()])
        call = builder.inttoptr(args[0], kind.as_pointer())
        builder.call(call, [builder.inttoptr(args[1], _VOID_P), args[2]])
        return context.get_dummy_value()

    return sig, codegen


def function_address(name: str) -> int:
    """The address of a function of pymunk's Chipmunk library (for `each_body`, `step_space`)."""
    return int(ffi.cast("intptr_t", ffi.addressof(lib, name)))


def pointer(cdata) -> int:
    """A cffi pointer's address as an int (spaces, pymunk.batch request blocks and arrays)."""
    return int(ffi.cast("intptr_t", cdata))


def address(body: pymunk.Body) -> int:
    """The address of a body's cpBody (what a compiled callback compares arbiter bodies to)."""
    return int(ffi.cast("intptr_t", body._body))


def set_velocity_func(body: pymunk.Body, compiled) -> None:
    """Make Chipmunk integrate `body`'s velocity with a compiled VELOCITY_FUNC `cfunc`."""
    check_layout()
    lib.cpBodySetVelocityUpdateFunc(body._body, ffi.cast("cpBodyVelocityFunc", compiled.address))
    body._compiled_velocity_func = compiled  # keeps the machine code alive with the body


def set_pre_solve(space: pymunk.Space, type_a: int, type_b: int, compiled, data) -> None:
    """Call a compiled PRE_SOLVE_FUNC `cfunc` for every contact of collision types type_a and
    type_b, every physics step it lasts, with `data` (an int64 numpy array, kept alive here) as
    its user data. The handler is Chipmunk's own, so pymunk's `on_collision` must not also be
    used for this pair."""
    check_layout()
    handler = lib.cpSpaceAddCollisionHandler(space._space, type_a, type_b)
    handler.preSolveFunc = ffi.cast("cpCollisionPreSolveFunc", compiled.address)
    handler.userData = ffi.cast("void *", data.ctypes.data)
    space._compiled_handlers = getattr(space, "_compiled_handlers", []) + [(compiled, data)]


_checked = False


def check_layout() -> None:
    """Verify BODY_P, BODY_V, ARBITER_BODIES and the velocity-function convention against
    pymunk (once per process); RuntimeError naming what differs."""
    global _checked
    if _checked:
        return
    body = pymunk.Body(2.0, float("inf"))
    body.position, body.velocity = (1.25, -2.5), (0.375, 0.625)
    doubles = ffi.cast("double *", body._body)
    fields = [doubles[BODY_P], doubles[BODY_P + 1], doubles[BODY_V], doubles[BODY_V + 1]]
    if fields != [1.25, -2.5, 0.375, 0.625]:
        raise RuntimeError(f"pymunk {pymunk.version}: cpBody's p and v are not at doubles "
                           f"{BODY_P} and {BODY_V} (read {fields}); sim.chipmunk needs the "
                           "pinned pymunk")
    space = pymunk.Space()
    space.gravity = (0.5, -0.25)
    a = pymunk.Body(1.0, float("inf"))
    b = pymunk.Body(1.0, float("inf"))
    b.position = (0.5, 0.0)
    for who, kind in ((a, 91), (b, 92)):
        shape = pymunk.Circle(who, 0.3)
        shape.collision_type = kind
        shape.sensor = True  # pre-solves still run; no contact changes b's velocity
        space.add(who, shape)
    seen = []

    def record(arb, space, data):
        pointers = ffi.cast("intptr_t *", arb._arbiter)
        seen.append({pointers[ARBITER_BODIES], pointers[ARBITER_BODIES + 1]})

    space.on_collision(91, 92, pre_solve=record)
    lib.cpBodySetVelocityUpdateFunc(b._body, ffi.cast("cpBodyVelocityFunc", _echo.address))
    space.step(0.125)
    if seen != [{address(a), address(b)}]:
        raise RuntimeError(f"pymunk {pymunk.version}: cpArbiter's bodies are not at pointers "
                           f"{ARBITER_BODIES}, {ARBITER_BODIES + 1}; sim.chipmunk needs the "
                           "pinned pymunk")
    # _echo stores (gravity.x, gravity.y) + damping * dt as the velocity: (0.5, -0.25) + 0.125
    if not (math.isclose(b.velocity.x, 0.625) and math.isclose(b.velocity.y, -0.125)):
        raise RuntimeError(f"compiled velocity functions do not receive Chipmunk's arguments "
                           f"as two doubles for gravity (got {tuple(b.velocity)}) on this "
                           "platform's calling convention")
    _checked = True


@cfunc(VELOCITY_FUNC, cache=True)
def _echo(body, gx, gy, damping, dt):
    """check_layout's probe: the velocity becomes gravity + damping * dt."""
    body[BODY_V] = gx + damping * dt
    body[BODY_V + 1] = gy + damping * dt
