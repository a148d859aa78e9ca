"""Broken study files and bad flags: exit status 2, a message naming the file, the key path and
the problem, and nothing written (docs/architecture.md, "The pipeline": Study)."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.cli import app

GOOD = """
[study]
name = "good"
seed = 1

[[experiment]]
name = "e"
task = "foraging"
teams = ["homogeneous"]
rewards = ["local"]
team_sizes = [1, 2]
worlds = 1
trials = 2

[experiment.params]
trial_steps = 20
"""

BROKEN = {
    "unknown-key": (
        GOOD.replace("team_sizes", "team_size"),
        ["experiment[0].team_size: unknown key", "experiment[0].team_sizes: missing"],
    ),
    "wrong-type": (
        GOOD.replace("worlds = 1", 'worlds = "one"'),
        ["experiment[0].worlds: must be a whole number"],
    ),
    "team-size-zero": (
        GOOD.replace("[1, 2]", "[2, 0]"),
        ["experiment[0].team_sizes[1]: a team size must be a whole number of at least 1, got 0"],
    ),
    "trials-zero": (
        GOOD.replace("trials = 2", "trials = 0"),
        ["experiment[0].trials: must be at least 1, got 0"],
    ),
    "bad-trace": (
        GOOD.replace("seed = 1", 'seed = 1\ntrace = "sometimes"'),
        ["study.trace: unknown trace policy 'sometimes'"],
    ),
    "unknown-task": (
        GOOD.replace('"foraging"', '"hockey"'),
        ["experiment[0].task: unknown task 'hockey'"],
    ),
    "unknown-team": (
        GOOD.replace('"homogeneous"', '"lazy"'),
        ["experiment[0].teams[0]: unknown hand-coded team 'lazy'"],
    ),
    "reward-as-team": (
        GOOD.replace('["homogeneous"]', '["local"]'),
        ["experiment[0].teams[0]: unknown hand-coded team 'local'"],
    ),
    "unknown-reward": (
        GOOD.replace('["local"]', '["selfish"]'),
        ["experiment[0].rewards[0]: unknown reward 'selfish'"],
    ),
    "unknown-param": (
        GOOD.replace("trial_steps", "trial_stepz"),
        ["experiment[0].params.trial_stepz: unknown parameter of task 'foraging'"],
    ),
    "param-type": (
        GOOD.replace("trial_steps = 20", "trial_steps = 2.5"),
        ["experiment[0].params.trial_steps: must be of type whole number"],
    ),
    "param-not-finite": (
        GOOD.replace("trial_steps = 20", "trial_steps = 20\nspeed = nan"),
        ["experiment[0].params.speed: must be finite, got nan"],
    ),
    "param-impossible": (
        GOOD.replace(
            "trial_steps = 20", 'trial_steps = 20\nquery = "bogus"\nspeed = -0.1\nalpha = 0'
        ),
        [
            "experiment[0].params.query: must be one of change, step, every, got 'bogus'",
            "experiment[0].params.speed: must be positive, got -0.1",
            "experiment[0].params.alpha: must lie in (0, 1], got 0.0",
        ],
    ),
    "sweep-problems": (
        GOOD + '\n[experiment.sweep]\ngamma = [0.5, 0.5, 1.5, "x"]\ntrial_steps = [5]\n'
        "speeds = [1.0]\nalpha = []\n",
        [
            "experiment[0].sweep.gamma[1]: 0.5 is listed twice",
            "experiment[0].sweep.gamma[2]: must lie in [0, 1]",
            "experiment[0].sweep.gamma[3]: must be a number like its default 0.8, got 'x'",
            "experiment[0].sweep.trial_steps: also set in params",
            "experiment[0].sweep.speeds: unknown parameter of task 'foraging'",
            "experiment[0].sweep.alpha: must be a non-empty list of values",
        ],
    ),
    "sweep-not-a-table": (
        GOOD.replace("worlds = 1", "worlds = 1\nsweep = [1, 2]"),
        ["experiment[0].sweep: must be a table of parameter = [values]"],
    ),
    "soccer-problems": (
        GOOD.replace('"foraging"', '"soccer"').replace('["homogeneous"]', '["control"]')
        .replace('["local"]', '["touch"]').replace("trial_steps = 20", 'domain = "indoor"')
        + '\n[experiment.sweep]\nopponent = ["dteam", "martians"]\n',
        [
            "experiment[0].params.domain: must be one of simplified, robocup, got 'indoor'",
            "experiment[0].sweep.opponent[1]: must be one of control, brispec, dteam, kechze, "
            "all_forward, got 'martians'",
        ],
    ),
    "toml-syntax": (GOOD.replace("worlds = 1", "worlds = "), ["not valid TOML"]),
    "no-experiments": (GOOD.split("[[experiment]]")[0], ["experiment: no [[experiment]] tables"]),
    "bad-name": (
        GOOD.replace('name = "good"', 'name = "../up"'),
        ["study.name: '../up' is not a usable name"],
    ),
    "many-problems": (
        GOOD.replace("worlds = 1", "worlds = 0").replace("seed = 1", "seed = -1")
        + '\n[[experiment]]\nname = "e"\ntask = "foraging"\nteams = []\n',
        [
            "study.seed: must be at least 0",
            "experiment[0].worlds: must be at least 1",
            "experiment[1]: no teams and no rewards",
            "experiment[1].team_sizes: missing",
            "experiment[1].name: duplicate experiment name 'e'",
        ],
    ),
}


def _run(args: list[str]) -> tuple[int, str]:
    result = CliRunner().invoke(app, args)
    return result.exit_code, result.output


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_study_file_exits_2_and_writes_nothing(case: str, tmp_path: Path) -> None:
    text, expected = BROKEN[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    out = tmp_path / "out"
    code, output = _run(["run", str(path), "--out", str(out)])
    assert code == 2, output
    for message in expected:
        assert f"{path}: " in output
        assert message in output, output
    assert "Fix: " in output
    assert not out.exists()


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--scale", "0"], "--scale"),
        (["--scale", "-0.5"], "--scale"),
        (["--scale", "abc"], "--scale"),
        (["--workers", "0"], "--workers"),
        (["--trace", "every:0"], "--trace: unknown trace policy 'every:0'"),
        (["--trace", "most"], "--trace: unknown trace policy 'most'"),
        (["--frobnicate"], "No such option"),
    ],
)
def test_bad_flags_exit_2_and_write_nothing(flags: list[str], message: str, tmp_path: Path) -> None:
    out = tmp_path / "out"
    code, output = _run(["run", "smoke", "--out", str(out), *flags])
    assert code == 2, output
    assert message in output, output
    assert not out.exists()


def test_unknown_study_names_the_builtins(tmp_path: Path) -> None:
    code, output = _run(["run", "no-such-study", "--out", str(tmp_path / "out")])
    assert code == 2
    assert "no such study file or built-in study" in output and "smoke" in output
    assert not (tmp_path / "out").exists()


def test_bad_query_format_and_folders(tmp_path: Path) -> None:
    code, output = _run(["query", str(tmp_path), "SELECT 1", "--format", "xml"])
    assert code == 2 and "--format" in output
    for command in (
        ["status", str(tmp_path)],
        ["tables", str(tmp_path)],
        ["query", str(tmp_path), "SELECT 1"],
    ):
        code, output = _run(command)
        assert code == 2 and "not a study folder" in output
