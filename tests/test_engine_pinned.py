"""Foraging's results pinned to the bit for a fixed seed (issue 9: the task interface must not
change them). The digest covers every trial's performance and metrics, every event, the visit
profiles, final policies and the traced steps of a hand-coded and a learning batch. A deliberate
change to the foraging model changes it: update PINNED then, and say why in the commit.

History: issue 12's compiled kernels (sums in object order, lengths as sqrt(x^2 + y^2) instead of
numpy's hypot) changed the last bits of the schemas, hence every trajectory after a few cycles;
the tables of a fixed study agree with the earlier code's within their confidence intervals
(README, "Performance")."""

from __future__ import annotations

import hashlib

import numpy as np
from test_engine import Collect

from pipeline.contract import RunSpec
from pipeline.simulate.engine import Batch, run_batch

PINNED = "b56724373046212d3b6cc56a0cf34ad281d8517dee6c4330b37cf96d5cb92122"


def _digest(sink: Collect) -> str:
    h = hashlib.sha256()
    for r in sink.trials:
        h.update(repr((r.run.run_id, r.trial, r.performance, sorted(r.metrics.items()))).encode())
        for key in sorted(r.events):
            h.update(key.encode() + np.ascontiguousarray(r.events[key]).tobytes())
        if r.trace is not None:
            for array in (r.trace.robot_xy, r.trace.behaviour, r.trace.state, r.trace.reward):
                h.update(np.ascontiguousarray(array).tobytes())
    for r in sink.runs:
        h.update(r.run.run_id.encode() + r.visits.tobytes())
        if r.final_policy is not None:
            h.update(r.final_policy.tobytes())
    return h.hexdigest()


def test_foraging_results_are_pinned() -> None:
    sink = Collect()
    for condition, learning in (("territorial", False), ("shaped", True)):
        runs = tuple(RunSpec("foraging", "pin", condition, learning, 3, w, 3,
                             (("trial_steps", 250),)) for w in (0, 1))
        state = run_batch(Batch(runs, 11), sink, 0, 2, trace=lambda k: k == 1)
        run_batch(Batch(runs, 11), sink, 2, 3, state)
    assert _digest(sink) == PINNED
