"""`pipeline bench` (issue 12, items 4 and 5): the full rate against the bare physics of the same
worlds, a study plan's own batch shapes, a traced worker's peak memory, and bad flags.

The measuring runs go through the real command line in subprocesses, since bench pins its
process to one core; the refusals run in-process (they exit before pinning)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from pipeline.bench import plan_shapes
from pipeline.cli import app
from pipeline.study import spec as studies
from pipeline.study.plan import batch_size_for, make_plan


def _bench(*args: str) -> list[dict]:
    """The JSON lines `python -m pipeline bench ARGS --json` prints."""
    done = subprocess.run([sys.executable, "-m", "pipeline", "bench", *args, "--json"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]


@pytest.mark.parametrize("task", ["foraging", "soccer", "movement"])
def test_full_rate_beside_the_bare_physics(task: str) -> None:
    (figures,) = _bench("--task", task, "--robots", "2", "--batch", "2", "--steps", "20")
    full = figures["robot_steps_per_s_per_core"]
    physics = figures["physics_robot_steps_per_s_per_core"]
    assert full > 0 and physics > 0
    assert figures["ratio"] == pytest.approx(full / physics, abs=1e-4)
    assert figures["robot_steps"] == 2 * (2 if task == "soccer" else 1) * 2 * 20
    assert 0.0 <= figures["physics_fine_share"] <= 1.0
    assert figures["traced"] is False and "peak_rss_mib" not in figures


def test_traced_run_reports_its_peak_memory() -> None:
    (figures,) = _bench("--robots", "1", "--batch", "2", "--steps", "20", "--trace")
    assert figures["traced"] is True
    assert figures["peak_rss_mib"] >= figures["baseline_rss_mib"] > 0
    assert figures["ratio"] > 0
    # the same trial untraced, timed beside it: tracing (steps rows, a replay, the commit)
    # costs more
    assert 0 < figures["untraced_cpu_s"] < figures["cpu_s"]
    assert figures["trace_ratio"] == pytest.approx(
        figures["cpu_s"] / figures["untraced_cpu_s"], rel=0.01)


def test_plan_lists_the_smoke_study_batch_shapes() -> None:
    (figures,) = _bench("--plan", "smoke", "--workers", "2", "--steps", "20")
    smoke = studies.load("smoke")
    plan = make_plan(smoke, batch_size_for(smoke, 2))
    expected = list(plan_shapes(plan))
    got = [(r["task"], r["team_size"], r["batch"], r["learning"]) for r in figures["shapes"]]
    assert got == expected
    assert sum(r["trials"] for r in figures["shapes"]) == figures["trials"] == plan.trials()
    assert all(r["robot_steps_per_s_per_core"] > 0 for r in figures["shapes"])
    assert figures["estimated_core_s"] == pytest.approx(
        sum(r["estimated_core_s"] for r in figures["shapes"]), abs=0.1)
    assert figures["overall_robot_steps_per_s_per_core"] > 0
    # beside the timed rates, the planner's cost model of the same batches
    for row, batches in zip(figures["shapes"], plan_shapes(plan).values(), strict=True):
        assert row["model_core_s"] == pytest.approx(sum(b.cost() for b in batches), abs=0.1)
    assert figures["model_core_s"] == pytest.approx(
        sum(r["model_core_s"] for r in figures["shapes"]), abs=0.1)


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--task", "chess"], "--task"),
        (["--batch", "0"], "--batch"),
        (["--plan", "no-such-study"], "--plan"),
        (["--plan", "smoke", "--robots", "2"], "--robots"),
    ],
)
def test_bad_flags_exit_2_naming_the_option(args: list[str], option: str) -> None:
    result = CliRunner().invoke(app, ["bench", *args])
    assert result.exit_code == 2
    assert option in result.output


def test_foraging_bare_physics_replays_the_compiled_trials_fine_steps() -> None:
    """Foraging's trials run as one compiled call (no `step` from Python to watch): the bench
    reads the worlds' `fine_history`, so the bare physics steps finely where the task did."""
    from pipeline import bench

    batch = bench._bench_batch("foraging", "local", True, 8, 3, 300, 0)
    _, cycles, masks = bench._time_full(batch, bench._NullSink())
    assert cycles == 3 * 300
    assert len(masks) == 300 and all(m.shape == (3,) for m in masks)
    assert 0.0 < bench._fine_share(masks, 300) < 1.0
