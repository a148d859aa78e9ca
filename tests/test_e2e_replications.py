"""A replicated study end to end: `--replications 2` of the smoke study runs both copies into
one folder, each with its own seed; a driver killed with SIGKILL part-way and run again ends
with exactly the bits of an uninterrupted run, and replication 1 is the unreplicated study."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
from conftest import kill_group, run_pipeline, start_pipeline, study_content

pytestmark = pytest.mark.slow


def _run(out: Path, *extra: str) -> None:
    result = run_pipeline("run", "smoke", "--out", str(out), "--workers", "2", *extra)
    assert result.returncode == 0, result.stdout


def test_a_replicated_study_resumes_after_sigkill_to_identical_bits(tmp_path: Path) -> None:
    reference = tmp_path / "reference"
    _run(reference, "--replications", "2")
    expected = study_content(reference / "smoke")
    runs = ds.dataset(reference / "smoke" / "runs", format="parquet",
                      partitioning="hive").to_table().to_pylist()
    experiments = {r["experiment"] for r in runs}
    assert experiments >= {"hand-coded", "hand-coded.rep2", "learning", "learning.rep2"}
    findings = pq.read_table(reference / "smoke" / "tables" / "findings.parquet").to_pylist()
    assert all(r["reproduced_in"].endswith(" of 2") for r in findings)
    named = run_pipeline("tables", str(reference / "smoke"), "findings", "performance")
    assert named.returncode == 0 and named.stdout.count("\n## ") + 1 == 2, named.stdout[:300]
    assert named.stdout.startswith("## The thesis's findings") and "reproduced_in" in named.stdout
    unknown = run_pipeline("tables", str(reference / "smoke"), "nope")
    assert unknown.returncode == 2 and "no table named nope" in unknown.stdout

    folder = tmp_path / "killed"
    proc = start_pipeline("run", "smoke", "--out", str(folder), "--workers", "2",
                          "--replications", "2")
    try:
        deadline = time.monotonic() + 120
        while not list((folder / "smoke" / "checkpoints").glob("*rep2*/segment-*.json")):
            assert proc.poll() is None, proc.stdout.read()
            assert time.monotonic() < deadline, "no checkpoint of replication 2"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait() == -signal.SIGKILL
    finally:
        kill_group(proc)
    _run(folder, "--replications", "2")
    assert study_content(folder / "smoke") == expected

    single = tmp_path / "single"
    _run(single)
    alone = study_content(single / "smoke")
    for table in ("trials", "policies"):
        first = [row for row in expected[table] if ".rep2" not in dict(row)["run_id"]]
        assert first == alone[table], table  # replication 1 is the study itself
