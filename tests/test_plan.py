"""Plan: runs, batches and segments (docs/architecture.md, "The pipeline": Plan)."""

from __future__ import annotations

import pytest

from pipeline import tasks
from pipeline.study import spec as studies
from pipeline.study.plan import (
    TASKS_PER_CPU,
    batch_size_for,
    group_names,
    make_plan,
    next_batches,
    run_groups,
    segments,
)


def test_segments_cover_every_trial_once() -> None:
    assert segments(10, 4) == ((0, 4), (4, 8), (8, 10))
    assert segments(3, 5) == ((0, 3),)
    assert segments(1, 1) == ((0, 1),)


def test_runs_expand_every_condition_size_and_world() -> None:
    s = studies.load("full-study")
    groups = run_groups(s)
    runs = [r for g in groups for r in g]
    foraging = 3 * 8 * 5 + 3 * 8 * 5 + 2 * 2 * 5
    soccer = 2 * 10 + 10 * 10 + 3 * 10 + 10 + 10  # simplified, gamma, human, 2 x control
    movement = 4 * 8 * 5 + 2 * 8 * 5  # fixed formations, local and global learners (8.4, 8.5)
    assert len(runs) == foraging + soccer + movement
    assert len({r.run_id for r in runs}) == len(runs)
    # 69,500 foraging and soccer trials + 8,000 fixed and 24,000 learning movement trials
    assert sum(r.trials for r in runs) == s.total_trials() == 101_500
    for g in groups:  # one experiment, size, kind and world parameters; all its conditions
        assert len({tasks.batch_key(r) for r in g}) == 1
        assert len({(r.variant, r.team_size, r.world) for r in g}) == len(g)
        mixed = g[0].learning and tasks.get(g[0].task).mixes_team_sizes
        assert mixed or len({r.team_size for r in g}) == 1
    # foraging's learning runs of every team size share one group (`MIXED_TEAM_SIZES`), in
    # (reward, team size, world) order; its hand-coded runs keep one group per size
    learning = next(g for g in groups if g[0].experiment == "learning" and g[0].learning)
    assert [(r.condition, r.team_size, r.world) for r in learning] == [
        (c, n, w) for c in ("local", "global", "shaped") for n in range(1, 9) for w in range(5)]
    assert [len(g) for g in groups if g[0].experiment == "hand-coded"] == [15] * 8
    assert "foraging.learning.n1-8" in group_names(groups)
    # gamma (a reward parameter) and the opponent are per-world parameters of soccer's: each
    # sweep is one group, every value in it; a swept world parameter still splits groups
    gamma = [g for g in groups if g[0].experiment == "soccer-robocup-gamma"]
    assert len(gamma) == 1 and len(gamma[0]) == 100
    assert sorted({dict(r.sweep)["touch_gamma"] for r in gamma[0]}) == pytest.approx(
        [0.1 * k for k in range(1, 11)])
    human = [g for g in groups if g[0].experiment == "soccer-robocup-human"]
    assert len(human) == 1 and {dict(r.sweep)["opponent"] for r in human[0]} == {
        "brispec", "dteam", "kechze"}


def test_plan_is_deterministic_and_json_stable() -> None:
    s = studies.load("full-study")
    a, b = make_plan(s, 3), make_plan(studies.load("full-study"), 3)
    assert a == b
    assert a.to_json() == b.to_json()
    assert a.matches(b.to_json())
    assert not a.matches(make_plan(s, 2).to_json())


def test_batches_split_worlds_evenly_with_stable_ids() -> None:
    s = studies.load("full-study")
    plan = make_plan(s, 6)
    first = [b for b in plan.batches if b.batch_id.startswith("foraging.hand-coded.n1.")]
    assert [b.batch_id for b in first] == [  # 3 teams x 5 worlds in 3 batches of 5
        "foraging.hand-coded.n1.r0-4",
        "foraging.hand-coded.n1.r5-9",
        "foraging.hand-coded.n1.r10-14",
    ]
    assert [(r.condition, r.world) for r in first[1].runs] == [
        ("territorial", w) for w in range(5)]
    assert len({b.batch_id for b in plan.batches}) == len(plan.batches)
    assert plan.trials() == s.total_trials()
    whole = make_plan(s, 20)
    # foraging: hand-coded 8 sizes, learning 3 rewards x 8 sizes x 5 worlds in one group (team
    # sizes mix) cut into 6 batches of 20, the lab's hand-coded 2 sizes and its learners of
    # both sizes; soccer: simplified, 10 gamma values x 10 worlds in 5 batches of 20 and 3
    # human-designed opponents x 10 in 2 of 15 (per-world parameters share a group), 2 control
    # rows; movement: fixed x 8 sizes, learning 2 rewards x 8 sizes x 5 worlds in 4 batches of
    # 20; a batch per group of at most 20
    assert len(whole.batches) == 8 + 6 + 3 + (1 + 5 + 2 + 2) + 8 + 4
    gamma = [b for b in whole.batches if b.experiment == "soccer-robocup-gamma"]
    assert [len(b.runs) for b in gamma] == [20] * 5
    learning = [b for b in whole.batches if b.experiment == "learning"]
    assert [len(b.runs) for b in learning] == [20] * 6
    assert [r.team_size for r in learning[0].runs] == [n for n in (1, 2, 3, 4) for _ in range(5)]
    lab = [b.batch_id for b in whole.batches if b.experiment == "lab"]
    assert lab == ["foraging.lab.n1.r0-4", "foraging.lab.n1-2.r0-9", "foraging.lab.n2.r0-4"]


def test_batch_size_leaves_several_tasks_per_cpu() -> None:
    s = studies.load("full-study")
    runs = sum(len(g) for g in run_groups(s))
    assert batch_size_for(s, 1) == 120  # the largest group: foraging's learners, 8 sizes
    for cpus in (1, 2, 16, 64, 1000):
        size = batch_size_for(s, cpus)
        batches = len(make_plan(s, size).batches)
        assert batches >= min(TASKS_PER_CPU * cpus, runs)
        if size < 120:
            assert len(make_plan(s, size + 1).batches) < TASKS_PER_CPU * cpus
    assert batch_size_for(s, 1000) == 1


def test_learners_batch_at_most_batch_worlds_of_every_team_size() -> None:
    """On two CPUs the batch size is 120, but foraging's learners (3 rewards x 8 team sizes x 5
    worlds, one group) are cut at BATCH_WORLDS: 3 batches of 40, one reward each, every team
    size in each; movement's (2 rewards) in 2; soccer's gamma sweep keeps its one batch of
    100."""
    from sim.tasks import foraging

    s = studies.load("full-study")
    plan = make_plan(s, batch_size_for(s, 2))
    learning = [b for b in plan.batches if b.experiment == "learning"]
    assert foraging.BATCH_WORLDS == 40
    assert [b.batch_id for b in learning] == [
        "foraging.learning.n1-8.r0-39", "foraging.learning.n1-8.r40-79",
        "foraging.learning.n1-8.r80-119"]
    for b, reward in zip(learning, ("local", "global", "shaped"), strict=True):
        assert {r.condition for r in b.runs} == {reward}
        assert [r.team_size for r in b.runs] == [n for n in range(1, 9) for _ in range(5)]
    gamma = [b for b in plan.batches if b.experiment == "soccer-robocup-gamma"]
    assert [len(b.runs) for b in gamma] == [100]
    movement = [b for b in plan.batches if b.experiment == "movement-learning"]
    assert [b.batch_id for b in movement] == [
        "movement.movement-learning.n1-8.r0-39", "movement.movement-learning.n1-8.r40-79"]
    assert [{r.condition for r in b.runs} for b in movement] == [{"local"}, {"global"}]


def test_segments_follow_segment_trials_and_training() -> None:
    s = studies.load("full-study")
    plan = make_plan(s, 5)
    by_id = {b.batch_id: b for b in plan.batches}
    hand = by_id["foraging.hand-coded.n3.r10-14"]
    assert {r.condition for r in hand.runs} == {"colour"}
    assert hand.segments == ((0, 25), (25, 50), (50, 75), (75, 100))
    lab = by_id["foraging.lab.n1-2.r5-9"]  # the lab's learners, both team sizes in one group
    assert {(r.condition, r.team_size) for r in lab.runs} == {("local", 2)}
    assert lab.segments[-1] == (300, 305) and len(lab.segments) == 13
    assert dict(lab.runs[0].params)["evaluation_trials"] == 5
    assert by_id["foraging.lab.n1.r0-4"].segments == ((0, 5),)


def test_scale_shrinks_the_plan() -> None:
    small = make_plan(studies.load("full-study", scale=0.2), 5)
    # one world: 3 conditions a hand-coded group, 1 in the lab's hand-coded groups, its
    # learners of 2 sizes in one; the learners of 3 rewards x 8 sizes in batches of 5 (4)
    assert {len(b.runs) for b in small.batches if b.runs[0].task == "foraging"} == {
        1, 2, 3, 4, 5}
    # 2 control runs, simplified soccer's 2 rewards x 2 runs, 3 opponents x 2 runs in 2 batches
    # of 3, 10 gammas x 2 runs in 4 batches of 5
    assert {len(b.runs) for b in small.batches if b.runs[0].task == "soccer"} == {2, 3, 4, 5}
    hand = next(b for b in small.batches if b.experiment == "hand-coded")
    assert hand.segments == ((0, 20),)
    assert small.trials() == studies.load("full-study", scale=0.2).total_trials()


def test_cost_grows_with_team_and_batch_size() -> None:
    plan = make_plan(studies.load("full-study"), 5)
    by_id = {b.batch_id: b for b in plan.batches}
    one = by_id["foraging.hand-coded.n1.r10-14"]
    eight = by_id["foraging.hand-coded.n8.r10-14"]
    assert 0 < one.cost() < eight.cost()
    assert sum(one.cost(k) for k in range(len(one.segments))) == pytest.approx(one.cost())
    traced, untraced = one.cost(0), one.cost(1)
    assert traced > untraced
    untraced_plan = make_plan(studies.load("full-study", trace="none"), 5)
    assert untraced_plan.batches[0].cost(0) == pytest.approx(untraced)


def test_next_batches_keep_started_ones_going_then_costliest_first() -> None:
    plan = make_plan(studies.load("full-study"), 5)
    done = {b.batch_id: 0 for b in plan.batches}
    first = next_batches(plan, done, set(), 2)
    # the simplified-soccer learners: the longest chains (their games last longest)
    assert [b.batch_id for b in first] == [
        "soccer.soccer-simplified.n4.r0-4",
        "soccer.soccer-simplified.n4.r5-9",
    ]
    assert min(b.cost() for b in first) >= max(
        b.cost() for b in plan.batches if b.experiment != "soccer-simplified")
    done[first[0].batch_id] = 1
    again = next_batches(plan, done, {first[1].batch_id}, 1)
    assert again == [first[0]]
    assert next_batches(plan, done, set(), 0) == []
    finished = {b.batch_id: len(b.segments) for b in plan.batches}
    assert next_batches(plan, finished, set(), 4) == []
