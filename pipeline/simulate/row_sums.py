"""A world's reward sum over its own robots, with numpy's bits whatever batch it is in (the
engine's cycle and its compiled trials, `pipeline.simulate.compiled_trial`, both add with it)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def add_row_sums(x: np.ndarray, robots: np.ndarray, active: np.ndarray,
                 out: np.ndarray) -> None:
    """out[b] += the sum of x[b, :robots[b]] times active[b] (x (B, N) float64, robots (B,),
    active (B,) bool), each row summed as numpy sums the rows of a (K, robots[b]) array: in
    order from 0.0 under 8 values, else 0.0 plus numpy's pairwise blocks of 8 (numpy 2.4, rows
    of up to its block of 128 values), so that a world's reward sum has the same bits whatever
    team sizes share its batch (tested against numpy)."""
    for b in range(x.shape[0]):
        n = robots[b]
        if n < 8:
            total = 0.0
            for i in range(n):
                total += x[b, i]
        else:
            r0, r1, r2, r3 = x[b, 0], x[b, 1], x[b, 2], x[b, 3]
            r4, r5, r6, r7 = x[b, 4], x[b, 5], x[b, 6], x[b, 7]
            i = 8
            while i < n - n % 8:
                r0 += x[b, i]
                r1 += x[b, i + 1]
                r2 += x[b, i + 2]
                r3 += x[b, i + 3]
                r4 += x[b, i + 4]
                r5 += x[b, i + 5]
                r6 += x[b, i + 6]
                r7 += x[b, i + 7]
                i += 8
            total = 0.0 + (((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)))  # from 0.0
            while i < n:
                total += x[b, i]
                i += 1
        out[b] += total * (1.0 if active[b] else 0.0)
