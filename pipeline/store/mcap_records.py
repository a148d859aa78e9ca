"""MCAP Message records written by one compiled kernel (the MCAP format's "Message" record;
issue 12, "fast replays").

A replay's chunks are almost all Message records: a 31-byte header (opcode 0x05, the record's
length, channel id, sequence number, log and publish time, all little-endian) and the message's
bytes. `place_messages` writes K of them where they lie in the chunks' records (one buffer a
call of `pipeline.store.mcap_writer._McapFile.add_parts`, which then hands each chunk a
contiguous slice of it), each channel's sequence numbers counted on from where its last call
left them: no per-message objects, slices or joins.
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


@njit("void(uint8[::1], uint8[::1])", cache=True)
def copy_bytes(to: np.ndarray, source: np.ndarray) -> None:
    """source's bytes into `to` (as long). A loop over two views, which LLVM vectorises (17
    times a loop indexing the whole buffers, 4 times a slice assignment, which takes 2 s longer
    to compile)."""
    for j in range(len(source)):
        to[j] = source[j]


@njit("void(uint8[::1], uint8[::1], int64[::1], int64[::1], int64[::1], int64[::1], "
      "int64[::1])", cache=True)
def _place(out: np.ndarray, data: np.ndarray, bounds: np.ndarray, at: np.ndarray,
           channels: np.ndarray, times: np.ndarray, next_sequence: np.ndarray) -> None:
    """Message p's record (its data data[bounds[p]:bounds[p + 1]]) at out[at[p]:], p = 0..K-1
    in that order, each channel's sequence numbers counted on in next_sequence."""
    for p in range(len(at)):
        a, c, n = at[p], channels[p], bounds[p + 1] - bounds[p]
        out[a] = MESSAGE_OPCODE
        _little(out, a + 1, np.uint64(n + HEADER_BYTES - 9), 8)
        _little(out, a + 9, np.uint64(c), 2)
        _little(out, a + 11, np.uint64(next_sequence[c]), 4)
        next_sequence[c] += 1
        _little(out, a + 15, np.uint64(times[p]), 8)
        _little(out, a + 23, np.uint64(times[p]), 8)
        copy_bytes(out[a + HEADER_BYTES:a + HEADER_BYTES + n], data[bounds[p]:bounds[p + 1]])


def place_messages(out: np.ndarray, data: np.ndarray, bounds: np.ndarray, at: np.ndarray,
                   channels: np.ndarray, times: np.ndarray, next_sequence: np.ndarray) -> None:
    """The Message records of K messages written into `out` (uint8), record p from out[at[p]]
    (HEADER_BYTES of header, then its data), visited in the order given: each channel's
    sequence numbers are counted on from next_sequence ((C + 1,) int64 by channel id, advanced
    in place), so a channel's messages must come in their order.

    data: uint8, message p being data[bounds[p]:bounds[p + 1]] ((K + 1,) ints); at, channels,
    times: (K,) ints (log time = publish time, ns).
    """
    def ints(values: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(values, dtype=np.int64)

    if not data.flags.writeable:  # (the kernel's one signature takes writable arrays)
        data = data.copy()
    _place(out, np.ascontiguousarray(data, dtype=np.uint8), ints(bounds), ints(at),
           ints(channels), ints(times), next_sequence)
