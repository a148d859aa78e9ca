"""`pipeline replay`: a traced trial drawn from its MCAP file (`pipeline.results.replay`).

The replays are real: a small engine run (no Ray) written by `pipeline.store.mcap_writer` and
committed as a segment of a planned smoke study, so the command reads them as it reads any study
folder: through the segment records.
"""

from __future__ import annotations

import io
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from test_engine import Collect
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.contract import RunSpec
from pipeline.results import replay
from pipeline.simulate.engine import Batch, run_batch
from pipeline.store import mcap_writer
from pipeline.store.folder import Store
from pipeline.study import spec as studies
from pipeline.study.plan import make_plan

FORAGING = RunSpec("foraging", "hand-coded", "homogeneous", False, 2, 0, 3,
                   (("trial_steps", 60),))
"""A run of the smoke study, shortened to 60 steps a trial; trials 0 and 2 traced."""

TRACED = (0, 2)


def traced_records(run: RunSpec, traced: tuple[int, ...]) -> list:
    """The trial records of `run` through the engine, those in `traced` with their trace."""
    sink = Collect()
    run_batch(Batch((run,), 0), sink, 0, run.trials, trace=lambda k: k in traced)
    return [r for r in sink.trials if r.trace is not None]


def mcap_bytes(record) -> bytes:
    """One traced trial as MCAP, as the store's sinks write it."""
    buffer = io.BytesIO()
    mcap_writer.write_trial(buffer, record, record.trace.scene, record.trace.behaviour_names)
    return buffer.getvalue()


@pytest.fixture(scope="module")
def records() -> list:
    return traced_records(FORAGING, TRACED)


@pytest.fixture(scope="module")
def study(tmp_path_factory, records) -> Path:
    """A planned smoke study folder whose one committed segment (the first segment of the plan's
    first batch: integrity checks records, not what a batch holds) has the two replays."""
    s = studies.load("smoke")
    store = Store(tmp_path_factory.mktemp("study") / "smoke")
    store.open_for_run(s, fresh=False)
    plan = make_plan(s, 2).to_json()
    store.record_start(s, plan, "smoke", workers=2, address=None)
    files = [(f"mcap/{FORAGING.run_id}/trial-{r.trial}.mcap", mcap_bytes(r), None)
             for r in records]
    store.commit_segment(plan["batches"][0]["id"], 0, files, b"state", {})
    store.release()
    return store.root


def _invoke(*args: str | Path) -> tuple[int, str]:
    result = CliRunner().invoke(app, ["replay", *map(str, args)])
    return result.exit_code, result.output


def _mcap(study: Path, trial: int) -> Path:
    return study / "mcap" / FORAGING.run_id / f"trial-{trial}.mcap"


def test_steps_to_draw_subsample_long_trials_and_keep_the_last():
    steps = replay.steps_to_draw(3000, ".gif")
    assert len(steps) <= replay.MAX_FRAMES and steps[:2] == [0, 16] and steps[-1] == 2999
    assert replay.steps_to_draw(10, ".gif", every=4) == [0, 4, 8, 9]
    assert replay.steps_to_draw(3000, ".png", frames=6) == [0, 600, 1200, 1799, 2399, 2999]
    assert replay.steps_to_draw(2, ".png", frames=6) == [0, 1]
    assert replay.steps_to_draw(1, ".gif") == [0]


def test_frames_draw_the_robots_where_the_mcap_has_them(study, records):
    """Every 7th step of trial 0 and its last; in each drawn frame a disc of the robot's diameter
    at each robot's position, and two lines starting there: its heading line (1.7 radii) and,
    shorter (1.2 radii), its turret's (thesis 6.6.1)."""
    from matplotlib.figure import Figure

    record = records[0]
    shown = replay.read_replay(_mcap(study, 0), ".gif", every=7)
    assert [f.step for f in shown.frames] == [*range(0, 60, 7), 59] and shown.steps == 60
    assert shown.metadata["run_id"] == FORAGING.run_id and shown.magnification == 1.0
    assert set(shown.behaviours) <= set(record.trace.behaviour_names) and not shown.teams
    assert {p.kind for p in shown.static} == {"rect", "disc"}  # walls, bins; obstacles, home
    ax = replay.figure(shown)[1][0]
    diameter = 2 * record.trace.scene.robot_radius
    for frame in shown.frames:
        discs, _, lines, title = replay.draw_frame(ax, shown, frame)
        assert f"step {frame.step + 1} of 60" in title.get_text()
        centres, widths = discs.get_offsets(), discs.get_widths()
        for (x, y), yaw, turret in zip(record.trace.robot_xy[frame.step],
                                       record.trace.robot_heading[frame.step],
                                       record.trace.robot_turret[frame.step], strict=True):
            at = np.flatnonzero(np.hypot(centres[:, 0] - x, centres[:, 1] - y) < 1e-3)
            assert [widths[i] for i in at] == [pytest.approx(diameter, abs=1e-3)]
            starting = [g for g in lines.get_segments() if np.hypot(*(g[0] - (x, y))) < 1e-3]
            heading, aim = sorted(starting, key=lambda g: -np.hypot(*(g[1] - g[0])))
            for line, angle, radii in ((heading, yaw, 1.7), (aim, turret, 1.2)):
                (dx, dy) = line[1] - line[0]  # along the heading / the turret
                assert math.hypot(dx, dy) == pytest.approx(radii * diameter / 2, abs=1e-3)
                assert math.atan2(dy, dx) == pytest.approx(
                    math.atan2(math.sin(angle), math.cos(angle)), abs=1e-4)
        in_play = int(record.trace.object_active[frame.step].sum())
        assert len(centres) == len(record.trace.robot_xy[frame.step]) + in_play
    Figure()  # the drawing needs no pyplot


def test_gif_and_png_outputs_decode(study, tmp_path):
    code, output = _invoke(study, FORAGING.run_id, "--trial", "2", "--every", "5",
                           "--out", tmp_path / "t.gif")
    assert code == 0, output
    assert f"MCAP replay: {_mcap(study, 2).resolve()}" in output and "Foxglove" in output
    with Image.open(tmp_path / "t.gif") as gif:
        assert gif.format == "GIF" and gif.n_frames == 13  # 0, 5, ..., 55, 59
    code, output = _invoke(study, FORAGING.run_id, "--frames", "4", "--out", tmp_path / "t.png")
    assert code == 0 and "trial 0, 4 frames of 60 steps" in output
    with Image.open(tmp_path / "t.png") as png:
        png.verify()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.gif", "t.png"]  # no temporaries


def test_default_is_the_first_traced_trial_as_a_gif_under_the_current_folder(study, tmp_path,
                                                                             monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, output = _invoke(study, FORAGING.run_id)
    assert code == 0, output
    with Image.open(tmp_path / "replays" / FORAGING.run_id / "trial-0.gif") as gif:
        assert gif.n_frames == 60


def test_an_untraced_trial_or_unknown_run_is_refused_naming_what_there_is(study, tmp_path):
    out = tmp_path / "new" / "t.gif"
    code, output = _invoke(study, FORAGING.run_id, "--trial", "1", "--out", out)
    assert code == 2 and "trial 1 of foraging.hand-coded.homogeneous.n2.w0 was not traced" in output
    assert "its traced trials: 0, 2" in output
    code, output = _invoke(study, "foraging.hand-coded.homogenous.n2.w0", "--out", out)
    assert code == 2 and f"Did you mean {FORAGING.run_id}?" in output
    assert f"Runs with replays: {FORAGING.run_id}." in output
    code, output = _invoke(study, FORAGING.run_id, "--out", tmp_path / "t.avi")
    assert code == 2 and ".gif, .mp4, .png" in output
    code, output = _invoke(study, FORAGING.run_id, "--out", study / "replays" / "t.gif")
    assert code == 2 and "inside the study folder" in output and not (study / "replays").exists()
    assert not any(tmp_path.iterdir())


def test_mp4_without_ffmpeg_says_so_and_suggests_a_gif(study, tmp_path, monkeypatch):
    from matplotlib import animation

    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    code, output = _invoke(study, FORAGING.run_id, "--out", tmp_path / "t.mp4")
    assert code == 2 and "needs ffmpeg" in output and f"--out {tmp_path / 't.gif'}" in output
    assert not any(tmp_path.iterdir())


def test_mp4_with_ffmpeg(study, tmp_path):
    from matplotlib import animation

    if not animation.writers.is_available("ffmpeg"):
        pytest.skip("ffmpeg is not installed")
    code, output = _invoke(study, FORAGING.run_id, "--every", "10", "--out", tmp_path / "t.mp4")
    assert code == 0, output
    assert (tmp_path / "t.mp4").read_bytes()[4:8] == b"ftyp"


def test_a_failed_render_leaves_no_file_and_no_folder(study, tmp_path, monkeypatch):
    def half_written(shown, partial, fps):
        partial.write_bytes(b"GIF89a")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(replay, "_gif", half_written)
    shown = replay.read_replay(_mcap(study, 0))
    with pytest.raises(OSError):
        replay.write(shown, tmp_path / "a" / "b" / "t.gif")
    assert not any(tmp_path.iterdir())


def test_a_damaged_replay_is_refused_as_query_refuses_damage(study, tmp_path):
    copy = tmp_path / "smoke"
    shutil.copytree(study, copy)
    path = copy / "mcap" / FORAGING.run_id / "trial-2.mcap"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    code, output = _invoke(copy, FORAGING.run_id, "--trial", "0", "--out", tmp_path / "t.gif")
    assert code == 2 and "the study folder is damaged" in output
    assert f"mcap/{FORAGING.run_id}/trial-2.mcap: content differs" in output
    assert not (tmp_path / "t.gif").exists()


ATTRACTORS = ((0.85, 0.1, 0.1), (0.1, 0.3, 0.9))
"""The red and blue attractors' colours (`mcap_writer.NAMED_COLOURS`)."""


def _frame_pixels(shown: replay.Replay, frame: replay.Frame, dpi: int = 200) -> np.ndarray:
    """One frame drawn as `pipeline replay` draws it, as an (H, W, 3) array in [0, 1]."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig, (ax,) = replay.figure(shown)
    fig.set_dpi(dpi)
    replay.draw_frame(ax, shown, frame)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3] / 255.0


def _near(pixels: np.ndarray, rgb: tuple[float, ...], tolerance: float = 0.12) -> int:
    """Pixels within `tolerance` (each channel) of colour `rgb`."""
    return int(np.all(np.abs(pixels - np.asarray(rgb[:3])) <= tolerance, axis=-1).sum())


def _without(frame: replay.Frame, *prefixes: str) -> replay.Frame:
    """The frame less the entities whose ids start with one of `prefixes`."""
    keep = {k: v for k, v in frame.patches.items() if not k.startswith(prefixes)}
    return replace(frame, patches=keep)


def test_the_robot_palette_keeps_clear_of_the_objects_and_bins() -> None:
    from pipeline.store.mcap_writer import NAMED_COLOURS

    taken = [*NAMED_COLOURS.values(), replay.BALL_COLOUR[:3], (0.9, 0.1, 0.1), (0.1, 0.2, 0.9)]
    for colour in [*replay.ROBOT_PALETTE, *replay.TEAM_FILLS]:
        assert min(max(abs(a - b) for a, b in zip(colour[:3], t[:3], strict=True))
                   for t in taken) > 0.25, colour


def _drawn(rgba: tuple[float, ...], layers: int = 1) -> tuple[float, ...]:
    """A translucent colour as drawn on the white floor, `layers` times over (a rectangle's
    edge lies on its face: 2)."""
    alpha = 1 - (1 - rgba[3]) ** layers
    return tuple(alpha * c + (1 - alpha) for c in rgba[:3])


def test_a_movement_frame_draws_robots_and_sites_in_a_colour_the_field_has_not(tmp_path):
    """A formation's robots and their attachment sites (`targets`) in their behaviour's colour,
    more than 0.25 (each channel) from every colour of the field (walls, obstacles, the start
    and finish lines as written and as drawn); drawn without the field no pixel is within 0.12
    of a line's colour, drawn whole the lines are there."""
    run = RunSpec("movement", "t", "column", False, 3, 0, 1, (("cap_s", 4.0),))
    (record,) = traced_records(run, (0,))
    path = tmp_path / "trial-0.mcap"
    path.write_bytes(mcap_bytes(record))
    shown = replay.read_replay(path, ".png", frames=2)
    frame = shown.frames[-1]
    (colour,) = shown.behaviours.values()
    drawn = [p for k, ps in frame.patches.items() if k.startswith(("robot/", "targets"))
             for p in ps]
    assert len(drawn) >= 5 and {p.rgba[:3] for p in drawn} == {colour[:3]}
    lines = {p.rgba for p in shown.static if p.rgba[3] < 1}
    assert len(lines) == 2  # start and finish
    field = {p.rgba[:3] for p in shown.static} | {_drawn(c, k) for c in lines for k in (1, 2)}
    for c in replay.ROBOT_PALETTE:
        assert min(max(abs(a - b) for a, b in zip(c, f, strict=True)) for f in field) > 0.25, c
    robots_only = _frame_pixels(replace(shown, static=[]), frame)
    assert _near(robots_only, colour) > 50
    whole = _frame_pixels(shown, frame)
    for line in lines:
        assert _near(robots_only, line) == _near(robots_only, _drawn(line)) == 0
        assert _near(whole, _drawn(line), 0.1) > 20


def test_a_foraging_frame_has_no_robot_pixel_in_an_attractors_colour(study, records):
    """Drawn without its attractors and zones, a frame has robot pixels in the palette and none
    within 0.12 of an attractor's colour; drawn whole, the attractors' colours are there. The
    legend names the home zone and both bins."""
    again = replay.read_replay(_mcap(study, 0), ".png", frames=2)
    frame = again.frames[-1]
    whole = _frame_pixels(again, frame)
    assert all(_near(whole, rgb) > 20 for rgb in ATTRACTORS)
    shown = replace(again, objects={}, zones={},  # nor in the legend
                    static=[p for p in again.static if p.rgba[3] > replay.ZONE_ALPHA])
    robots_only = _frame_pixels(shown, _without(frame, "objects/"))
    for rgb in ATTRACTORS:
        assert _near(robots_only, rgb) == 0
    assert sum(_near(robots_only, c) for c in shown.behaviours.values()) > 50
    assert list(again.zones) == ["blue bin", "home zone", "red bin"]
    labels = [h.get_label() for h in replay._legend_handles(again)]
    assert {"home zone", "red bin", "blue bin", "red attractor", "blue attractor",
            "turret (camera)"} <= set(labels)
    assert set(again.behaviours) <= set(labels)


def test_a_soccer_frame_fills_teams_shows_a_large_ball_and_the_score(tmp_path):
    """Both teams' robots filled in their team's colour; the ball drawn BALL_SCALE times its
    size in BALL_COLOUR, which no robot pixel has; the score in each frame's title."""
    run = RunSpec("soccer", "t", "control", False, 2, 0, 1, (("trial_seconds", 1.0),))
    (record,) = traced_records(run, (0,))
    path = tmp_path / "trial-0.mcap"
    path.write_bytes(mcap_bytes(record))
    shown = replay.read_replay(path, ".png", frames=2)
    assert [f.step for f in shown.frames] == [0, 19]  # 1 s of 50 ms cycles
    assert list(shown.teams) == ["west", "east (control)"]
    assert sum(k.startswith("robot/") for k in shown.frames[0].patches) == 4
    frame = shown.frames[0]
    (ball,) = frame.patches["objects/ball"]
    assert ball.width == pytest.approx(replay.BALL_SCALE * 2 * record.trace.scene.object_radius)
    robots_only = _frame_pixels(replace(shown, objects={}), _without(frame, "objects/"))
    assert _near(robots_only, replay.BALL_COLOUR, 0.1) == 0
    for fill in shown.teams.values():
        assert _near(robots_only, fill, 0.05) > 10
    assert _near(_frame_pixels(shown, frame), replay.BALL_COLOUR, 0.1) > 10
    ax = replay.figure(shown)[1][0]
    title = replay.draw_frame(ax, shown, shown.frames[-1])[-1].get_text()
    assert title.endswith(", west 0 : 0 east (control)")


@pytest.mark.parametrize(("text", "goal"), [("goal a=1 b=0", 1), ("goal a=-1 b=0", -1),
                                            ("own_goal a=-1 b=0", -1), ("kick a=0 b=0", 0),
                                            ("goal a=x b=0", 0)])
def test_goal_events_count_for_the_team_they_name(text: str, goal: int) -> None:
    assert replay._goal(text) == goal


def test_a_replay_written_before_tf_is_drawn_from_its_scene_messages(tmp_path):
    """Files written before `/tf` (robots drawn in frame `world` on every `/scene` message, the
    walls there too where there was no `/layout`) still draw: each step's robots and objects
    from that step's message, the walls once."""
    import json

    from mcap.writer import Writer

    def entity(entity_id: str, **primitives) -> dict:
        return {"timestamp": {"sec": 0, "nsec": 0}, "frame_id": "world", "id": entity_id,
                "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
                "metadata": [{"key": "behaviour", "value": "wander"}],
                **{k: primitives.get(k, []) for k in ("arrows", "cubes", "spheres", "cylinders",
                                                       "lines", "triangles", "texts", "models")}}

    def pose(x: float, y: float) -> dict:
        return {"position": {"x": x, "y": y, "z": 0.1},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}

    colour = {"r": 0.5, "g": 0.5, "b": 0.5, "a": 1.0}
    path = tmp_path / "old.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        writer.add_metadata("trial", {"run_id": "old.run", "trial": "0", "dt": "0.1"})
        schema = writer.register_schema("foxglove.SceneUpdate", "jsonschema", b"{}")
        scene = writer.register_channel("/scene", "json", schema)
        kept = writer.register_channel("/objects", "json", schema)
        robots = writer.register_channel("/robots", "json", writer.register_schema(
            "balch.RobotStates", "jsonschema", b"{}"))
        for k in range(3):
            t = (k + 1) * 100_000_000
            walls = entity("walls", cubes=[{"pose": pose(0.0, 0.0), "size": {
                "x": 10.0, "y": 0.1, "z": 0.3}, "color": colour}])
            robot = entity("robot/0", cylinders=[{"pose": pose(1.0 + k, 2.0), "size": {
                "x": 0.5, "y": 0.5, "z": 0.3}, "bottom_scale": 1.0, "top_scale": 1.0,
                "color": colour}])
            ball = entity("objects/ball", spheres=[{"pose": pose(5.0, 5.0 - k), "size": {
                "x": 0.1, "y": 0.1, "z": 0.1}, "color": colour}])
            writer.add_message(scene, t, json.dumps(
                {"deletions": [], "entities": [walls, robot, ball]}).encode(), t)
            if k == 1:  # a JSON channel of entities that live until replaced
                marker = entity("marker", spheres=[{"pose": pose(7.0, 7.0), "size": {
                    "x": 0.2, "y": 0.2, "z": 0.1}, "color": colour}])
                writer.add_message(kept, t, json.dumps(
                    {"deletions": [], "entities": [marker]}).encode(), t)
            writer.add_message(robots, t, b"{}", t)
        writer.finish()
    shown = replay.read_replay(path, ".png", frames=3)
    assert shown.steps == 3 and [f.step for f in shown.frames] == [0, 1, 2]
    assert len(shown.static) == 1 and shown.static[0].width == 10.0
    for k, frame in enumerate(shown.frames):
        assert sorted(frame.patches) == sorted(["objects/ball", "robot/0"] + ["marker"] * (k > 0))
        assert [(p.x, p.y) for p in frame.patches["robot/0"]] == [(1.0 + k, 2.0)]
        assert [(p.x, p.y) for p in frame.patches["objects/ball"]] == [(5.0, 5.0 - k)]
    assert shown.behaviours == {"wander": (*replay.ROBOT_PALETTE[0], 1.0)}  # no names: in order
