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
Step k is logged at (k + 1) * dt (`TrialTrace.dt`), in nanoseconds. Messages are written one at a
time in time order; the file never exists as a list of messages in memory.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from importlib import resources
from typing import IO, Any

import numpy as np
from mcap.writer import Writer

from pipeline.contract import EVENT_KINDS, Scene, TrialRecord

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


def _packaged_schema(name: str) -> bytes:
    """A Foxglove JSON schema shipped in `pipeline/store/foxglove_schemas/`."""
    return (resources.files("pipeline.store") / "foxglove_schemas" / f"{name}.json").read_bytes()


def _time(ns: int) -> dict[str, int]:
    """A Foxglove time {sec, nsec} from nanoseconds."""
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> dict[str, Any]:
    """A foxglove.Pose at (x, y, z) turned by yaw (radians) about z."""
    return {
        "position": {"x": round(x, 4), "y": round(y, 4), "z": round(z, 4)},
        "orientation": {
            "x": 0.0, "y": 0.0, "z": round(math.sin(yaw / 2), 6), "w": round(math.cos(yaw / 2), 6)
        },
    }


def _colour(rgb: Sequence[float], alpha: float = 1.0) -> dict[str, float]:
    """A foxglove.Color from (r, g, b) or (r, g, b, a) in [0, 1]; alpha used if rgb has none."""
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": rgb[3] if len(rgb) > 3 else alpha}


def _size(x: float, y: float, z: float) -> dict[str, float]:
    """A foxglove.Vector3 used as a primitive's size."""
    return {"x": round(x, 4), "y": round(y, 4), "z": round(z, 4)}


def _entity(entity_id: str, ns: int, metadata: dict[str, str] | None = None,
            **primitives: list[dict[str, Any]]) -> dict[str, Any]:
    """A foxglove.SceneEntity in frame `world` that lives until replaced (lifetime 0)."""
    entity: dict[str, Any] = {
        "timestamp": _time(ns),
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
    return [
        _entity("walls", ns, cubes=walls),
        _entity("obstacles", ns, **obstacles),
        _entity("zones", ns, **zones),
    ]


def _object_colour(kind: int, kind_names: Sequence[str]) -> tuple[float, ...]:
    """Colour of an object kind: by name where known, else by index."""
    name = kind_names[kind] if kind < len(kind_names) else ""
    return NAMED_COLOURS.get(name, BEHAVIOUR_COLOURS[kind % len(BEHAVIOUR_COLOURS)])


def _targets(ns: int, targets: np.ndarray, behaviour: np.ndarray,
             robot_r: float) -> dict[str, Any]:
    """Entity `targets`: a small flat marker at each robot's target point (movement's attachment
    site), in its robot's behaviour colour; robots without one (NaN) get none."""
    spheres = []
    for (x, y), b in zip(np.asarray(targets, float), behaviour, strict=True):
        if np.isfinite(x) and np.isfinite(y):
            rgb = BEHAVIOUR_COLOURS[int(b) % len(BEHAVIOUR_COLOURS)]
            spheres.append({"pose": _pose(float(x), float(y), 0.02),
                            "size": _size(0.4 * robot_r, 0.4 * robot_r, 0.04),
                            "color": _colour(rgb, alpha=0.8)})
    return _entity("targets", ns, spheres=spheres)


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


class _SphereCache:
    """JSON of each object's sphere, rebuilt only when the object moves (most lie still).

    radius: object radius (m); colours: (r, g, b) per object.
    """

    def __init__(self, radius: float, colours: Sequence[Sequence[float]]) -> None:
        self._radius = radius
        self._colours = [json.dumps(_colour(c), separators=(",", ":")) for c in colours]
        self._size = json.dumps(_size(2 * radius, 2 * radius, 2 * radius), separators=(",", ":"))
        self._at: dict[int, tuple[float, float]] = {}
        self._json: dict[int, str] = {}

    def get(self, j: int, xy: np.ndarray) -> str:
        """The sphere of object j at position xy (2,)."""
        at = (float(xy[0]), float(xy[1]))
        if self._at.get(j) != at:
            pose = json.dumps(_pose(at[0], at[1], self._radius), separators=(",", ":"))
            self._json[j] = f'{{"pose":{pose},"size":{self._size},"color":{self._colours[j]}}}'
            self._at[j] = at
        return self._json[j]


def _with_primitives(entity: dict[str, Any], kind: str, items_json: str) -> str:
    """The entity as JSON with its `kind` list replaced by pre-rendered JSON items."""
    text = json.dumps(entity, separators=(",", ":"))
    return text.replace(f'"{kind}":[]', f'"{kind}":[{items_json}]', 1)


def _events_by_step(events: dict[str, np.ndarray]) -> Iterator[tuple[int, int, str, int, int]]:
    """(step, robot, kind name, a, b) of every event, stably sorted by step."""
    step = np.asarray(events["step"])
    for i in np.argsort(step, kind="stable"):
        yield (int(step[i]), int(events["robot"][i]), EVENT_KINDS[int(events["kind"][i])],
               int(events["a"][i]), int(events["b"][i]))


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
    steps, robots = trace.behaviour.shape
    dt_ns = round(trace.dt * 1e9)
    kind_names = list(scene.object_kind_names) if scene is not None else []
    robot_r = scene.robot_radius if scene is not None else FALLBACK_ROBOT_RADIUS
    object_r = scene.object_radius if scene is not None else FALLBACK_OBJECT_RADIUS
    object_kind = np.asarray(trace.object_kind, dtype=int)
    kinds_present = sorted(set(object_kind.tolist()))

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

    def emit(topic: str, ns: int, message: dict[str, Any] | str) -> None:
        data = message if isinstance(message, str) else json.dumps(message, separators=(",", ":"))
        writer.add_message(ids[topic], ns, data.encode(), ns, sequence=counts[topic])
        counts[topic] += 1

    static = (
        ",".join(json.dumps(e, separators=(",", ":")) for e in static_entities(scene, dt_ns))
        if scene is not None
        else ""
    )
    teams = list(scene.robot_teams) if scene is not None else []
    names = list(scene.team_names) if scene is not None else []
    prefix = {team: (f"{names[team]} " if team < len(names) and len(set(teams)) > 1 else "")
              for team in set(teams) | {0}}
    spheres_json = _SphereCache(object_r, [_object_colour(int(c), kind_names) for c in object_kind])
    events = _events_by_step(record.events)
    pending = next(events, None)
    for k in range(steps):
        ns = (k + 1) * dt_ns
        dynamic = []
        states = []
        for i in range(robots):
            team = teams[i] if i < len(teams) else 0
            x, y = (float(v) for v in trace.robot_xy[k, i])
            yaw = float(trace.robot_heading[k, i])
            behaviour = int(trace.behaviour[k, i])
            name = _behaviour_name(behaviour, behaviour_names)
            rgb = BEHAVIOUR_COLOURS[behaviour % len(BEHAVIOUR_COLOURS)]
            state, reward = int(trace.state[k, i]), float(trace.reward[k, i])
            dynamic.append(_entity(
                f"robot/{i}", ns,
                metadata={"behaviour": name, "state": str(state), "reward": repr(reward)},
                cylinders=[{
                    "pose": _pose(x, y, ROBOT_HEIGHT / 2, yaw),
                    "size": _size(2 * robot_r, 2 * robot_r, ROBOT_HEIGHT),
                    "bottom_scale": 1.0, "top_scale": 1.0, "color": _colour(rgb),
                }],
                arrows=[{
                    "pose": _pose(x, y, ROBOT_HEIGHT + 0.01, yaw),
                    "shaft_length": round(1.2 * robot_r, 4),
                    "shaft_diameter": round(0.2 * robot_r, 4),
                    "head_length": round(0.5 * robot_r, 4),
                    "head_diameter": round(0.5 * robot_r, 4),
                    "color": _colour(TEAM_ARROWS[team % len(TEAM_ARROWS)]),
                }],
                texts=[{
                    "pose": _pose(x, y, ROBOT_HEIGHT + 2 * robot_r),
                    "billboard": True, "font_size": 12.0, "scale_invariant": True,
                    "color": _colour((0.0, 0.0, 0.0)), "text": f"{prefix[team]}{i}: {name}",
                }],
            ))
            states.append({"robot": i, "x": x, "y": y, "heading": yaw, "behaviour": behaviour,
                           "behaviour_name": name, "state": state, "reward": reward})
        active = np.asarray(trace.object_active[k], dtype=bool)
        for kind in kinds_present:
            label = kind_names[kind] if kind < len(kind_names) else str(kind)
            in_play = np.flatnonzero(active & (object_kind == kind))
            spheres = ",".join(spheres_json.get(j, trace.object_xy[k, j]) for j in in_play)
            dynamic.append(_with_primitives(_entity(f"objects/{label}", ns), "spheres", spheres))
        if trace.robot_target is not None:
            dynamic.append(_targets(ns, trace.robot_target[k], trace.behaviour[k], robot_r))
        entities = ",".join([static] * bool(static) + [
            e if isinstance(e, str) else json.dumps(e, separators=(",", ":")) for e in dynamic
        ])
        emit("/scene", ns, f'{{"deletions":[],"entities":[{entities}]}}')
        emit("/robots", ns, {"timestamp": _time(ns), "step": k, "robots": states})
        while pending is not None and pending[0] <= k:
            step, robot, kind_name, a, b = pending
            event_ns = (step + 1) * dt_ns
            emit("/events", event_ns, {
                "timestamp": _time(event_ns), "level": _LOG_INFO,
                "message": _event_text(kind_name, a, b, behaviour_names, kind_names),
                "name": f"robot/{robot}", "file": "", "line": 0,
            })
            pending = next(events, None)
    if pending is not None:
        raise ValueError(f"event at step {pending[0]} beyond the trace's {steps} steps")
    writer.finish()
    return counts
