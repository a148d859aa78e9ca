"""The replay's binary channels: the compiled encoders give the bytes the protobuf library's
own serializer gives for the same values (signed zeros, negative states, empty lists, times at
0 and past a second included), and the schemas decode them from the file's schema alone."""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.records import Schema

from pipeline.store import protobuf_messages as pb


def _values(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Doubles with the cases a serializer treats apart: +0.0 (left out), -0.0 (written),
    integers, tiny and large values."""
    pool = np.array([0.0, -0.0, 1.0, -2.5, 1e-300, 3.7e12, np.pi])
    out = rng.normal(0, 5, shape)
    pick = rng.random(shape) < 0.3
    out[pick] = rng.choice(pool, int(pick.sum()))
    return out


def _stamp(message, ns: int) -> None:
    message.seconds, message.nanos = ns // 10**9, ns % 10**9


def test_frame_transforms_are_what_protobuf_serializes():
    rng = np.random.default_rng(1)
    n, robots = 40, 5
    ns = np.concatenate(([0, 999_999_999, 10**9], rng.integers(0, 10**13, n - 3)))
    xy, heading = _values(rng, (n, robots, 2)), _values(rng, (n, robots))
    names = ["world", *(f"robot/{i}" for i in range(robots - 1)), "r" * 200]  # (a long one:
    # a length of two bytes)
    ours = pb.frame_transforms(ns, xy, heading, pb.strings(names)).messages()
    assert len(ours) == n
    for s in range(n):
        expected = FrameTransforms()
        for i in range(robots):
            t = expected.transforms.add()
            _stamp(t.timestamp, int(ns[s]))
            t.parent_frame_id, t.child_frame_id = "world", names[i + 1]
            t.translation.x, t.translation.y = xy[s, i]
            t.rotation.z, t.rotation.w = np.sin(heading[s, i] / 2), np.cos(heading[s, i] / 2)
        assert ours[s] == expected.SerializeToString(), s


def test_robot_states_are_what_protobuf_serializes():
    rng = np.random.default_rng(2)
    n, robots = 30, 4
    ns = rng.integers(0, 10**12, n)
    step = np.arange(n)
    reward = _values(rng, (n, robots))
    behaviour = rng.integers(-1, 3, (n, robots))  # -1: none
    state = rng.integers(-3, 200, (n, robots))
    ours = pb.robot_states(ns, step, behaviour, state, reward).messages()
    cls = pb.robot_states_class()
    for s in range(n):
        expected = cls()
        _stamp(expected.timestamp, int(ns[s]))
        expected.step = s
        for i in range(robots):
            r = expected.robots.add()
            r.robot, r.behaviour = i, behaviour[s, i]
            r.state, r.reward = state[s, i], reward[s, i]
        assert ours[s] == expected.SerializeToString(), s
        assert cls.FromString(ours[s]).robots[3].state == state[s, 3]


def test_sphere_updates_are_what_protobuf_serializes():
    rng = np.random.default_rng(3)
    count, ids = 25, ["objects/red", "objects/" + "b" * 150, "targets"]  # (one id long)
    spheres = 200
    entity = rng.integers(0, count * len(ids), spheres)
    entity[:5] = 0  # several in one entity; many entities stay empty
    x, y = _values(rng, spheres), _values(rng, spheres)
    look = rng.integers(0, 3, spheres)
    z, size, colour = _values(rng, 3), _values(rng, (3, 3)), rng.random((3, 4))
    ns = rng.integers(1, 10**12, count)
    ours = pb.sphere_updates(ns, pb.strings(ids), pb.strings(["world"]), entity, x, y, look, z,
                             size, colour).messages()
    for u in range(count):
        expected = SceneUpdate()
        for j, name in enumerate(ids):
            e = expected.entities.add()
            _stamp(e.timestamp, int(ns[u]))
            e.frame_id, e.id = "world", name
            e.lifetime.SetInParent()  # present, 0: lives until replaced
            for p in np.flatnonzero(entity == u * len(ids) + j):  # in their given order
                s, k = e.spheres.add(), look[p]
                s.pose.position.x, s.pose.position.y, s.pose.position.z = x[p], y[p], z[k]
                s.pose.orientation.w = 1.0
                s.size.x, s.size.y, s.size.z = size[k]
                s.color.r, s.color.g, s.color.b, s.color.a = colour[k]
        assert ours[u] == expected.SerializeToString(), u


def test_stamped_messages_are_what_protobuf_serializes():
    """A message whose field 1 is its time, the rest serialized once: foxglove.Log as is, and
    a SceneEntity wrapped as a SceneUpdate's one entity."""
    rng = np.random.default_rng(4)
    logs = [Log(level=2, message=f"pickup object {k}", name=f"robot/{k}") for k in range(3)]
    entities = [SceneUpdate().entities.add(id=f"robot/{k}", frame_id="world") for k in range(3)]
    ns = np.concatenate(([0, 10**9], rng.integers(0, 10**13, 20)))
    rows = rng.integers(0, 3, len(ns))
    ours_logs = pb.stamped(ns, rows, pb.strings([m.SerializeToString() for m in logs])).messages()
    ours_updates = pb.stamped(ns, rows, pb.strings([e.SerializeToString() for e in entities]),
                              wrap=2).messages()
    for u, t in enumerate(ns.tolist()):
        log = Log()
        log.CopyFrom(logs[rows[u]])
        _stamp(log.timestamp, t)
        log.timestamp.SetInParent()
        assert ours_logs[u] == log.SerializeToString(), u
        update = SceneUpdate()
        entity = update.entities.add()
        entity.CopyFrom(entities[rows[u]])
        _stamp(entity.timestamp, t)
        entity.timestamp.SetInParent()
        assert ours_updates[u] == update.SerializeToString(), u


@pytest.mark.parametrize("name", ["foxglove.FrameTransforms", "foxglove.SceneUpdate",
                                  "balch.RobotStates"])
def test_a_schema_record_alone_decodes_its_messages(name):
    """The reader's decoder is built from the schema record's FileDescriptorSet only."""
    frames = pb.strings(["world", "robot/0"])
    data = {
        "foxglove.FrameTransforms": lambda: pb.frame_transforms(
            np.array([5]), np.array([[[1.5, -2.0]]]), np.array([[0.3]]), frames).messages()[0],
        "foxglove.SceneUpdate": lambda: pb.sphere_updates(
            np.array([5]), pb.strings(["a"]), pb.strings(["world"]), np.array([0]),
            np.array([1.5]), np.array([2.0]), np.array([0]), np.array([0.1]), np.ones((1, 3)),
            np.ones((1, 4))).messages()[0],
        "balch.RobotStates": lambda: pb.robot_states(
            np.array([5]), np.array([7]), np.array([[2]]), np.array([[-1]]),
            np.array([[0.5]])).messages()[0],
    }[name]()
    schema = Schema(id=1, name=name, encoding=pb.SCHEMA_ENCODING, data=pb.schema_data(name))
    decoded = pb.decoder(schema, pb.MESSAGE_ENCODING)(data)
    assert decoded.DESCRIPTOR.full_name == name
    if name == "balch.RobotStates":
        assert (decoded.step, decoded.robots[0].behaviour, decoded.robots[0].state,
                decoded.robots[0].reward) == (7, 2, -1, 0.5)
    elif name == "foxglove.FrameTransforms":
        assert decoded.transforms[0].translation.x == 1.5
    else:
        assert decoded.entities[0].spheres[0].pose.position.y == 2.0


def test_as_dict_gives_every_field_by_its_proto_name():
    """As `json_format.MessageToDict` with proto names and default-valued fields, but times as
    {seconds, nanos}, enums as numbers and a nested message never set as its defaults."""
    from google.protobuf import json_format

    update = SceneUpdate()
    entity = update.entities.add(id="a", frame_id="world")
    entity.spheres.add().pose.position.x = 1.5
    entity.timestamp.SetInParent()
    ours = pb.as_dict(update)
    theirs = json_format.MessageToDict(update, preserving_proto_field_name=True,
                                       always_print_fields_with_no_presence=True)
    assert ours["entities"][0]["timestamp"] == {"seconds": 0, "nanos": 0}
    for got in (ours, theirs):
        sphere = got["entities"][0]["spheres"][0]
        assert sphere["pose"]["position"] == {"x": 1.5, "y": 0.0, "z": 0.0}
        assert got["entities"][0]["cubes"] == [] and got["deletions"] == []
    assert set(ours["entities"][0]) == set(theirs["entities"][0]) | {"lifetime"}
    assert ours["entities"][0]["lifetime"] == {"seconds": 0, "nanos": 0}
    assert pb.as_dict(Log(level=2))["level"] == 2
