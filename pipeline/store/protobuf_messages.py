"""The replays' messages: protobuf schemas and compiled encoders (docs/architecture.md, "Per-step
streams"; issue 12, "fast replays").

Every channel of a replay is protobuf: `foxglove.FrameTransforms`, `foxglove.SceneUpdate` and
`foxglove.Log` as Foxglove defines them (`foxglove-schemas-protobuf`, the ecosystem's own), and
`balch.RobotStates` (`ROBOT_STATES_PROTO`, below). Each channel's schema record carries its
FileDescriptorSet (schema encoding `protobuf`), so Foxglove and the `mcap` readers decode the
messages from the file alone (`decoder`, `dict_decoder`).

The messages written every step (`/tf`, `/robots`, `/scene`) and the objects lying still
(`/objects/<kind>`) are encoded by numba kernels a block of steps at a time, straight from the
trace's numpy columns: no message objects, no text. A message of which only the timestamp
changes (a robot's entity, an event's log) is serialized once by the protobuf library and
written with each message's timestamp before it (`stamped`: the timestamp is field 1 of both).
Each message is written front to back, a nested message's length counted from its values
before its content is written (a double is 9 bytes or none, a varint's size is known), in one
pass; writing backwards (the last field first, each length prefixed once its content is
written, as upb encodes) took four times as long (0.8 ms where 0.2 ms for 1024 steps of 8
robots' `/tf`), its primitives compiled apart and called, not inlined. The bytes are what
the protobuf library's `SerializeToString` gives for the same values (fields in number order,
a scalar equal to its default left out, every nested message present):
tests/test_protobuf_messages.py checks it value for value. Doubles are written in full (the
Parquet `steps` table holds the same values); a double enters a kernel as its bit pattern
(uint64), so +0.0 (bits 0) is the one left out. The kernels' messages come back packed in
their buffer (`Packed`), as the MCAP writer copies them into its chunks.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import (
    descriptor_pb2,
    descriptor_pool,
    message_factory,
    timestamp_pb2,
)
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set
from numba import njit

SCHEMA_ENCODING = "protobuf"
MESSAGE_ENCODING = "protobuf"

ROBOT_STATES_PROTO = """\
syntax = "proto3";
package balch;
import "google/protobuf/timestamp.proto";

// One robot at one control step. Its pose is on /tf (frame robot/<i>), its behaviour's
// name in the file's `behaviours` metadata and its entity on /scene/robot/<i>.
message RobotState {
  uint32 robot = 1;
  int32 behaviour = 5;        // index of the active behaviour (assemblage)
  int32 state = 7;            // perceptual state
  double reward = 8;
  reserved 2, 3, 4, 6;        // x, y, heading, behaviour_name: written here before 2026-12-14
  reserved "x", "y", "heading", "behaviour_name";
}

// Every robot of the team at one control step.
message RobotStates {
  google.protobuf.Timestamp timestamp = 1;
  uint32 step = 2;
  repeated RobotState robots = 3;
}
"""
"""The `/robots` schema, as .proto text (the descriptor `_robot_states_file` builds)."""

_U64 = np.uint64


# The tags the kernels write, (field << 3) | wire type (VAR 0: a varint, F64 1: a double, LEN 2:
# a string or nested message), as typed ints: a Python int passed to a helper is a literal, and
# numba compiles the helper once per literal value.
_VAR_1 = np.int64(0x08)
_F64_1 = np.int64(0x09)
_LEN_1 = np.int64(0x0A)
_VAR_2 = np.int64(0x10)
_F64_2 = np.int64(0x11)
_LEN_2 = np.int64(0x12)
_F64_3 = np.int64(0x19)
_LEN_3 = np.int64(0x1A)
_F64_4 = np.int64(0x21)
_VAR_5 = np.int64(0x28)
_VAR_7 = np.int64(0x38)
_F64_8 = np.int64(0x41)
_LEN_9 = np.int64(0x4A)


def _robot_states_file() -> descriptor_pb2.FileDescriptorProto:
    """`ROBOT_STATES_PROTO` as a FileDescriptorProto."""
    f = descriptor_pb2.FieldDescriptorProto
    file = descriptor_pb2.FileDescriptorProto(
        name="balch/RobotStates.proto", package="balch", syntax="proto3",
        dependency=["google/protobuf/timestamp.proto"])
    state = file.message_type.add(name="RobotState")
    for number, name, kind in ((1, "robot", f.TYPE_UINT32), (5, "behaviour", f.TYPE_INT32),
                               (7, "state", f.TYPE_INT32), (8, "reward", f.TYPE_DOUBLE)):
        state.field.add(name=name, number=number, type=kind, label=f.LABEL_OPTIONAL,
                        json_name=name)
    for number in (2, 3, 4, 6):
        state.reserved_range.add(start=number, end=number + 1)
    state.reserved_name.extend(["x", "y", "heading", "behaviour_name"])
    states = file.message_type.add(name="RobotStates")
    states.field.add(name="timestamp", number=1, type=f.TYPE_MESSAGE, label=f.LABEL_OPTIONAL,
                     type_name=".google.protobuf.Timestamp", json_name="timestamp")
    states.field.add(name="step", number=2, type=f.TYPE_UINT32, label=f.LABEL_OPTIONAL,
                     json_name="step")
    states.field.add(name="robots", number=3, type=f.TYPE_MESSAGE, label=f.LABEL_REPEATED,
                     type_name=".balch.RobotState", json_name="robots")
    return file


@functools.cache
def robot_states_class() -> type:
    """The generated message class of `balch.RobotStates` (its own descriptor pool)."""
    pool = descriptor_pool.DescriptorPool()
    timestamp = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.DESCRIPTOR.CopyToProto(timestamp)
    pool.Add(timestamp)
    pool.Add(_robot_states_file())
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("balch.RobotStates"))


@functools.cache
def schema_data(name: str) -> bytes:
    """The FileDescriptorSet (serialised) of message `name`: foxglove.FrameTransforms,
    foxglove.SceneUpdate, foxglove.Log or balch.RobotStates, with every file it imports."""
    classes = {"foxglove.FrameTransforms": FrameTransforms, "foxglove.SceneUpdate": SceneUpdate,
               "foxglove.Log": Log}
    if name in classes:
        return build_file_descriptor_set(classes[name]).SerializeToString()
    if name == "balch.RobotStates":
        return build_file_descriptor_set(robot_states_class()).SerializeToString()
    raise KeyError(f"no protobuf schema named {name!r}")


def decoder(schema: Any, message_encoding: str) -> Callable[[bytes], Any] | None:
    """A function from a message's bytes to its decoded protobuf message, built from the schema
    record alone (as any MCAP reader does); None where the channel is not protobuf."""
    return DecoderFactory().decoder_for(message_encoding, schema)


def as_dict(message: Any) -> dict[str, Any]:
    """A message's content as JSON-like data: a JSON message (a dict, as `message_decoder`
    reads it) as it is; a protobuf one with every field by its proto name, a default-valued
    scalar, an empty list and a nested message never set (as its defaults) included, nested
    messages as dicts (a time as {"seconds", "nanos"}), enums as their numbers.
    (`json_format.MessageToDict` is three times slower, and gives times as text.)"""
    if isinstance(message, dict):
        return message
    out = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        if field.message_type is not None:
            out[field.name] = ([as_dict(v) for v in value] if field.is_repeated
                               else as_dict(value))
        else:
            out[field.name] = list(value) if field.is_repeated else value
    return out


def message_decoder(schema: Any, message_encoding: str) -> Callable[[bytes], Any]:
    """A function from a message's bytes to the message, for a channel of either encoding: a
    JSON message as json.loads reads it, a protobuf one as its class (`decoder`)."""
    if message_encoding == "json":
        return json.loads
    decode = decoder(schema, message_encoding)
    if decode is None:
        raise ValueError(f"cannot decode messages encoded {message_encoding!r}")
    return decode


def dict_decoder(schema: Any, message_encoding: str) -> Callable[[bytes], dict[str, Any]]:
    """`message_decoder`, its message turned into JSON-like data (`as_dict`)."""
    decode = message_decoder(schema, message_encoding)
    return lambda data: as_dict(decode(data))


# --- the writer's primitives (numba) ---------------------------------------------------------
#
# Each writes a field at buf[pos:] and returns where it ends; a nested message's length is
# counted (`_size`, `_uint_size`, `_time_size`) before its content is written. A tag is one
# byte (every field number here is below 16: `_VAR_1` and the like). They carry no explicit
# signature: compiled with the kernel that calls them, LLVM inlines them (an explicit signature
# compiles a function apart, and every call stays a call: what made the backward writer four
# times slower); numba's own inline="always" ran as fast and compiled 1.2 s longer. Their int
# arguments are typed (the tags, the first position), never literals: numba would compile a
# helper once per literal value (20 copies, 0.9 s more on a fresh install).


@njit(cache=True)
def _size(value: np.uint64) -> int:
    """Bytes of `value` as a varint."""
    n = 1
    value >>= _U64(7)
    while value:
        n += 1
        value >>= _U64(7)
    return n


@njit(cache=True)
def _varint(buf: np.ndarray, pos: int, value: np.uint64) -> int:
    """`value` as a varint at pos."""
    while value >= _U64(0x80):
        buf[pos] = (value & _U64(0x7F)) | _U64(0x80)
        value >>= _U64(7)
        pos += 1
    buf[pos] = value
    return pos + 1


@njit(cache=True)
def _uint(buf: np.ndarray, pos: int, tag: int, value: np.uint64) -> int:
    """A varint field (uint32, int32, int64, enum) of one-byte `tag`, left out where 0 (its
    default); it takes `_uint_size` bytes."""
    if value == 0:
        return pos
    buf[pos] = tag
    return _varint(buf, pos + 1, value)


@njit(cache=True)
def _uint_size(value: np.uint64) -> int:
    """Bytes of a varint field of `value` (0 where left out)."""
    return 1 + _size(value) if value else 0


@njit(cache=True)
def _double(buf: np.ndarray, pos: int, tag: int, bits: np.uint64) -> int:
    """A double field of one-byte `tag` from its bit pattern (9 bytes), left out where +0.0
    (bits 0, its default)."""
    if bits == 0:
        return pos
    buf[pos] = tag
    for i in range(8):
        buf[pos + 1 + i] = (bits >> _U64(8 * i)) & _U64(0xFF)
    return pos + 9


@njit(cache=True)
def _head(buf: np.ndarray, pos: int, tag: int, length: int) -> int:
    """The tag and length prefix of a length-delimited field (a string, a nested message)."""
    buf[pos] = tag
    return _varint(buf, pos + 1, _U64(length))


@njit(cache=True)
def _text_size(n: int) -> int:
    """Bytes of a string field of n bytes (0 where left out, empty)."""
    return 1 + _size(_U64(n)) + n if n else 0


@njit(cache=True)
def _copy(buf: np.ndarray, pos: int, table: np.ndarray, start: int, n: int) -> int:
    """table[start:start + n] at pos (a loop over two views, which LLVM vectorises; a slice
    assignment compiles slowly)."""
    to, source = buf[pos:pos + n], table[start:start + n]
    for j in range(n):
        to[j] = source[j]
    return pos + n


@njit(cache=True)
def _time_size(sec: np.uint64, nsec: np.uint64) -> int:
    """Bytes of a google.protobuf.Timestamp's content {seconds = 1, nanos = 2}."""
    return (1 + _size(sec) if sec else 0) + (1 + _size(nsec) if nsec else 0)


@njit(cache=True)
def _time(buf: np.ndarray, pos: int, tag: int, sec: np.uint64, nsec: np.uint64) -> int:
    """A google.protobuf.Timestamp (or Duration) field of one-byte `tag`, present even where
    both are 0 (2 + `_time_size` bytes: the content is under 128)."""
    buf[pos] = tag
    buf[pos + 1] = _time_size(sec, nsec)
    pos += 2
    if sec:
        buf[pos] = 0x08
        pos = _varint(buf, pos + 1, sec)
    if nsec:
        buf[pos] = 0x10
        pos = _varint(buf, pos + 1, nsec)
    return pos


# --- the messages ------------------------------------------------------------------------------


@njit(cache=True)
def _frame_transforms(buf: np.ndarray, sec: np.ndarray, nsec: np.ndarray, x: np.ndarray,
                      y: np.ndarray, qz: np.ndarray, qw: np.ndarray, frames: np.ndarray,
                      frames_at: np.ndarray, starts: np.ndarray) -> int:
    """foxglove.FrameTransforms of n steps written from buf[0]; returns where the last ends
    (message s is buf[starts[s]:starts[s + 1]]).

    sec, nsec: (n,) each step's time; x, y, qz, qw: (n, N) bits of each robot's position and
    heading quaternion (0, 0, qz, qw); frames: the parent frame (entry 0) and robot i's frame
    (entry i + 1), as `strings` tables them.
    FrameTransforms: transforms 1. FrameTransform: timestamp 1, parent_frame_id 2,
    child_frame_id 3, translation 4 (Vector3 x 1, y 2, z 3), rotation 5 (Quaternion x 1, y 2,
    z 3, w 4).
    """
    pos = np.int64(0)  # (typed: a literal 0 would compile the helpers once more)
    n, robots = x.shape
    parent = frames_at[1] - frames_at[0]
    for s in range(n):
        starts[s] = pos
        stamp = 2 + _time_size(sec[s], nsec[s])
        for i in range(robots):
            child = frames_at[i + 2] - frames_at[i + 1]
            moved = (9 if x[s, i] else 0) + (9 if y[s, i] else 0)
            turned = (9 if qz[s, i] else 0) + (9 if qw[s, i] else 0)
            size = stamp + _text_size(parent) + _text_size(child) + 2 + moved + 2 + turned
            pos = _head(buf, pos, _LEN_1, size)
            pos = _time(buf, pos, _LEN_1, sec[s], nsec[s])
            if parent:
                pos = _copy(buf, _head(buf, pos, _LEN_2, parent), frames, frames_at[0], parent)
            if child:
                pos = _copy(buf, _head(buf, pos, _LEN_3, child), frames, frames_at[i + 1], child)
            buf[pos], buf[pos + 1] = 0x22, moved
            pos = _double(buf, pos + 2, _F64_1, x[s, i])
            pos = _double(buf, pos, _F64_2, y[s, i])
            buf[pos], buf[pos + 1] = 0x2A, turned
            pos = _double(buf, pos + 2, _F64_3, qz[s, i])
            pos = _double(buf, pos, _F64_4, qw[s, i])
    starts[n] = pos
    return pos


@njit(cache=True)
def _robot_states(buf: np.ndarray, sec: np.ndarray, nsec: np.ndarray, step: np.ndarray,
                  behaviour: np.ndarray, state: np.ndarray, reward: np.ndarray,
                  starts: np.ndarray) -> int:
    """balch.RobotStates (`ROBOT_STATES_PROTO`) of n steps, written as `_frame_transforms`
    writes. sec, nsec, step: (n,); reward: (n, N) bits; behaviour, state: (n, N) as uint64 (an
    int32 below 0 is written sign-extended, as protobuf writes it).
    RobotStates: timestamp 1, step 2, robots 3. RobotState: robot 1, behaviour 5, state 7,
    reward 8."""
    pos = np.int64(0)  # (typed: a literal 0 would compile the helpers once more)
    n, robots = reward.shape
    for s in range(n):
        starts[s] = pos
        pos = _time(buf, pos, _LEN_1, sec[s], nsec[s])
        pos = _uint(buf, pos, _VAR_2, step[s])
        for i in range(robots):
            size = (_uint_size(_U64(i)) + _uint_size(behaviour[s, i])
                    + _uint_size(state[s, i]) + (9 if reward[s, i] else 0))
            buf[pos], buf[pos + 1] = 0x1A, size  # (under 128: at most 3 + 11 + 11 + 9)
            pos = _uint(buf, pos + 2, _VAR_1, _U64(i))
            pos = _uint(buf, pos, _VAR_5, behaviour[s, i])
            pos = _uint(buf, pos, _VAR_7, state[s, i])
            pos = _double(buf, pos, _F64_8, reward[s, i])
    starts[n] = pos
    return pos


@njit(cache=True)
def _sphere_updates(buf: np.ndarray, sec: np.ndarray, nsec: np.ndarray, ids: np.ndarray,
                    ids_at: np.ndarray, frame: np.ndarray, frame_at: np.ndarray,
                    spheres_at: np.ndarray, x: np.ndarray, y: np.ndarray, look: np.ndarray,
                    z: np.ndarray, size: np.ndarray, colour: np.ndarray,
                    starts: np.ndarray) -> int:
    """foxglove.SceneUpdate messages of E entities each, every entity a list of spheres, written
    as `_frame_transforms` writes.

    sec, nsec: (U,) each message's time (also its entities' timestamp); ids: entity j's id
    (a `strings` table of E); frame: the entities' frame (a table of one); spheres_at: (U E + 1,)
    entity j of message u holds spheres spheres_at[u E + j] to spheres_at[u E + j + 1]; x, y:
    (S,) bits of each sphere's centre; look: (S,) its row of z (L,), size (L, 3) and colour
    (L, 4) (bits). Every entity lives until replaced (lifetime present, 0), is not frame-locked
    and has no metadata. SceneUpdate: entities 2. SceneEntity: timestamp 1, frame_id 2, id 3,
    lifetime 4, spheres 9; SpherePrimitive: pose 1 (Pose: position 1, orientation 2), size 2,
    color 3 (r 1, g 2, b 3, a 4); the orientation is the identity (w = 1).
    """
    one = _U64(0x3FF0000000000000)  # 1.0
    looks = len(z)
    lift = np.zeros(looks, dtype=np.int64)  # each look's bytes of z, of its size, its colour
    scale = np.zeros(looks, dtype=np.int64)
    tint = np.zeros(looks, dtype=np.int64)
    for k in range(looks):
        lift[k] = 9 if z[k] else 0
        for c in range(3):
            scale[k] += 9 if size[k, c] else 0
        for c in range(4):
            tint[k] += 9 if colour[k, c] else 0
    pos = np.int64(0)  # (typed: a literal 0 would compile the helpers once more)
    count = len(sec)
    entities = len(ids_at) - 1
    framed = frame_at[1] - frame_at[0]
    for u in range(count):
        starts[u] = pos
        stamp = 2 + _time_size(sec[u], nsec[u])
        for j in range(entities):
            e = u * entities + j
            named = ids_at[j + 1] - ids_at[j]
            spheres = 0
            for p in range(spheres_at[e], spheres_at[e + 1]):
                k = look[p]
                centre = (9 if x[p] else 0) + (9 if y[p] else 0) + lift[k]
                inner = 2 + (2 + centre + 2 + 9) + 2 + scale[k] + 2 + tint[k]
                spheres += 1 + _size(_U64(inner)) + inner
            entity = stamp + _text_size(framed) + _text_size(named) + 2 + spheres
            pos = _head(buf, pos, _LEN_2, entity)
            pos = _time(buf, pos, _LEN_1, sec[u], nsec[u])
            if framed:
                pos = _copy(buf, _head(buf, pos, _LEN_2, framed), frame, frame_at[0], framed)
            if named:
                pos = _copy(buf, _head(buf, pos, _LEN_3, named), ids, ids_at[j], named)
            buf[pos], buf[pos + 1] = 0x22, 0  # lifetime 0: until replaced
            pos += 2
            for p in range(spheres_at[e], spheres_at[e + 1]):
                k = look[p]
                centre = (9 if x[p] else 0) + (9 if y[p] else 0) + lift[k]
                pose = 2 + centre + 2 + 9  # (each part under 128 bytes: one-byte lengths)
                pos = _head(buf, pos, _LEN_9, 2 + pose + 2 + scale[k] + 2 + tint[k])
                buf[pos], buf[pos + 1], buf[pos + 2], buf[pos + 3] = 0x0A, pose, 0x0A, centre
                pos = _double(buf, pos + 4, _F64_1, x[p])
                pos = _double(buf, pos, _F64_2, y[p])
                pos = _double(buf, pos, _F64_3, z[k])
                buf[pos], buf[pos + 1] = 0x12, 9  # the orientation
                pos = _double(buf, pos + 2, _F64_4, one)
                buf[pos], buf[pos + 1] = 0x12, scale[k]
                pos += 2
                for c in range(3):
                    pos = _double(buf, pos, 0x09 + 8 * c, size[k, c])
                buf[pos], buf[pos + 1] = 0x1A, tint[k]
                pos += 2
                for c in range(4):
                    pos = _double(buf, pos, 0x09 + 8 * c, colour[k, c])
    starts[count] = pos
    return pos


@njit(cache=True)
def _stamped(buf: np.ndarray, sec: np.ndarray, nsec: np.ndarray, rows: np.ndarray,
             table: np.ndarray, table_at: np.ndarray, wrap: int, starts: np.ndarray) -> int:
    """Messages whose first field is a timestamp, written as `_frame_transforms` writes: message
    u is field 1, a google.protobuf.Timestamp (sec[u], nsec[u]), followed by entry rows[u] of a
    table of the other fields already serialized (as `strings` tables them); where wrap > 0, it
    is itself field `wrap` (below 16) of an outer message with no other field (a SceneUpdate's
    one entity)."""
    pos = np.int64(0)  # (typed: a literal 0 would compile the helpers once more)
    count = len(sec)
    for u in range(count):
        starts[u] = pos
        k = rows[u]
        start, size = table_at[k], table_at[k + 1] - table_at[k]
        if wrap > 0:
            pos = _head(buf, pos, (wrap << 3) | 2, 2 + _time_size(sec[u], nsec[u]) + size)
        pos = _time(buf, pos, _LEN_1, sec[u], nsec[u])
        pos = _copy(buf, pos, table, start, size)
    starts[count] = pos
    return pos


# --- from numpy columns to messages ------------------------------------------------------------


def strings(texts: list[str] | list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """A table of strings (or of bytes) as the kernels take it: their (UTF-8) bytes joined,
    (K + 1,) bounds."""
    encoded = [t.encode() if isinstance(t, str) else t for t in texts]
    at = np.zeros(len(encoded) + 1, dtype=np.int64)
    at[1:] = np.cumsum([len(e) for e in encoded])
    return np.frombuffer(b"".join(encoded), dtype=np.uint8).copy(), at


def bits(values: Any) -> np.ndarray:
    """Doubles as the kernels take them: their bit patterns (uint64, same shape)."""
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


def _signed(values: Any) -> np.ndarray:
    """Ints as the kernels take them: as uint64, a negative one sign-extended (two's
    complement), as protobuf writes an int32 or int64."""
    return np.asarray(values, dtype=np.int64).astype(np.uint64)


class Packed(NamedTuple):
    """Messages laid end to end: message p is data[bounds[p]:bounds[p + 1]].

    data: (bytes,) uint8; bounds: (K + 1,) int64, from 0 to len(data).
    """

    data: np.ndarray
    bounds: np.ndarray

    @classmethod
    def of(cls, messages: list[bytes]) -> Packed:
        """Messages given one by one, packed."""
        bounds = np.zeros(len(messages) + 1, dtype=np.int64)
        bounds[1:] = np.cumsum([len(m) for m in messages])
        return cls(np.frombuffer(b"".join(messages), dtype=np.uint8), bounds)

    def __len__(self) -> int:
        return len(self.bounds) - 1

    def part(self, first: int, last: int) -> Packed:
        """Messages first to last - 1."""
        low = int(self.bounds[first])
        return Packed(self.data[low:int(self.bounds[last])], self.bounds[first:last + 1] - low)

    def messages(self) -> list[bytes]:
        """The messages one by one."""
        data, bounds = self.data.tobytes(), self.bounds.tolist()
        return [data[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _packed(buf: np.ndarray, end: int, starts: np.ndarray) -> Packed:
    """The messages a kernel wrote into buf, from its start to `end`."""
    return Packed(buf[:end], starts)


def _times(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(seconds, nanoseconds) of times in ns, as uint64."""
    ns = np.asarray(ns, dtype=np.int64)
    return (ns // 1_000_000_000).astype(np.uint64), (ns % 1_000_000_000).astype(np.uint64)


def frame_transforms(ns: np.ndarray, xy: np.ndarray, heading: np.ndarray,
                     frames: tuple[np.ndarray, np.ndarray]) -> Packed:
    """Each step's foxglove.FrameTransforms: robot i's frame (`frames` entry i + 1) in the
    parent frame (entry 0) at its position, turned by its heading about z. ns: (n,) the steps'
    times; xy: (n, N, 2); heading: (n, N) radians."""
    n, robots = heading.shape
    half = np.asarray(heading, dtype=float) / 2
    sec, nsec = _times(ns)
    longest = int(np.diff(frames[1]).max())  # a frame's name: each transform holds two
    buf = np.empty(n * robots * (80 + 2 * longest) + 64, dtype=np.uint8)
    starts = np.empty(n + 1, dtype=np.int64)
    xy = np.asarray(xy, dtype=float)
    end = _frame_transforms(buf, sec, nsec, bits(xy[..., 0]), bits(xy[..., 1]),
                              bits(np.sin(half)), bits(np.cos(half)), *frames, starts)
    return _packed(buf, end, starts)


def robot_states(ns: np.ndarray, step: np.ndarray, behaviour: np.ndarray, state: np.ndarray,
                 reward: np.ndarray) -> Packed:
    """Each step's balch.RobotStates. ns, step: (n,); behaviour, state, reward: (n, N)."""
    n, robots = np.shape(reward)
    sec, nsec = _times(ns)
    buf = np.empty(n * (robots * 40 + 40) + 64, dtype=np.uint8)
    starts = np.empty(n + 1, dtype=np.int64)
    end = _robot_states(buf, sec, nsec, np.asarray(step, dtype=np.uint64), _signed(behaviour),
                          _signed(state), bits(reward), starts)
    return _packed(buf, end, starts)


def sphere_updates(ns: np.ndarray, ids: tuple[np.ndarray, np.ndarray],
                   frame: tuple[np.ndarray, np.ndarray], entity: np.ndarray, x: np.ndarray,
                   y: np.ndarray, look: np.ndarray, z: np.ndarray, size: np.ndarray,
                   colour: np.ndarray) -> Packed:
    """foxglove.SceneUpdate messages, one at each of U times `ns`, each with entities ids (E:
    `strings`) in `frame`, entity j of message u holding the spheres whose `entity` is u E + j
    in their given order (S spheres: (S,) entity, centre x, y, look; a look's z (L,), size
    (L, 3) and colour (L, 4) rgba)."""
    count, entities = len(ns), len(ids[1]) - 1
    entity = np.asarray(entity, dtype=np.int64)
    order = np.argsort(entity, kind="stable")
    spheres_at = np.searchsorted(entity[order], np.arange(count * entities + 1))
    sec, nsec = _times(ns)
    tail = len(ids[0]) + entities * (48 + len(frame[0]))
    buf = np.empty(len(entity) * 140 + count * (tail + 8) + 64, dtype=np.uint8)
    starts = np.empty(count + 1, dtype=np.int64)
    end = _sphere_updates(buf, sec, nsec, *ids, *frame, spheres_at, bits(np.asarray(x)[order]),
                            bits(np.asarray(y)[order]), np.asarray(look, dtype=np.int64)[order],
                            bits(z), bits(size), bits(colour), starts)
    return _packed(buf, end, starts)


def stamped(ns: np.ndarray, rows: np.ndarray, rest: tuple[np.ndarray, np.ndarray],
            wrap: int = 0) -> Packed:
    """Messages of a type whose field 1 is its timestamp (foxglove.Log, a SceneEntity), each
    the time ns[u] followed by entry rows[u] of `rest` (a `strings` table of the messages'
    other fields, serialized once per distinct message); wrapped as field `wrap` of an outer
    message where wrap > 0 (2: a SceneUpdate of that one entity)."""
    count = len(ns)
    sec, nsec = _times(ns)
    rows = np.asarray(rows, dtype=np.int64)
    longest = int(np.diff(rest[1]).max()) if len(rest[1]) > 1 else 0
    buf = np.empty(count * (longest + 40) + 64, dtype=np.uint8)
    starts = np.empty(count + 1, dtype=np.int64)
    end = _stamped(buf, sec, nsec, rows, *rest, wrap, starts)
    return _packed(buf, end, starts)
