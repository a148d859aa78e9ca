"""Cooperative movement through the engine (issue 10): a learner's choice holds for the whole
trial, at most one policy change per robot and trial, terminal rewards, determinism whatever
the batch or the segments, the records, and bad parameters refused by the CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_engine import Collect, go, same
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.contract import EVENT_KINDS, RunSpec
from pipeline.simulate.engine import Batch, run_batch
from sim.tasks import movement as m

SHORT = {"field_length": 30.0, "obstacle_zone_start": 10.0, "obstacle_zone_end": 25.0,
         "obstacles": 12}
"""A shorter field (trials of ~45 s) with the thesis's obstacle density kept roughly."""


def movement_runs(condition, learning, size, worlds, trials, **params):
    pairs = tuple(sorted({**SHORT, **params}.items()))
    return tuple(RunSpec("movement", "test", condition, learning, size, w, trials, pairs)
                 for w in worlds)


def test_a_learners_choice_holds_for_the_trial_and_changes_at_most_once():
    specs = movement_runs("local", True, 3, range(2), 6)
    sink = Collect()
    run_batch(Batch(specs, 5), sink, 0, 6, trace=lambda t: True)
    timeouts = 0
    switch, change = EVENT_KINDS.index("switch"), EVENT_KINDS.index("policy_change")
    crossing = EVENT_KINDS.index("crossing")
    for record in sink.trials:
        kinds = record.events["kind"]
        assert not (kinds == switch).any()  # one behaviour per robot for the whole trial
        held = record.trace.behaviour
        assert (held == held[0]).all()
        assert record.robot_metrics["formation"] == held[0].tolist()
        changes = record.events["robot"][kinds == change]
        assert len(changes) == len(set(changes.tolist())) <= 3  # at most once per robot
        assert (record.events["step"][kinds == change] == record.metrics["steps"] - 1).all()
        assert record.metrics["policy_changes"] == len(changes)
        # the terminal reward, in ms, at the last step only; 0 before
        reward = record.trace.reward
        ms = np.array(record.robot_metrics["crossing_ms"])
        own = np.where(ms < 0, 600_000.0, ms)  # a robot that did not cross: the cap
        assert (reward[:-1] == 0).all()
        assert (reward[-1] == -own).all()  # R_local: each robot's own time
        assert (kinds == crossing).sum() == (ms >= 0).sum() == record.metrics["crossed"]
        assert record.performance == -record.metrics["team_time_ms"] == -own.max()
        assert record.metrics["steps"] == np.ceil(own.max() / 200.0)
        timeouts += record.metrics["timeouts"]
    # Seen here: a line, a diamond and a column robot chase each other's sites into the
    # start corner and stay there until the cap (world 1, trial 3).
    assert timeouts == 1
    run = sink.runs[0]
    assert run.final_policy.shape == (3, 1) and run.behaviour_names == list(m.BEHAVIOURS)


def test_global_reward_is_the_team_time_for_every_robot():
    sink = Collect()
    run_batch(Batch(movement_runs("global", True, 2, [0], 2), 5), sink, 0, 2,
              trace=lambda t: True)
    for record in sink.trials:
        assert (record.trace.reward[-1] == record.performance).all()


def test_fixed_teams_cross_and_the_same_run_is_the_same_alone_in_a_batch_and_in_segments():
    batch = go(movement_runs("column", False, 4, range(3), 2))
    alone = go(movement_runs("column", False, 4, [2], 2))
    mine = Collect()
    mine.trials = [r for r in batch.trials if r.run.world == 2]
    mine.runs = [r for r in batch.runs if r.run.world == 2]
    same(mine, alone)
    for record in batch.trials:
        assert record.metrics["timeouts"] == 0 and record.performance < -40_000
    learn = go(movement_runs("local", True, 3, range(2), 4))
    same(learn, go(movement_runs("local", True, 3, range(2), 4), cuts=[1, 3, 4]))
    one = go(movement_runs("local", True, 3, [1], 4))
    assert [r.performance for r in learn.trials if r.run.world == 1] == [
        r.performance for r in one.trials]


def test_rerandomized_worlds_change_between_trials_and_stay_reproducible():
    a = go(movement_runs("no_formation", False, 2, [0], 3, rerandomize_worlds=True))
    b = go(movement_runs("no_formation", False, 2, [0], 3, rerandomize_worlds=True))
    fixed = go(movement_runs("no_formation", False, 2, [0], 3))
    same(a, b)
    assert [r.performance for r in a.trials] != [r.performance for r in fixed.trials]


STUDY = """
[study]
name = "mv"
seed = 1

[[experiment]]
name = "e"
task = "movement"
teams = ["column"]
team_sizes = [2]
worlds = 1
trials = 1

[experiment.params]
speed = -1.0
site_frame = "compass"
"""


def test_bad_movement_parameters_exit_2_with_their_key_paths(tmp_path: Path):
    path = tmp_path / "mv.toml"
    path.write_text(STUDY)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(path), "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert "experiment[0].params.speed: must be positive" in result.output
    assert "experiment[0].params.site_frame" in result.output
    assert not out.exists()
