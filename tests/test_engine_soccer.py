"""Robot soccer through the engine (the task interface, issue 9): both teams in one world, games
that end at different steps in different worlds, determinism whatever the batch or the segments,
and what the records carry (thesis chapter 7, docs/model.md section 4)."""

from __future__ import annotations

import numpy as np
import pytest
from test_engine import Collect, go, same

from pipeline.contract import EVENT_KINDS, RunSpec
from pipeline.simulate.engine import Batch, run_batch


def soccer_runs(condition: str, learning: bool, size: int, worlds, trials: int,
                **params) -> tuple[RunSpec, ...]:
    pairs = tuple(sorted({"trial_seconds": 20.0, **params}.items()))
    return tuple(RunSpec("soccer", "test", condition, learning, size, w, trials, pairs)
                 for w in worlds)


@pytest.mark.parametrize("condition, learning", [("control", False), ("touch", True)])
def test_a_run_is_the_same_alone_in_a_batch_and_across_segments(condition, learning):
    batch = go(soccer_runs(condition, learning, 3, range(3), 3, touch_gamma=0.5))
    alone = go(soccer_runs(condition, learning, 3, [1], 3, touch_gamma=0.5))
    mine = Collect()
    mine.trials = [r for r in batch.trials if r.run.world == 1]
    mine.runs = [r for r in batch.runs if r.run.world == 1]
    same(mine, alone)
    same(batch, go(soccer_runs(condition, learning, 3, range(3), 3, touch_gamma=0.5),
                   cuts=[1, 3]))


def test_simplified_games_end_at_their_last_goal_and_stop_costing_steps():
    specs = soccer_runs("global", True, 4, range(3), 1, domain="simplified", q_init="zero",
                        goals_to_end=3)
    sink = go(specs)
    for record in sink.trials:
        m = record.metrics
        assert m["goals_for"] + m["goals_against"] == 3 and m["capped"] == 0
        assert record.performance == m["goals_for"] - m["goals_against"]
        goals = np.isin(record.events["kind"], [EVENT_KINDS.index("goal"),
                                                EVENT_KINDS.index("own_goal")])
        assert goals.sum() == 3
        assert record.events["step"].max() == m["steps"] - 1  # nothing after the last goal
    assert len({r.metrics["steps"] for r in sink.trials}) > 1  # the games ended apart


def test_records_carry_both_teams_touches_and_a_two_state_policy():
    specs = soccer_runs("touch", True, 5, [0], 2)
    sink = Collect()
    run_batch(Batch(specs, 4), sink, 0, 2, trace=lambda t: t == 1)
    record = sink.trials[1]
    assert record.trace.robot_xy.shape == (400, 10, 2)  # 20 s at 0.05 s, both teams
    assert record.trace.object_xy.shape == (400, 1, 2)
    assert (record.trace.reward[:, 5:] == 0).all()  # the opponent does not learn
    assert len(record.robot_metrics["touches"]) == 10
    assert record.metrics["steps"] == 400
    scene = record.trace.scene
    assert scene.origin == pytest.approx((-1.37, -0.7625))
    assert scene.robot_teams == [0] * 5 + [1] * 5
    run = sink.runs[0]
    assert run.final_policy.shape == (5, 2) and set(run.final_policy.ravel()) <= {0, 1, 2}
    assert run.behaviour_names == ["move_to_ball", "get_behind_ball", "move_to_backfield"]
    assert run.visits.sum() == 5 * 400
