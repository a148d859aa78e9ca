"""One MCAP file per traced trial, replayable in Foxglove (ARCHITECTURE.md, "Per-step streams").

Channels (all JSON messages; schemas with encoding `jsonschema`):

- `/scene`, `foxglove.SceneUpdate`, one message per step: the arena walls (cubes) and obstacles
  (cylinders for disc obstacles, as foraging's gray circles of Figure 6.1; cubes for rectangles),
  the zones and bins (flat, translucent cylinders, or flat cubes for square zones such as
  foraging's delivery areas), every robot (a cylinder of its radius coloured
  by its active behaviour, an arrow along its heading, a label "robot: behaviour") and every
  object still in play (spheres coloured by kind; objects out of play are not drawn), and where
  the trace has them each robot's target point (movement's attachment sites) as a small marker
  in the robot's colour. Each message
  is a complete picture, so seeking in Foxglove shows the right scene at once.
- `/robots`, `balch.RobotStates` (schema below), one message per step: per robot its pose,
  behaviour (index and name), perceptual state and reward, for Foxglove's plot and raw panels.
- `/events`, `foxglove.Log`, one message per event (pickups, drops, deliveries, behaviour
  switches, policy changes: `pipeline.contract.EVENT_KINDS`) at the step it happened.

Everything is in frame `world` (metres, x right, y up; the arena's lower-left corner at the
scene's `origin`). Where a world holds two teams (soccer) each robot's heading arrow and label
carry its team: white arrows and the first team's name for one side, black for the other.
Step k is logged at (k + 1) * dt (`TrialTrace.dt`), in nanoseconds.

Writing costs a fraction of simulating: each message's fixed text is dumped once per trial into a
template, and the values that change fill it from whole-trace numpy columns (no per-robot dicts
or json.dumps per step), BLOCK_STEPS steps at a time; the text is byte for byte what json.dumps
writes for the same message. Messages are written in time order, so the file never exists as a
list of messages in memory (at most one block's).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from importlib import resources
from typing import IO, Any

import numpy as np
from mcap.writer import Writer

from pipeline.contract import EVENT_KINDS, Scene, TrialRecord, TrialTrace

FRAME = "world"
"""The one coordinate frame of every entity."""

ROBOT_HEIGHT = 0.3
"""Height (m) of the robot cylinders and of the walls and obstacles drawn from the 2-D world."""

WALL_THICKNESS = 0.05
"""Thickness (m) of the drawn arena walls (outside the arena)."""

TEAM_ARROWS = ((1.0, 1.0, 1.0), (0.0, 0.0, 0.0))
"""Heading-arrow colour of each team's robots (the first team white, the second black)."""

FALLBACK_ROBOT_RADIUS = 0.25
"""Robot radius (m) drawn when the trial's Scene is not known to the writer."""

FALLBACK_OBJECT_RADIUS = 0.05
"""Object radius (m) drawn when the trial's Scene is not known to the writer."""

BEHAVIOUR_COLOURS = (
    (0.12, 0.47, 0.71),
    (1.00, 0.50, 0.05),
    (0.17, 0.63, 0.17),
    (0.84, 0.15, 0.16),
    (0.58, 0.40, 0.74),
    (0.55, 0.34, 0.29),
    (0.89, 0.47, 0.76),
    (0.50, 0.50, 0.50),
    (0.74, 0.74, 0.13),
    (0.09, 0.75, 0.81),
)
"""Robot colour by behaviour index (cycled for more than ten behaviours)."""

NAMED_COLOURS = {
    "red": (0.85, 0.1, 0.1),
    "blue": (0.1, 0.3, 0.9),
    "ball": (1.0, 0.55, 0.0),
}
"""Object colour by kind name; other kinds take BEHAVIOUR_COLOURS by kind index."""

ROBOT_STATES_SCHEMA: dict[str, Any] = {
    "title": "balch.RobotStates",
    "description": "Every robot of the team at one control step",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "step": {"type": "integer"},
        "robots": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "robot": {"type": "integer"},
                    "x": {"type": "number"},
                    "y": {"type": "number"},
                    "heading": {"type": "number", "description": "radians"},
                    "behaviour": {"type": "integer"},
                    "behaviour_name": {"type": "string"},
                    "state": {"type": "integer", "description": "perceptual state"},
                    "reward": {"type": "number"},
                },
            },
        },
    },
}
"""JSON schema of the `/robots` channel."""

_LOG_INFO = 2
"""foxglove.LogLevel INFO."""

BLOCK_STEPS = 256
"""Steps whose `/scene` and `/robots` messages are rendered together; the writer holds at most
these besides the trace."""


def _packaged_schema(name: str) -> bytes:
    """A Foxglove JSON schema shipped in `pipeline/store/foxglove_schemas/`."""
    return (resources.files("pipeline.store") / "foxglove_schemas" / f"{name}.json").read_bytes()


def _dumps(value: Any) -> str:
    """Compact JSON, as every message is written."""
    return json.dumps(value, separators=(",", ":"))


def _time(ns: int) -> dict[str, int]:
    """A Foxglove time {sec, nsec} from nanoseconds."""
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose_of(x: Any, y: Any, z: Any, qz: Any = 0.0, qw: Any = 1.0) -> dict[str, Any]:
    """A foxglove.Pose from its values as written: numbers, or template slots (`_slot`); the
    orientation is a turn about z, quaternion (0, 0, qz, qw)."""
    return {"position": {"x": x, "y": y, "z": z},
            "orientation": {"x": 0.0, "y": 0.0, "z": qz, "w": qw}}


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> dict[str, Any]:
    """A foxglove.Pose at (x, y, z) turned by yaw (radians) about z."""
    return _pose_of(round(x, 4), round(y, 4), round(z, 4),
                    round(math.sin(yaw / 2), 6), round(math.cos(yaw / 2), 6))


def _colour(rgb: Sequence[float], alpha: float = 1.0) -> dict[str, float]:
    """A foxglove.Color from (r, g, b) or (r, g, b, a) in [0, 1]; alpha used if rgb has none."""
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": rgb[3] if len(rgb) > 3 else alpha}


def _size(x: float, y: float, z: float) -> dict[str, float]:
    """A foxglove.Vector3 used as a primitive's size."""
    return {"x": round(x, 4), "y": round(y, 4), "z": round(z, 4)}


def _entity(entity_id: str, stamp: dict[str, Any], metadata: dict[str, str] | None = None,
            **primitives: Any) -> dict[str, Any]:
    """A foxglove.SceneEntity in frame `world` that lives until replaced (lifetime 0).

    stamp: its timestamp (`_time`, or slots); primitives: a list per kind (arrows, cubes, ...),
    or a slot that a template fills with the whole list.
    """
    entity: dict[str, Any] = {
        "timestamp": stamp,
        "frame_id": FRAME,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                 "models"):
        entity[kind] = primitives.get(kind, [])
    return entity


def _cube(x0: float, y0: float, x1: float, y1: float, rgba: Sequence[float]) -> dict[str, Any]:
    """A cube standing on the floor over the rectangle [x0, x1] x [y0, y1]."""
    return {
        "pose": _pose((x0 + x1) / 2, (y0 + y1) / 2, ROBOT_HEIGHT / 2),
        "size": _size(x1 - x0, y1 - y0, ROBOT_HEIGHT),
        "color": _colour(rgba),
    }


def _pillar(x: float, y: float, radius: float, rgba: Sequence[float]) -> dict[str, Any]:
    """A cylinder of `radius` standing on the floor at (x, y)."""
    return {
        "pose": _pose(x, y, ROBOT_HEIGHT / 2),
        "size": _size(2 * radius, 2 * radius, ROBOT_HEIGHT),
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": _colour(rgba),
    }


def _zone(zone: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """A zone as a 1 cm high primitive: ("cubes", square) when zone["shape"] is "square" (side
    zone["side"], else twice zone["radius"]), else ("cylinders", disc of zone["radius"])."""
    x, y = float(zone["x"]), float(zone["y"])
    colour = _colour([float(c) for c in zone["color"]], alpha=0.3)
    if zone.get("shape") == "square":
        side = float(zone.get("side", 2 * float(zone.get("radius", 0.0))))
        return "cubes", {"pose": _pose(x, y, 0.005), "size": _size(side, side, 0.01),
                         "color": colour}
    d = 2 * float(zone["radius"])
    return "cylinders", {"pose": _pose(x, y, 0.005), "size": _size(d, d, 0.01),
                         "bottom_scale": 1.0, "top_scale": 1.0, "color": colour}


def static_entities(scene: Scene, ns: int) -> list[dict[str, Any]]:
    """Walls, obstacles and zones of a Scene as SceneEntities (ids `walls`, `obstacles`, `zones`).

    scene.obstacles: (K, 3) discs x, y, radius, drawn as cylinders, or (K, 4) rectangles x0, y0,
    x1, y1, drawn as cubes. Zones drawn 1 cm high: discs, or squares where zone["shape"] is
    "square" (side zone["side"]).
    """
    width, height = scene.arena
    x0, y0 = (float(v) for v in scene.origin)
    x1, y1 = x0 + width, y0 + height
    t = WALL_THICKNESS
    grey = (0.35, 0.35, 0.35, 1.0)
    walls = [
        _cube(x0 - t, y0 - t, x1 + t, y0, grey),
        _cube(x0 - t, y1, x1 + t, y1 + t, grey),
        _cube(x0 - t, y0, x0, y1, grey),
        _cube(x1, y0, x1 + t, y1, grey),
    ]
    dark = (0.2, 0.2, 0.2, 1.0)
    shapes = np.asarray(scene.obstacles, dtype=float)
    if shapes.ndim == 2 and shapes.shape[1] == 3:
        obstacles = {"cylinders": [_pillar(*map(float, disc), dark) for disc in shapes]}
    else:
        obstacles = {"cubes": [_cube(*map(float, box), dark) for box in shapes.reshape(-1, 4)]}
    zones: dict[str, list[dict[str, Any]]] = {"cylinders": [], "cubes": []}
    for zone in scene.zones:
        kind, primitive = _zone(zone)
        zones[kind].append(primitive)
    stamp = _time(ns)
    return [
        _entity("walls", stamp, cubes=walls),
        _entity("obstacles", stamp, **obstacles),
        _entity("zones", stamp, **zones),
    ]


def _object_colour(kind: int, kind_names: Sequence[str]) -> tuple[float, ...]:
    """Colour of an object kind: by name where known, else by index."""
    name = kind_names[kind] if kind < len(kind_names) else ""
    return NAMED_COLOURS.get(name, BEHAVIOUR_COLOURS[kind % len(BEHAVIOUR_COLOURS)])


def _behaviour_name(index: int, names: Sequence[str]) -> str:
    """Name of behaviour `index`, or its number when the names are not known."""
    return names[index] if 0 <= index < len(names) else str(index)


def _event_text(kind: str, a: int, b: int, behaviours: Sequence[str], kinds: Sequence[str]) -> str:
    """Human-readable text of one event (column meanings: `pipeline.contract.EVENT_KINDS`)."""
    if kind in ("pickup", "drop", "delivery"):
        colour = kinds[b] if 0 <= b < len(kinds) else str(b)
        return f"{kind} object {a} ({colour})"
    if kind == "switch":
        return f"switch {_behaviour_name(a, behaviours)} -> {_behaviour_name(b, behaviours)}"
    if kind == "policy_change":
        return f"policy change: state {a} -> {_behaviour_name(b, behaviours)}"
    return f"{kind} a={a} b={b}"


# --- per-step messages from templates ---------------------------------------------------------
#
# A message's fixed text (the layout, sizes, colours of teams, entity ids) is dumped once per
# trial into a template; what changes from step to step fills its slots, taken from whole-trace
# columns computed with numpy. The text is what json.dumps would give for the same message.

_SLOT_MARK = "\x00"
_INNER_MARK = "\x01"
_SLOTS = re.compile(r'"\\u0000([\w.]+)\\u0000"|\\u0001([\w.]+)\\u0001')
"""A slot as json.dumps writes it: a whole value (quotes included), or text inside a string."""


def _slot(name: str) -> str:
    """A template slot filled with a whole JSON value (a number, a string with its quotes, a
    list): column `name` (one entry per step) or, as "name.i", entry i of column `name`."""
    return f"{_SLOT_MARK}{name}{_SLOT_MARK}"


def _inner(name: str) -> str:
    """A template slot inside a JSON string, filled with the value's text as is (an int, a
    float's repr: nothing that needs escaping); names as for `_slot`."""
    return f"{_INNER_MARK}{name}{_INNER_MARK}"


class _Template:
    """A message as JSON text with slots (`_slot`, `_inner`), rendered for many steps at once.

    message: JSON-able data, slot strings among its values.
    """

    def __init__(self, message: Any) -> None:
        text = _dumps(message)
        pieces, self.fields, last = [], [], 0
        for match in _SLOTS.finditer(text):
            pieces.append(text[last:match.start()])
            column, _, index = (match.group(1) or match.group(2)).partition(".")
            self.fields.append((column, int(index) if index else None))
            last = match.end()
        pieces.append(text[last:])
        self.pieces = pieces
        """The fixed text around the slots: len(fields) + 1 pieces."""

    @property
    def format(self) -> str:
        """The text with one %s per slot, in the order of `fields` (for a small template)."""
        return "%s".join(piece.replace("%", "%%") for piece in self.pieces)

    def render(self, columns: dict[str, np.ndarray], steps: int) -> list[str]:
        """The message of each of `steps` steps.

        columns: name -> (steps,) or (steps, K) object arrays of JSON text (`_texts`).
        """
        table = np.empty((steps, 2 * len(self.fields) + 1), dtype=object)
        table[:, 0::2] = self.pieces
        for j, (name, index) in enumerate(self.fields):
            table[:, 2 * j + 1] = columns[name] if index is None else columns[name][:, index]
        return ["".join(row) for row in table.tolist()]


def _rounded(values: np.ndarray, places: int) -> np.ndarray:
    """round(v, places) of every value, as Python's round gives it (float array, same shape).

    rint(v * 10**places) / 10**places is that value (the float nearest the exactly rounded
    decimal) except where v * 10**places lies within a hair of a tie, where the product's own
    rounding may pick the other side; those few (and non-finite or huge values) go through
    round() itself.
    """
    values = np.asarray(values, dtype=float)
    scale = 10.0**places
    with np.errstate(over="ignore", invalid="ignore"):
        scaled = values * scale
        out = np.rint(scaled) / scale
        near = ~(np.abs(scaled - np.floor(scaled) - 0.5) > 1e-6) | ~(np.abs(scaled) < 2.0**52)
    flat, source = out.reshape(-1), values.reshape(-1)
    for i in np.flatnonzero(near):
        flat[i] = round(float(source[i]), places)
    return out


def _texts(values: np.ndarray) -> np.ndarray:
    """Each value as json.dumps writes it (object array of str, same shape): ints in decimal,
    floats by their repr, NaN and the infinities as `NaN`, `Infinity`, `-Infinity`."""
    values = np.asarray(values)
    floats = values.dtype.kind == "f"
    out = np.empty(values.shape, dtype=object)
    out.reshape(-1)[:] = list(map(repr if floats else str, values.reshape(-1).tolist()))
    if floats and not np.isfinite(values).all():
        bad = ~np.isfinite(values)
        out[bad] = [json.dumps(float(v)) for v in values[bad]]
    return out


def _few_texts(values: np.ndarray) -> np.ndarray:
    """`_texts` of values that take few distinct values (rewards), each written once (told apart
    by their bits, so 0.0 and -0.0 keep their own text)."""
    values = np.ascontiguousarray(values, dtype=float)
    unique, inverse = np.unique(values.reshape(-1).view(np.int64), return_inverse=True)
    return _texts(unique.view(float))[inverse].reshape(values.shape)


def _lookup(codes: np.ndarray, text: Any) -> np.ndarray:
    """text(code) for every entry of an int array, computed once per distinct code (object array,
    same shape)."""
    unique, inverse = np.unique(codes, return_inverse=True)
    table = np.empty(len(unique), dtype=object)
    table[:] = [text(int(c)) for c in unique]
    return table[inverse.reshape(codes.shape)]


def _half_turns(heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quaternion z and w of each yaw (radians), as `_pose` writes them: round(sin(yaw / 2), 6)
    and round(cos(yaw / 2), 6), with math's sin and cos (float arrays, heading's shape)."""
    halves = (np.asarray(heading, dtype=float) / 2).reshape(-1).tolist()
    sin = np.array([math.sin(h) for h in halves]).reshape(np.shape(heading))
    cos = np.array([math.cos(h) for h in halves]).reshape(np.shape(heading))
    return _rounded(sin, 6), _rounded(cos, 6)


class _Messages:
    """The `/scene` and `/robots` messages of a traced trial, rendered a block of steps at a time.

    trace: the TrialTrace (shapes there: T steps, N robots, M objects). scene: the layout (None:
    none drawn, fallback radii). behaviour_names: names of the behaviour indices. dt_ns: the step.
    """

    def __init__(self, trace: TrialTrace, scene: Scene | None, behaviour_names: Sequence[str],
                 dt_ns: int) -> None:
        self.trace, self.dt_ns = trace, dt_ns
        robots = trace.behaviour.shape[1]
        kind_names = list(scene.object_kind_names) if scene is not None else []
        robot_r = scene.robot_radius if scene is not None else FALLBACK_ROBOT_RADIUS
        object_r = scene.object_radius if scene is not None else FALLBACK_OBJECT_RADIUS
        teams = list(scene.robot_teams) if scene is not None else []
        names = list(scene.team_names) if scene is not None else []
        prefix = {team: (f"{names[team]} " if team < len(names) and len(set(teams)) > 1 else "")
                  for team in set(teams) | {0}}
        teams += [0] * (robots - len(teams))
        behaviour = np.asarray(trace.behaviour)

        def name(b: int) -> str:
            return _behaviour_name(b, behaviour_names)

        # (T, N) JSON text by behaviour: name, robot colour, label, target marker colour
        self.name = _lookup(behaviour, lambda b: _dumps(name(b)))
        self.colour = _lookup(behaviour, lambda b: _dumps(
            _colour(BEHAVIOUR_COLOURS[b % len(BEHAVIOUR_COLOURS)])))
        self.text = np.empty(behaviour.shape, dtype=object)
        for i in range(robots):
            self.text[:, i] = _lookup(behaviour[:, i], lambda b, i=i: _dumps(
                f"{prefix[teams[i]]}{i}: {name(b)}"))
        self.target_colour = (None if trace.robot_target is None else _lookup(
            behaviour, lambda b: _dumps(
                _colour(BEHAVIOUR_COLOURS[b % len(BEHAVIOUR_COLOURS)], alpha=0.8))))

        object_kind = np.asarray(trace.object_kind, dtype=int)
        self.kinds = sorted(set(object_kind.tolist()))
        self.kind_of = object_kind
        self.spheres = {kind: _Template({
            "pose": _pose_of(_slot("x"), _slot("y"), round(object_r, 4)),
            "size": _size(2 * object_r, 2 * object_r, 2 * object_r),
            "color": _colour(_object_colour(kind, kind_names)),
        }).format for kind in self.kinds}
        self.marker = _Template({
            "pose": _pose_of(_slot("x"), _slot("y"), 0.02),
            "size": _size(0.4 * robot_r, 0.4 * robot_r, 0.04),
            "color": _slot("colour"),
        }).format
        self.members = {kind: object_kind == kind for kind in self.kinds}
        """(M,) bool: the objects of each kind."""
        self.current: list[str] = [""] * len(object_kind)
        """Each object's sphere JSON as of the last rendered step where it was in play."""
        self.in_play: dict[int, list[int]] = {kind: [] for kind in self.kinds}
        self.joined = dict.fromkeys(self.kinds, "[]")
        """Each kind's objects in play and their JSON list, as of the last rendered step."""

        stamp = {"sec": _slot("sec"), "nsec": _slot("nsec")}
        entities = static_entities(scene, dt_ns) if scene is not None else []
        entities += [_robot_entity(i, stamp, teams[i], robot_r) for i in range(robots)]
        for kind in self.kinds:
            label = kind_names[kind] if kind < len(kind_names) else str(kind)
            entities.append(_entity(f"objects/{label}", stamp, spheres=_slot(f"spheres_{kind}")))
        if trace.robot_target is not None:
            entities.append(_entity("targets", stamp, spheres=_slot("targets")))
        self.scene = _Template({"deletions": [], "entities": entities})
        self.robots = _Template({"timestamp": stamp, "step": _slot("step"), "robots": [
            {"robot": i, "x": _slot(f"x.{i}"), "y": _slot(f"y.{i}"),
             "heading": _slot(f"heading.{i}"), "behaviour": _slot(f"behaviour.{i}"),
             "behaviour_name": _slot(f"name.{i}"), "state": _slot(f"state.{i}"),
             "reward": _slot(f"reward.{i}")} for i in range(robots)]})

    def block(self, start: int, stop: int) -> tuple[list[str], list[str]]:
        """(`/scene` messages, `/robots` messages) of steps [start, stop)."""
        columns = self._columns(start, stop)
        return (self.scene.render(columns, stop - start),
                self.robots.render(columns, stop - start))

    def _columns(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """The slot values of steps [start, stop): (n,) per step, (n, N) per robot."""
        trace, steps = self.trace, slice(start, stop)
        ns = (np.arange(start, stop, dtype=np.int64) + 1) * self.dt_ns
        xy = np.asarray(trace.robot_xy[steps], dtype=float)
        heading = np.asarray(trace.robot_heading[steps], dtype=float)
        qz, qw = _half_turns(heading)
        columns = {
            "sec": _texts(ns // 1_000_000_000), "nsec": _texts(ns % 1_000_000_000),
            "step": _texts(np.arange(start, stop)),
            "x": _texts(xy[..., 0]), "y": _texts(xy[..., 1]), "heading": _texts(heading),
            "x4": _texts(_rounded(xy[..., 0], 4)), "y4": _texts(_rounded(xy[..., 1], 4)),
            "qz": _texts(qz), "qw": _texts(qw),
            "behaviour": _texts(np.asarray(trace.behaviour[steps], dtype=np.int64)),
            "state": _texts(np.asarray(trace.state[steps], dtype=np.int64)),
            "reward": _few_texts(trace.reward[steps]),
            "name": self.name[steps], "colour": self.colour[steps], "text": self.text[steps],
        }
        columns.update(self._objects(start, stop))
        if trace.robot_target is not None:
            columns["targets"] = self._targets(start, stop)
        return columns

    def _objects(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Column `spheres_<kind>`: (n,) JSON lists of the spheres of the kind's objects in play.

        An object's sphere is rebuilt at the steps where it is in play and has moved or has just
        come into play (most lie still), and a kind's list where one of its spheres was rebuilt
        or left play; `current`, `in_play` and `joined` carry them from block to block.
        """
        trace, n = self.trace, stop - start
        xy = np.asarray(trace.object_xy[start:stop], dtype=float)  # (n, M, 2)
        active = np.asarray(trace.object_active[start:stop], dtype=bool)  # (n, M)
        if start == 0:
            before_xy, before_active = np.full_like(xy[:1], np.nan), np.zeros_like(active[:1])
        else:
            before_xy = np.asarray(trace.object_xy[start - 1:start], dtype=float)
            before_active = np.asarray(trace.object_active[start - 1:start], dtype=bool)
        moved = (xy != np.concatenate((before_xy, xy[:-1]))).any(-1)
        toggled = active != np.concatenate((before_active, active[:-1]))
        fresh = active & (moved | toggled)
        rows, objects = np.nonzero(fresh)  # row-major: by step
        x = _texts(_rounded(xy[rows, objects, 0], 4)).tolist()
        y = _texts(_rounded(xy[rows, objects, 1], 4)).tolist()
        kind_of = self.kind_of.tolist()
        built = [self.spheres[kind_of[j]] % (a, b)
                 for j, a, b in zip(objects.tolist(), x, y, strict=True)]
        starts = np.searchsorted(rows, np.arange(n + 1)).tolist()
        toggle_rows, toggle_objects = np.nonzero(toggled)
        toggle_starts = np.searchsorted(toggle_rows, np.arange(n + 1)).tolist()
        toggle_objects, objects = toggle_objects.tolist(), objects.tolist()
        columns = {kind: np.empty(n, dtype=object) for kind in self.kinds}
        current, in_play, joined = self.current, self.in_play, self.joined
        for r in range(n):
            dirty = set()
            for p in range(starts[r], starts[r + 1]):
                current[objects[p]] = built[p]
                dirty.add(kind_of[objects[p]])
            if toggle_starts[r] < toggle_starts[r + 1]:
                left = toggle_objects[toggle_starts[r]:toggle_starts[r + 1]]
                dirty.update(kind_of[j] for j in left)
                for kind in dirty:
                    in_play[kind] = np.flatnonzero(active[r] & self.members[kind]).tolist()
            for kind in dirty:
                joined[kind] = "[" + ",".join([current[j] for j in in_play[kind]]) + "]"
            for kind in self.kinds:
                columns[kind][r] = joined[kind]
        return {f"spheres_{kind}": column for kind, column in columns.items()}

    def _targets(self, start: int, stop: int) -> np.ndarray:
        """(n,) JSON lists of the target markers: one per robot with a finite target, in robot
        order, in its behaviour colour."""
        target = np.asarray(self.trace.robot_target[start:stop], dtype=float)  # (n, N, 2)
        shown = np.isfinite(target).all(-1)
        marks = np.full(shown.shape, "", dtype=object)
        rows, robots = np.nonzero(shown)
        x = _texts(_rounded(target[rows, robots, 0], 4)).tolist()
        y = _texts(_rounded(target[rows, robots, 1], 4)).tolist()
        colour = self.target_colour[start:stop][rows, robots].tolist()
        marks[rows, robots] = [self.marker % v for v in zip(x, y, colour, strict=True)]
        out = np.empty(len(marks), dtype=object)
        out[:] = ["[" + ",".join(m for m in row if m) + "]" for row in marks.tolist()]
        return out


def _event_logs(events: dict[str, np.ndarray], dt_ns: int, behaviour_names: Sequence[str],
                kind_names: Sequence[str]) -> tuple[list[int], list[str]]:
    """(step, foxglove.Log JSON) of every event, stably sorted by step; each logged at
    (step + 1) * dt_ns by robot `robot/<robot>`. events: columns as in TrialRecord.events."""
    step = np.asarray(events["step"], dtype=np.int64)
    order = np.argsort(step, kind="stable")
    step = step[order]
    columns = {"sec": _texts((step + 1) * dt_ns // 1_000_000_000),
               "nsec": _texts((step + 1) * dt_ns % 1_000_000_000),
               "name": _lookup(np.asarray(events["robot"])[order], lambda r: _dumps(f"robot/{r}"))}
    texts: dict[tuple[int, int, int], str] = {}
    message = np.empty(len(order), dtype=object)
    kinds, a_s, b_s = (np.asarray(events[c])[order].tolist() for c in ("kind", "a", "b"))
    keys = zip(kinds, a_s, b_s, strict=True)
    for n, key in enumerate(keys):
        if key not in texts:
            kind, a, b = key
            texts[key] = _dumps(_event_text(EVENT_KINDS[kind], a, b, behaviour_names, kind_names))
        message[n] = texts[key]
    columns["message"] = message
    log = _Template({"timestamp": {"sec": _slot("sec"), "nsec": _slot("nsec")},
                     "level": _LOG_INFO, "message": _slot("message"), "name": _slot("name"),
                     "file": "", "line": 0})
    return step.tolist(), log.render(columns, len(order))


def _robot_entity(i: int, stamp: dict[str, Any], team: int, robot_r: float) -> dict[str, Any]:
    """Template of entity `robot/<i>`: a cylinder in its behaviour's colour, an arrow along its
    heading in its team's colour, a label; metadata behaviour, state, reward (the reward's text
    as `/robots` writes the number: a non-finite one reads NaN or Infinity)."""

    def at(z: float, turned: bool = True) -> dict[str, Any]:
        turn = (_slot(f"qz.{i}"), _slot(f"qw.{i}")) if turned else (0.0, 1.0)
        return _pose_of(_slot(f"x4.{i}"), _slot(f"y4.{i}"), round(z, 4), *turn)

    return _entity(
        f"robot/{i}", stamp,
        metadata={"behaviour": _slot(f"name.{i}"), "state": _inner(f"state.{i}"),
                  "reward": _inner(f"reward.{i}")},
        cylinders=[{
            "pose": at(ROBOT_HEIGHT / 2),
            "size": _size(2 * robot_r, 2 * robot_r, ROBOT_HEIGHT),
            "bottom_scale": 1.0, "top_scale": 1.0, "color": _slot(f"colour.{i}"),
        }],
        arrows=[{
            "pose": at(ROBOT_HEIGHT + 0.01),
            "shaft_length": round(1.2 * robot_r, 4),
            "shaft_diameter": round(0.2 * robot_r, 4),
            "head_length": round(0.5 * robot_r, 4),
            "head_diameter": round(0.5 * robot_r, 4),
            "color": _colour(TEAM_ARROWS[team % len(TEAM_ARROWS)]),
        }],
        texts=[{
            "pose": at(ROBOT_HEIGHT + 2 * robot_r, turned=False),
            "billboard": True, "font_size": 12.0, "scale_invariant": True,
            "color": _colour((0.0, 0.0, 0.0)), "text": _slot(f"text.{i}"),
        }],
    )


def write_trial(
    output: IO[bytes],
    record: TrialRecord,
    scene: Scene | None = None,
    behaviour_names: Sequence[str] = (),
) -> dict[str, int]:
    """Write one traced trial as MCAP to a writable binary stream; returns messages per topic.

    record.trace (required): robot_xy (T, N, 2), robot_heading (T, N), behaviour (T, N),
    state (T, N), reward (T, N), object_xy (T, M, 2), object_active (T, M), object_kind (M,).
    scene: the world's layout; without it no walls, obstacles or zones are drawn and robots and
    objects get the fallback radii. behaviour_names: names of the A behaviours (else numbers).
    """
    trace = record.trace
    if trace is None:
        raise ValueError(f"trial {record.trial} of {record.run.run_id} has no trace")
    steps = trace.behaviour.shape[0]
    dt_ns = round(trace.dt * 1e9)
    kind_names = list(scene.object_kind_names) if scene is not None else []

    writer = Writer(output)
    writer.start(profile="", library="balch-teams pipeline.store.mcap_writer")
    writer.add_metadata(
        "trial",
        {
            "run_id": record.run.run_id,
            "task": record.run.task,
            "experiment": record.run.experiment,
            "condition": record.run.condition,
            "team_size": str(record.run.team_size),
            "world": str(record.run.world),
            "trial": str(record.trial),
            "performance": repr(float(record.performance)),
            "dt": repr(float(trace.dt)),
        },
    )
    channels = {
        "/scene": ("foxglove.SceneUpdate", _packaged_schema("SceneUpdate")),
        "/robots": ("balch.RobotStates", json.dumps(ROBOT_STATES_SCHEMA).encode()),
        "/events": ("foxglove.Log", _packaged_schema("Log")),
    }
    ids = {}
    for topic, (schema_name, schema_data) in channels.items():
        schema_id = writer.register_schema(schema_name, "jsonschema", schema_data)
        ids[topic] = writer.register_channel(topic, "json", schema_id)
    counts = dict.fromkeys(channels, 0)

    def emit(topic: str, ns: int, message: str) -> None:
        writer.add_message(ids[topic], ns, message.encode(), ns, sequence=counts[topic])
        counts[topic] += 1

    messages = _Messages(trace, scene, behaviour_names, dt_ns)
    event_steps, event_logs = _event_logs(record.events, dt_ns, behaviour_names, kind_names)
    if event_steps and event_steps[-1] >= steps:
        raise ValueError(f"event at step {event_steps[-1]} beyond the trace's {steps} steps")
    e = 0
    for start in range(0, steps, BLOCK_STEPS):
        scenes, states = messages.block(start, min(start + BLOCK_STEPS, steps))
        for k, (scene_json, states_json) in enumerate(zip(scenes, states, strict=True), start):
            ns = (k + 1) * dt_ns
            emit("/scene", ns, scene_json)
            emit("/robots", ns, states_json)
            while e < len(event_steps) and event_steps[e] <= k:
                emit("/events", (event_steps[e] + 1) * dt_ns, event_logs[e])
                e += 1
    writer.finish()
    return counts
