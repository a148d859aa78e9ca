"""MCAP Message records packed by one compiled kernel (the MCAP format's "Message" record; issue
12, "fast replays").

A replay's chunks are almost all Message records: a 31-byte header (opcode 0x05, the record's
length, channel id, sequence number, log and publish time, all little-endian) and the message's
bytes. `pack_messages` writes K of them end to end into one buffer, each channel's sequence
numbers counted on from where its last call left them, so that `pipeline.store.mcap_writer`
hands its chunks contiguous slices of that buffer (no per-message objects, slices or joins).
"""

from __future__ import annotations

import numpy as np
from numba import njit

MESSAGE_OPCODE = 0x05
"""The MCAP opcode of a Message record."""

HEADER_BYTES = 31
"""A Message record's bytes before its data: opcode (1), record length (8), channel id (2),
sequence (4), log time (8), publish time (8)."""


@njit("void(uint8[::1], int64, uint64, int64)", cache=True)
def _little(out: np.ndarray, at: int, value: np.uint64, width: int) -> None:
    """`value`'s low `width` bytes, little-endian, at out[at:at + width]."""
    for b in range(width):
        out[at + b] = (value >> np.uint64(8 * b)) & np.uint64(0xFF)


@njit(cache=True)
def _pack(out: np.ndarray, data: np.ndarray, starts: np.ndarray, lengths: np.ndarray,
          channels: np.ndarray, times: np.ndarray, next_sequence: np.ndarray,
          ends: np.ndarray) -> None:
    """Records of messages p = 0..K-1 in that order into `out`, record p ending at ends[p]."""
    at = 0
    for p in range(len(starts)):
        c, n = channels[p], lengths[p]
        out[at] = MESSAGE_OPCODE
        _little(out, at + 1, np.uint64(n + HEADER_BYTES - 9), 8)
        _little(out, at + 9, np.uint64(c), 2)
        _little(out, at + 11, np.uint64(next_sequence[c]), 4)
        next_sequence[c] += 1
        _little(out, at + 15, np.uint64(times[p]), 8)
        _little(out, at + 23, np.uint64(times[p]), 8)
        at += HEADER_BYTES
        out[at:at + n] = data[starts[p]:starts[p] + n]  # (4 times a byte loop's speed)
        at += n
        ends[p] = at


def pack_messages(data: np.ndarray, starts: np.ndarray, lengths: np.ndarray,
                  channels: np.ndarray, times: np.ndarray,
                  next_sequence: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(records, ends): the Message records of K messages, in the order given, laid end to end
    (uint8; record p is records[ends[p] - HEADER_BYTES - lengths[p]:ends[p]], its data the last
    lengths[p] bytes) and (K,) int64 `ends`.

    data: uint8, message p being data[starts[p]:starts[p] + lengths[p]]; channels, times: (K,)
    ints (log time = publish time, ns); next_sequence: (C + 1,) int64 by channel id, each
    channel's next sequence number, advanced in place by the messages it gets.
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    records = np.empty(int(lengths.sum()) + HEADER_BYTES * len(lengths), dtype=np.uint8)
    ends = np.empty(len(lengths), dtype=np.int64)
    _pack(records, np.ascontiguousarray(data, dtype=np.uint8),
          np.asarray(starts, dtype=np.int64), lengths, np.asarray(channels, dtype=np.int64),
          np.asarray(times, dtype=np.int64), next_sequence, ends)
    return records, ends
