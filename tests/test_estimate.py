"""Time left from the plan's cost model corrected by measured segment times, scheduled as the
driver schedules (`pipeline.study.estimate`), on hand-computed cases."""

from __future__ import annotations

import pytest

from pipeline.study import estimate
from pipeline.study import spec as studies
from pipeline.study.estimate import BatchWork, TimeLeft, from_plan, shape
from pipeline.study.plan import make_plan

FORAGING_2 = shape("foraging", [2, 2], True)
FORAGING_4 = shape("foraging", [4], True)
SOCCER = shape("soccer", [4], False)


def _two_batches(workers: int) -> TimeLeft:
    """Batch a (experiment e1): segments of 2 and 2 cost units; b (e2): one of 3."""
    return TimeLeft({"a": BatchWork("e1", FORAGING_2, [2.0, 2.0], [0, 1]),
                     "b": BatchWork("e2", FORAGING_4, [3.0], [0])}, workers)


def test_shape_names_mixed_team_sizes_as_a_range() -> None:
    assert shape("foraging", [2, 4, 2], True) == ("foraging", "2-4", 3, True)
    assert FORAGING_2 == ("foraging", 2, 2, True)


def test_one_worker_runs_the_costliest_batch_first_then_keeps_it_going() -> None:
    # a (4 units) before b (3): a0 0-2, a1 2-4 (started batches first), b 4-7
    assert _two_batches(1).seconds_left() == (7.0, {"e1": 4.0, "e2": 7.0})


def test_two_workers_are_bounded_by_the_longest_chain() -> None:
    # a0 0-2 and b 0-3 side by side, then a1 2-4: 4 s, not the 3.5 s of 7 units over 2 workers
    assert _two_batches(2).seconds_left() == (4.0, {"e1": 4.0, "e2": 3.0})


def test_measured_segments_scale_their_shape_then_their_task() -> None:
    est = _two_batches(1)
    est.measured("a", 0, 4.0)  # twice the model: a1 takes 4 s; b, another foraging shape, 6 s
    assert est.scale(FORAGING_2) == est.scale(FORAGING_4) == 2.0
    assert est.scale(SOCCER) == 2.0  # no soccer measured: all segments' ratio
    assert est.seconds_left() == (10.0, {"e1": 4.0, "e2": 10.0})
    est.batches["c"] = BatchWork("e2", FORAGING_4, [1.0, 1.0], [1])
    est.measured("c", 0, 0.5)  # its own shape now: 0.5 s a unit; the task's pooled ratio 4.5/3
    assert est.scale(FORAGING_4) == 0.5
    assert est.scale(FORAGING_2) == 2.0
    assert est.scale(SOCCER) == pytest.approx(4.5 / 3)


def test_a_segment_in_flight_counts_its_seconds_and_bounds_the_ratio() -> None:
    est = _two_batches(2)
    # a0 has run 1.5 s of its 2: 0.5 s left, then a1 2 s; b has run 1 s of 3
    assert est.seconds_left({"a": 1.5, "b": 1.0}) == (2.5, {"e1": 2.5, "e2": 2.0})
    # until both workers have run a foraging learning segment, one in flight may be a
    # worker's first, which compiles: no sign
    assert est.scale(FORAGING_4, {"b": 6.0}) == 1.0
    est.warmed[("foraging", True)] = 2  # each worker has run its first foraging learning one
    # b has run 6 s, twice its cost: counted as if it ended now, its shape and its task take
    # 2 s a unit (b has a tenth of its 6 s left), and so does a, unmeasured, of the same task:
    # 8 s; a soccer shape, of no task measured, takes the study's ratio, 2 s a unit too
    assert est.scale(FORAGING_4, {"b": 6.0}) == est.scale(FORAGING_2, {"b": 6.0}) == 2.0
    assert est.scale(SOCCER, {"b": 6.0}) == 2.0
    assert est.scale(FORAGING_2, {"b": 2.0}) == 1.0  # within its predicted time: no sign
    total, each = est.seconds_left({"b": 6.0})
    assert total == pytest.approx(8.0) and each["e2"] == pytest.approx(0.6)
    est.measured("a", 0, 1.0)  # its own shape measured at half the model: a1 takes 1 s
    assert est.seconds_left({"b": 8.0})[1] == pytest.approx({"e1": 1.0, "e2": 0.8})


def test_nothing_left_is_zero() -> None:
    est = _two_batches(2)
    for bid, k, s in (("a", 0, 2.0), ("a", 1, 2.0), ("b", 0, 3.0)):
        est.measured(bid, k, s)
    assert est.seconds_left() == (0.0, {})


def test_from_plan_reads_the_manifest_batches_and_earlier_records() -> None:
    plan = make_plan(studies.load("smoke"), batch_size=2)
    batches = plan.to_json()["batches"]
    first = batches[0]
    left = {b["id"]: range(len(b["segments"])) for b in batches}
    left[first["id"]] = range(1, len(first["segments"]))
    cost = first["segment_costs"][0]
    est = from_plan(batches, left, {first["id"]: {0: 3 * cost}}, workers=1)
    assert est.batches[first["id"]].started and est.batches[first["id"]].left == list(
        left[first["id"]])
    assert est.scale(est.batches[first["id"]].shape) == pytest.approx(3.0)
    total, each = est.seconds_left()
    # one worker: the whole of what is left, one after another, at each shape's ratio
    expected = sum(c * est.scale(est.batches[b["id"]].shape)
                   for b in batches for k, c in enumerate(b["segment_costs"])
                   if k in left[b["id"]])
    assert total == pytest.approx(expected)
    assert set(each) == {b["experiment"] for b in batches}


def test_record_seconds_are_the_done_segments_recorded_times() -> None:
    from pipeline.store.integrity import SegmentHealth

    health = [SegmentHealth(done=True, state_ok=True, record={"seconds": 30.0, "warm": False}),
              SegmentHealth(done=True, state_ok=True, record={"seconds": 2.0, "warm": True}),
              SegmentHealth(done=True, state_ok=True, record={}),
              SegmentHealth()]
    assert estimate.record_seconds(health) == {0: 30.0, 1: 2.0}
