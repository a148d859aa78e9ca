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
    # its own shape now at 0.5 s a unit; the task's pooled ratio 4.5 / 3 = 1.5; each shape is
    # drawn toward the task's by one of its segments: (0.5 + 1 x 1.5) / (1 + 1) and
    # (4 + 2 x 1.5) / (2 + 2)
    est.measured("c", 0, 0.5)
    assert est.scale(FORAGING_4) == pytest.approx(1.0)
    assert est.scale(FORAGING_2) == pytest.approx(1.75)
    assert est.scale(SOCCER) == pytest.approx(1.5)


def test_an_unmeasured_shape_borrows_from_its_task_and_kind_then_its_kind() -> None:
    hand = shape("foraging", [8], False)
    est = TimeLeft({"a": BatchWork("e1", FORAGING_2, [1.0, 1.0], [0, 1]),
                    "h": BatchWork("e1", hand, [1.0, 1.0], [0, 1]),
                    "x": BatchWork("e2", FORAGING_4, [1.0], [0])}, 1)
    est.measured("a", 0, 3.0)  # learning: 3 s a unit
    est.measured("h", 0, 0.5)  # hand-coded: 0.5 s a unit
    # the study's 3.5 / 2 = 1.75; the learners' (3 + 1.75) / 2 = 2.375 (their one segment
    # against the study's); foraging's learners (3 + 2.375) / 2; another learning shape of
    # foraging takes that, not the study's
    assert est.scale(FORAGING_4) == pytest.approx(2.6875)
    assert est.scale(shape("foraging", [4], False)) == pytest.approx((0.5 + 1.125) / 2)
    # a hand-coded soccer shape, its task unmeasured: the hand-coded teams' (0.5 + 1.75) / 2
    assert est.scale(SOCCER) == pytest.approx(1.125)
    assert est.scale(shape("soccer", [4], True)) == pytest.approx(2.375)


def test_a_cold_segment_counts_only_while_no_warm_one_is_measured() -> None:
    est = _two_batches(1)
    est.measured("a", 0, 20.0, warm=False)  # a worker's first: compiling, 10 s a unit
    assert est.scale(FORAGING_2) == est.scale(SOCCER) == 10.0  # the study's, cold
    est.measured("b", 0, 3.0)  # warm, another shape of the task: 1 s a unit
    assert est.scale(FORAGING_2) == est.scale(SOCCER) == 1.0  # its compiling is no rate
    est.measured("a", 1, 4.0)  # the study 7 / 5; its shape (4 + 2 x 1.4) / (2 + 2)
    assert est.scale(FORAGING_2) == pytest.approx(1.7)


def test_a_segment_in_flight_counts_its_seconds_and_bounds_the_ratio() -> None:
    est = _two_batches(2)
    # a0 has run 1.5 s of its 2: 0.5 s left, then a1 2 s; b has run 1 s of 3
    assert est.seconds_left({"a": 1.5, "b": 1.0}) == (2.5, {"e1": 2.5, "e2": 2.0})
    # until both workers have run a foraging learning segment, one in flight may be a
    # worker's first, which compiles: no sign
    assert est.scale(FORAGING_4, {"b": 6.0}) == 1.0
    est.warmed[("foraging", True)] = 2  # each worker has run its first foraging learning one
    # b has run 6 s, twice its cost: counted as if it ended now, its shape and its task take
    # 2 s a unit (b keeps a quarter of its 6 s so far: 1.5 s), and so does a, unmeasured, of
    # the same task: 8 s; a soccer shape, of no task measured, takes the study's ratio, 2 s a
    # unit too
    assert est.scale(FORAGING_4, {"b": 6.0}) == est.scale(FORAGING_2, {"b": 6.0}) == 2.0
    assert est.scale(SOCCER, {"b": 6.0}) == 2.0
    assert est.scale(FORAGING_2, {"b": 2.0}) == 1.0  # within its predicted time: no sign
    total, each = est.seconds_left({"b": 6.0})
    assert total == pytest.approx(8.0) and each["e2"] == pytest.approx(1.5)
    # a's shape measured at half the model; with b's 8 s in flight its task's ratio is 9 / 5,
    # so a1 takes 2 x (1 + 2 x 1.8) / (2 + 2) = 2.3 s; b keeps a quarter of its 8 s
    est.measured("a", 0, 1.0)
    assert est.seconds_left({"b": 8.0})[1] == pytest.approx({"e1": 2.3, "e2": 2.0})


def test_each_segment_left_adds_the_drivers_measured_gap() -> None:
    est = _two_batches(1)
    assert est.gap() == 0.0
    est.measured("a", 0, 2.0, wall=2.5)  # 0.5 s beyond its worker's 2 s
    # a1 and b at 1 s a unit, each 0.5 s more: 2.5 + 3.5
    assert est.gap() == 0.5
    assert est.seconds_left() == (6.0, {"e1": 2.5, "e2": 6.0})
    est.measured("a", 1, 2.0, wall=1.9)  # never below its worker's time
    assert est.gap() == 0.25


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
    est = from_plan(batches, left, {first["id"]: {0: (3 * cost, True)}}, workers=1)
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
    assert estimate.record_seconds(health) == {0: (30.0, False), 1: (2.0, True)}
