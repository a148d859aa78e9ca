"""Wide batches (issue: performance): the worlds of one batch may hold different conditions and
learner variants, and each world's records are bit for bit those of the world run alone."""

from dataclasses import replace

import numpy as np
import pytest

from pipeline.contract import RunSpec
from pipeline.simulate.engine import Batch, run_batch
from tests.test_engine import Collect, same


def spec(task, condition, learning, size, world, trials, **params):
    return RunSpec(task, "test", condition, learning, size, world, trials,
                   tuple(sorted(params.items())))


def alone_vs_together(specs, seed=11, trials=3):
    together = Collect()
    state = run_batch(Batch(specs, seed), together, 0, 2)
    run_batch(Batch(specs, seed), together, 2, trials, state)  # across a segment boundary too
    for run in specs:
        alone = Collect()
        run_batch(Batch((run,), seed), alone, 0, trials)
        mine = Collect()
        mine.trials = [r for r in together.trials if r.run == run]
        mine.runs = [r for r in together.runs if r.run == run]
        assert len(mine.trials) == trials
        same(mine, alone)
        if run.learning:
            assert alone.runs[0].final_policy is not None
        else:
            assert np.array_equal(mine.runs[0].roles, alone.runs[0].roles)
    return together


FORAGE = {"trial_steps": 150}


def test_foraging_hand_coded_teams_share_a_batch():
    specs = tuple(spec("foraging", team, False, 3, w, 3, **FORAGE)
                  for team in ("homogeneous", "territorial", "colour") for w in (0, 1))
    together = alone_vs_together(specs)
    roles = {r.run.condition: tuple(r.roles) for r in together.runs}
    assert roles == {"homogeneous": (0, 0, 0), "territorial": (0, 1, 1), "colour": (0, 0, 1)}


def test_foraging_rewards_and_learner_variants_share_a_batch():
    variants = [{}, {"terminal": "bootstrap"}, {"terminal": "none"}, {"query": "step"},
                {"query": "every"}, {"query_reward": "accumulated"},
                {"epsilon_decay_per": "trial"}, {"q_init": "zero"}, {"alpha": 0.5}]
    specs = tuple(spec("foraging", reward, True, 2, w, 3, **FORAGE, **v)
                  for reward in ("local", "global", "shaped") for w, v in enumerate(variants))
    together = alone_vs_together(specs)
    # the variants do differ: not every learner ends with the same policy changes
    changes = {r.run.params: r.metrics["policy_changes"] for r in together.trials if r.trial == 2}
    assert len(set(changes.values())) > 3


MIXED = [
    ("foraging", (1, 9, 4, 8, 2, 5), ("shaped", "local"), FORAGE),
    ("movement", (1, 6, 3, 2), ("local", "global"),
     {"field_length": 30.0, "obstacle_zone_start": 10.0, "obstacle_zone_end": 25.0,
      "obstacles": 12}),
]


@pytest.mark.parametrize("task, sizes, rewards, params", MIXED)
def test_learners_of_every_team_size_share_a_batch(task, sizes, rewards, params):
    """Learning teams of several sizes (`MIXED_TEAM_SIZES`: robot arrays padded to the largest
    team, kernels looping over each world's own robots; movement's worlds restarting one by one
    as their teams cross) in one batch, with a learner variant beside, traced trial included:
    each run's records, events, visits, final policy, robot metrics and trace are bit for bit
    those of the run alone, and shaped to its own team."""
    from pipeline import tasks

    variants = ({}, {"query": "every"})
    specs = tuple(spec(task, reward, True, n, w, 4, **params, **variant)
                  for reward, variant in zip(rewards, variants, strict=True)
                  for w, n in enumerate(sizes))
    assert len({tasks.batch_key(r) for r in specs}) == 1
    traced = lambda k: k == 3  # noqa: E731
    together = Collect()  # trials 0 and 1 in one group (movement's worlds restart), 2, 3 traced
    state = run_batch(Batch(specs, 7), together, 0, 2, trace=traced)
    run_batch(Batch(specs, 7), together, 2, 4, state, trace=traced)
    for run in specs:
        alone = Collect()
        run_batch(Batch((run,), 7), alone, 0, 4, trace=traced)
        mine = Collect()
        mine.trials = [r for r in together.trials if r.run == run]
        mine.runs = [r for r in together.runs if r.run == run]
        same(mine, alone)
        n = run.team_size
        assert mine.runs[0].final_policy.shape[0] == mine.runs[0].visits.shape[0] == n
        for x, y in zip(mine.trials, alone.trials, strict=True):
            assert x.robot_metrics == y.robot_metrics
            assert all(len(v) == n for v in x.robot_metrics.values())
            assert (x.trace is None) == (y.trace is None) == (x.trial != 3)
            assert x.events["robot"].max(initial=0) < n
            if x.trace is not None:
                assert x.trace.robot_xy.shape[1] == n
                for field in ("robot_xy", "robot_heading", "behaviour", "state", "reward",
                              "object_xy"):
                    assert np.array_equal(getattr(x.trace, field), getattr(y.trace, field))
    # the worlds did different things: reward means differ from run to run
    assert len({r.metrics["reward_mean"] for r in together.trials}) > len(sizes)


def test_row_sums_are_numpys_for_every_team_size():
    """`add_row_sums` (a world's reward sum over its own robots) has numpy's bits: rows of
    1 to 20 values summed as numpy sums a (K, n) array, signed zeros included."""
    from pipeline.simulate.row_sums import add_row_sums

    rng = np.random.default_rng(3)
    for n in range(1, 21):
        x = rng.standard_normal((500, n)) * 10.0 ** rng.uniform(-6, 6, (500, n))
        x[rng.random(x.shape) < 0.1] = -0.0
        x[:5] = -0.0
        padded = np.full((500, 24), np.nan)
        padded[:, :n] = x
        active = rng.random(500) < 0.8
        start = rng.standard_normal(500)
        start[:3] = -0.0
        got = start.copy()
        add_row_sums(padded, np.full(500, n), active, got)
        want = start + x.sum(-1) * active
        assert np.array_equal(got.view(np.int64), want.view(np.int64)), n


def test_a_world_parameter_cannot_vary_within_a_batch():
    specs = (spec("foraging", "local", True, 2, 0, 1, **FORAGE),
             spec("foraging", "local", True, 2, 1, 1, speed=0.2, **FORAGE))
    with pytest.raises(ValueError, match="cannot share a batch"):
        Batch(specs, 1)


def test_soccer_rewards_share_a_batch_and_games_of_any_length_count_alike():
    specs = tuple(spec("soccer", reward, True, 2, w, 3, trial_seconds=10.0, domain="simplified")
                  for reward in ("local", "global") for w in (0, 1))
    alone_vs_together(specs)


def test_soccer_gammas_and_opponents_share_a_batch():
    """touch_gamma and opponent are per-world parameters (read by the reward and the opposing
    team only): a sweep over them plays in one batch, each world as it plays alone."""
    from pipeline import tasks

    specs = tuple(spec("soccer", "touch", True, 2, w, 3, trial_seconds=6.0, touch_gamma=g,
                       opponent=o)
                  for g, o in ((0.1, "control"), (1.0, "control"), (0.5, "kechze"),
                               (1.0, "dteam")) for w in (0, 1))
    assert len({tasks.batch_key(r) for r in specs}) == 1
    together = alone_vs_together(specs)
    # each world's scene names its own opponent (the rewards: the next test)
    names = {dict(r.run.params)["opponent"]: r.scene.team_names[1] for r in together.runs}
    assert names == {o: f"east ({o})" for o in ("control", "kechze", "dteam")}


def test_each_world_gets_its_own_reward_parameters():
    """The engine's reward groups give each world the reward of its own parameters: R_touch
    with gamma 0.5 and 1.0 side by side (one group, gamma a column), the same goal and touch
    times; a parameter all worlds share stays a number."""
    from types import SimpleNamespace

    from learners.soccer import reward_touch
    from pipeline.simulate.engine import _Groups, _reward_params
    from pipeline.tasks import get

    own = [get("soccer").make_params({"touch_gamma": g}) for g in (0.5, 1.0, 0.5)]
    keys = ["touch"] * 3
    params = _reward_params(own, keys, ("touch_gamma",))
    assert params["touch"].touch_gamma.tolist() == [[0.5], [1.0], [0.5]]
    assert _reward_params(own[::2], keys[:2], ("touch_gamma",))["touch"].touch_gamma == 0.5
    ev = SimpleNamespace(scored=np.array([1, 1, -1]), closest=np.array([0, 0, 0]),
                         since_touch_s=np.full((3, 2), 0.002))  # 2 ms since each robot's touch
    reward = _Groups(keys).reward({"touch": reward_touch}, ev, 2, params)
    assert reward == pytest.approx(np.array([[0.25, 0.25], [1.0, 1.0], [-0.25, -0.25]]))
    alone = [reward_touch(ev, 2, q)[w] for w, q in enumerate(own)]
    assert np.array_equal(reward, np.stack(alone))  # bit for bit


def test_movement_formations_share_a_batch():
    short = {"field_length": 30.0, "obstacle_zone_start": 10.0, "obstacle_zone_end": 25.0,
             "obstacles": 12}
    specs = tuple(spec("movement", formation, False, 3, 0, 3, **short)
                  for formation in ("line", "column", "diamond", "no_formation"))
    alone_vs_together(specs)


def test_movement_rewards_share_a_batch_and_games_of_any_length_count_alike():
    """Trials that end at different cycles (the team crossed) count only the cycles played in
    the visit profile, alone or in a batch."""
    short = {"field_length": 30.0, "obstacle_zone_start": 10.0, "obstacle_zone_end": 25.0,
             "obstacles": 12}
    specs = tuple(spec("movement", reward, True, 2, w, 3, **short)
                  for reward in ("local", "global") for w in (0, 1))
    together = alone_vs_together(specs)
    for r in together.runs:  # the visit window (the last trial) counts each played cycle once
        last = next(t for t in together.trials if t.run == r.run and t.trial == 2)
        assert r.visits.sum() == last.metrics["steps"] * r.run.team_size


def test_trial_groups_keep_traced_trials_alone_and_cap_the_lanes():
    from pipeline.simulate.engine import trial_groups

    traced = {0, 5}
    groups = trial_groups(0, 9, lambda k: k in traced, 3)
    assert groups == [[0], [1, 2, 3], [4], [5], [6, 7, 8]]
    assert trial_groups(2, 4, lambda k: False, 1) == [[2], [3]]


@pytest.mark.parametrize("task, size, conditions, params", [
    ("foraging", 3, ("homogeneous", "colour"), FORAGE),
    ("soccer", 2, ("control", "kechze"), {"trial_seconds": 30.0}),
    ("movement", 3, ("line", "diamond"), {"field_length": 30.0, "obstacle_zone_start": 10.0,
                                          "obstacle_zone_end": 25.0, "obstacles": 12}),
])
def test_hand_coded_trials_side_by_side_match_one_at_a_time(monkeypatch, task, size, conditions,
                                                           params):
    """Lanes (several trials of each run in one cycle) change no number: records, events, visit
    profiles and traces equal those of trials played one at a time, traced trials included."""
    from pipeline.simulate import engine

    specs = tuple(spec(task, c, False, size, w, 6, **params) for c in conditions for w in (0, 1))
    traced = lambda k: k == 2  # noqa: E731
    wide = Collect()
    state = run_batch(Batch(specs, 4), wide, 0, 4, trace=traced)
    run_batch(Batch(specs, 4), wide, 4, 6, state, trace=traced)
    monkeypatch.setattr(engine, "LANE_WORLDS", 1)
    single = Collect()
    run_batch(Batch(specs, 4), single, 0, 6, trace=traced)
    same(wide, single)
    assert [r.trial for r in wide.trials] == [r.trial for r in single.trials]
    for x, y in zip(wide.trials, single.trials, strict=True):
        assert (x.trace is None) == (y.trace is None) == (x.trial != 2)
        if x.trace is not None:
            assert np.array_equal(x.trace.robot_xy, y.trace.robot_xy)
    assert len({r.performance for r in wide.trials}) > 1  # the trials are different draws


SHORT_FIELD = {"field_length": 30.0, "obstacle_zone_start": 10.0, "obstacle_zone_end": 25.0,
               "obstacles": 12}


SIMPLIFIED = {"domain": "simplified", "goals_to_end": 2, "step_cap": 400}


@pytest.mark.parametrize("task, size, learning, conditions, params", [
    ("movement", 3, True, ("local", "global"), SHORT_FIELD),
    ("movement", 3, True, ("local", "global"),  # learners that read their own cycle count
     {**SHORT_FIELD, "query": "step", "query_max_steps": 7, "epsilon_decay_per": "trial",
      "query_reward": "accumulated", "terminal": "bootstrap", "evaluation_trials": 2}),
    ("movement", 3, False, ("line", "diamond", "no_formation"), SHORT_FIELD),
    ("soccer", 2, True, ("local", "global"), SIMPLIFIED),
    ("soccer", 2, False, ("control", "kechze"), SIMPLIFIED),
    ("soccer", 2, True, ("touch",), {"trial_seconds": 8.0}),
])
def test_worlds_that_restart_alone_give_the_numbers_of_lockstep_trials(
        monkeypatch, task, size, learning, conditions, params):
    """A world whose trial ends starts its run's next trial while the others play on (slots);
    every record, event, visit profile, policy and trace equals that of trials played in
    lockstep (each trial's worlds built together, the batch waiting for its last world)."""
    from pipeline import tasks as registry

    declared = registry.get(task)
    assert declared.restarts
    specs = tuple(spec(task, c, learning, size, w, 7, **params)
                  for c in conditions for w in (0, 1))
    traced = lambda k: k in (0, 6)  # noqa: E731

    def play() -> Collect:
        out = Collect()
        state = run_batch(Batch(specs, 9), out, 0, 4, trace=traced)
        run_batch(Batch(specs, 9), out, 4, 7, state, trace=traced)
        return out

    ragged = play()
    monkeypatch.setitem(registry.TASKS, task, replace(declared, restarts=False))
    lockstep = play()
    same(ragged, lockstep)
    assert [r.robot_metrics for r in ragged.trials] == [r.robot_metrics for r in lockstep.trials]
    assert [(r.run.run_id, r.trial) for r in ragged.trials] == [
        (r.run.run_id, r.trial) for r in lockstep.trials]
    for x, y in zip(ragged.trials, lockstep.trials, strict=True):
        assert (x.trace is None) == (y.trace is None) == (x.trial not in (0, 6))
        if x.trace is not None:
            assert np.array_equal(x.trace.robot_xy, y.trace.robot_xy)
    steps = {r.metrics["steps"] for r in ragged.trials}
    assert len(steps) > 3 or "trial_seconds" in params  # trials end at different cycles
    assert len({tuple(sorted(r.metrics.items())) for r in ragged.trials}) > 3  # real games
