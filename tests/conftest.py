"""Shared helpers for the pipeline's command-line and end-to-end tests.

The end-to-end tests drive the real `pipeline` command in subprocesses with an embedded Ray
(docs/architecture.md, "The pipeline") and compare what two runs wrote, table by table.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pyarrow.dataset as ds
import pytest

SHARD_TABLES = ("runs", "trials", "events", "steps", "policies")

RESUME_STUDY = """
[study]
name = "resume"
seed = 3
trace = "every:3"
segment_trials = 2

[[experiment]]
name = "hand"
task = "foraging"
teams = ["homogeneous", "territorial"]
team_sizes = [1, 3]
worlds = 2
trials = 6
params = { trial_steps = 600 }

[[experiment]]
name = "learn"
task = "foraging"
rewards = ["shaped"]
team_sizes = [2]
worlds = 3
trials = 8
params = { trial_steps = 600 }

[[experiment]]
name = "soccer"
task = "soccer"
teams = ["control"]
rewards = ["touch"]
team_sizes = [2]
worlds = 3
trials = 6
params = { trial_seconds = 10.0, touch_gamma = 0.5 }
"""
"""A study of some 20 s of simulation on two cores, in about 50 segments: long enough to be
killed part-way, small enough for CI. Foraging and soccer, hand-coded and learning batches (whose
Q-tables and exploration rates cross segment boundaries), traced and untraced trials."""


def cli_env(**extra: str) -> dict[str, str]:
    """The environment of a `pipeline` subprocess: an embedded Ray unless told otherwise."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    return {**env, "PYTHONUNBUFFERED": "1", **extra}


def start_pipeline(*args: str, **env: str) -> subprocess.Popen[str]:
    """Start `pipeline ARGS...` as the leader of a new process group (see `kill_group`)."""
    return subprocess.Popen(
        [sys.executable, "-m", "pipeline", *args],
        env=cli_env(**env),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def run_pipeline(*args: str, timeout: float = 300, **env: str) -> subprocess.CompletedProcess[str]:
    """Run `pipeline ARGS...` to its end; returns its exit status and its merged output."""
    proc = start_pipeline(*args, **env)
    try:
        out, _ = proc.communicate(timeout=timeout)
    finally:
        kill_group(proc)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, "")


def kill_group(proc: subprocess.Popen[str]) -> None:
    """SIGKILL whatever is left of the process group that `proc` leads (the embedded Ray's
    helper processes outlive a killed driver), then reap `proc`."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def run_until_killed(code: str) -> None:
    """Run `code` (indented as it likes) in a child Python, which must die with status 137 where
    the code calls `os._exit(137)`: no cleanup runs, as under SIGKILL."""
    child = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                           text=True, timeout=120, env=cli_env())
    assert child.returncode == 137, child.stderr


def _rows(table: Any) -> list[tuple[tuple[str, str], ...]]:
    """A pyarrow table's rows as sorted, comparable tuples (shard order is free)."""
    columns = sorted(table.column_names)
    return sorted(tuple((c, repr(row[c])) for c in columns) for row in table.to_pylist())


def study_content(folder: Path) -> dict[str, Any]:
    """What a finished study folder holds: every shard table's rows, every final table's rows
    and the names of the MCAP replays. No table holds wall-clock values
    (pipeline.results.reduce)."""
    content: dict[str, Any] = {}
    for table in SHARD_TABLES:
        path = folder / table
        content[table] = (
            _rows(ds.dataset(path, format="parquet", partitioning="hive").to_table())
            if path.exists()
            else []
        )
    for path in sorted((folder / "tables").glob("*.parquet")):
        content[f"tables/{path.name}"] = _rows(ds.dataset(path, format="parquet").to_table())
    content["mcap"] = sorted(str(p.relative_to(folder)) for p in (folder / "mcap").rglob("*.mcap"))
    return content


@pytest.fixture(scope="session")
def resume_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The resume study's file."""
    path = tmp_path_factory.mktemp("studies") / "resume.toml"
    path.write_text(RESUME_STUDY)
    return path


@pytest.fixture(scope="session")
def reference(resume_study: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The resume study run once, uninterrupted, on two workers: what every other way of
    running it must reproduce."""
    out = tmp_path_factory.mktemp("reference")
    result = run_pipeline("run", str(resume_study), "--out", str(out), "--workers", "2")
    assert result.returncode == 0, result.stdout
    content = study_content(out / "resume")
    assert len(content["trials"]) == 2 * 2 * 2 * 6 + 3 * 8 + 2 * 3 * 6
    return content
