"""The engine: behaviour, determinism and batch independence (docs/architecture.md)."""

import numpy as np
import pytest

from pipeline.contract import EVENT_KINDS, RunSpec
from pipeline.simulate.engine import Batch, run_batch, visit_window


class Collect:
    """A sink that keeps every record."""

    def __init__(self):
        self.trials, self.runs = [], []

    def trial(self, record):
        self.trials.append(record)

    def run_end(self, record):
        self.runs.append(record)


def runs(condition, learning, size, worlds, trials, steps=300):
    return tuple(
        RunSpec("foraging", "test", condition, learning, size, w, trials, (("trial_steps", steps),))
        for w in worlds
    )


def go(specs, seed=3, cuts=None):
    sink = Collect()
    trials = specs[0].trials
    cuts = cuts or [trials]
    state, start = None, 0
    for stop in cuts:
        state = run_batch(Batch(specs, seed), sink, start, stop, state)
        start = stop
    return sink


def same(a, b):
    assert [(r.run.run_id, r.trial, r.performance, r.metrics) for r in a.trials] == [
        (r.run.run_id, r.trial, r.performance, r.metrics) for r in b.trials
    ]
    for x, y in zip(a.trials, b.trials, strict=True):
        for k in x.events:
            assert np.array_equal(x.events[k], y.events[k])
    for x, y in zip(a.runs, b.runs, strict=True):
        assert np.array_equal(x.visits, y.visits)
        if x.final_policy is not None:
            assert np.array_equal(x.final_policy, y.final_policy)


def test_one_homogeneous_robot_delivers_in_a_ten_minute_trial():
    sink = go(runs("homogeneous", False, 1, [0], 1, steps=3000))
    rec = sink.trials[0]
    assert rec.performance >= 5
    assert rec.metrics["deliveries"] == rec.performance
    assert rec.metrics["pickups"] >= rec.performance


@pytest.mark.parametrize("condition, learning", [("territorial", False), ("shaped", True)])
def test_same_seed_same_bits_and_batch_independence(condition, learning):
    batch = go(runs(condition, learning, 3, range(8), 2))
    for w in (0, 5):
        alone = go(runs(condition, learning, 3, [w], 2))
        mine = Collect()
        mine.trials = [r for r in batch.trials if r.run.world == w]
        mine.runs = [r for r in batch.runs if r.run.world == w]
        same(mine, alone)
    same(batch, go(runs(condition, learning, 3, range(8), 2)))


def test_segments_resume_with_the_same_bits():
    specs = runs("global", True, 2, [0, 1], 4)
    same(go(specs), go(specs, cuts=[1, 3, 4]))


def test_a_different_seed_gives_a_different_trial():
    a = go(runs("homogeneous", False, 2, [0], 1), seed=1)
    b = go(runs("homogeneous", False, 2, [0], 1), seed=2)
    assert not np.array_equal(a.trials[0].events["step"], b.trials[0].events["step"])


def test_records_carry_events_policies_visits_and_traces():
    specs = runs("local", True, 2, [0], 3, steps=200)
    sink = Collect()
    run_batch(Batch(specs, 0), sink, 0, 3, None, trace=lambda t: t == 2)
    assert [r.trial for r in sink.trials] == [0, 1, 2]
    kinds = {EVENT_KINDS[k] for r in sink.trials for k in r.events["kind"]}
    assert {"switch", "policy_change"} <= kinds
    changes = sum(r.metrics["policy_changes"] for r in sink.trials)
    assert changes == sum(
        (r.events["kind"] == EVENT_KINDS.index("policy_change")).sum() for r in sink.trials
    )
    run = sink.runs[0]
    assert run.final_policy.shape == (2, 512) and run.roles is None
    assert run.visits.sum() == 2 * 200 * visit_window(3)
    tr = sink.trials[2].trace
    assert sink.trials[0].trace is None
    assert tr.robot_xy.shape == (200, 2, 2) and tr.object_xy.shape == (200, 40, 2)
    assert tr.behaviour.shape == (200, 2) and tr.object_kind.tolist() == [0] * 20 + [1] * 20


@pytest.mark.slow
def test_four_local_learners_improve_over_100_trials():
    sink = go(runs("local", True, 4, [0], 100, steps=3000))
    perf = np.array([r.performance for r in sink.trials])
    assert perf[-20:].mean() > perf[:20].mean()


def test_a_block_of_several_kinds_logs_as_its_kinds_one_by_one():
    """A task's events of several kinds in one add ((names, index) kinds, foraging's step) give
    each world the events, kinds and order that adding them kind by kind gives."""
    from pipeline.simulate.engine import _EventLog

    names = ("pickup", "drop", "delivery")
    index = np.array([0, 0, 1, 2, 2])  # pickups, then drops, then deliveries
    b, n = np.array([0, 2, 1, 0, 2]), np.array([3, 1, 0, 3, 4])
    a, v = np.array([5, 6, 7, 5, 8]), np.array([0, 1, 0, 0, 1])
    one, kind_by_kind = _EventLog(), _EventLog()
    for log in (one, kind_by_kind):
        log.add(4, "switch", np.array([1, 0]), np.array([2, 3]), np.array([0, 2]),
                np.array([2, 4]))
    one.add(4, (names, index), b, n, a, v)
    for k, name in enumerate(names):
        pick = index == k
        kind_by_kind.add(4, name, b[pick], n[pick], a[pick], v[pick])
    one.add(np.array([6, 7]), (names, np.array([2, 1])), np.array([2, 2]), np.array([0, 1]),
            np.array([9, 9]), np.array([1, 0]))
    kind_by_kind.add(np.array([6]), "delivery", np.array([2]), np.array([0]), np.array([9]),
                     np.array([1]))
    kind_by_kind.add(np.array([7]), "drop", np.array([2]), np.array([1]), np.array([9]),
                     np.array([0]))
    got, want = one.per_world(3), kind_by_kind.per_world(3)
    for w in range(3):
        for column in ("step", "robot", "kind", "a", "b"):
            assert got[w][column].dtype == want[w][column].dtype
            assert got[w][column].tolist() == want[w][column].tolist()
    assert [EVENT_KINDS[k] for k in got[2]["kind"]] == ["pickup", "delivery", "delivery", "drop"]
