"""MCAP replays: channels, schemas, message counts, timestamps and scene contents; every
message decodes from the file's own protobuf schemas and serializes back to its own bytes
(canonical protobuf), and the same trial always gives the same bytes."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest
import record_factory as f
import zstandard
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex, Message, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from pipeline.contract import EVENT_KINDS, Scene
from pipeline.store import mcap_writer, protobuf_messages
from sim.tasks import foraging


@pytest.fixture(scope="module")
def traced():
    """A traced N=4, T=3000, M=40 trial written to MCAP with its scene, read back."""
    record = f.trial(f.spec("local", True, 4), 0, 12.0, traced=True, policy_changes=3)
    buffer = io.BytesIO()
    counts = mcap_writer.write_trial(buffer, record, f.scene(), f.BEHAVIOURS)
    buffer.seek(0)
    messages: dict[str, list] = {}
    reader = make_reader(buffer)
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        messages.setdefault(channel.topic, []).append((schema, channel, message))
    buffer.seek(0)
    return record, counts, messages, make_reader(buffer)


_DECODERS: dict = {}
"""(schema name, schema data, message encoding) -> that channel's `dict_decoder`."""


def _decoded(schema, channel, message) -> dict:
    """A message's content (JSON-like), decoded by its channel's encoding from its schema."""
    key = (schema.name, schema.data, channel.message_encoding)
    if key not in _DECODERS:
        _DECODERS[key] = protobuf_messages.dict_decoder(schema, channel.message_encoding)
    return _DECODERS[key](message.data)


def _robot_messages(behaviour: np.ndarray) -> list[int]:
    """Messages on each robot's `/scene/robot/<i>`: at step 0 and where its behaviour changed."""
    return (1 + (behaviour[1:] != behaviour[:-1]).sum(axis=0)).tolist()


def _still(trace) -> np.ndarray:
    """(T, M) the objects in play lying where they lay the step before (all at step 0)."""
    xy = np.asarray(trace.object_xy)
    moved = np.zeros(xy.shape[:2], dtype=bool)
    moved[1:] = (xy[1:] != xy[:-1]).any(-1)
    return np.asarray(trace.object_active) & ~moved


def test_channels_schemas_and_counts(traced):
    record, counts, messages, reader = traced
    tr = record.trace
    still = _still(tr)
    robots = {f"/scene/robot/{i}": n for i, n in enumerate(_robot_messages(tr.behaviour))}
    kinds = np.asarray(tr.object_kind)
    objects = {f"/objects/{name}": 1 + int((still[1:, kinds == k] != still[:-1, kinds == k]).any(
        axis=1).sum()) for k, name in enumerate(f.scene().object_kind_names)}
    # step 0, then each of its 20 objects leaving play
    assert objects == {"/objects/red": 21, "/objects/blue": 21}
    assert counts == {"/layout": 1, "/tf": 3000, **robots, **objects, "/scene": 3000,
                      "/robots": 3000, "/events": 50}
    assert {topic: len(m) for topic, m in messages.items()} == counts
    names = {topic: (m[0][0].name, m[0][0].encoding, m[0][1].message_encoding)
             for topic, m in messages.items()}
    scene = ("foxglove.SceneUpdate", "protobuf", "protobuf")
    assert names == {"/layout": scene, "/tf": ("foxglove.FrameTransforms", "protobuf", "protobuf"),
                     **dict.fromkeys(robots, scene), **dict.fromkeys(objects, scene),
                     "/scene": scene,
                     "/robots": ("balch.RobotStates", "protobuf", "protobuf"),
                     "/events": ("foxglove.Log", "protobuf", "protobuf")}
    for topic in ("/tf", "/scene", "/robots", "/events"):  # a FileDescriptorSet naming the
        # message's own file
        schema = messages[topic][0][0]
        files = FileDescriptorSet.FromString(schema.data).file
        assert schema.name.split(".")[1] + ".proto" in {p.name.split("/")[-1] for p in files}
    summary = reader.get_summary()
    assert summary.statistics.message_count == sum(counts.values())
    metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert metadata["trial"]["run_id"] == "foraging.learning.local.n4.w0"
    assert metadata["trial"]["performance"] == "12.0"
    assert metadata["behaviours"] == {str(b): name for b, name in enumerate(f.BEHAVIOURS)}


def test_timestamps_are_step_plus_one_times_dt(traced):
    record, _, messages, _ = traced
    times = [m.log_time for _, _, m in messages["/scene"]]
    assert times == [(k + 1) * 200_000_000 for k in range(3000)]
    assert [m.log_time for _, _, m in messages["/robots"]] == times
    assert [m.log_time for _, _, m in messages["/tf"]] == times
    assert [m.log_time for _, _, m in messages["/layout"]] == times[:1]
    behaviour = record.trace.behaviour[:, 1]
    changed = [0, *(np.flatnonzero(behaviour[1:] != behaviour[:-1]) + 1).tolist()]
    assert [m.log_time for _, _, m in messages["/scene/robot/1"]] == [times[k] for k in changed]
    schema, channel, _ = messages["/scene/robot/1"][0]
    decode = protobuf_messages.decoder(schema, channel.message_encoding)
    for _, _, m in messages["/scene/robot/1"]:  # the entity's own stamp is its message's time
        assert decode(m.data).entities[0].timestamp.ToNanoseconds() == m.log_time
    expected = sorted((int(s) + 1) * 200_000_000 for s in record.events["step"])
    assert [m.log_time for _, _, m in messages["/events"]] == expected


def _shown_at(messages: dict, k: int) -> tuple[dict, dict]:
    """What Foxglove shows at step k, read independently of the writer's reader: each
    SceneUpdate channel's entities as its messages up to step k left them (`/scene`: step k's
    own) by (topic, id), and the frames of step k's `/tf` message by child frame."""
    t = (k + 1) * 200_000_000
    shown = {}
    for topic, listed in messages.items():
        for schema, channel, m in listed:
            if schema.name != "foxglove.SceneUpdate" or m.log_time > t:
                continue
            if topic == "/scene" and m.log_time != t:
                continue
            shown.update(((topic, e["id"]), e) for e in _decoded(schema, channel, m)["entities"])
    transforms = _decoded(*messages["/tf"][k])["transforms"]
    return shown, {f["child_frame_id"]: f for f in transforms}


def _spheres(shown: dict, entity_id: str) -> list[tuple[float, float]]:
    """(x, y) of the spheres of entity `entity_id` (`objects/<kind>`) on `/objects/<kind>` and
    `/scene` together, sorted."""
    return sorted((s["pose"]["position"]["x"], s["pose"]["position"]["y"])
                  for topic in (f"/{entity_id}", "/scene")
                  for s in shown.get((topic, entity_id), {"spheres": []})["spheres"])


def test_scene_draws_layout_robots_and_active_objects(traced):
    """The layout once on `/layout` (entities that live until replaced); each robot an entity in
    its own frame, placed every step by `/tf`; the objects in play on `/objects` (lying still)
    and `/scene` (moved this step)."""
    record, _, messages, _ = traced
    tr = record.trace
    layout = {e["id"]: e for e in _decoded(*messages["/layout"][0])["entities"]}
    assert sorted(layout) == ["obstacles", "walls", "zones"]
    assert all(e["lifetime"] == {"seconds": 0, "nanos": 0} for e in layout.values())
    assert len(layout["walls"]["cubes"]) == 4 and len(layout["obstacles"]["cubes"]) == 5
    assert layout["obstacles"]["cubes"][4]["pose"]["position"]["x"] == 5.0
    assert [c["size"]["x"] for c in layout["zones"]["cylinders"]] == [6.0, 1.0, 1.0]
    k = 150
    shown, frames = _shown_at(messages, k)
    assert sorted(shown) == sorted([("/layout", i) for i in ("obstacles", "walls", "zones")]
                                   + [(f"/scene/robot/{i}", f"robot/{i}") for i in range(4)]
                                   + [(t, f"objects/{c}") for c in ("red", "blue")
                                      for t in (f"/objects/{c}", "/scene")])
    robot = shown["/scene/robot/2", "robot/2"]
    assert (robot["frame_id"], robot["frame_locked"]) == ("robot/2", True)
    assert robot["cylinders"][0]["pose"]["position"] == {"x": 0.0, "y": 0.0, "z": 0.15}
    assert robot["cylinders"][0]["size"]["x"] == pytest.approx(0.494)
    behaviour = f.BEHAVIOURS[tr.behaviour[k, 2]]
    assert robot["texts"][0]["text"] == f"2: {behaviour}"
    assert {m["key"]: m["value"] for m in robot["metadata"]} == {"behaviour": behaviour}
    rgb = mcap_writer.BEHAVIOUR_COLOURS[tr.behaviour[k, 2] % len(mcap_writer.BEHAVIOUR_COLOURS)]
    assert robot["cylinders"][0]["color"] == dict(zip("rgba", (*rgb, 1.0), strict=True))
    frame = frames["robot/2"]
    assert frame["parent_frame_id"] == "world"
    assert (frame["translation"]["x"], frame["translation"]["y"]) == tuple(tr.robot_xy[k, 2])
    yaw = tr.robot_heading[k, 2]
    assert (frame["rotation"]["z"], frame["rotation"]["w"]) == (np.sin(yaw / 2), np.cos(yaw / 2))
    # object j leaves play at step 10 (j + 1): at step 150, objects 15..39 remain
    active = np.flatnonzero(tr.object_active[k])
    assert active.tolist() == list(range(15, 40))
    red = [j for j in active if j % 2 == 0]
    assert len(_spheres(shown, "objects/red")) == len(red)
    assert shown["/objects/red", "objects/red"]["spheres"][0]["color"]["r"] == 0.85
    assert {s["color"]["b"] for s in shown["/objects/blue", "objects/blue"]["spheres"]} == {0.9}
    assert shown["/scene", "objects/red"]["spheres"] == []  # these objects never move
    last, _ = _shown_at(messages, 2999)
    assert _spheres(last, "objects/red") == [] and _spheres(last, "objects/blue") == []


def test_robot_states_and_events(traced):
    record, _, messages, _ = traced
    tr = record.trace
    schema, channel, message = messages["/robots"][42]
    state = _decoded(schema, channel, message)
    stamp = protobuf_messages.decoder(schema, channel.message_encoding)(message.data).timestamp
    assert state["step"] == 42 and (stamp.seconds, stamp.nanos) == (8, 600_000_000)
    robot = state["robots"][3]
    assert robot["robot"] == 3 and robot["behaviour"] == tr.behaviour[42, 3]
    assert robot["state"] == tr.state[42, 3] and robot["reward"] == tr.reward[42, 3]
    assert set(robot) == {"robot", "behaviour", "state", "reward"}  # its pose is on /tf
    logs = [_decoded(*listed) for listed in messages["/events"]]
    order = np.argsort(record.events["step"], kind="stable")
    kinds = [EVENT_KINDS[record.events["kind"][i]] for i in order]
    assert [log["message"].split()[0] for log in logs] == [
        "policy" if k == "policy_change" else k for k in kinds]
    assert {log["level"] for log in logs} == {2}  # foxglove.LogLevel INFO
    assert logs[0]["name"] == f"robot/{record.events['robot'][order[0]]}"


def test_messages_decode_from_their_schemas(traced):
    """Every message decodes from the file's own schema (a message of another type, or bytes
    that do not parse, would fail) and serializes back to its own bytes (canonical protobuf:
    fields in order, defaults left out)."""
    _, _, messages, _ = traced
    for topic, listed in messages.items():
        schema, channel, _ = listed[0]
        decode = protobuf_messages.decoder(schema, channel.message_encoding)
        for _, _, message in listed:
            decoded = decode(message.data)
            assert decoded.DESCRIPTOR.full_name == schema.name, topic
            assert decoded.SerializeToString() == message.data, topic


def test_replay_draws_figure_6_1_shapes():
    """Figure 6.1: "obstacles are drawn as gray circles", delivery areas as "color-coded
    squares". A drawn foraging world's scene (`foraging.scene`, what the engine replays) has its
    disc obstacles drawn as cylinders of the disc's diameter at its centre and the delivery
    areas as flat cubes of side bin_side; the home zone stays a disc."""
    p = foraging.ForagingParams()
    layout = foraging.make_layout(p, np.random.default_rng(3), np.random.default_rng(4), 2)
    scene = Scene(**foraging.scene(p, layout))
    entities = {e["id"]: e for e in mcap_writer.static_entities(scene, 0)}
    discs = entities["obstacles"]["cylinders"]
    assert entities["obstacles"]["cubes"] == [] and len(discs) == p.obstacles == 5
    for drawn, (x, y, r) in zip(discs, layout.discs, strict=True):
        assert drawn["size"]["x"] == drawn["size"]["y"] == pytest.approx(2 * 0.564)
        assert (drawn["pose"]["position"]["x"], drawn["pose"]["position"]["y"]) == (
            pytest.approx(x, abs=1e-4), pytest.approx(y, abs=1e-4))
        assert r == p.obstacle_radius
    assert [c["size"]["x"] for c in entities["zones"]["cylinders"]] == [6.0]
    squares = entities["zones"]["cubes"]
    assert [(c["size"]["x"], c["size"]["y"]) for c in squares] == [(1.0, 1.0), (1.0, 1.0)]
    assert [c["pose"]["position"]["x"] for c in squares] == [4.25, 5.75]
    for entity in entities.values():  # every field a foxglove.SceneEntity's, of its type
        assert mcap_writer._scene_entity(entity).id == entity["id"]


def test_without_scene_draws_robots_with_fallback_radius():
    record = f.trial(f.spec(), 0, 1.0, traced=True, steps=20)
    buffer = io.BytesIO()
    mcap_writer.write_trial(buffer, record)
    buffer.seek(0)
    first = {channel.topic: _decoded(schema, channel, m) for schema, channel, m in make_reader(
        buffer).iter_messages(topics=["/objects/0", "/scene/robot/0"]) if m.log_time == 200_000_000}
    objects = {e["id"] for e in first["/objects/0"]["entities"]}
    assert "walls" not in objects and "objects/0" in objects
    buffer.seek(0)
    assert "/layout" not in {c.topic for c in make_reader(buffer).get_summary().channels.values()}
    (robot,) = first["/scene/robot/0"]["entities"]
    assert robot["cylinders"][0]["size"]["x"] == 0.5
    assert robot["texts"][0]["text"].startswith("0: ")


def test_untraced_trial_is_refused():
    with pytest.raises(ValueError, match="no trace"):
        mcap_writer.write_trial(io.BytesIO(), f.trial(f.spec(), 0, 1.0))


def _engine_replay(run) -> dict[str, list[dict]]:
    """The SceneUpdate messages of one traced trial of `run` (a RunSpec) through the engine, by
    topic."""
    from test_engine import Collect

    from pipeline.simulate.engine import Batch, run_batch

    sink = Collect()
    run_batch(Batch((run,), 0), sink, 0, 1, trace=lambda k: True)
    record = sink.trials[0]
    buffer = io.BytesIO()
    mcap_writer.write_trial(buffer, record, record.trace.scene, record.trace.behaviour_names)
    buffer.seek(0)
    out: dict[str, list[dict]] = {}
    for schema, channel, m in make_reader(buffer).iter_messages():
        if schema.name == "foxglove.SceneUpdate":
            out.setdefault(channel.topic, []).append(_decoded(schema, channel, m))
    return out


def test_a_soccer_replay_draws_the_centred_field_and_both_teams():
    """A traced soccer trial from the engine: walls around SoccerBots' centred field, ten robots
    labelled by team with white (west) and black (east) heading arrows, the ball."""
    from pipeline.contract import RunSpec

    run = RunSpec("soccer", "t", "control", False, 5, 0, 1, (("trial_seconds", 1.0),))
    replay = _engine_replay(run)
    (layout,) = replay["/layout"]
    entities = {e["id"]: e for e in layout["entities"] + replay["/objects/ball"][0]["entities"]}
    for i in range(10):
        entities |= {e["id"]: e for e in replay[f"/scene/robot/{i}"][0]["entities"]}
    walls = [c["pose"]["position"] for c in entities["walls"]["cubes"]]
    assert [round(w["x"], 3) for w in walls[2:]] == [-1.395, 1.395]  # west and east walls
    assert [round(w["y"], 4) for w in walls[:2]] == [-0.7875, 0.7875]
    robots = [entities[f"robot/{i}"] for i in range(10)]
    assert robots[0]["texts"][0]["text"].startswith("west 0: ")
    assert robots[9]["texts"][0]["text"].startswith("east (control) 9: ")
    arrows = {r["arrows"][0]["color"]["r"] for r in robots[:5]}, {
        r["arrows"][0]["color"]["r"] for r in robots[5:]}
    assert arrows == ({1.0}, {0.0})
    assert len(entities["objects/ball"]["spheres"]) == 1  # at step 0, lying still


def test_a_movement_replay_marks_each_robots_attachment_site():
    """A traced column team of 3: the `targets` entity holds one marker per robot steering to a
    site (8.3), none for a lone no_formation robot."""
    from pipeline.contract import RunSpec

    def last_scene(condition: str, size: int) -> dict:
        run = RunSpec("movement", "t", condition, False, size, 0, 1, (("cap_s", 4.0),))
        return {e["id"]: e for e in _engine_replay(run)["/scene"][-1]["entities"]}

    column = last_scene("column", 3)
    assert len(column["targets"]["spheres"]) == 3
    assert not last_scene("no_formation", 1)["targets"]["spheres"]


def test_the_same_trial_gives_the_same_bytes(traced):
    """No wall-clock time anywhere: two writes are identical, and the summary's times are the
    first and last step's."""
    record = traced[0]
    first, second = io.BytesIO(), io.BytesIO()
    mcap_writer.write_trial(first, record, f.scene(), f.BEHAVIOURS)
    mcap_writer.write_trial(second, record, f.scene(), f.BEHAVIOURS)
    assert first.getvalue() == second.getvalue()
    statistics = traced[3].get_summary().statistics
    assert (statistics.message_start_time, statistics.message_end_time) == (
        200_000_000, 3000 * 200_000_000)


def test_objects_across_block_boundaries():
    """Spheres follow their objects: one carried (moving every step: on `/scene`), one that
    leaves play just before a block boundary, moves while out of play and comes back after it
    (drawn at its new place), one that lies still (on `/objects/<kind>`, written where what lies
    still changed); each step draws exactly the objects in play, where they are."""
    block = mcap_writer.BLOCK_STEPS
    steps = block + 40
    record = f.trial(f.spec(), 0, 1.0, traced=True, steps=steps)
    trace = record.trace
    xy = np.array(trace.object_xy[:, :3])
    xy[:, 0] = trace.robot_xy[:, 1]
    xy[block:, 1] += (0.123456, -0.5)  # while out of play
    active = np.ones((steps, 3), dtype=bool)
    active[block - 3:block + 5, 1] = False
    record.trace = dataclasses.replace(trace, object_xy=xy, object_active=active,
                                       object_kind=np.array([0, 1, 0]))
    buffer = io.BytesIO()
    mcap_writer.write_trial(buffer, record, f.scene(), f.BEHAVIOURS)
    buffer.seek(0)
    messages: dict[str, list] = {}
    for schema, channel, message in make_reader(buffer).iter_messages():
        messages.setdefault(channel.topic, []).append((schema, channel, message))
    for k in range(steps):
        shown, _ = _shown_at(messages, k)
        drawn = _spheres(shown, "objects/red") + _spheres(shown, "objects/blue")
        expected = sorted((float(x), float(y)) for j in (0, 2) if active[k, j]
                          for x, y in [xy[k, j]])
        expected += [(float(x), float(y)) for x, y in [xy[k, 1]] if active[k, 1]]
        assert drawn == expected, k
        moving = [(s["pose"]["position"]["x"], s["pose"]["position"]["y"])
                  for s in shown["/scene", "objects/red"]["spheres"]]
        assert moving == ([(float(xy[k, 0, 0]), float(xy[k, 0, 1]))]
                          if k and (xy[k, 0] != xy[k - 1, 0]).any() else []), k
    # written where what lies still changed
    assert len(messages["/objects/red"]) + len(messages["/objects/blue"]) < steps // 4


def _messages_of(traced) -> list[tuple[str, int, bytes]]:
    """(topic, log time, data) of every message of the traced trial, in file order: by time,
    then channel (the writer registers channels in the order of a step's messages)."""
    _, _, messages, _ = traced
    listed = [(m.log_time, channel.id, m.sequence, topic, m.data) for topic in messages
              for _, channel, m in messages[topic]]
    listed.sort(key=lambda k: k[:3])
    return [(topic, t, data) for t, _, _, topic, data in listed]


@pytest.mark.parametrize("chunk_size", [100, 50_000, mcap_writer.CHUNK_BYTES])
def test_the_file_is_laid_out_as_the_mcap_library_writes_it(traced, chunk_size):
    """Given the library's compression (zstd at its default level) and chunk CRCs, the writer
    gives the bytes `mcap.writer.Writer` gives for the same records, messages added in batches
    of any size: every chunk, message index, summary record and offset where the library puts
    it; times that go back (the last 50 messages repeat earlier ones) included."""
    messages = _messages_of(traced)[:1500]
    messages += messages[100:150]
    schemas = {topic: (listed[0][0].name, listed[0][0].encoding, listed[0][0].data,
                       listed[0][1].message_encoding)
               for topic, listed in sorted(traced[2].items(), key=lambda t: t[1][0][1].id)}
    metadata = {"run_id": "r", "trial": "3"}
    reference = io.BytesIO()
    writer = Writer(reference, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    writer.start(profile="", library=mcap_writer.LIBRARY)
    writer.add_metadata("trial", metadata)
    ids = {topic: writer.register_channel(topic, encoding, writer.register_schema(
        name, schema_encoding, data))
        for topic, (name, schema_encoding, data, encoding) in schemas.items()}
    sequence = dict.fromkeys(schemas, 0)
    for topic, t, data in messages:
        writer.add_message(ids[topic], t, data, t, sequence=sequence[topic])
        sequence[topic] += 1
    writer.finish()

    ours = io.BytesIO()
    mcap = mcap_writer._McapFile(ours, mcap_writer.LIBRARY, zstandard.compress, "zstd",
                                 chunk_crc=True, chunk_size=chunk_size)
    mcap.add_metadata("trial", metadata)
    for topic, (name, schema_encoding, data, encoding) in schemas.items():
        mcap.register_channel(topic, encoding, mcap.register_schema(name, schema_encoding, data))
    start = 0
    for size in (1, 2, 300, 5, 10_000):
        batch = messages[start:start + size]
        start += size
        mcap.add_messages(np.array([ids[topic] for topic, _, _ in batch], dtype=int),
                          np.array([t for _, t, _ in batch], dtype=int),
                          [data for _, _, data in batch])
    mcap.finish()
    assert ours.getvalue() == reference.getvalue()


def test_every_message_index_points_at_its_message(traced):
    """Read record by record: each chunk is zstd without a CRC (0: not computed), and the
    summary's ChunkIndex records point at the chunks and at their MessageIndex records, which
    give each message's channel, time and offset within its chunk, every message once."""
    record, counts, _, _ = traced
    buffer = io.BytesIO()
    mcap_writer.write_trial(buffer, record, f.scene(), f.BEHAVIOURS)
    data = buffer.getvalue()

    def at(blob: bytes, offset: int, kind):
        """The record of type `kind` starting at `offset` of blob (opcode, length, fields)."""
        length = int.from_bytes(blob[offset + 1:offset + 9], "little")
        stream = StreamReader(io.BytesIO(blob[offset + 9:offset + 9 + length]), skip_magic=True)
        return kind.read(stream._stream, length) if kind is Message else kind.read(stream._stream)

    chunk_indexes = make_reader(io.BytesIO(data)).get_summary().chunk_indexes
    chunks = [r for r in StreamReader(io.BytesIO(data), emit_chunks=True).records
              if isinstance(r, Chunk)]
    assert len(chunk_indexes) == len(chunks) > 1
    assert {(c.compression, c.uncompressed_crc) for c in chunks} == {("zstd", 0)}
    seen = []
    for index in chunk_indexes:
        assert isinstance(index, ChunkIndex) and data[index.chunk_start_offset] == 0x06
        chunk = at(data, index.chunk_start_offset, Chunk)
        assert index.chunk_length == 9 + int.from_bytes(
            data[index.chunk_start_offset + 1:index.chunk_start_offset + 9], "little")
        body = zstandard.decompress(chunk.data, chunk.uncompressed_size)
        times = [m.log_time for m in breakup_chunk(chunk) if isinstance(m, Message)]
        assert (index.message_start_time, index.message_end_time) == (min(times), max(times))
        for channel, offset in index.message_index_offsets.items():
            message_index = at(data, offset, MessageIndex)
            assert message_index.channel_id == channel
            for t, where in message_index.records:
                message = at(body, where, Message)
                assert (body[where], message.channel_id, message.log_time) == (0x05, channel, t)
                seen.append((channel, message.sequence))
    assert len(seen) == len(set(seen)) == sum(counts.values())


def test_blocks_placed_by_channel_give_the_bytes_of_messages_added_one_by_one(traced):
    """write_trial hands `_McapFile.add_parts` a block's messages a channel at a time, with the
    order that interleaves them; written again through `add_messages` in the file's own order
    (the path checked against the `mcap` library above), the same messages give the same file,
    byte for byte: records, sequence numbers (each channel's from 0, in its order), chunks
    and indexes. Then the sequences, read back, count each channel's messages from 0."""
    record, _, _, reader = traced
    written = io.BytesIO()
    mcap_writer.write_trial(written, record, f.scene(), f.BEHAVIOURS)
    summary = make_reader(io.BytesIO(written.getvalue())).get_summary()
    again = io.BytesIO()
    mcap = mcap_writer._McapFile(again, mcap_writer.LIBRARY, mcap_writer._compressor(), "zstd")
    for metadata in make_reader(io.BytesIO(written.getvalue())).iter_metadata():
        mcap.add_metadata(metadata.name, metadata.metadata)
    for schema in sorted(summary.schemas.values(), key=lambda s: s.id):
        assert mcap.register_schema(schema.name, schema.encoding, schema.data) == schema.id
    for channel in sorted(summary.channels.values(), key=lambda c: c.id):
        assert mcap.register_channel(channel.topic, channel.message_encoding,
                                     channel.schema_id) == channel.id
    listed = list(make_reader(io.BytesIO(written.getvalue())).iter_messages(
        log_time_order=False))
    for start in range(0, len(listed), 700):  # batches that cut across the writer's blocks
        batch = listed[start:start + 700]
        mcap.add_messages(np.array([c.id for _, c, _ in batch]),
                          np.array([m.log_time for _, _, m in batch]),
                          [m.data for _, _, m in batch])
    mcap.finish()
    assert again.getvalue() == written.getvalue()
    sequences: dict[int, list[int]] = {}
    for _, channel, message in listed:
        assert message.publish_time == message.log_time
        sequences.setdefault(channel.id, []).append(message.sequence)
    assert all(s == list(range(len(s))) for s in sequences.values())
    assert len(sequences) == len(summary.channels) > 5
