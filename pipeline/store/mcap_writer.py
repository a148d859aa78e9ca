"""One MCAP file per traced trial, replayable in Foxglove (docs/architecture.md, "Per-step
streams").

Channels, every one protobuf (message and schema encoding `protobuf`, each schema record the
FileDescriptorSet of its message: `pipeline.store.protobuf_messages`, which encodes them):

- `/layout`, `foxglove.SceneUpdate`, one message, at the first step (written only with a
  scene): what never moves, the arena walls (cubes) and obstacles (cylinders for disc
  obstacles, as foraging's gray circles of Figure 6.1; cubes for rectangles), the zones and bins
  (flat, translucent cylinders, or flat cubes for square zones such as foraging's delivery
  areas). Its entities live until replaced (lifetime 0), and Foxglove, seeking, shows each
  topic's latest message before the time sought: the one layout message.
- `/tf`, `foxglove.FrameTransforms`, one message per step: each robot's frame
  `robot/<i>` in `world` (its position and heading as a turn about z) and, where the trace has
  turrets (foraging, thesis 6.6.1), its frame `turret/<i>` (its position and turret heading).
- `/scene/turrets`, `foxglove.SceneUpdate`, one message at the first step, where the trace has
  turrets: entity `turret/<i>` in frame `turret/<i>`, frame-locked, an arrow along the turret
  (`TURRET_ARROW`), the direction vision and the gripper look.
- `/scene/robot/<i>`, `foxglove.SceneUpdate`, one channel per robot: its entity
  `robot/<i>` in its own frame, frame-locked (it follows the frame as `/tf` moves it): a
  cylinder of its radius coloured by its active behaviour, an arrow along its heading, a label
  "robot: behaviour", metadata its behaviour's name. Written at step 0 and at each step where
  the robot's behaviour changed (a few hundred times a trial where `/scene` drew every robot
  3000 times).
- `/objects/<kind>`, `foxglove.SceneUpdate`, one channel per object kind (`red`, `blue`; the
  kind's index where the scene does not name it): the objects of that kind in play lying where
  they lay the step before (at step 0 all of them), as spheres of the kind's colour, the one
  entity `objects/<kind>`; written at step 0 and at each step where that set changed (an object
  of the kind picked up, put down, delivered, pushed). A channel a kind, not one for all: a
  pickup rewrites one kind's spheres, not every kind's (half the bytes of one `/objects`
  channel in foraging), and each channel's latest message is still its whole picture.
- `/scene`, `foxglove.SceneUpdate`, one message per step: the objects in play that
  moved that step (a carried attractor, the ball; same entity ids as on `/objects/<kind>`) and,
  where the trace has them, each robot's target point (movement's attachment sites) as a small
  marker in the robot's colour.

Each channel's latest message is its complete picture, and Foxglove, seeking, shows each
topic's latest message before the time sought, so a seek shows the right scene at once; the
scene at a step is the union of the channels' (`pipeline.results.replay` composes it so).
- `/robots`, `balch.RobotStates` (`protobuf_messages.ROBOT_STATES_PROTO`), one
  message per step: per robot its behaviour (index), perceptual state and reward, for
  Foxglove's plot and raw panels (its pose is on `/tf`, the behaviours' names in the file's
  `behaviours` metadata record, index -> name).
- `/events`, `foxglove.Log` (level INFO), one message per event (pickups, drops, deliveries,
  behaviour switches, policy changes: `pipeline.contract.EVENT_KINDS`) at the step it happened.

Everything but the robots is in frame `world` (metres, x right, y up; the arena's lower-left
corner at the scene's `origin`). Where a world holds two teams (soccer) each robot's heading
arrow and label carry its team: white arrows and the first team's name for one side, black for
the other. Positions and angles are written in full (the values of the Parquet `steps` table).
Step k is logged at (k + 1) * dt (`TrialTrace.dt`), in nanoseconds.

The file: one indexed MCAP file, its chunks zstd-compressed (`ZSTD_LEVEL`, `ZSTD_WINDOW_LOG`),
laid out as the `mcap` library's Writer lays it out (chunks of about `CHUNK_BYTES` with their
message indexes, a summary with schemas, channels, statistics, chunk and metadata indexes and
summary offsets, a `trial` metadata record with the run's identity and a `behaviours` one with
the behaviours' names), read back by the library's reader; the chunks carry no CRC (0, "not
computed": the store's checkpoints hold each file's sha256). Each channel's messages carry
sequence numbers from 0, publish time = log time. No wall-clock time anywhere: the same trial
gives the same bytes.

What writing costs (a 3000-step trial of 8 learning foragers: about 16,500 messages, 5.2 MB of
records, 1.56 MB written; 19 ms of CPU, where the same channels in JSON, rendered from
templates, took 75 ms for 16 MB of text): nearly a third is zstd's pass over the chunks (5.8
ms), an eighth the compiled encoders (`protobuf_messages`: the per-step channels and
`/objects/<kind>` a block of `BLOCK_STEPS` steps a call, straight from the trace's columns; a
robot's entity and an event's log serialized once per distinct message, then only their
timestamps written), a sixteenth placing the records (`mcap_records.place_messages`), the rest
the events' texts, the blocks' numpy glue, the chunks' joins and message indexes and the
stream's writes. `_McapFile.add_parts` takes a block's messages at
once, a packed buffer per channel: one kernel call a channel writes each message's record
header and data where the record lies in one buffer of the block's records, in time order;
each chunk is a slice of that buffer (compressed from it where it is one slice), its message
indexes built from numpy columns at its close (none of the library's per-message record
objects). Messages are written in time order, so the file never exists as a list of messages
in memory (at most one block's and one chunk's).
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Callable, Sequence
from typing import IO, Any

import numpy as np
import zstandard
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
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
from pipeline.store import mcap_records
from pipeline.store import protobuf_messages as protobuf

FRAME = "world"
"""The one coordinate frame of every entity."""

ROBOT_HEIGHT = 0.3
"""Height (m) of the robot cylinders and of the walls and obstacles drawn from the 2-D world."""

WALL_THICKNESS = 0.05
"""Thickness (m) of the drawn arena walls (outside the arena)."""

TEAM_ARROWS = ((1.0, 1.0, 1.0), (0.0, 0.0, 0.0))
"""Heading-arrow colour of each team's robots (the first team white, the second black)."""

TURRET_ARROW = (1.0, 0.8, 0.0)
"""Colour of the turret arrows (amber), shorter than the heading arrows and above them."""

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

_LOG_INFO = 2
"""foxglove.LogLevel INFO."""

BLOCK_STEPS = 1024
"""Steps whose `/scene` and `/robots` messages are rendered together; the writer holds at most
these besides the trace."""

LAYOUT_TOPIC = "/layout"
"""The channel of what never moves (one message a trial)."""

OBJECTS_PREFIX = "/objects/"
"""The objects in play of kind k lying still are on channel `/objects/<k>` (its name, else its
index; a message where they change)."""

TF_TOPIC = "/tf"
"""The channel of the robots' frames (`foxglove.FrameTransforms`, one message a step)."""

SCENE_TOPIC = "/scene"
"""The channel of what moved this step (`foxglove.SceneUpdate`, one message a step)."""

ROBOTS_TOPIC = "/robots"
"""The channel of the robots' states (`balch.RobotStates`, one message a step)."""

EVENTS_TOPIC = "/events"
"""The channel of the events (`foxglove.Log`, one message an event)."""

TURRET_TOPIC = "/scene/turrets"
"""The channel of the turrets' entities (one message, at the first step)."""

ROBOT_TOPIC_PREFIX = "/scene/robot/"
"""Robot i's entity is on channel `/scene/robot/<i>` (a message where its behaviour changes)."""

LIBRARY = "balch-teams pipeline.store.mcap_writer"
"""The Header record's `library`."""

CHUNK_BYTES = 1024 * 1024
"""A chunk is closed after the message that takes its records past this many bytes (the `mcap`
library's default chunk size)."""

ZSTD_LEVEL = -1
"""zstd level of the chunks: -1, the first of zstd's fast levels, compresses a trial faster
than the library's default (3) and than level 1 (which took 1 ms more of a 3000-step foraging
trial's 32 for a file 3 % smaller: 1.88 MB where -1 gives 1.94; -2 saves 1 ms more for 8 %
more bytes)."""

ZSTD_WINDOW_LOG = 18
"""zstd window of the chunks, 2**18 bytes (the level alone would take 2**19): it spans several
steps' messages, and the matches that count are in the step before's; on a 3000-step foraging
trial it compressed a tenth faster than 2**19, to the same size (measured at level 1)."""


def _compressor() -> Callable[[bytes], bytes]:
    """The chunks' zstd compressor (deterministic: single-threaded, fixed parameters)."""
    parameters = zstandard.ZstdCompressionParameters.from_level(
        ZSTD_LEVEL, window_log=ZSTD_WINDOW_LOG, write_content_size=True)
    return zstandard.ZstdCompressor(compression_params=parameters).compress


def _time(ns: int) -> dict[str, int]:
    """A Foxglove time {sec, nsec} from nanoseconds."""
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose_of(x: float, y: float, z: float, qz: float = 0.0, qw: float = 1.0) -> dict[str, Any]:
    """A foxglove.Pose from its values as written; the orientation is a turn about z,
    quaternion (0, 0, qz, qw)."""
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

    stamp: its timestamp (`_time`); locked: it follows its frame as the frame moves (a robot's,
    through `/tf`), rather than staying where the frame was at its timestamp; primitives: a
    list per kind (arrows, cubes, ...). Turned into protobuf by `_scene_entity`.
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


def _scene_entity(entity: dict[str, Any]) -> SceneEntity:
    """An entity as `_entity` gives it (foxglove's JSON form, times as {sec, nsec}) as a
    protobuf foxglove.SceneEntity, its timestamp and lifetime present. (Built by the message's
    constructor, nested dicts and all: `json_format.ParseDict` gives the same bytes 15 times
    slower.)"""
    times = {field: {"seconds": entity[field]["sec"], "nanos": entity[field]["nsec"]}
             for field in ("timestamp", "lifetime")}
    return SceneEntity(**{key: value for key, value in entity.items() if key not in times},
                       **times)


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


def _small_unique(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """np.unique(values, return_inverse=True) of ints (the inverse in values' shape), counted
    (np.bincount) where their range is at most a few times their number, else sorted."""
    values = np.asarray(values)
    if not values.size:
        return np.unique(values), np.zeros(values.shape, dtype=np.int64)
    low, high = int(values.min()), int(values.max())
    if high - low > 4 * values.size + 1024:
        present, inverse = np.unique(values, return_inverse=True)
        return present, inverse.reshape(values.shape)
    seen = np.bincount((values - low).reshape(-1), minlength=high - low + 1) > 0
    return np.flatnonzero(seen) + low, (np.cumsum(seen) - 1)[values - low]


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


class _Messages:
    """The messages of a traced trial, a block of steps at a time (`pipeline.store.
    protobuf_messages` encodes them): one a step on `/tf`, `/robots` and `/scene`,
    `/objects/<kind>` where what lies still of that kind changes, and each robot's entity on
    `/scene/robot/<i>` where its behaviour changes (serialized once per behaviour it shows, then
    only its timestamp written).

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
        played, self.played_at = _small_unique(behaviour)
        """(T, N) each robot's behaviour at each step as its row in `played`."""

        def name(b: int) -> str:
            return _behaviour_name(b, behaviour_names)

        turrets = [f"turret/{i}" for i in range(robots)] if trace.robot_turret is not None else []
        self.frames = protobuf.strings([FRAME, *(f"robot/{i}" for i in range(robots)), *turrets])
        self.turrets = None if not turrets else SceneUpdate(entities=[
            _scene_entity(_turret_entity(i, _time(dt_ns), robot_r))
            for i in range(robots)]).SerializeToString()
        """The `/scene/turrets` message, None where the trace has no turrets."""
        self.world = protobuf.strings([FRAME])

        entities, self.robot_rest_row = [], np.full((robots, len(played)), -1, dtype=np.int64)
        """(N, P) row in `robot_rest` of robot i showing behaviour played[p] (-1: never)."""
        team_entity: dict[int, SceneEntity] = {}
        shown = np.zeros((robots, len(played)), dtype=bool)
        shown[np.arange(robots), self.played_at] = True
        for i in range(robots):
            for p in np.flatnonzero(shown[i]).tolist():
                b = int(played[p])
                if teams[i] not in team_entity:  # parsed once a team, then only what differs
                    team_entity[teams[i]] = _scene_entity(_robot_entity(
                        0, _time(0), teams[i], robot_r, "", "", _colour((0.0, 0.0, 0.0))))
                entity = SceneEntity()
                entity.CopyFrom(team_entity[teams[i]])
                _show(entity, i, name(b), f"{prefix[teams[i]]}{i}: {name(b)}",
                      BEHAVIOUR_COLOURS[b % len(BEHAVIOUR_COLOURS)])
                entity.ClearField("timestamp")  # field 1, written with each message
                self.robot_rest_row[i, p] = len(entities)
                entities.append(entity.SerializeToString())
        self.robot_rest = protobuf.strings(entities)
        """Each (robot, behaviour) entity's fields but its timestamp, serialized."""

        object_kind = np.asarray(trace.object_kind, dtype=int)
        self.kinds = sorted(set(object_kind.tolist()))
        self.slot_of = np.searchsorted(self.kinds, object_kind)
        """(M,) each object's kind as its position in `kinds` (its entity, its look)."""
        labels = [kind_names[kind] if kind < len(kind_names) else str(kind) for kind in self.kinds]
        ids = [f"objects/{label}" for label in labels]
        self.object_topics = [objects_topic(label) for label in labels]
        """Each kind's channel of the objects lying still, in the order of `kinds`."""
        self.object_ids = [protobuf.strings([i]) for i in ids]
        """Each kind's entity id, a table of one."""
        self.scene_ids = protobuf.strings(
            ids + (["targets"] if trace.robot_target is not None else []))
        # looks: a sphere of each object kind, then a target marker in each played behaviour's
        # colour (K + P rows)
        d, marker = round(2 * object_r, 4), round(0.4 * robot_r, 4)
        self.look_z = np.array([round(object_r, 4)] * len(self.kinds) + [0.02] * len(played))
        self.look_size = np.array([(d, d, d)] * len(self.kinds)
                                  + [(marker, marker, 0.04)] * len(played), dtype=float)
        self.look_colour = np.array(
            [_rgba(_object_colour(kind, kind_names)) for kind in self.kinds]
            + [_rgba(BEHAVIOUR_COLOURS[b % len(BEHAVIOUR_COLOURS)], 0.8) for b in played.tolist()],
            dtype=float).reshape(-1, 4)

        self.layout = None if scene is None else SceneUpdate(entities=[
            _scene_entity(e) for e in static_entities(scene, dt_ns)]).SerializeToString()
        """The `/layout` message, None without a scene."""

    def block(self, start: int, stop: int) -> dict[str, tuple[np.ndarray, protobuf.Packed]]:
        """Topic -> (the steps of its messages, the messages) of steps [start, stop): one a step
        on `/tf`, `/scene` and `/robots`; on `/scene/robot/<i>` at step 0 and where robot i's
        behaviour changed; on `/objects/<kind>` at step 0 and where the objects of that kind
        lying still changed."""
        trace, steps = self.trace, slice(start, stop)
        every = np.arange(start, stop)
        objects = self._objects(max(start - 1, 0), stop)  # and the step before, for `_still`
        ns = (every + 1) * self.dt_ns
        xy = np.asarray(trace.robot_xy[steps], dtype=float)
        heading = np.asarray(trace.robot_heading[steps], dtype=float)
        if trace.robot_turret is not None:  # the turret frames after the robots'
            xy = np.concatenate((xy, xy), axis=1)
            heading = np.concatenate(
                (heading, np.asarray(trace.robot_turret[steps], dtype=float)), axis=1)
        out = {
            TF_TOPIC: (every, protobuf.frame_transforms(ns, xy, heading, self.frames)),
            SCENE_TOPIC: (every, self._moving(start, stop, ns, objects)),
            ROBOTS_TOPIC: (every, protobuf.robot_states(
                ns, every, trace.behaviour[steps], trace.state[steps], trace.reward[steps])),
        }
        for topic, (rows, messages) in self._still(start, stop, ns, objects).items():
            out[topic] = (every[rows], messages)
        behaviour = np.asarray(trace.behaviour)
        before = behaviour[start - 1] if start else np.full(behaviour.shape[1], -1)
        now = behaviour[start:stop]
        switched = now != np.concatenate((before[None], now[:-1]))
        robot, rows = np.nonzero(switched.T)  # by robot, then step
        shown = protobuf.stamped(ns[rows], self.robot_rest_row[robot, self.played_at[start:stop][
            rows, robot]], self.robot_rest, wrap=2)
        bounds = np.searchsorted(robot, np.arange(self.robot_count + 1)).tolist()
        for i in range(self.robot_count):
            out[robot_topic(i)] = (every[rows[bounds[i]:bounds[i + 1]]],
                                   shown.part(bounds[i], bounds[i + 1]))
        return out

    def _objects(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xy (n, M, 2), in play (n, M) bool, moved (n, M) bool) of steps [start, stop): an
        object has moved at step k > 0 where it is not where it was at step k - 1; at step 0
        every object lies still."""
        trace = self.trace
        xy = np.asarray(trace.object_xy[start:stop], dtype=float)
        active = np.asarray(trace.object_active[start:stop], dtype=bool)
        before = xy[:1] if start == 0 else np.asarray(trace.object_xy[start - 1:start],
                                                       dtype=float)
        previous = np.concatenate((before, xy[:-1]))
        moved = (xy[..., 0] != previous[..., 0]) | (xy[..., 1] != previous[..., 1])
        return xy, active, moved

    def _spheres(self, xy: np.ndarray, member: np.ndarray,
                 entities: int) -> tuple[np.ndarray, ...]:
        """(entity, x, y, look) of the spheres of the objects `member` ((U, M) bool) picks in U
        messages of `entities` entities each, the objects of kind slot j in entity j, each
        object's sphere in its kind's look. xy: (U, M, 2)."""
        rows, objects = np.nonzero(member)  # by message, then object
        slot = self.slot_of[objects]
        return rows * entities + slot, xy[rows, objects, 0], xy[rows, objects, 1], slot

    def _moving(self, start: int, stop: int, ns: np.ndarray,
                objects: tuple[np.ndarray, ...]) -> protobuf.Packed:
        """Each step's `/scene`: the objects in play that moved that step, one entity per kind,
        and (where the trace has them) a `targets` entity with a marker at each robot's finite
        target point, in robot order, in its behaviour's colour. objects: `_objects` of steps
        [max(start - 1, 0), stop)."""
        kinds, entities = len(self.kinds), len(self.scene_ids[1]) - 1
        skip = 1 if start else 0
        xy, active, moved = (column[skip:] for column in objects)
        entity, x, y, look = self._spheres(xy, active & moved, entities)
        if self.trace.robot_target is not None:
            target = np.asarray(self.trace.robot_target[start:stop], dtype=float)  # (n, N, 2)
            rows, robots = np.nonzero(np.isfinite(target).all(-1))  # by step, then robot
            entity = np.concatenate((entity, rows * entities + kinds))
            x = np.concatenate((x, target[rows, robots, 0]))
            y = np.concatenate((y, target[rows, robots, 1]))
            look = np.concatenate((look, kinds + self.played_at[start:stop][rows, robots]))
        return protobuf.sphere_updates(ns, self.scene_ids, self.world, entity, x, y, look,
                                       self.look_z, self.look_size, self.look_colour)

    def _still(self, start: int, stop: int, ns: np.ndarray,
               objects: tuple[np.ndarray, ...]) -> dict[str, tuple[np.ndarray, protobuf.Packed]]:
        """Topic -> (rows, messages) of each object kind's `/objects/<kind>`: a message at each
        step of [start, stop) where the set of that kind's objects lying still (in play, not
        moved) changed, and at step 0: every one of them, its kind's one entity. objects:
        `_objects` of steps [max(start - 1, 0), stop)."""
        first = max(start - 1, 0)
        xy, active, moved = objects
        still = active & ~moved
        out = {}
        for slot, topic in enumerate(self.object_topics):
            mine = np.flatnonzero(self.slot_of == slot)
            kept = still[:, mine]
            changed = (kept != np.concatenate((kept[:1], kept[:-1]))).any(axis=1)
            changed[0] = first == 0
            rows = np.flatnonzero(changed[start - first:])
            message, which = np.nonzero(kept[rows + start - first])  # by message, then object
            at = xy[rows[message] + start - first, mine[which]]
            out[topic] = (rows, protobuf.sphere_updates(
                ns[rows], self.object_ids[slot], self.world, message, at[:, 0], at[:, 1],
                np.full(len(message), slot), self.look_z, self.look_size, self.look_colour))
        return out


def _rgba(rgb: Sequence[float], alpha: float = 1.0) -> tuple[float, float, float, float]:
    """(r, g, b, a) of a colour given as (r, g, b) or (r, g, b, a); alpha used if it has none."""
    colour = _colour(rgb, alpha)
    return colour["r"], colour["g"], colour["b"], colour["a"]


def _event_logs(events: dict[str, np.ndarray], dt_ns: int, behaviour_names: Sequence[str],
                kind_names: Sequence[str]) -> tuple[np.ndarray, protobuf.Packed]:
    """(step, foxglove.Log) of every event, stably sorted by step; each logged at
    (step + 1) * dt_ns by robot `robot/<robot>`, at level INFO. events: columns as in
    TrialRecord.events.

    Each distinct text (kind, a, b) is formatted and serialized once (Log's level and message,
    fields 2 and 3) and each robot's name once (field 4): a log's fields after its timestamp
    are the two joined, as the protobuf library serializes them (in field order), and a few
    hundred texts are formatted where there were 1,300 distinct (text, robot) pairs."""
    step = np.asarray(events["step"], dtype=np.int64)
    order = np.argsort(step, kind="stable")
    step = step[order]
    kind, a, b, robot = (np.asarray(events[c])[order] for c in ("kind", "a", "b", "robot"))
    texts, text = _distinct(kind, a, b)
    said = [Log(level=_LOG_INFO, message=_event_text(
        EVENT_KINDS[k], i, j, behaviour_names, kind_names)).SerializeToString()
        for k, i, j in texts]
    pairs, which = _distinct(text, robot)
    names = {r: Log(name=f"robot/{r}").SerializeToString() for r in set(robot.tolist())}
    logs = [said[t] + names[r] for t, r in pairs]
    return step, protobuf.stamped((step + 1) * dt_ns, which, protobuf.strings(logs))


def objects_topic(kind: str) -> str:
    """The channel of the objects of a kind lying still (`/objects/<kind>`)."""
    return f"{OBJECTS_PREFIX}{kind}"


def robot_topic(i: int) -> str:
    """The channel of robot i's entity (`/scene/robot/<i>`)."""
    return f"{ROBOT_TOPIC_PREFIX}{i}"


def _robot_entity(i: int, stamp: dict[str, Any], team: int, robot_r: float, behaviour: str,
                  label: str, colour: dict[str, float]) -> dict[str, Any]:
    """Entity `robot/<i>` in its own frame `robot/<i>` (frame-locked: it follows the robot's
    `/tf` transform): a cylinder in its behaviour's `colour`, an arrow along the frame's x (the
    robot's heading) in its team's colour, the `label`; metadata: the `behaviour`'s name. The
    fields by which one robot's differs from another's of its team: `_show`."""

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


def _turret_entity(i: int, stamp: dict[str, Any], robot_r: float) -> dict[str, Any]:
    """Entity `turret/<i>` in frame `turret/<i>` (frame-locked, `/tf`): an arrow along the
    turret, where vision and the gripper look (thesis 6.6.1)."""
    return _entity(
        f"turret/{i}", stamp, frame=f"turret/{i}", locked=True,
        arrows=[{
            "pose": _pose_of(0.0, 0.0, round(ROBOT_HEIGHT + 0.02, 4)),
            "shaft_length": round(0.8 * robot_r, 4),
            "shaft_diameter": round(0.15 * robot_r, 4),
            "head_length": round(0.4 * robot_r, 4),
            "head_diameter": round(0.4 * robot_r, 4),
            "color": _colour(TURRET_ARROW),
        }],
    )


def _show(entity: SceneEntity, i: int, behaviour: str, label: str,
          rgb: Sequence[float]) -> None:
    """Make an entity of `_robot_entity` robot i's, showing `behaviour` (its metadata), `label`
    and its cylinder in colour rgb: the fields by which one robot's entity differs from
    another's of the same team."""
    entity.id = entity.frame_id = f"robot/{i}"
    entity.metadata[0].value = behaviour
    entity.texts[0].text = label
    colour = entity.cylinders[0].color
    colour.r, colour.g, colour.b, colour.a = _rgba(rgb)


# --- the MCAP file ----------------------------------------------------------------------------

_MAGIC = b"\x89MCAP0\r\n"
_CHUNK_HEAD = struct.Struct("<BQQQQI")
"""A Chunk record's opcode, length, message start and end time, uncompressed size and CRC; its
compression (a 4-byte-prefixed string) and its records (8-byte-prefixed) follow."""
_MESSAGE_INDEX = struct.Struct("<BQHI")
"""A MessageIndex record's opcode, length, channel and the byte length of its (time, offset)
pairs, which follow."""


def _record(record: McapRecord) -> bytes:
    """One record as the `mcap` library serialises it."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def _channel_groups(channel: np.ndarray) -> tuple[np.ndarray, ...]:
    """(order, present, first, count) of (K,) channel ids (0 to 65535, MCAP's uint16): the
    messages by channel, each channel's in message order (a stable radix sort); the channels
    present, ascending; each one's first message and its count of messages."""
    order = np.argsort(channel.astype(np.uint16), kind="stable")
    ordered = channel[order]
    begin = np.flatnonzero(np.diff(ordered, prepend=-1))
    return order, ordered[begin], order[begin], np.diff(begin, append=len(channel))


def _message_indexes(channel: np.ndarray, time: np.ndarray,
                     offset: np.ndarray) -> list[tuple[int, bytes]]:
    """A chunk's MessageIndex bodies: for each channel, in the order of its first message,
    (channel, its messages' (log time, offset) pairs as little-endian uint64s, in message
    order). channel, time, offset: (K,) the chunk's messages in order."""
    order, present, first, count = _channel_groups(channel)
    pairs = np.stack((time[order], offset[order]), -1).astype("<u8").tobytes()
    bounds = np.concatenate(([0], np.cumsum(count))) * 16
    return [(int(present[g]), pairs[bounds[g]:bounds[g + 1]])
            for g in np.argsort(first).tolist()]


class _McapFile:
    """A chunked, indexed MCAP file written to a binary stream in one pass.

    The layout is the one `mcap.writer.Writer` (chunked, every index, statistics, summary
    offsets, repeated schemas and channels) writes: magic, Header, the Metadata records, the
    chunks (the schema and channel records open the first), each followed by one MessageIndex
    record per channel it holds, DataEnd, then the summary (schemas, channels, Statistics,
    ChunkIndex, the empty attachment index group, MetadataIndex, SummaryOffset records), Footer
    (with the summary's CRC) and magic. The difference is in how messages enter: many at a time,
    their records written by a kernel into one buffer (`mcap_records`) of which each chunk takes
    slices, the chunk's message indexes built from numpy columns.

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
        self._next_sequence = np.zeros(1, dtype=np.int64)
        """Next sequence number of each channel, by id (from 1; entry 0 unused)."""
        self._counts: dict[int, int] = {}
        """Messages per channel, in the order of each channel's first message."""
        self._start_time = self._end_time = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._messages = 0
        # the open chunk: its records, their bytes, its messages
        self._parts: list[bytes | memoryview] = []
        self._size = 0
        self._held = 0
        self._chunk_start = self._chunk_end = 0
        self._index: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        """The open chunk's (channel, time, offset) columns of its messages, a part per call."""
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
        self._next_sequence = np.append(self._next_sequence, 0)
        self._hold(_record(channel))
        return channel.id

    def add_messages(self, channels: np.ndarray, times: np.ndarray, datas: list[bytes]) -> None:
        """Messages in the order given (each channel's sequence counts its messages from 0; log
        and publish time alike). channels, times: (K,) ints; datas: K messages."""
        self.add_parts([(np.asarray(channels), np.asarray(times), protobuf.Packed.of(datas))])

    def add_parts(self, parts: Sequence[tuple[np.ndarray, np.ndarray, protobuf.Packed]],
                  order: np.ndarray | None = None) -> None:
        """`add_messages` of messages given in parts, each (channel ids (k,), times (k,), its k
        messages packed), a channel's messages all in one part and in their order; written in
        the parts' order, or in `order` ((K,) a permutation of the parts' K messages laid end
        to end). Their records are written by one kernel call a part
        (`mcap_records.place_messages`) into one buffer, of which the open chunk takes
        slices."""
        channels = np.concatenate([np.asarray(c, dtype=np.int64) for c, _, _ in parts])
        times = np.concatenate([np.asarray(t, dtype=np.int64) for _, t, _ in parts])
        lengths = np.concatenate([np.diff(packed.bounds) for _, _, packed in parts])
        k, size = len(lengths), mcap_records.HEADER_BYTES
        if not k:
            return
        if order is not None:
            channels, times, lengths = channels[order], times[order], lengths[order]
        ends = np.cumsum(lengths + size)  # record order
        at = starts = ends - lengths - size
        if order is not None:  # back to the parts' order
            at = np.empty_like(starts)
            at[order] = starts
        buffer = np.empty(int(ends[-1]), dtype=np.uint8)
        first = 0
        for c, t, packed in parts:
            last = first + len(packed)
            mcap_records.place_messages(buffer, packed.data, packed.bounds, at[first:last], c, t,
                                        self._next_sequence)
            first = last
        _, present, first_at, count = _channel_groups(channels)
        for g in np.argsort(first_at).tolist():
            c = int(present[g])
            self._counts[c] = self._counts.get(c, 0) + int(count[g])
        low, high = int(times.min()), int(times.max())
        self._start_time = min(self._start_time, low) if self._messages else low
        self._end_time = max(self._end_time, high)
        self._messages += k
        records = memoryview(buffer)
        i = 0
        while i < k:
            # messages i..j-1 join the open chunk: it closes after the one that takes it past
            # chunk_size
            begin = int(ends[i - 1]) if i else 0
            base = self._size - begin
            j = min(k, i + 1 + int(np.searchsorted(ends[i:], self._chunk_size - base,
                                                   side="right")))
            self._parts.append(records[begin:int(ends[j - 1])])
            when = times[i:j]
            self._index.append((channels[i:j], when, base + ends[i:j] - lengths[i:j] - size))
            start, end = int(when.min()), int(when.max())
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
        whole = len(self._parts) == 1 and self._compress is not None and not self._chunk_crc
        data = self._parts[0] if whole else b"".join(self._parts)  # (compressed from the view)
        packed = self._compress(data) if self._compress is not None else data
        start = self._offset
        name = self._compression.encode()
        body = _CHUNK_HEAD.size - 9 + 4 + len(name) + 8 + len(packed)
        self._write(_CHUNK_HEAD.pack(Opcode.CHUNK, body, self._chunk_start, self._chunk_end,
                                     len(data), zlib.crc32(data) if self._chunk_crc else 0)
                    + struct.pack("<I", len(name)) + name + struct.pack("<Q", len(packed)))
        self._write(packed)  # (as `mcap.records.Chunk` lays it out, the records not copied)
        chunk_length = self._offset - start
        indexes, offsets, at = [], {}, self._offset
        for c, body in _message_indexes(*(np.concatenate(column)
                                          for column in zip(*self._index, strict=True))):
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
        self._parts, self._size, self._held, self._index = [], 0, 0, []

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
    mcap.add_metadata("behaviours", {str(i): name for i, name in enumerate(behaviour_names)})
    schemas = {name: mcap.register_schema(name, protobuf.SCHEMA_ENCODING,
                                          protobuf.schema_data(name))
               for name in ("foxglove.SceneUpdate", "foxglove.FrameTransforms",
                            "balch.RobotStates", "foxglove.Log")}
    scene = "foxglove.SceneUpdate"
    topics = {LAYOUT_TOPIC: scene} if messages.layout is not None else {}
    topics |= {TF_TOPIC: "foxglove.FrameTransforms"}
    topics |= {robot_topic(i): scene for i in range(messages.robot_count)}
    topics |= {TURRET_TOPIC: scene} if messages.turrets is not None else {}
    topics |= dict.fromkeys(messages.object_topics, scene)
    topics |= {SCENE_TOPIC: scene, ROBOTS_TOPIC: "balch.RobotStates", EVENTS_TOPIC: "foxglove.Log"}
    ids = {topic: mcap.register_channel(topic, protobuf.MESSAGE_ENCODING, schemas[name])
           for topic, name in topics.items()}
    """Channel ids in the order a step's messages are written."""
    counts = dict.fromkeys(topics, 0)
    if messages.layout is not None:  # first, at step 0's time
        mcap.add_messages(np.array([ids[LAYOUT_TOPIC]]), np.array([dt_ns]), [messages.layout])
        counts[LAYOUT_TOPIC] = 1
    if messages.turrets is not None:
        mcap.add_messages(np.array([ids[TURRET_TOPIC]]), np.array([dt_ns]), [messages.turrets])
        counts[TURRET_TOPIC] = 1
    for start in range(0, steps, BLOCK_STEPS):
        stop = min(start + BLOCK_STEPS, steps)
        block = messages.block(start, stop)
        first, last = np.searchsorted(event_steps, (start, stop))
        block[EVENTS_TOPIC] = (event_steps[first:last], event_logs.part(first, last))
        parts = [(np.full(len(at), ids[topic]), (at + 1) * dt_ns, packed)
                 for topic, (at, packed) in block.items()]
        for topic, (_, packed) in block.items():
            counts[topic] += len(packed)
        # by step, then channel (the order of `ids`), each channel's messages in their order
        step = np.concatenate([at for at, _ in block.values()]).astype(np.int64)
        channel = np.concatenate([c for c, _, _ in parts])
        mcap.add_parts(parts, np.argsort(step * (len(ids) + 1) + channel, kind="stable"))
    mcap.finish()
    return counts
