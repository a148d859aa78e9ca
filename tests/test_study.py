"""Study files: loading, resolution, hashing, scale and trace policies (docs/architecture.md,
"The pipeline": Study; docs/model.md section 9)."""

from __future__ import annotations

import pytest

from pipeline import tasks
from pipeline.study import spec as studies
from pipeline.study.plan import make_plan

GOOD = """
[study]
name = "s"
seed = 4

[[experiment]]
name = "e"
task = "foraging"
teams = ["homogeneous"]
rewards = ["local"]
team_sizes = [1, 3]
worlds = 5
trials = 10

[experiment.params]
trial_steps = 50
speed = 1
"""


def test_builtins_load_and_round_trip() -> None:
    assert {"full-study", "quick-study", "smoke"} <= set(studies.builtin_names())
    for name in studies.builtin_names():
        s = studies.load(name)
        again = studies.parse(s.to_toml(), "resolved")
        assert again == s
        assert again.digest() == s.digest()


def test_full_study_matches_spec_section_9() -> None:
    s = studies.load("full-study")
    by_name = {e.name: e for e in s.experiments}
    hand, learn, lab = by_name["hand-coded"], by_name["learning"], by_name["lab"]
    assert hand.teams == ("homogeneous", "territorial", "colour")
    assert hand.team_sizes == tuple(range(1, 9)) and hand.worlds == 5 and hand.trials == 100
    assert hand.total_trials() == 12_000
    assert learn.rewards == ("local", "global", "shaped") and learn.trials == 300
    assert learn.total_trials() == 36_000
    params = dict(lab.params)
    assert (params["arena_width"], params["arena_height"]) == (10.0, 5.0)
    assert params["attractors_per_colour"] == 10 and params["obstacles"] == 0
    assert lab.team_sizes == (1, 2) and lab.total_trials() == 3_100
    assert dict(lab.run_params(True))["evaluation_trials"] == 5
    assert dict(lab.run_params(False))["evaluation_trials"] == 0
    assert lab.run_trials(True) == 305 and lab.run_trials(False) == 5
    simplified = by_name["soccer-simplified"]
    assert simplified.rewards == ("local", "global") and simplified.team_sizes == (4,)
    assert dict(simplified.params)["domain"] == "simplified"
    assert dict(simplified.params)["q_init"] == "zero" and simplified.total_trials() == 2_000
    gamma = by_name["soccer-robocup-gamma"]
    assert dict(gamma.sweep)["touch_gamma"] == tuple(round(0.1 * k, 1) for k in range(1, 11))
    assert dict(gamma.params)["q_init"] == "uniform" and gamma.total_trials() == 10_000
    human = by_name["soccer-robocup-human"]
    assert dict(human.sweep)["opponent"] == ("brispec", "dteam", "kechze")
    assert dict(human.params)["touch_gamma"] == 1.0 and human.total_trials() == 6_000
    # Thesis 8.4 / 8.5: movement, 8,000 fixed and 24,000 learning trials.
    fixed, moving = by_name["movement-fixed"], by_name["movement-learning"]
    assert fixed.teams == ("diamond", "line", "column", "no_formation")
    assert fixed.team_sizes == tuple(range(1, 9)) and fixed.worlds == 5 and fixed.trials == 50
    assert fixed.total_trials() == 8_000
    assert moving.rewards == ("local", "global") and moving.trials == 300
    assert moving.team_sizes == tuple(range(1, 9)) and moving.total_trials() == 24_000
    assert s.total_trials() == 101_500  # docs/model.md section 9: about 101,000


def test_params_resolve_every_default_and_accept_int_for_float() -> None:
    s = studies.parse(GOOD, "good.toml")
    params = dict(s.experiments[0].params)
    assert set(params) == set(tasks.task_defaults("foraging"))
    assert params["trial_steps"] == 50
    assert params["speed"] == 1.0 and isinstance(params["speed"], float)


def test_defaults() -> None:
    s = studies.parse(GOOD, "good.toml")
    assert s.trace == studies.DEFAULT_TRACE
    assert s.description == ""
    assert s.experiments[0].segment_trials == studies.DEFAULT_SEGMENT_TRIALS


def test_hash_changes_with_content_not_with_formatting() -> None:
    base = studies.parse(GOOD, "a").digest()
    assert (
        studies.parse("# a comment\n" + GOOD.replace("seed = 4", "seed   =   4"), "b").digest()
        == base
    )
    assert studies.parse(GOOD.replace("trials = 10", "trials = 11"), "c").digest() != base


def test_scale_rounds_up_and_keeps_at_least_one() -> None:
    s = studies.parse(GOOD, "good.toml")
    small = s.scaled(0.01)
    assert small.experiments[0].worlds == 1 and small.experiments[0].trials == 1
    half = s.scaled(0.25)
    assert half.experiments[0].worlds == 2 and half.experiments[0].trials == 3
    lab = next(e for e in studies.load("full-study", scale=0.1).experiments if e.name == "lab")
    assert (lab.trials, lab.training_trials, lab.worlds) == (1, 30, 1)


def test_trace_override_changes_the_study() -> None:
    s = studies.load("smoke", trace="all")
    assert s.trace == "all"
    assert s.digest() != studies.load("smoke").digest()


@pytest.mark.parametrize(
    ("policy", "trials", "traced"),
    [
        ("none", 4, []),
        ("all", 4, [0, 1, 2, 3]),
        ("first-last", 4, [0, 3]),
        ("first-last", 1, [0]),
        ("every:2", 5, [0, 2, 4]),
    ],
)
def test_trace_selector(policy: str, trials: int, traced: list[int]) -> None:
    select = studies.trace_selector(policy, trials)
    assert [t for t in range(trials) if select(t)] == traced


@pytest.mark.parametrize("policy", ["every:0", "every:", "every:x", "first", "", "ALL"])
def test_bad_trace_policies(policy: str) -> None:
    assert studies.trace_problem(policy) is not None


def test_every_error_is_collected() -> None:
    text = GOOD.replace("worlds = 5", "worlds = 0").replace("trials = 10", 'trials = "ten"')
    text = text.replace('teams = ["homogeneous"]', 'teams = ["homogeneous", "lazy"]')
    text += "colour = 3\n"
    with pytest.raises(studies.StudyError) as info:
        studies.parse(text, "bad.toml")
    errors = info.value.errors
    assert len(errors) == 4
    assert all(e.startswith("bad.toml: ") and "Fix: " in e for e in errors)
    joined = "\n".join(errors)
    for path in (
        "experiment[0].worlds",
        "experiment[0].trials",
        "experiment[0].teams[1]",
        "experiment[0].params.colour",
    ):
        assert path in joined


def test_plan_of_scaled_study_is_smaller() -> None:
    full = make_plan(studies.load("full-study"), 5)
    small = make_plan(studies.load("full-study", scale=0.1), 5)
    assert small.trials() < full.trials() / 5

    def groups(plan):
        return {(r.experiment, r.variant, r.team_size) for b in plan.batches for r in b.runs}

    assert groups(small) == groups(full)


SWEPT = GOOD.replace("rewards = [\"local\"]", "rewards = [\"local\", \"global\"]") + """
[experiment.sweep]
gamma = [0.1, 0.5, 1]
epsilon = [0.1, 0.2]
"""


def test_a_sweep_is_the_cross_product_of_its_values_with_readable_run_ids() -> None:
    s = studies.parse(SWEPT, "swept")
    (e,) = s.experiments
    assert e.sweep == (("epsilon", (0.1, 0.2)), ("gamma", (0.1, 0.5, 1.0)))
    assert len(e.variants()) == 6
    assert e.total_trials() == (1 + 2) * 6 * 2 * 5 * 10  # the hand-coded team is swept too
    assert studies.parse(s.to_toml(), "resolved") == s
    runs = [r for group in make_plan(s, 5).batches for r in group.runs]
    assert len({r.run_id for r in runs}) == len(runs) == e.total_trials() // 10
    run = next(r for r in runs if r.condition == "global" and r.team_size == 3 and r.world == 2
               and dict(r.sweep) == {"epsilon": 0.2, "gamma": 0.5})
    assert run.run_id == "foraging.e.global.epsilon-0.2.gamma-0.5.n3.w2"
    assert dict(run.params)["gamma"] == 0.5 and dict(run.params)["epsilon"] == 0.2
    assert run.sweep_json == '{"epsilon": 0.2, "gamma": 0.5}'
    assert len({r.key for r in runs}) == len(runs)  # every run draws its own numbers


def test_without_a_sweep_run_ids_and_keys_are_unchanged() -> None:
    run = make_plan(studies.parse(GOOD, "good"), 5).batches[0].runs[0]
    assert run.sweep == () and run.sweep_json == "{}"
    assert run.run_id == "foraging.e.homogeneous.n1.w0"
    assert run.key == ("foraging", "e", "homogeneous", 1, 0)


def test_a_tasks_learner_defaults_resolve_and_reach_its_runs(monkeypatch) -> None:
    """A task's own Q-learner default (Task.learner_defaults) is what a study resolves and what
    its runs' QParams carry, unless the study overrides it."""
    from dataclasses import replace
    from types import SimpleNamespace
    monkeypatch.setitem(tasks.TASKS, "foraging",
                        replace(tasks.TASKS["foraging"], learner_defaults=(("query", "every"),)))
    assert tasks.task_defaults("foraging")["query"] == "every"
    s = studies.parse(GOOD, "good.toml")
    assert dict(s.experiments[0].params)["query"] == "every"
    overridden = GOOD.replace("trial_steps = 50", "trial_steps = 50\nquery = \"step\"")
    assert dict(studies.parse(overridden, "o.toml").experiments[0].params)["query"] == "step"
    _, q_p, _ = tasks.split_params(SimpleNamespace(task="foraging", params={}))
    assert q_p.query == "every"
