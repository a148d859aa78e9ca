"""The smoke study end to end through the real CLI and an embedded Ray: tables, SQL, status,
and a second run that finds nothing left to do (docs/architecture.md, "The pipeline")."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import run_pipeline

from pipeline.study import spec as studies
from pipeline.study.plan import run_groups

pytestmark = pytest.mark.slow

FINAL_TABLES = (
    "performance",
    "learning_curve",
    "convergence",
    "diversity",
    "ranking",
    "correlation",
    "summary",
)


def test_smoke_study_end_to_end(tmp_path: Path) -> None:
    result = run_pipeline("run", "smoke", "--out", str(tmp_path), "--workers", "2")
    assert result.returncode == 0, result.stdout
    assert "Done in" in result.stdout
    folder = tmp_path / "smoke"
    smoke = studies.load("smoke")

    for name in FINAL_TABLES:
        for suffix in ("parquet", "csv", "md"):
            assert (folder / "tables" / f"{name}.{suffix}").is_file(), name
    performance = pq.read_table(folder / "tables" / "performance.parquet").to_pylist()
    cells = {(r["experiment"], r["condition"], r["team_size"]) for r in performance}
    assert cells == {
        (e.name, c, n) for e in smoke.experiments for c, _ in e.conditions() for n in e.team_sizes
    }

    answer = run_pipeline(
        "query",
        str(folder),
        "SELECT count(*) AS n, count(DISTINCT run_id || '/' || trial) AS unique_trials FROM trials",
        "--format",
        "json",
    )
    assert answer.returncode == 0, answer.stdout
    rows = json.loads(answer.stdout)
    assert rows == [{"n": smoke.total_trials(), "unique_trials": smoke.total_trials()}]

    traced = sum(len({0, run.trials - 1}) for group in run_groups(smoke) for run in group)
    assert len(list((folder / "mcap").rglob("*.mcap"))) == traced

    status = run_pipeline("status", str(folder), "--json")
    report = json.loads(status.stdout)
    assert report["state"] == "complete"
    assert report["trials_done"] == report["trials"] == smoke.total_trials()
    assert all(e["reduced"] for e in report["experiments"])

    tables = run_pipeline("tables", str(folder))
    assert tables.returncode == 0 and "Performance" in tables.stdout

    again = run_pipeline("run", "smoke", "--out", str(tmp_path))
    assert again.returncode == 0 and "already complete" in again.stdout
