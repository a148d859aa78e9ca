"""`pipeline replay`: a traced trial drawn from its MCAP replay, for those without Foxglove.

In: one `mcap/<run>/trial-<k>.mcap` of a study folder (written by `pipeline.store.mcap_writer`,
found through the segment records that vouch for it, `pipeline.store.integrity`). Out: a GIF or
MP4 (a matplotlib animation; MP4 through ffmpeg) or a PNG strip of key frames, seen from above:
the arena walls, obstacles and goal posts (dark grey), zones, bins and goals (translucent),
objects in play (attractors, the ball), each robot a disc of its radius coloured by its active
behaviour with a heading line in its team's colour (white for the first team, black for the
second, as in Foxglove), and movement's attachment sites as small markers.

Everything is read from the scene channels (`foxglove.SceneUpdate`: `/layout`, what never
moves, once; `/scene/robot/<i>` and `/objects/<kind>` (before 2026-12-14 one `/objects`),
written where they change; `/scene`, one complete picture a step of what else moves) and
`/tf` (the robots' frames, a message a step), each decoded by its channel's encoding (JSON, or
protobuf from the file's own schemas: `pipeline.store.protobuf_messages.message_decoder`,
`as_dict`), as Foxglove shows them at each step
(`read_replay`), so the drawing is the Foxglove scene flattened onto the floor: a cube becomes
a rectangle, a cylinder or sphere a disc, an arrow a line along its heading; labels become the
legend. Long trials are subsampled: an animation draws every `every`-th step (by default as
many as keep it within `MAX_FRAMES` frames), always ending on the last step; a strip draws
`frames` steps evenly spaced from the first to the last.
"""

from __future__ import annotations

import difflib
import math
import os
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from pipeline.store import integrity
from pipeline.store.protobuf_messages import as_dict, message_decoder

SUFFIXES = (".gif", ".mp4", ".png")
"""Output kinds, chosen by the output file's suffix: animations, or a strip of key frames."""

MAX_FRAMES = 200
"""Frames an animation draws at most unless `every` is given (3000 steps: every 15th)."""

DEFAULT_FPS = 10.0
"""Animation frames per second."""

KEY_FRAMES = 6
"""Panels of a PNG strip."""

STRIP_INCHES = 13.0
"""Width of a PNG strip: as many panels per row as fit (at most 3)."""

PANEL_INCHES = 4.0
"""Width of a square arena's panel (inches); wider arenas get wider, lower panels (up to
MAX_PANEL_INCHES), so that each frame shows about the same area."""

MAX_PANEL_INCHES = 8.0

MIN_ROBOT = 0.015
"""Smallest drawn robot diameter, as a fraction of the view's width: in a larger field
(movement's 80 m) robots, objects and markers are drawn magnified alike, and the title says by
how much."""

DPI = 100
"""Pixels per inch of the output."""

BACKGROUND = "0.85"
"""Colour around and under the arena (light grey: white and black heading lines both show)."""

SCENE_TOPIC = "/scene"
"""What moves besides the robots, one complete message a step (before `/tf` existed: all)."""

TF_TOPIC = "/tf"
"""The robots' frames, one message a step (`mcap_writer.TF_TOPIC`)."""

ROBOTS_TOPIC = "/robots"
"""One message a step: the clock of the steps."""

EVENTS_TOPIC = "/events"

LAYOUT_TOPIC = "/layout"
"""What never moves, one message a trial (`mcap_writer.LAYOUT_TOPIC`)."""

STATIC_IDS = ("walls", "obstacles", "zones")
"""Scene entities that never change within a trial (`mcap_writer.static_entities`): on
`/layout`, or in every `/scene` message of a file written before `/layout` existed."""


ROBOT_PALETTE = (
    (0.00, 0.62, 0.55),
    (0.58, 0.40, 0.80),
    (0.40, 0.50, 0.80),
    (0.95, 0.55, 0.80),
    (0.60, 0.40, 0.05),
    (0.55, 0.55, 0.00),
    (0.35, 0.85, 0.95),
    (0.00, 0.25, 0.55),
    (0.80, 0.70, 0.95),
    (0.55, 0.00, 0.45),
)
"""A robot's colour by its behaviour's index (the trial's `behaviours` metadata; cycled): none
near an object's colour (red and blue attractors, the ball), a bin's or the field's (walls,
obstacles, movement's start and finish lines), so that a robot never looks like what it goes
for or what it avoids (the MCAP's own colours, which Foxglove shows, are left as written)."""

TEAM_FILLS = ((0.35, 0.65, 1.00), (1.00, 0.45, 0.35))
"""A robot's fill by its team where a world holds two (soccer: west, east); its behaviour's
colour is then its rim."""

BALL_COLOUR = (1.0, 0.9, 0.0, 1.0)
"""The ball's colour: yellow, which no robot fill or rim uses."""

RIM_WIDTH = 2.5
"""Line width (points) of a robot's rim in its behaviour's colour (where teams fill it)."""

BALL_SCALE = 2.0
"""How much larger than its size the ball is drawn, so that it shows beside the robots."""

BALL_LIFT = 1.0
"""Metres the ball is lifted in the drawing order: drawn over the robots crowding it."""

ZONE_ALPHA = 0.5
"""Zones are the translucent static shapes (`mcap_writer` draws them at alpha 0.3; walls and
obstacles are opaque)."""


class ReplayError(ValueError):
    """A replay that cannot be drawn as asked (unknown run, untraced trial, bad output): exit 2,
    nothing written."""


@dataclass(frozen=True)
class Patch:
    """A filled shape on the floor: a rectangle ("rect") or an ellipse ("disc") centred at (x, y),
    width x height metres, turned `angle` degrees; rgba in [0, 1]; z orders the drawing."""

    kind: str
    x: float
    y: float
    width: float
    height: float
    angle: float
    rgba: tuple[float, float, float, float]
    z: float
    edge: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class Segment:
    """A line from (x0, y0) to (x1, y1): a heading arrow seen from above."""

    x0: float
    y0: float
    x1: float
    y1: float
    rgba: tuple[float, float, float, float]


@dataclass
class Frame:
    """One step's scene: `patches` and `segments` per entity id (`robot/3`, `objects/red`...)."""

    step: int
    time_s: float
    patches: dict[str, list[Patch]]
    segments: dict[str, list[Segment]]
    robots: dict[str, tuple[str, str]] = field(default_factory=dict)
    """Robot entity id -> (behaviour, team label) at this step."""
    score: tuple[int, int] | None = None
    """Soccer: goals of the first team (the experimental one) and of the second so far."""


@dataclass
class Replay:
    """A trial read back from its MCAP file: `steps` in all, `frames` the drawn ones.

    static: the walls, obstacles and zones (drawn once); behaviours: behaviour name -> robot
    colour (`ROBOT_PALETTE`), in order of first appearance; teams: team label -> robot fill
    (`TEAM_FILLS`), only where the world holds more than one team (soccer); zones: legend label
    -> colour of the foraging zones (home zone, bins); objects: kind -> colour.
    """

    path: Path
    metadata: dict[str, str]
    steps: int
    static: list[Patch]
    frames: list[Frame]
    behaviours: dict[str, tuple[float, ...]] = field(default_factory=dict)
    teams: dict[str, tuple[float, ...]] = field(default_factory=dict)
    zones: dict[str, tuple[float, ...]] = field(default_factory=dict)
    objects: dict[str, tuple[float, ...]] = field(default_factory=dict)

    @property
    def title(self) -> str:
        """The run and trial, e.g. `foraging.hand-coded.homogeneous.n2.w0, trial 0`, and the
        magnification of what moves where it is not 1."""
        title = (f"{self.metadata.get('run_id', self.path.parent.name)}, trial "
                 f"{self.metadata.get('trial', '?')}")
        scale = self.magnification
        return title + (f" (robots and objects drawn {scale:.1f}x)" if scale > 1 else "")

    @property
    def magnification(self) -> float:
        """How much the drawing enlarges robots, objects and markers: enough that a robot is
        MIN_ROBOT of the view wide, never less than 1."""
        robots = [p.width for f in self.frames for key, ps in f.patches.items()
                  if key.startswith("robot/") for p in ps]
        x0, x1, _, _ = _extent(self)
        return max(1.0, MIN_ROBOT * (x1 - x0) / max(robots)) if robots else 1.0


@dataclass(frozen=True)
class Rendered:
    """What `render_trial` wrote: the output file, the MCAP it drew, its trial, the steps drawn
    out of the trial's, and the seconds it took."""

    out: Path
    mcap: Path
    trial: int
    drawn: list[int]
    steps: int
    seconds: float


# --- which file -------------------------------------------------------------------------------


def traced_trials(found: integrity.Inspection, run: str) -> dict[int, str]:
    """Trial index -> MCAP path (relative to the store) of every traced trial of `run` that a done
    segment recorded, by trial."""
    prefix = f"mcap/{run}/trial-"
    out = {}
    for entry in found.recorded_files("mcap"):
        rest = entry["path"].removeprefix(prefix)
        if rest != entry["path"] and rest.endswith(".mcap") and rest[:-5].isdigit():
            out[int(rest[:-5])] = entry["path"]
    return dict(sorted(out.items()))


def replayed_runs(found: integrity.Inspection) -> list[str]:
    """The runs with at least one recorded MCAP replay, sorted."""
    return sorted({entry["path"].split("/")[1] for entry in found.recorded_files("mcap")})


def _listing(names: Sequence[str], limit: int = integrity.LISTED) -> str:
    """`a, b, c` or `a, b, ... (N more)`."""
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(names) - limit} more)" if len(names) > limit else "")


def locate(found: integrity.Inspection, run: str, trial: int | None) -> tuple[int, str]:
    """(trial, relative MCAP path) of `trial` of `run`, or of its first traced trial when `trial`
    is None. ReplayError naming the runs with replays, or the run's traced trials, otherwise."""
    traced = traced_trials(found, run)
    if not traced:
        runs = replayed_runs(found)
        if not runs:
            raise ReplayError("this study has no traced trials yet (trace policy `none`, or no "
                              "segment done). Fix: run it with --trace first-last (or all).")
        close = difflib.get_close_matches(run, runs, n=3, cutoff=0.6)
        hint = f" Did you mean {' or '.join(close)}?" if close else ""
        raise ReplayError(f"run {run!r} has no traced trials in this study.{hint} Runs with "
                          f"replays: {_listing(runs)}.")
    if trial is None:
        trial = next(iter(traced))
    if trial not in traced:
        numbers = [str(k) for k in traced]
        raise ReplayError(f"trial {trial} of {run} was not traced; its traced trials: "
                          f"{_listing(numbers)}. Fix: --trial {numbers[0]} (or run the study "
                          "with a wider --trace, e.g. every:K or all).")
    return trial, traced[trial]


def check_output(out: Path, root: Path) -> None:
    """ReplayError unless `out` names a kind this module writes (and MP4 can be: ffmpeg) outside
    the study folder `root` (where `pipeline.store.integrity` would count it as damage: a file
    no record names, which `pipeline query` refuses and `pipeline run` removes)."""
    if out.resolve().is_relative_to(root.resolve()):
        raise ReplayError(f"--out {out}: inside the study folder, where a file no record names "
                          "counts as damage (`pipeline query` would refuse the folder). Fix: "
                          "write it elsewhere, e.g. the default replays/RUN/trial-K.gif.")
    if out.suffix.lower() not in SUFFIXES:
        raise ReplayError(f"--out {out}: unknown kind {out.suffix or '(no suffix)'!r}. Fix: end "
                          f"it with one of {', '.join(SUFFIXES)}.")
    if out.suffix.lower() == ".mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise ReplayError(f"--out {out}: an MP4 needs ffmpeg, which is not installed (not "
                              "on PATH). Fix: install it (e.g. `apt-get install ffmpeg`, `brew "
                              f"install ffmpeg`) or write a GIF: --out {out.with_suffix('.gif')}")


def default_output(run: str, trial: int) -> Path:
    """Where a replay goes without --out: `replays/<run>/trial-<k>.gif` under the current
    folder, not inside the study folder (its integrity check counts every file no record names
    as damage, and `pipeline run` would remove it)."""
    return Path("replays") / run / f"trial-{trial}.gif"


def steps_to_draw(total: int, kind: str, every: int | None = None,
                  frames: int = KEY_FRAMES) -> list[int]:
    """The steps a drawing shows. kind ".png": `frames` steps evenly spaced from the first to the
    last; else every `every`-th step (default: the fewest that stay within MAX_FRAMES), plus the
    last step."""
    if total < 1:
        return []
    if kind == ".png":
        n = max(1, min(frames, total))
        return sorted({round(i * (total - 1) / max(n - 1, 1)) for i in range(n)})
    every = every or max(1, math.ceil((total - 1) / (MAX_FRAMES - 1)))
    chosen = list(range(0, total, every))
    return chosen if chosen[-1] == total - 1 else [*chosen, total - 1]


# --- reading ----------------------------------------------------------------------------------


def _yaw(pose: dict[str, Any]) -> float:
    """Rotation (radians) about z of a foxglove.Pose."""
    q = pose["orientation"]
    return 2.0 * math.atan2(q["z"], q["w"])


def _rgba(colour: dict[str, float]) -> tuple[float, float, float, float]:
    return (colour["r"], colour["g"], colour["b"], colour["a"])


def _patch(kind: str, primitive: dict[str, Any]) -> Patch:
    """A cube ("rect") or cylinder or sphere ("disc") primitive flattened onto the floor."""
    pose, size = primitive["pose"], primitive["size"]
    at = pose["position"]
    return Patch(kind, at["x"], at["y"], size["x"], size["y"], math.degrees(_yaw(pose)),
                 _rgba(primitive["color"]), at["z"])


def _segment(arrow: dict[str, Any]) -> Segment:
    """An arrow primitive as the line it covers, seen from above."""
    at, yaw = arrow["pose"]["position"], _yaw(arrow["pose"])
    length = arrow["shaft_length"] + arrow["head_length"]
    return Segment(at["x"], at["y"], at["x"] + length * math.cos(yaw),
                   at["y"] + length * math.sin(yaw), _rgba(arrow["color"]))


def entity_shapes(entity: dict[str, Any]) -> tuple[list[Patch], list[Segment]]:
    """A foxglove.SceneEntity's cubes, cylinders and spheres as patches, its arrows as segments
    (its texts are left to the legend)."""
    patches = [_patch("rect", c) for c in entity["cubes"]]
    patches += [_patch("disc", c) for key in ("cylinders", "spheres") for c in entity[key]]
    return patches, [_segment(a) for a in entity["arrows"]]


def _step_count(reader: Any) -> int | None:
    """Messages on `/robots` per the file's summary (one per step), None without a summary."""
    summary = reader.get_summary()
    if summary is None or summary.statistics is None:
        return None
    ids = [c.id for c in summary.channels.values() if c.topic == ROBOTS_TOPIC]
    return sum(summary.statistics.channel_message_counts.get(i, 0) for i in ids)


def _step_clock(path: Path, metadata: dict[str, str]) -> tuple[int, int]:
    """(steps, step length ns) of the trial: step k is logged at (k + 1) * dt (the `dt` of the
    file's `trial` metadata, else the first `/robots` message's time)."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        total = _step_count(reader)
        dt_ns = round(float(metadata["dt"]) * 1e9) if "dt" in metadata else None
        if total is None or dt_ns is None:
            times = [m.log_time for _, _, m in reader.iter_messages(topics=[ROBOTS_TOPIC],
                                                                    log_time_order=False)]
            total, dt_ns = len(times), dt_ns or (times[0] if times else 1)
    return total, dt_ns


def _posed(patches: list[Patch], segments: list[Segment],
           pose: tuple[float, float, float]) -> tuple[list[Patch], list[Segment]]:
    """Shapes given in a frame placed at pose (x, y, yaw radians) in `world`, in `world`."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)

    def at(px: float, py: float) -> tuple[float, float]:
        return x + c * px - s * py, y + s * px + c * py

    turn = math.degrees(yaw)
    moved = [replace(p, x=px, y=py, angle=p.angle + turn)
             for p in patches for px, py in [at(p.x, p.y)]]
    lines = [Segment(*at(g.x0, g.y0), *at(g.x1, g.y1), g.rgba) for g in segments]
    return moved, lines


def _frame_poses(message: dict[str, Any]) -> dict[str, tuple[float, float, float]]:
    """Child frame -> (x, y, yaw) of a `/tf` message (foxglove.FrameTransforms, decoded)."""
    out = {}
    for t in message["transforms"]:
        q = t["rotation"]
        out[t["child_frame_id"]] = (t["translation"]["x"], t["translation"]["y"],
                                    2.0 * math.atan2(q["z"], q["w"]))
    return out


def _legend_entries(replay: Replay, frame: Frame, entity: dict[str, Any]) -> None:
    """Note a robot entity's behaviour and, from its label `<team> <i>: <behaviour>`, its team
    (in the frame and, in order of first appearance, the replay)."""
    if not entity["id"].startswith("robot/") or not entity["cylinders"]:
        return
    behaviour = {m["key"]: m["value"] for m in entity["metadata"]}.get("behaviour", "?")
    team = ""
    if entity["texts"]:
        label = entity["texts"][0]["text"].split(":", 1)[0].rsplit(" ", 1)
        team = label[0] if len(label) == 2 else ""
    frame.robots[entity["id"]] = (behaviour, team)
    replay.behaviours.setdefault(behaviour, ())
    replay.teams.setdefault(team, ())


def _palette_index(names: dict[str, str]) -> dict[str, int]:
    """Behaviour name -> its index in the trial's `behaviours` metadata record."""
    return {name: int(k) for k, name in names.items() if k.isdigit()}


def _recolour(replay: Replay, names: dict[str, str]) -> None:
    """Colour the robots as this module draws them: by behaviour (`ROBOT_PALETTE`, by the
    behaviour's index in the metadata `names`, else its order of appearance), or in a world of
    two teams by team (`TEAM_FILLS`) with the behaviour's colour as the rim; the ball larger,
    in `BALL_COLOUR` and over the robots; movement's target markers in their robot's colour."""
    index = _palette_index(names)
    order = list(replay.behaviours)
    colour = {b: (*ROBOT_PALETTE[index.get(b, order.index(b)) % len(ROBOT_PALETTE)], 1.0)
              for b in order}
    replay.behaviours = colour
    teams = [t for t in replay.teams if t]
    replay.teams = ({t: (*TEAM_FILLS[k % len(TEAM_FILLS)], 1.0) for k, t in enumerate(teams)}
                    if len(teams) >= 2 else {})
    written = _written_colours(replay, names)
    for frame in replay.frames:
        for key, (behaviour, team) in frame.robots.items():
            fill, rim = colour[behaviour], None
            if team in replay.teams:
                fill, rim = replay.teams[team], colour[behaviour]
            frame.patches[key] = [replace(p, rgba=fill, edge=rim) if p.kind == "disc" else p
                                  for p in frame.patches[key]]
        for key, patches in frame.patches.items():
            if key == "objects/ball":
                frame.patches[key] = [replace(p, rgba=BALL_COLOUR, width=p.width * BALL_SCALE,
                                              height=p.height * BALL_SCALE, z=p.z + BALL_LIFT)
                                      for p in patches]
            elif not key.startswith(("robot/", "objects/")):
                frame.patches[key] = [replace(p, rgba=(*written[p.rgba[:3]][:3], p.rgba[3]))
                                      if p.rgba[:3] in written else p for p in patches]
    replay.objects = {key.removeprefix("objects/"): ps[0].rgba for f in replay.frames
                      for key, ps in f.patches.items() if key.startswith("objects/") and ps}
    replay.zones = _zone_labels(replay)


def _written_colours(replay: Replay, names: dict[str, str]) -> dict[tuple, tuple]:
    """The writer's colour of each behaviour (`mcap_writer.BEHAVIOUR_COLOURS`, by index) ->
    this module's (for the markers drawn in a robot's behaviour colour)."""
    from pipeline.store.mcap_writer import BEHAVIOUR_COLOURS

    out = {}
    for name, k in _palette_index(names).items():
        if name in replay.behaviours:
            out[tuple(BEHAVIOUR_COLOURS[k % len(BEHAVIOUR_COLOURS)])] = replay.behaviours[name]
    return out


def _zone_labels(replay: Replay) -> dict[str, tuple[float, ...]]:
    """Foraging's zones for the legend: the disc the "home zone", each square the bin of the
    object kind nearest its colour (`red bin`, `blue bin`)."""
    if not replay.metadata.get("run_id", "").startswith("foraging.") or not replay.objects:
        return {}
    out = {}
    for p in replay.static:
        if p.rgba[3] > ZONE_ALPHA:
            continue
        if p.kind == "disc":
            out["home zone"] = p.rgba
        else:
            kind = min(replay.objects, key=lambda k: sum(
                (a - b) ** 2 for a, b in zip(replay.objects[k][:3], p.rgba[:3], strict=True)))
            out[f"{kind} bin"] = p.rgba
    return dict(sorted(out.items()))


def _goal(text: str) -> int:
    """+1 / -1 for an event text `goal a=<+1|-1> ...` or `own_goal a=...` (scored / conceded
    by the experimental team, `pipeline.contract.EVENT_KINDS`), else 0."""
    kind, _, rest = text.partition(" a=")
    if kind not in ("goal", "own_goal"):
        return 0
    try:
        value = int(rest.split(" ", 1)[0])
    except ValueError:
        return 0
    return (value > 0) - (value < 0)


class _Entity:
    """A SceneEntity as a message left it: the JSON data, or the protobuf message, turned into
    the same data the first time it is drawn (most robot entities and objects are replaced
    before they are: a 3000-step trial writes thousands, a GIF draws 200 steps)."""

    def __init__(self, entity: Any) -> None:
        self._entity, self._data = entity, None

    def data(self) -> dict[str, Any]:
        if self._data is None:
            self._data = as_dict(self._entity)
        return self._data


class _Update:
    """A foxglove.SceneUpdate message, JSON (a dict) or protobuf."""

    def __init__(self, update: Any) -> None:
        self._update = update

    def deletions(self) -> list[tuple[int, str]]:
        """(type, id) of each deletion."""
        if isinstance(self._update, dict):
            return [(d.get("type"), d.get("id")) for d in self._update.get("deletions", [])]
        return [(d.type, d.id) for d in self._update.deletions]

    def entities(self) -> list[tuple[str, _Entity]]:
        """(id, entity) of each entity."""
        if isinstance(self._update, dict):
            return [(e["id"], _Entity(e)) for e in self._update["entities"]]
        return [(e.id, _Entity(e)) for e in self._update.entities]


def read_replay(path: Path, kind: str = ".gif", every: int | None = None,
                frames: int = KEY_FRAMES) -> Replay:
    """The trial in MCAP file `path`, with the frames `steps_to_draw(kind, every, frames)` picks.

    The scene at a step is what Foxglove shows there: each SceneUpdate channel's entities as its
    messages up to that step left them (`/layout`, `/objects/<kind>`, `/scene/robot/<i>`:
    written where they change), `/scene` and `/tf` as of that step (one complete message a
    step, decoded only at the steps drawn), entities in a robot's frame placed by its `/tf`
    transform. A file written before `/tf` existed has everything on `/scene`, in frame
    `world`.
    """
    with open(path, "rb") as stream:
        records = {m.name: dict(m.metadata) for m in make_reader(stream).iter_metadata()}
    metadata, names = records.get("trial", {}), records.get("behaviours", {})
    total, dt_ns = _step_clock(path, dict(metadata))
    wanted = set(steps_to_draw(total, kind, every, frames))
    replay = Replay(path, dict(metadata), total, [], [])
    kept: dict[str, dict[str, _Entity]] = {}  # topic -> entity id -> entity
    now: dict[str, Any] = {"poses": {}, "scene": []}  # as of the step being read

    def draw(step: int) -> None:
        frame = Frame(step, (step + 1) * dt_ns / 1e9, {}, {})
        entities = [e.data() for topic in kept.values() for e in topic.values()] + now["scene"]
        for entity in entities:
            patches, segments = entity_shapes(entity)
            if entity["frame_id"] in now["poses"]:
                patches, segments = _posed(patches, segments, now["poses"][entity["frame_id"]])
            frame.patches.setdefault(entity["id"], []).extend(patches)
            frame.segments.setdefault(entity["id"], []).extend(segments)
            _legend_entries(replay, frame, entity)
        frame.score = tuple(score) if any(score) or soccer else None
        replay.frames.append(frame)

    soccer = replay.metadata.get("run_id", "").startswith("soccer.")
    score = [0, 0]

    step = -1
    decoders: dict[int, Any] = {}  # channel id -> its messages' decoder (JSON or protobuf)

    def read(schema: Any, channel: Any, data: bytes) -> Any:
        """The message decoded: a dict (JSON), or a protobuf message."""
        if channel.id not in decoders:
            decoders[channel.id] = message_decoder(schema, channel.message_encoding)
        return decoders[channel.id](data)

    def decoded(schema: Any, channel: Any, data: bytes) -> dict[str, Any]:
        """The message's content as JSON-like data."""
        return as_dict(read(schema, channel, data))

    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            at = round(message.log_time / dt_ns) - 1
            if at != step:
                if step in wanted:
                    draw(step)
                step = at
            topic = channel.topic
            if topic == EVENTS_TOPIC:
                if soccer:
                    goal = _goal(decoded(schema, channel, message.data).get("message", ""))
                    score[0 if goal > 0 else 1] += goal != 0
                continue
            if topic == ROBOTS_TOPIC:
                continue
            if topic == TF_TOPIC:
                if at in wanted:
                    now["poses"] = _frame_poses(decoded(schema, channel, message.data))
            elif topic == SCENE_TOPIC:
                if at in wanted:
                    now["scene"] = decoded(schema, channel, message.data)["entities"]
                    for entity in now["scene"]:  # a file written before `/layout`
                        if entity["id"] in STATIC_IDS and not replay.frames:
                            replay.static += entity_shapes(entity)[0]
                    now["scene"] = [e for e in now["scene"] if e["id"] not in STATIC_IDS]
            elif topic == LAYOUT_TOPIC:
                replay.static += [p for entity in decoded(schema, channel, message.data)["entities"]
                                  for p in entity_shapes(entity)[0]]
            else:  # entities that live until replaced (turned into data only where drawn)
                update = _Update(read(schema, channel, message.data))
                mine = kept.setdefault(topic, {})
                for kind, gone in update.deletions():
                    if kind == 1:  # foxglove.SceneEntityDeletion ALL
                        mine.clear()
                    mine.pop(gone, None)
                mine.update(update.entities())
    if step in wanted:
        draw(step)
    _recolour(replay, names)
    return replay


# --- drawing ----------------------------------------------------------------------------------


def _extent(replay: Replay) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) to show: the static layout's bounds (the walls), else every drawn
    shape's, with a small margin."""
    shapes = replay.static or [p for f in replay.frames for ps in f.patches.values() for p in ps]
    if not shapes:
        return (-1.0, 1.0, -1.0, 1.0)
    x0 = min(p.x - p.width / 2 for p in shapes)
    x1 = max(p.x + p.width / 2 for p in shapes)
    y0 = min(p.y - p.height / 2 for p in shapes)
    y1 = max(p.y + p.height / 2 for p in shapes)
    margin = 0.02 * max(x1 - x0, y1 - y0, 1e-6)
    return (x0 - margin, x1 + margin, y0 - margin, y1 + margin)


def _edge(rgba: Sequence[float]) -> tuple[float, float, float, float]:
    """The thin dark outline of a disc, as opaque as the disc."""
    return (0.1, 0.1, 0.1, rgba[3])


def _patches(patches: Iterable[Patch], zorder: float) -> Any:
    """A matplotlib PatchCollection of the patches (rectangles and discs), lowest z first: for
    the static layout, drawn once."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Ellipse, Rectangle

    drawn = []
    for p in sorted(patches, key=lambda p: p.z):
        if p.kind == "rect":
            drawn.append(Rectangle((p.x - p.width / 2, p.y - p.height / 2), p.width, p.height,
                                   angle=p.angle, rotation_point="center", facecolor=p.rgba,
                                   edgecolor=p.rgba, linewidth=0.6))
        else:
            drawn.append(Ellipse((p.x, p.y), p.width, p.height, angle=p.angle, facecolor=p.rgba,
                                 edgecolor=_edge(p.rgba), linewidth=0.4))
    return PatchCollection(drawn, match_original=True, zorder=zorder)


def _discs(ax: Any, discs: list[Patch], animated: bool) -> Any:
    """One EllipseCollection of the discs (robots, objects, markers) in data units, lowest z
    first: `get_offsets()` their centres, `get_widths()` their diameters."""
    from matplotlib.collections import EllipseCollection

    discs = sorted(discs, key=lambda p: p.z)
    return ax.add_collection(EllipseCollection(
        [p.width for p in discs], [p.height for p in discs], [p.angle for p in discs],
        units="xy", offsets=[(p.x, p.y) for p in discs] or None,
        offset_transform=ax.transData, facecolors=[p.rgba for p in discs],
        edgecolors=[p.edge or _edge(p.rgba) for p in discs],
        linewidths=[RIM_WIDTH if p.edge else 0.4 for p in discs], zorder=2,
        animated=animated))


def _lines(ax: Any, segments: list[Segment], animated: bool) -> Any:
    """One LineCollection of the heading segments, over the discs."""
    from matplotlib.collections import LineCollection

    return ax.add_collection(LineCollection(
        [((s.x0, s.y0), (s.x1, s.y1)) for s in segments], colors=[s.rgba for s in segments],
        linewidths=1.5, zorder=3, animated=animated))


def setup_axes(ax: Any, replay: Replay) -> None:
    """Frame the axes on the arena (equal scale, metres) and draw the static layout."""
    x0, x1, y0, y1 = _extent(replay)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_facecolor(BACKGROUND)
    ax.tick_params(labelsize=7)
    ax.add_collection(_patches(replay.static, zorder=1))


def _magnified(frame: Frame, scale: float) -> tuple[list[Patch], list[Segment]]:
    """The frame's patches enlarged `scale` times about their centres and its segments
    lengthened as much from their starts."""
    patches = [replace(p, width=p.width * scale, height=p.height * scale)
               for ps in frame.patches.values() for p in ps]
    segments = [replace(s, x1=s.x0 + scale * (s.x1 - s.x0), y1=s.y0 + scale * (s.y1 - s.y0))
                for ss in frame.segments.values() for s in ss]
    return patches, segments


def draw_frame(ax: Any, replay: Replay, frame: Frame, animated: bool = False) -> list[Any]:
    """Add one step's robots, objects and markers (magnified as `replay.magnification` says) to
    axes prepared by `setup_axes` (the previous step's removed) and set its time as the axes'
    title; returns the artists that change from step to step: [discs (EllipseCollection),
    rectangles (PatchCollection), headings (LineCollection), title]. `animated`: leave them out
    of full draws (blitting)."""
    for artist in ax.collections[1:]:
        artist.remove()
    patches, segments = _magnified(frame, replay.magnification)
    rects = ax.add_collection(_patches([p for p in patches if p.kind == "rect"], zorder=2))
    rects.set_animated(animated)
    discs = _discs(ax, [p for p in patches if p.kind == "disc"], animated)
    lines = _lines(ax, segments, animated)
    ax.set_title(f"t = {frame.time_s:.1f} s (step {frame.step + 1} of {replay.steps})"
                 + _score_text(replay, frame), fontsize=8)
    ax.title.set_animated(animated)
    return [discs, rects, lines, ax.title]


def _score_text(replay: Replay, frame: Frame) -> str:
    """`, west 1 : 0 east (control)`: the soccer score so far, the first team's first."""
    if frame.score is None:
        return ""
    names = list(replay.teams) or ["team", "opponents"]
    return f", {names[0]} {frame.score[0]} : {frame.score[1]} {names[-1]}"


def _legend_handles(replay: Replay) -> list[Any]:
    """Legend entries: each behaviour (a disc, or with teams a rim), team (a fill), object kind,
    foraging zone (the home zone, the bins) and, where the robots have one, the turret (the
    camera's heading, thesis 6.6.1)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch as Swatch

    rims = bool(replay.teams)
    handles = [Line2D([], [], marker="o", linestyle="", markersize=7,
                      markerfacecolor="none" if rims else c, markeredgewidth=2 if rims else 1,
                      markeredgecolor=c if rims else "0.1", label=name)
               for name, c in replay.behaviours.items()]
    handles += [Line2D([], [], marker="o", linestyle="", markersize=8, markerfacecolor=c,
                       markeredgecolor="0.1", label=f"{team} (fill)")
                for team, c in replay.teams.items()]
    handles += [Line2D([], [], marker="o", linestyle="", markersize=6 if k != "ball" else 8,
                       markerfacecolor=c, markeredgecolor="0.1",
                       label=k if k == "ball" else f"{k} attractor")
                for k, c in replay.objects.items()]
    handles += [Swatch(facecolor=c, edgecolor="0.3", label=name)
                for name, c in replay.zones.items()]
    turret = _turret_colour(replay)
    if turret is not None:
        handles.append(Line2D([], [], color=turret, linewidth=2, label="turret (camera)"))
    return handles


def _turret_colour(replay: Replay) -> tuple[float, ...] | None:
    """The colour of the turrets' arrows (entities `turret/<i>`), None where there are none."""
    for frame in replay.frames:
        for key, segments in frame.segments.items():
            if key.startswith("turret/") and segments:
                return segments[0].rgba
    return None


def _legend(fig: Any, replay: Replay) -> None:
    """Behaviours, teams, objects and zones under the frames (`_legend_handles`)."""
    handles = _legend_handles(replay)
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4),
                   fontsize=7, facecolor=BACKGROUND)


def _even_inches(inches: float) -> float:
    """`inches` rounded to an even number of pixels (MP4's yuv420p needs even sizes)."""
    return 2 * round(inches * DPI / 2) / DPI


def figure(replay: Replay, panels: int = 1) -> tuple[Any, list[Any]]:
    """A figure of `panels` frames (as many per row as STRIP_INCHES holds) framed on the arena,
    with the trial's title and the legend (constrained layout); returns it and its axes."""
    from matplotlib.figure import Figure

    x0, x1, y0, y1 = _extent(replay)
    aspect = (y1 - y0) / (x1 - x0)
    panel = min(PANEL_INCHES / math.sqrt(aspect), MAX_PANEL_INCHES)
    columns = min(panels, 3, max(1, int(STRIP_INCHES // panel)))
    rows = math.ceil(panels / columns)
    legend_rows = math.ceil(len(_legend_handles(replay)) / 4)
    width = columns * (panel + 0.4) + 0.2
    height = rows * (panel * aspect + 0.55) + 0.3 + 0.22 * legend_rows
    fig = Figure(figsize=(_even_inches(width), _even_inches(height)), dpi=DPI,
                 layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False).ravel().tolist()
    for extra in axes[panels:]:
        extra.set_visible(False)
    for ax in axes[:panels]:
        setup_axes(ax, replay)
    fig.suptitle(replay.title, fontsize=9)
    _legend(fig, replay)
    return fig, axes[:panels]


def _strip(replay: Replay, out: Path) -> None:
    """Write the frames side by side as a PNG."""
    fig, axes = figure(replay, len(replay.frames))
    for ax, frame in zip(axes, replay.frames, strict=True):
        draw_frame(ax, replay, frame)
    fig.savefig(out, format="png")


def frames_rgba(replay: Replay) -> Iterable[tuple[tuple[int, int], bytes]]:
    """((width, height), RGBA bytes) of each frame of the animation, by blitting: the figure
    (axes, layout, legend) is drawn once, then per frame only what changes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig, (ax,) = figure(replay)
    canvas = FigureCanvasAgg(fig)
    for frame in replay.frames:
        artists = draw_frame(ax, replay, frame, animated=True)
        if frame is replay.frames[0]:
            canvas.draw()
            fig.set_layout_engine("none")
            background = canvas.copy_from_bbox(fig.bbox)
        canvas.restore_region(background)
        for artist in artists:
            ax.draw_artist(artist)
        yield canvas.get_width_height(), bytes(canvas.buffer_rgba())


def _gif(replay: Replay, out: Path, fps: float) -> None:
    """Write the frames as a looping GIF (Pillow), each reduced to a palette as it is drawn."""
    from PIL import Image

    images = [Image.frombuffer("RGBA", size, data).convert("RGB").quantize(
        method=Image.Quantize.FASTOCTREE) for size, data in frames_rgba(replay)]
    images[0].save(out, format="GIF", save_all=True, append_images=images[1:],
                   duration=round(1000 / fps), loop=0)


def _mp4(replay: Replay, out: Path, fps: float) -> None:
    """Write the frames as an H.264 MP4 through ffmpeg (matplotlib's `animation.ffmpeg_path`),
    streamed: memory stays flat however many frames."""
    import subprocess

    import matplotlib

    frames = iter(frames_rgba(replay))
    (width, height), first = next(frames)
    command = [matplotlib.rcParams["animation.ffmpeg_path"], "-loglevel", "error", "-y",
               "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{width}x{height}",
               "-framerate", str(fps), "-i", "-", "-c:v", "libx264", "-pix_fmt", "yuv420p",
               str(out)]
    with subprocess.Popen(command, stdin=subprocess.PIPE, stderr=subprocess.PIPE) as ffmpeg:
        ffmpeg.stdin.write(first)
        for _, data in frames:
            ffmpeg.stdin.write(data)
        _, errors = ffmpeg.communicate()
    if ffmpeg.returncode:
        raise RuntimeError(f"ffmpeg failed ({ffmpeg.returncode}): {errors.decode().strip()}")


def _new_folders(folder: Path) -> list[Path]:
    """The folders that creating `folder` would make, deepest first."""
    out = []
    while not folder.exists():
        out.append(folder)
        folder = folder.parent
    return out


def write(replay: Replay, out: Path, fps: float = DEFAULT_FPS) -> None:
    """Draw the replay to `out` (its suffix picks the kind) under a temporary name beside it,
    renamed into place at the end: a failure leaves neither a partial file nor a new folder."""
    import matplotlib

    matplotlib.use("Agg")
    kind = out.suffix.lower()
    made = _new_folders(out.parent)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.stem}.{os.getpid()}.partial{kind}")
    try:
        {".png": lambda: _strip(replay, partial), ".gif": lambda: _gif(replay, partial, fps),
         ".mp4": lambda: _mp4(replay, partial, fps)}[kind]()
        os.replace(partial, out)
    except BaseException:
        partial.unlink(missing_ok=True)
        for folder in made:
            if not any(folder.iterdir()):
                folder.rmdir()
        raise


# --- the command ------------------------------------------------------------------------------


def render_trial(root: Path, found: integrity.Inspection, run: str, trial: int | None = None,
                 out: Path | None = None, every: int | None = None, fps: float = DEFAULT_FPS,
                 frames: int = KEY_FRAMES) -> Rendered:
    """Draw traced trial `trial` (default: the run's first traced one) of `run` in the study
    folder `root` (inspected as `found`) to `out` (default: `default_output`)."""
    trial, rel = locate(found, run, trial)
    out = out or default_output(run, trial)
    check_output(out, root)
    started = time.perf_counter()
    replay = read_replay(root / rel, out.suffix.lower(), every, frames)
    write(replay, out, fps)
    return Rendered(out, root / rel, trial, [f.step for f in replay.frames], replay.steps,
                    time.perf_counter() - started)


def summary(done: Rendered) -> str:
    """What was written, and how to open the MCAP itself in Foxglove (README, "Replaying a trial
    in Foxglove")."""
    shown = len(done.drawn)
    return "\n".join([
        f"Wrote {done.out}: trial {done.trial}, {shown} frame{'s' if shown != 1 else ''} of "
        f"{done.steps} steps, in {done.seconds:.1f} s.",
        f"MCAP replay: {done.mcap.resolve()}",
        "To explore it in Foxglove (app.foxglove.dev or the desktop app): Open local file, add "
        "a 3D panel (display frame world) and show its scene topics (/layout, /tf, "
        "/scene/robot/<i>, /objects/<kind>, /scene); /robots (behaviours, perceptual states, "
        "rewards) suits plot panels and /events a log panel.",
    ])
