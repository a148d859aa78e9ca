"""One MCAP file per traced trial, replayable in Foxglove (ARCHITECTURE.md, "Per-step streams").

Channels (all JSON messages; schemas with encoding `jsonschema`):

- `/layout`, `foxglove.SceneUpdate`, one message, at the first step (written only with a
  scene): what never moves, the arena walls (cubes) and obstacles (cylinders for disc
  obstacles, as foraging's gray circles of Figure 6.1; cubes for rectangles), the zones and bins
  (flat, translucent cylinders, or flat cubes for square zones such as foraging's delivery
  areas). Its entities live until replaced (lifetime 0), and Foxglove, seeking, shows each
  topic's latest message before the time sought: the one layout message.
- `/tf`, `foxglove.FrameTransforms`, one message per step: each robot's frame `robot/<i>` in
  `world` (its position, rounded to 0.1 mm, and heading as a turn about z).
- `/scene/robot/<i>`, `foxglove.SceneUpdate`, one channel per robot: its entity `robot/<i>` in
  its own frame, frame-locked (it follows the frame as `/tf` moves it): a cylinder of its radius
  coloured by its active behaviour, an arrow along its heading, a label "robot: behaviour",
  metadata its behaviour's name. Written at step 0 and at each step where the robot's behaviour
  changed (a few hundred times a trial where `/scene` drew every robot 3000 times).
- `/objects`, `foxglove.SceneUpdate` (where the trial has objects): the objects in play lying
  where they lay the step before (at step 0 all of them), as spheres coloured by kind, one
  entity `objects/<kind>` per kind; written at step 0 and at each step where that set changed
  (an object picked up, put down, delivered, pushed).
- `/scene`, `foxglove.SceneUpdate`, one message per step: the objects in play that moved that
  step (a carried attractor, the ball; same entity ids as on `/objects`) and, where the trace
  has them, each robot's target point (movement's attachment sites) as a small marker in the
  robot's colour.

Each channel's latest message is its complete picture, and Foxglove, seeking, shows each
topic's latest message before the time sought, so a seek shows the right scene at once; the
scene at a step is the union of the channels' (`pipeline.results.replay` composes it so).
- `/robots`, `balch.RobotStates` (schema below), one message per step: per robot its pose
  (rounded as drawn: 0.1 mm, 1e-6 rad; the Parquet `steps` table holds it in full), behaviour
  (index and name), perceptual state and reward, for Foxglove's plot and raw panels.
- `/events`, `foxglove.Log`, one message per event (pickups, drops, deliveries, behaviour
  switches, policy changes: `pipeline.contract.EVENT_KINDS`) at the step it happened.

Everything but the robots is in frame `world` (metres, x right, y up; the arena's lower-left
corner at the scene's `origin`). Where a world holds two teams (soccer) each robot's heading
arrow and label carry its team: white arrows and the first team's name for one side, black for
the other.
Step k is logged at (k + 1) * dt (`TrialTrace.dt`), in nanoseconds.

The file: one indexed MCAP file, its chunks zstd-compressed (`ZSTD_LEVEL`, `ZSTD_WINDOW_LOG`),
laid out as the `mcap` library's Writer lays it out (chunks of about `CHUNK_BYTES` with their
message indexes, a summary with schemas, channels, statistics, chunk and metadata indexes and
summary offsets, a `trial` metadata record with the run's identity), read back by the library's
reader; the chunks carry no CRC (0, "not computed": the store's checkpoints hold each file's
sha256). Each channel's messages carry sequence numbers from 0, publish time = log time. No
wall-clock time anywhere: the same trial gives the same bytes.

What writing costs (a 3000-step trial of 8 learning foragers: about 17,000 messages, 16 MB of
JSON, 2.1 MB written; 0.07 s of CPU where drawing every robot and object on `/scene` every
step took 0.1 s for 51 MB, and the `mcap` library's Writer 0.25 s): a fifth is zstd's pass over
the JSON (it costs by what is new in the text more than by its bytes: 51 MB that repeated
itself step after step took no longer than these 16), a sixth the messages' record headers and
chunks, the rest turning the numbers into text, filling the templates and the objects' sphere
lists; it grows with the number of values and pieces, not with per-message Python. Each
message's fixed text is dumped once per trial into a template, and the values that change fill
it from whole-trace numpy columns, BLOCK_STEPS steps at a time, turned into text by one orjson
call per block and dtype (no per-robot dicts or json.dumps per step); the text is byte for
byte what json.dumps writes for the same message. `_McapFile` takes a block's messages at once:
their record headers packed with one struct call each, each chunk's records joined in one
call, its message indexes built from numpy columns (none of the library's per-message record
objects). Messages are written in time order, so the file never exists as a list of messages
in memory (at most one block's and one chunk's).
"""

from __future__ import annotations

import functools
import json
import math
import re
import struct
import zlib
from collections.abc import Callable, Sequence
from importlib import resources
from itertools import repeat
from typing import IO, Any

import numpy as np
import orjson
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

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

LAYOUT_TOPIC = "/layout"
"""The channel of what never moves (one message a trial)."""

OBJECTS_TOPIC = "/objects"
"""The channel of the objects in play lying still (a message where they change)."""

TF_TOPIC = "/tf"
"""The channel of the robots' frames (`foxglove.FrameTransforms`, one message a step)."""

ROBOT_TOPIC_PREFIX = "/scene/robot/"
"""Robot i's entity is on channel `/scene/robot/<i>` (a message where its behaviour changes)."""

LIBRARY = "balch-teams pipeline.store.mcap_writer"
"""The Header record's `library`."""

CHUNK_BYTES = 1024 * 1024
"""A chunk is closed after the message that takes its records past this many bytes (the `mcap`
library's default chunk size)."""

ZSTD_LEVEL = 1
"""zstd level of the chunks: level 1 here compresses a trial's JSON faster than the library's
default (3) and a little smaller."""

ZSTD_WINDOW_LOG = 18
"""zstd window of the chunks, 2**18 bytes (level 1 would take 2**19): it spans several steps'
messages, and the matches that count are in the step before's; on a 3000-step trial of each
task it compresses a sixth faster than 2**19, to the same size."""


def _compressor() -> Callable[[bytes], bytes]:
    """The chunks' zstd compressor (deterministic: single-threaded, fixed parameters)."""
    parameters = zstandard.ZstdCompressionParameters.from_level(
        ZSTD_LEVEL, window_log=ZSTD_WINDOW_LOG, write_content_size=True)
    return zstandard.ZstdCompressor(compression_params=parameters).compress


@functools.cache
def _packaged_schema(name: str) -> bytes:
    """A Foxglove JSON schema shipped in `pipeline/store/foxglove_schemas/` (read once)."""
    return (resources.files("pipeline.store") / "foxglove_schemas" / f"{name}.json").read_bytes()


def _dumps(value: Any) -> str:
    """Compact JSON, as every message is written."""
    return json.dumps(value, separators=(",", ":"))


def _json(value: Any) -> bytes:
    """`_dumps` as bytes (ASCII: json.dumps escapes everything else)."""
    return _dumps(value).encode()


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
            frame: str = FRAME, locked: bool = False, **primitives: Any) -> dict[str, Any]:
    """A foxglove.SceneEntity in `frame` that lives until replaced (lifetime 0).

    stamp: its timestamp (`_time`, or slots); locked: it follows its frame as the frame moves
    (a robot's, through `/tf`), rather than staying where the frame was at its timestamp;
    primitives: a list per kind (arrows, cubes, ...), or a slot that a template fills with the
    whole list.
    """
    entity: dict[str, Any] = {
        "timestamp": stamp,
        "frame_id": frame,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": locked,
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
    """A message as JSON text (bytes) with slots (`_slot`, `_inner`), rendered for many steps at
    once.

    message: JSON-able data, slot strings among its values.
    """

    def __init__(self, message: Any) -> None:
        text = _dumps(message)
        pieces, self.fields, last = [], [], 0
        for match in _SLOTS.finditer(text):
            pieces.append(text[last:match.start()].encode())
            column, _, index = (match.group(1) or match.group(2)).partition(".")
            self.fields.append((column, int(index) if index else None))
            last = match.end()
        pieces.append(text[last:].encode())
        self.pieces = pieces
        """The fixed text around the slots: len(fields) + 1 pieces."""

    @property
    def format(self) -> bytes:
        """The text with one %s per slot, in the order of `fields` (for a small template)."""
        return b"%s".join(piece.replace(b"%", b"%%") for piece in self.pieces)

    def render(self, columns: dict[str, Any], steps: int) -> list[bytes]:
        """The message of each of `steps` steps.

        columns: name -> the JSON text (bytes) of each step: (steps,) or (steps, K) object arrays
        (`_texts`), a list (steps,), or (flat, K): a list of the (steps, K) texts in row-major
        order (`_texts_of`).
        """
        parts: list[Any] = []
        for piece, (name, index) in zip(self.pieces, self.fields, strict=False):
            column = columns[name]
            if isinstance(column, tuple):
                values = column[0][index::column[1]]
            elif isinstance(column, list):
                values = column
            else:
                values = (column if index is None else column[:, index]).tolist()
            parts += (repeat(piece, steps), values)
        parts.append(repeat(self.pieces[-1], steps))
        return list(map(b"".join, zip(*parts, strict=False)))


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


def _text_list(values: np.ndarray) -> list[bytes]:
    """Each value as json.dumps writes it, in row-major order: ints in decimal, floats by their
    repr, NaN and the infinities as `NaN`, `Infinity`, `-Infinity`.

    orjson writes the whole array in one call: its ints, and its floats of magnitude in
    [1e-4, 1e16) and zeros, are repr's text (the shortest that reads back, in positional
    notation); the others (repr's exponent notation, which orjson writes differently, and the
    non-finite, which it writes as null) are few and go through json.dumps itself.
    """
    values = np.asarray(values)
    floats = values.dtype.kind == "f"
    flat = np.ascontiguousarray(values.reshape(-1), dtype=np.float64 if floats else np.int64)
    if not flat.size:
        return []
    out = orjson.dumps(flat, option=orjson.OPT_SERIALIZE_NUMPY)[1:-1].split(b",")
    if floats:
        size = np.abs(flat)
        with np.errstate(invalid="ignore"):
            other = ~((size >= 1e-4) & (size < 1e16)) & (flat != 0)
        for i in np.flatnonzero(other).tolist():
            out[i] = json.dumps(flat[i].item()).encode()
    return out


def _texts(values: np.ndarray) -> np.ndarray:
    """`_text_list` as an object array of values' shape."""
    values = np.asarray(values)
    out = np.empty(values.size, dtype=object)
    out[:] = _text_list(values)
    return out.reshape(values.shape)


def _texts_of(arrays: dict[str, Any], dtype: Any) -> dict[str, Any]:
    """`_text_list` of several 1-D or 2-D arrays, each cast to `dtype`, at once (one orjson
    call): name -> the list of a (n,) array's texts, or (flat, K) for a (n, K) array (the
    row-major list and K, as `_Template.render` takes them)."""
    arrays = {name: np.asarray(a, dtype=dtype) for name, a in arrays.items()}
    texts = _text_list(np.concatenate([a.reshape(-1) for a in arrays.values()]))
    out, at = {}, 0
    for name, a in arrays.items():
        part, at = texts[at:at + a.size], at + a.size
        out[name] = part if a.ndim == 1 else (part, a.shape[1])
    return out


def _few_texts(values: np.ndarray) -> np.ndarray:
    """`_texts` of values that take few distinct values (rewards), each written once (told apart
    by their bits, so 0.0 and -0.0 keep their own text)."""
    values = np.ascontiguousarray(values, dtype=float)
    unique, inverse = np.unique(values.reshape(-1).view(np.int64), return_inverse=True)
    return _texts(unique.view(float))[inverse].reshape(values.shape)


def _lookup(codes: np.ndarray, text: Any) -> np.ndarray:
    """text(code) for every entry of an int array (JSON as bytes), computed once per distinct
    code (object array, same shape)."""
    codes = np.asarray(codes)
    distinct, which = _distinct(codes)
    table = np.empty(len(distinct), dtype=object)
    table[:] = [text(c) for (c,) in distinct]
    return table[which.reshape(codes.shape)]


def _distinct(*columns: np.ndarray) -> tuple[list[tuple[int, ...]], np.ndarray]:
    """The distinct rows of equally long int columns (as tuples, sorted) and each row's index
    among them ((K,) ints); rows are told apart by one int64 code where the columns' ranges fit
    in it, else by numpy's (slower) row-wise unique."""
    ints = [np.asarray(c, dtype=np.int64).reshape(-1) for c in columns]
    if not len(ints[0]):
        return [], np.zeros(0, dtype=np.int64)
    code, span = np.zeros(len(ints[0]), dtype=np.int64), 1
    for column in ints:
        low, width = int(column.min()), int(column.max()) - int(column.min()) + 1
        span *= width
        if span >= 2**62:
            rows, which = np.unique(np.stack(ints, axis=-1), axis=0, return_inverse=True)
            return [tuple(row) for row in rows.tolist()], which.reshape(-1)
        code = code * width + (column - low)
    _, first, which = np.unique(code, return_index=True, return_inverse=True)
    return list(zip(*(column[first].tolist() for column in ints), strict=True)), which


def _stamps(sec: list[bytes], nsec: list[bytes]) -> list[bytes]:
    """Each step's foxglove time {"sec": s, "nsec": n} (JSON) from the texts of its parts."""
    return [b'{"sec":' + s + b',"nsec":' + n + b"}" for s, n in zip(sec, nsec, strict=True)]


def _half_turns(heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quaternion z and w of each yaw (radians), as `_pose` writes them: round(sin(yaw / 2), 6)
    and round(cos(yaw / 2), 6) (float arrays, heading's shape), with numpy's sin and cos (the
    bits of math's for 2 million random yaws on this project's machine; a last-bit difference
    would change a rounded value only within a bit of a tie of its 6th decimal)."""
    halves = np.asarray(heading, dtype=float) / 2
    return _rounded(np.sin(halves), 6), _rounded(np.cos(halves), 6)


class _SphereLists:
    """Each step's JSON list of spheres per object kind, of the objects a membership mask picks
    (those lying still, or those that moved), carried from block to block.

    An object's sphere is rebuilt at the steps where it is a member and has moved or has just
    become one, and a kind's list only at the steps where one of its spheres was rebuilt or its
    members changed; the other steps repeat the list before them.

    spheres: kind -> the sphere's JSON with two %s (x, y); kinds: the kinds, sorted; kind_of:
    (M,) each object's kind.
    """

    def __init__(self, spheres: dict[int, bytes], kinds: list[int], kind_of: np.ndarray) -> None:
        self.spheres, self.kinds, self.kind_of = spheres, kinds, kind_of
        self.slot_of = np.searchsorted(kinds, kind_of)
        """(M,) each object's kind as its position in `kinds`."""
        self.members = {kind: kind_of == kind for kind in kinds}
        """(M,) bool: the objects of each kind."""
        self.current: list[bytes] = [b""] * len(kind_of)
        """Each object's sphere JSON as of the last step where it was rebuilt."""
        self.listed: dict[int, list[int]] = {kind: [] for kind in kinds}
        self.joined = dict.fromkeys(kinds, b"[]")
        """Each kind's members and their JSON list, as of the last step rendered."""
        self.before = np.zeros(len(kind_of), dtype=bool)
        """(M,) the members at the step before the next block."""

    def lists(self, xy: np.ndarray, moved: np.ndarray,
              member: np.ndarray) -> tuple[dict[int, np.ndarray], np.ndarray]:
        """(kind -> (n,) JSON lists, (n,) bool: steps where some kind's members changed) of n
        steps. xy: (n, M, 2) positions; moved: (n, M) bool, moved since the step before;
        member: (n, M) bool."""
        n = len(member)
        toggled = member != np.concatenate((self.before[None], member[:-1]))
        fresh = member & (moved | toggled)
        rows, objects = np.nonzero(fresh)  # row-major: by step
        x = _texts(_rounded(xy[rows, objects, 0], 4)).tolist()
        y = _texts(_rounded(xy[rows, objects, 1], 4)).tolist()
        built = [self.spheres[kind] % (a, b)
                 for kind, a, b in zip(self.kind_of[objects].tolist(), x, y, strict=True)]
        starts = np.searchsorted(rows, np.arange(n + 1)).tolist()
        # (n, K): the kinds whose members changed, and those whose list is rebuilt
        changed = np.zeros((n, len(self.kinds)), dtype=bool)
        toggle_rows, toggle_objects = np.nonzero(toggled)
        changed[toggle_rows, self.slot_of[toggle_objects]] = True
        dirty = changed.copy()
        dirty[rows, self.slot_of[objects]] = True
        dirty_rows, dirty_kinds = np.nonzero(dirty)  # by step, then kind
        objects = objects.tolist()
        current, listed = self.current, self.listed
        lists = [[self.joined[kind]] for kind in self.kinds]
        """Each kind's lists: as the block starts, then as rebuilt, in step order."""
        updated = -1
        for r, k, again in zip(dirty_rows.tolist(), dirty_kinds.tolist(),
                               changed[dirty_rows, dirty_kinds].tolist(), strict=True):
            if r != updated:
                for p in range(starts[r], starts[r + 1]):
                    current[objects[p]] = built[p]
                updated = r
            kind = self.kinds[k]
            if again:
                listed[kind] = np.flatnonzero(member[r] & self.members[kind]).tolist()
            lists[k].append(b"[" + b",".join([current[j] for j in listed[kind]]) + b"]")
        versions = np.cumsum(dirty, axis=0)  # (n, K): the list each step shows
        columns = {}
        for k, kind in enumerate(self.kinds):
            table = np.empty(len(lists[k]), dtype=object)
            table[:] = lists[k]
            columns[kind] = table[versions[:, k]]
            self.joined[kind] = lists[k][-1]
        if n:
            self.before = member[-1].copy()
        return columns, changed.any(axis=1)

    def each_step(self, xy: np.ndarray, member: np.ndarray) -> dict[int, np.ndarray]:
        """kind -> (n,) JSON lists of the spheres of `member` ((n, M) bool) at each of n steps,
        every sphere built afresh (for objects that move: their spheres change every step);
        xy: (n, M, 2). Leaves the lists carried between blocks as they are."""
        n, kinds = len(member), len(self.kinds)
        rows, objects = np.nonzero(member)  # by step, then object
        x = _texts(_rounded(xy[rows, objects, 0], 4)).tolist()
        y = _texts(_rounded(xy[rows, objects, 1], 4)).tolist()
        built = [self.spheres[kind] % (a, b)
                 for kind, a, b in zip(self.kind_of[objects].tolist(), x, y, strict=True)]
        group = rows * kinds + self.slot_of[objects]
        order = np.argsort(group, kind="stable")  # by step, kind, then object
        keys, starts = np.unique(group[order], return_index=True)
        bounds = [*starts.tolist(), len(order)]
        order = order.tolist()
        joined = np.empty(len(keys), dtype=object)  # (a list of bytes would become an S array)
        joined[:] = [b"[" + b",".join([built[p] for p in order[a:b]]) + b"]"
                     for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        lists = np.full(n * kinds, b"[]", dtype=object)
        lists[keys] = joined
        lists = lists.reshape(n, kinds)
        return {kind: lists[:, k] for k, kind in enumerate(self.kinds)}


class _Messages:
    """The per-step messages of a traced trial (`/tf`, `/scene`, `/robots`) and those written
    when what they draw changes (`/scene/robot/<i>`, `/objects`), a block of steps at a time.

    trace: the TrialTrace (shapes there: T steps, N robots, M objects). scene: the layout (None:
    none drawn, fallback radii). behaviour_names: names of the behaviour indices. dt_ns: the step.
    """

    def __init__(self, trace: TrialTrace, scene: Scene | None, behaviour_names: Sequence[str],
                 dt_ns: int) -> None:
        self.trace, self.dt_ns = trace, dt_ns
        robots = trace.behaviour.shape[1]
        self.robot_count = robots
        kind_names = list(scene.object_kind_names) if scene is not None else []
        robot_r = scene.robot_radius if scene is not None else FALLBACK_ROBOT_RADIUS
        object_r = scene.object_radius if scene is not None else FALLBACK_OBJECT_RADIUS
        teams = list(scene.robot_teams) if scene is not None else []
        names = list(scene.team_names) if scene is not None else []
        prefix = {team: (f"{names[team]} " if team < len(names) and len(set(teams)) > 1 else "")
                  for team in set(teams) | {0}}
        teams += [0] * (robots - len(teams))
        behaviour = np.asarray(trace.behaviour)
        played, played_at = np.unique(behaviour, return_inverse=True)
        played_at = played_at.reshape(behaviour.shape)

        def name(b: int) -> str:
            return _behaviour_name(b, behaviour_names)

        def by_behaviour(text: Callable[[int], Any]) -> np.ndarray:
            """_json(text(b)) of each behaviour played, as an object array indexed by
            `played_at`."""
            table = np.empty(len(played), dtype=object)
            table[:] = [_json(text(b)) for b in played.tolist()]
            return table

        self.name = by_behaviour(name)[played_at]
        """(T, N) each robot's behaviour name (JSON) at each step."""
        self.target_colour = (None if trace.robot_target is None else by_behaviour(
            lambda b: _colour(BEHAVIOUR_COLOURS[b % len(BEHAVIOUR_COLOURS)], alpha=0.8)
        )[played_at])
        stamp = _slot("stamp")  # the step's {"sec": ..., "nsec": ...}
        self.robot_entities = []
        """Per robot: its `/scene/robot/<i>` message with a %s per slot, and the slots' names."""
        for i in range(robots):
            entity = _Template({"deletions": [], "entities": [_robot_entity(
                i, stamp, teams[i], robot_r, _slot("name"), _slot("label"), _slot("colour"))]})
            self.robot_entities.append((entity.format, [name for name, _ in entity.fields]))
        self.looks = {b: {"name": _json(name(b)),
                          "colour": _json(_colour(BEHAVIOUR_COLOURS[b % len(BEHAVIOUR_COLOURS)]))}
                      for b in played.tolist()}
        """Behaviour -> the JSON of its name and robot colour."""
        self.labels = {(i, b): _json(f"{prefix[teams[i]]}{i}: {name(b)}")
                       for i in range(robots) for b in np.unique(behaviour[:, i]).tolist()}
        """(robot, behaviour) -> the JSON of the robot's label."""

        object_kind = np.asarray(trace.object_kind, dtype=int)
        self.kinds = sorted(set(object_kind.tolist()))
        spheres = {kind: _Template({
            "pose": _pose_of(_slot("x"), _slot("y"), round(object_r, 4)),
            "size": _size(2 * object_r, 2 * object_r, 2 * object_r),
            "color": _colour(_object_colour(kind, kind_names)),
        }).format for kind in self.kinds}
        self.still = _SphereLists(spheres, self.kinds, object_kind)
        """The objects in play lying where they lay the step before (`/objects`)."""
        self.marker = _Template({
            "pose": _pose_of(_slot("x"), _slot("y"), 0.02),
            "size": _size(0.4 * robot_r, 0.4 * robot_r, 0.04),
            "color": _slot("colour"),
        })

        self.layout = None if scene is None else _json(
            {"deletions": [], "entities": static_entities(scene, dt_ns)})
        """The `/layout` message (JSON), None without a scene."""
        object_entities = [
            _entity(f"objects/{kind_names[kind] if kind < len(kind_names) else kind}", stamp,
                    spheres=_slot(f"spheres_{kind}")) for kind in self.kinds]
        self.objects = _Template({"deletions": [], "entities": object_entities})
        entities = list(object_entities)
        if trace.robot_target is not None:
            entities.append(_entity("targets", stamp, spheres=_slot("targets")))
        self.scene = _Template({"deletions": [], "entities": entities})
        self.tf = _Template({"transforms": [{
            "timestamp": stamp, "parent_frame_id": FRAME, "child_frame_id": f"robot/{i}",
            "translation": {"x": _slot(f"x4.{i}"), "y": _slot(f"y4.{i}"), "z": 0.0},
            "rotation": {"x": 0.0, "y": 0.0, "z": _slot(f"qz.{i}"), "w": _slot(f"qw.{i}")},
        } for i in range(robots)]})
        self.robots = _Template({"timestamp": stamp, "step": _slot("step"), "robots": [
            {"robot": i, "x": _slot(f"x4.{i}"), "y": _slot(f"y4.{i}"),
             "heading": _slot(f"heading6.{i}"), "behaviour": _slot(f"behaviour.{i}"),
             "behaviour_name": _slot(f"name.{i}"), "state": _slot(f"state.{i}"),
             "reward": _slot(f"reward.{i}")} for i in range(robots)]})

    def block(self, start: int, stop: int) -> dict[str, tuple[np.ndarray, list[bytes]]]:
        """Topic -> (the steps of its messages, the messages) of steps [start, stop): one a step
        on `/tf`, `/scene` and `/robots`; on `/scene/robot/<i>` at step 0 and where robot i's
        behaviour changed; on `/objects` (where the trial has objects) at step 0 and where the
        objects lying still changed."""
        n = stop - start
        columns, still_changed = self._columns(start, stop)
        every = np.arange(start, stop)
        out = {"/tf": (every, self.tf.render(columns, n)),
               "/scene": (every, self.scene.render(columns, n)),
               "/robots": (every, self.robots.render(columns, n))}
        if self.kinds:
            rows = np.flatnonzero(still_changed | (every == 0))
            picked = {f"spheres_{kind}": columns[f"still_{kind}"][rows] for kind in self.kinds}
            picked["stamp"] = [columns["stamp"][r] for r in rows.tolist()]
            out["/objects"] = (every[rows], self.objects.render(picked, len(rows)))
        behaviour = np.asarray(self.trace.behaviour)
        before = behaviour[start - 1] if start else np.full(behaviour.shape[1], -1)
        now = behaviour[start:stop]
        switched = now != np.concatenate((before[None], now[:-1]))
        for i in range(self.robot_count):
            rows = np.flatnonzero(switched[:, i]).tolist()
            form, slots = self.robot_entities[i]
            messages = []
            for r, b in zip(rows, now[rows, i].tolist(), strict=True):
                values = {"stamp": columns["stamp"][r], "label": self.labels[i, b], **self.looks[b]}
                messages.append(form % tuple(values[name] for name in slots))
            out[robot_topic(i)] = (every[rows], messages)
        return out

    def _columns(self, start: int, stop: int) -> tuple[dict[str, Any], np.ndarray]:
        """The slot values of steps [start, stop) ((n,) per step, (n, N) per robot) and (n,)
        bool: the steps where the objects lying still changed."""
        trace, steps = self.trace, slice(start, stop)
        ns = (np.arange(start, stop, dtype=np.int64) + 1) * self.dt_ns
        xy = np.asarray(trace.robot_xy[steps], dtype=float)
        heading = np.asarray(trace.robot_heading[steps], dtype=float)
        qz, qw = _half_turns(heading)
        floats = {"x4": _rounded(xy[..., 0], 4), "y4": _rounded(xy[..., 1], 4),
                  "heading6": _rounded(heading, 6), "qz": qz, "qw": qw}
        ints = {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000,
                "step": np.arange(start, stop), "behaviour": trace.behaviour[steps],
                "state": trace.state[steps]}
        columns = {**_texts_of(floats, float), **_texts_of(ints, np.int64),
                   "reward": _few_texts(trace.reward[steps]), "name": self.name[steps]}
        columns["stamp"] = _stamps(columns.pop("sec"), columns.pop("nsec"))
        still_changed = np.zeros(stop - start, dtype=bool)
        if self.kinds:
            still, moving, still_changed = self._objects(start, stop)
            columns |= {f"spheres_{kind}": lists for kind, lists in moving.items()}
            columns |= {f"still_{kind}": lists for kind, lists in still.items()}
        if trace.robot_target is not None:
            columns["targets"] = self._targets(start, stop)
        return columns, still_changed

    def _objects(self, start: int, stop: int) -> tuple[dict, dict, np.ndarray]:
        """(kind -> (n,) sphere lists of the objects lying still, the same of those that moved,
        (n,) bool: the steps where the still ones changed) of steps [start, stop). An object in
        play has moved at step k > 0 where it is not where it was at step k - 1; at step 0 every
        object lies still."""
        trace = self.trace
        xy = np.asarray(trace.object_xy[start:stop], dtype=float)  # (n, M, 2)
        active = np.asarray(trace.object_active[start:stop], dtype=bool)  # (n, M)
        if start == 0:
            before = xy[:1]  # step 0: nothing has moved
        else:
            before = np.asarray(trace.object_xy[start - 1:start], dtype=float)
        previous = np.concatenate((before, xy[:-1]))
        moved = (xy[..., 0] != previous[..., 0]) | (xy[..., 1] != previous[..., 1])
        still, still_changed = self.still.lists(xy, moved, active & ~moved)
        return still, self.still.each_step(xy, active & moved), still_changed

    def _targets(self, start: int, stop: int) -> np.ndarray:
        """(n,) JSON lists of the target markers: one per robot with a finite target, in robot
        order, in its behaviour colour."""
        target = np.asarray(self.trace.robot_target[start:stop], dtype=float)  # (n, N, 2)
        rows, robots = np.nonzero(np.isfinite(target).all(-1))  # by step, then robot
        columns = _texts_of({"x": _rounded(target[rows, robots, 0], 4),
                             "y": _rounded(target[rows, robots, 1], 4)}, float)
        columns["colour"] = self.target_colour[start:stop][rows, robots]
        marks = self.marker.render(columns, len(rows))
        bounds = np.searchsorted(rows, np.arange(stop - start + 1)).tolist()
        out = np.empty(stop - start, dtype=object)
        out[:] = [b"[" + b",".join(marks[a:b]) + b"]"
                  for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        return out


def _event_logs(events: dict[str, np.ndarray], dt_ns: int, behaviour_names: Sequence[str],
                kind_names: Sequence[str]) -> tuple[np.ndarray, list[bytes]]:
    """(step, foxglove.Log JSON) of every event, stably sorted by step; each logged at
    (step + 1) * dt_ns by robot `robot/<robot>`. events: columns as in TrialRecord.events."""
    step = np.asarray(events["step"], dtype=np.int64)
    order = np.argsort(step, kind="stable")
    step = step[order]
    columns = {"stamp": _stamps(_text_list((step + 1) * dt_ns // 1_000_000_000),
                                _text_list((step + 1) * dt_ns % 1_000_000_000)),
               "name": _lookup(np.asarray(events["robot"])[order], lambda r: _json(f"robot/{r}"))}
    distinct, which = _distinct(*(np.asarray(events[c])[order] for c in ("kind", "a", "b")))
    texts = np.empty(len(distinct), dtype=object)
    texts[:] = [_json(_event_text(EVENT_KINDS[kind], a, b, behaviour_names, kind_names))
                for kind, a, b in distinct]
    columns["message"] = texts[which]
    log = _Template({"timestamp": _slot("stamp"),
                     "level": _LOG_INFO, "message": _slot("message"), "name": _slot("name"),
                     "file": "", "line": 0})
    return step, log.render(columns, len(order))


def robot_topic(i: int) -> str:
    """The channel of robot i's entity (`/scene/robot/<i>`)."""
    return f"{ROBOT_TOPIC_PREFIX}{i}"


def _robot_entity(i: int, stamp: dict[str, Any], team: int, robot_r: float, behaviour: Any,
                  label: Any, colour: Any) -> dict[str, Any]:
    """Entity `robot/<i>` in its own frame `robot/<i>` (frame-locked: it follows the robot's
    `/tf` transform): a cylinder in its behaviour's `colour`, an arrow along the frame's x (the
    robot's heading) in its team's colour, the `label`; metadata: the `behaviour`'s name (all
    three as written, or slots)."""

    def at(z: float) -> dict[str, Any]:
        return _pose_of(0.0, 0.0, round(z, 4))

    return _entity(
        f"robot/{i}", stamp, frame=f"robot/{i}", locked=True,
        metadata={"behaviour": behaviour},
        cylinders=[{
            "pose": at(ROBOT_HEIGHT / 2),
            "size": _size(2 * robot_r, 2 * robot_r, ROBOT_HEIGHT),
            "bottom_scale": 1.0, "top_scale": 1.0, "color": colour,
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
            "pose": at(ROBOT_HEIGHT + 2 * robot_r),
            "billboard": True, "font_size": 12.0, "scale_invariant": True,
            "color": _colour((0.0, 0.0, 0.0)), "text": label,
        }],
    )


# --- the MCAP file ----------------------------------------------------------------------------

_MAGIC = b"\x89MCAP0\r\n"
_MESSAGE = struct.Struct("<BQHIQQ")
"""A Message record's opcode, length and fixed fields (channel, sequence, log and publish time);
its data follows."""
_MESSAGE_INDEX = struct.Struct("<BQHI")
"""A MessageIndex record's opcode, length, channel and the byte length of its (time, offset)
pairs, which follow."""


def _record(record: McapRecord) -> bytes:
    """One record as the `mcap` library serialises it."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


class _McapFile:
    """A chunked, indexed MCAP file written to a binary stream in one pass.

    The layout is the one `mcap.writer.Writer` (chunked, every index, statistics, summary
    offsets, repeated schemas and channels) writes: magic, Header, the Metadata records, the
    chunks (the schema and channel records open the first), each followed by one MessageIndex
    record per channel it holds, DataEnd, then the summary (schemas, channels, Statistics,
    ChunkIndex, the empty attachment index group, MetadataIndex, SummaryOffset records), Footer
    (with the summary's CRC) and magic. The difference is in how messages enter: many at a time,
    their records packed with one struct call each and joined into the chunk at once, the
    chunk's message indexes built from numpy columns.

    compress: the chunks' compressor (None: uncompressed), named `compression` in the records;
    chunk_crc: whether chunks carry the CRC of their uncompressed records (0, "not computed",
    otherwise); chunk_size: `CHUNK_BYTES`.
    """

    def __init__(self, output: IO[bytes], library: str,
                 compress: Callable[[bytes], bytes] | None, compression: str,
                 chunk_crc: bool = False, chunk_size: int = CHUNK_BYTES) -> None:
        self._output, self._offset = output, 0
        self._compress, self._compression = compress, compression
        self._chunk_crc, self._chunk_size = chunk_crc, chunk_size
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._sequence: list[int] = []
        """Next sequence number of each channel (ids from 1)."""
        self._counts: dict[int, int] = {}
        """Messages per channel, in the order of each channel's first message."""
        self._start_time = self._end_time = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._messages = 0
        # the open chunk: its records, their bytes, its messages and their (time, offset) pairs
        # per channel, in the order of each channel's first message in it
        self._parts: list[bytes] = []
        self._size = 0
        self._held = 0
        self._chunk_start = self._chunk_end = 0
        self._index: dict[int, list[np.ndarray]] = {}
        self._write(_MAGIC)
        self._write(_record(Header("", library)))

    def _write(self, data: bytes) -> None:
        self._output.write(data)
        self._offset += len(data)

    def _hold(self, data: bytes) -> None:
        """A record into the open chunk."""
        self._parts.append(data)
        self._size += len(data)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A Metadata record (before the first chunk is closed, as write_trial writes it)."""
        record = _record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(self._offset, len(record), name))
        self._write(record)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A Schema record; returns its id (from 1)."""
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._hold(_record(schema))
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        """A Channel record (no metadata); returns its id (from 1)."""
        channel = Channel(id=len(self._channels) + 1, topic=topic, schema_id=schema_id,
                          message_encoding=message_encoding, metadata={})
        self._channels.append(channel)
        self._sequence.append(0)
        self._hold(_record(channel))
        return channel.id

    def add_messages(self, channels: np.ndarray, times: np.ndarray, datas: list[bytes]) -> None:
        """Messages in the order given (each channel's sequence counts its messages from 0; log
        and publish time alike). channels, times: (K,) ints; datas: K messages."""
        k = len(datas)
        if not k:
            return
        channels = np.asarray(channels, dtype=np.int64)
        times = np.asarray(times, dtype=np.int64)
        sequence = np.empty(k, dtype=np.int64)
        present, first = np.unique(channels, return_index=True)
        for c in present[np.argsort(first)].tolist():
            mine = channels == c
            n = int(np.count_nonzero(mine))
            sequence[mine] = np.arange(self._sequence[c - 1], self._sequence[c - 1] + n)
            self._sequence[c - 1] += n
            self._counts[c] = self._counts.get(c, 0) + n
        low, high = int(times.min()), int(times.max())
        self._start_time = min(self._start_time, low) if self._messages else low
        self._end_time = max(self._end_time, high)
        self._messages += k
        lengths = np.fromiter(map(len, datas), dtype=np.int64, count=k)
        clock = times.tolist()
        headers = list(map(_MESSAGE.pack, repeat(Opcode.MESSAGE, k), (lengths + 22).tolist(),
                           channels.tolist(), sequence.tolist(), clock, clock))
        ends = np.cumsum(lengths + _MESSAGE.size)
        i = 0
        while i < k:
            # messages i..j-1 join the open chunk: it closes after the one that takes it past
            # chunk_size
            base = self._size - (int(ends[i - 1]) if i else 0)
            j = min(k, i + 1 + int(np.searchsorted(ends[i:], self._chunk_size - base,
                                                   side="right")))
            parts = [b""] * (2 * (j - i))
            parts[0::2], parts[1::2] = headers[i:j], datas[i:j]
            self._parts += parts
            offsets = base + ends[i:j] - lengths[i:j] - _MESSAGE.size
            mine, at = channels[i:j], times[i:j]
            present, first = np.unique(mine, return_index=True)
            for c in present[np.argsort(first)].tolist():
                pick = mine == c
                self._index.setdefault(c, []).append(np.stack((at[pick], offsets[pick]), -1))
            start, end = int(at.min()), int(at.max())
            self._chunk_start = min(self._chunk_start, start) if self._held else start
            self._chunk_end = max(self._chunk_end, end) if self._held else end
            self._held += j - i
            self._size = base + int(ends[j - 1])
            if self._size > self._chunk_size:
                self._close_chunk()
            i = j

    def _close_chunk(self) -> None:
        """The open chunk's Chunk record and MessageIndex records (none if it holds no
        message)."""
        if not self._held:
            return
        data = b"".join(self._parts)
        packed = self._compress(data) if self._compress is not None else data
        start = self._offset
        self._write(_record(Chunk(
            compression=self._compression, data=packed,
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            uncompressed_crc=zlib.crc32(data) if self._chunk_crc else 0,
            uncompressed_size=len(data))))
        chunk_length = self._offset - start
        indexes, offsets, at = [], {}, self._offset
        for c, pairs in self._index.items():
            body = np.concatenate(pairs).astype("<u8").tobytes()
            offsets[c] = at
            indexes.append(_MESSAGE_INDEX.pack(Opcode.MESSAGE_INDEX, 6 + len(body), c,
                                               len(body)) + body)
            at += len(indexes[-1])
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=start, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=at - self._offset,
            compression=self._compression, compressed_size=len(packed),
            uncompressed_size=len(data)))
        self._write(b"".join(indexes))
        self._parts, self._size, self._held, self._index = [], 0, 0, {}

    def finish(self) -> None:
        """The last chunk, DataEnd, the summary and the footer (the stream is left open)."""
        self._close_chunk()
        self._write(_record(DataEnd(0)))
        summary_start = self._offset
        builder = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: int, records: Sequence[McapRecord]) -> None:
            begin = builder.count
            for record in records:
                record.write(builder)
            groups.append(SummaryOffset(opcode, summary_start + begin, builder.count - begin))

        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=len(self._channels),
            channel_message_counts=self._counts, chunk_count=len(self._chunk_indexes),
            message_count=self._messages, metadata_count=len(self._metadata_indexes),
            message_start_time=self._start_time, message_end_time=self._end_time,
            schema_count=len(self._schemas))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offsets_start = summary_start + builder.count
        for offset in groups:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offsets_start),
                         zlib.crc32(summary))
        self._write(summary)
        self._write(_record(Footer(summary_start, offsets_start, crc)))
        self._write(_MAGIC)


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
    messages = _Messages(trace, scene, behaviour_names, dt_ns)
    event_steps, event_logs = _event_logs(record.events, dt_ns, behaviour_names, kind_names)
    if len(event_steps) and not 0 <= event_steps[0] <= event_steps[-1] < steps:
        raise ValueError(f"event at step {event_steps[0]} or {event_steps[-1]} outside the "
                         f"trace's {steps} steps")

    mcap = _McapFile(output, LIBRARY, _compressor(), "zstd")
    mcap.add_metadata(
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
    schemas = {name: mcap.register_schema(name, "jsonschema", data) for name, data in (
        ("foxglove.SceneUpdate", _packaged_schema("SceneUpdate")),
        ("foxglove.FrameTransforms", _packaged_schema("FrameTransforms")),
        ("balch.RobotStates", json.dumps(ROBOT_STATES_SCHEMA).encode()),
        ("foxglove.Log", _packaged_schema("Log")))}
    scene = "foxglove.SceneUpdate"
    topics = {LAYOUT_TOPIC: scene} if messages.layout is not None else {}
    topics |= {TF_TOPIC: "foxglove.FrameTransforms"}
    topics |= {robot_topic(i): scene for i in range(messages.robot_count)}
    topics |= {OBJECTS_TOPIC: scene} if messages.kinds else {}
    topics |= {"/scene": scene, "/robots": "balch.RobotStates", "/events": "foxglove.Log"}
    ids = {topic: mcap.register_channel(topic, "json", schemas[name])
           for topic, name in topics.items()}
    """Channel ids in the order a step's messages are written."""
    counts = dict.fromkeys(topics, 0)
    if messages.layout is not None:  # first, at step 0's time
        mcap.add_messages(np.array([ids[LAYOUT_TOPIC]]), np.array([dt_ns]), [messages.layout])
        counts[LAYOUT_TOPIC] = 1
    for start in range(0, steps, BLOCK_STEPS):
        stop = min(start + BLOCK_STEPS, steps)
        block = messages.block(start, stop)
        first, last = np.searchsorted(event_steps, (start, stop))
        block["/events"] = (event_steps[first:last], event_logs[first:last])
        # by step, then channel (the order of `ids`), each channel's messages in their order
        at = np.concatenate([block[topic][0] for topic in block]).astype(np.int64)
        channel = np.concatenate([np.full(len(block[topic][0]), ids[topic], dtype=np.int64)
                                  for topic in block])
        datas = [data for topic in block for data in block[topic][1]]
        order = np.lexsort((channel, at))  # stable: a channel's messages keep their order
        for topic in block:
            counts[topic] += len(block[topic][1])
        mcap.add_messages(channel[order], (at[order] + 1) * dt_ns,
                          [datas[i] for i in order.tolist()])
    mcap.finish()
    return counts
