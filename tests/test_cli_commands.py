"""The read-side commands on a planned study folder, `studies`, and the `bench` registration
(docs/architecture.md, "The command line")."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.store.folder import Store
from pipeline.study import spec as studies
from pipeline.study.plan import make_plan


@pytest.fixture
def planned(tmp_path: Path) -> Path:
    """A smoke study folder with its manifest and nothing run yet."""
    s = studies.load("smoke")
    store = Store(tmp_path / "smoke")
    store.open_for_run(s, fresh=False)
    store.record_start(s, make_plan(s, 2).to_json(), "smoke", workers=2, address=None)
    store.release()
    return store.root


def _invoke(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.output


def test_studies_lists_the_builtins_with_trial_counts() -> None:
    code, output = _invoke("studies")
    assert code == 0
    for name in studies.builtin_names():
        assert name in output
        assert f"{studies.load(name).total_trials():,}" in output
    # foraging 51,100 + soccer 18,000 (+ 400 control vs control) + movement 8,000 + 24,000
    assert "101,500" in output


def test_query_answers_and_refuses_writes(planned: Path) -> None:
    code, output = _invoke("query", str(planned), "SELECT 6 * 7 AS answer", "--format", "json")
    assert code == 0 and json.loads(output) == [{"answer": 42}]
    code, output = _invoke("query", str(planned), "CREATE TABLE x AS SELECT 1")
    assert code == 2 and "read-only" in output
    code, output = _invoke("query", str(planned), "SELECT * FROM nowhere")
    assert code == 2 and "nowhere" in output


@pytest.mark.parametrize("fmt, expected", [("csv", "answer,word\n42,x\n"),
                                           ("json", '[\n{"answer": 42, "word": "x"}\n]\n')])
def test_query_output_ends_with_exactly_one_newline(planned: Path, fmt: str,
                                                    expected: str) -> None:
    """What a shell sees on `pipeline query`'s standard output: the answer and one newline, no
    empty line after it (a CSV file of exactly its rows)."""
    done = subprocess.run([sys.executable, "-m", "pipeline", "query", str(planned),
                           "SELECT 6 * 7 AS answer, 'x' AS word", "--format", fmt],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout == expected


def test_status_of_a_fresh_study(planned: Path) -> None:
    code, output = _invoke("status", str(planned))
    assert code == 0
    assert "stopped" in output and f"0/{studies.load('smoke').total_trials()}" in output


def test_bench_is_registered() -> None:
    code, output = _invoke("bench", "--help")
    assert code == 0 and "robot-steps" in output


def test_bench_counts_both_soccer_teams() -> None:
    # In a subprocess: bench pins its process to one core.
    done = subprocess.run([sys.executable, "-m", "pipeline", "bench", "--task", "soccer",
                           "--robots", "2", "--batch", "2", "--steps", "20", "--json"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert figures["robot_steps"] == 2 * 2 * 2 * 20  # robots x both teams x worlds x cycles
    assert figures["robot_steps_per_s_per_core"] > 0


def test_an_unreachable_cluster_fails_fast(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code, output = _invoke("run", "smoke", "--out", str(tmp_path), "--address", f"127.0.0.1:{port}")
    assert code == 1
    assert f"no Ray cluster answers at 127.0.0.1:{port}" in output
