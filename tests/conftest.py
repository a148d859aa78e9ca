"""Shared helpers for the pipeline's command-line and end-to-end tests.

The end-to-end tests drive the real `pipeline` command in subprocesses with an embedded Ray
(ARCHITECTURE.md, "The pipeline"), and compare what they wrote table by table.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

SHARD_TABLES = ("runs", "trials", "events", "steps", "policies")
WALL_CLOCK_COLUMNS = frozenset({"seconds", "wall_s", "elapsed_s", "created", "written_at"})
"""Columns that may hold wall-clock times, left out of content comparisons."""


def cli_env() -> dict[str, str]:
    """The environment for a `pipeline` subprocess: embedded Ray, never a cluster found in
    the caller's environment."""
    env = dict(os.environ)
    env.pop("RAY_ADDRESS", None)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def pipeline_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "pipeline", *args]


def run_pipeline(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    """Run `pipeline ARGS...` to its end; its process group is killed if it overruns."""
    with subprocess.Popen(
        pipeline_cmd(*args),
        env=cli_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    ) as proc:
        try:
            out, _ = proc.communicate(timeout=timeout)
        finally:
            kill_group(proc)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, "")


def kill_group(proc: subprocess.Popen[Any]) -> None:
    """SIGKILL what is left of the process group `proc` leads (embedded Ray's helpers too)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def table_rows(folder: Path, table: str) -> list[tuple[Any, ...]]:
    """Every row of a shard table, wall-clock columns left out, sorted (shard order is free)."""
    path = folder / table
    if not path.exists():
        return []
    t = ds.dataset(path, format="parquet", partitioning="hive").to_table()
    columns = sorted(c for c in t.column_names if c not in WALL_CLOCK_COLUMNS)
    data = t.select(columns).to_pylist()
    return sorted(tuple((k, repr(row[k])) for k in columns) for row in data)


def final_tables(folder: Path) -> dict[str, list[tuple[Any, ...]]]:
    """Every Parquet file of tables/, as sorted rows without wall-clock columns."""
    out = {}
    for path in sorted((folder / "tables").rglob("*.parquet")):
        t = pq.read_table(path)
        columns = sorted(c for c in t.column_names if c not in WALL_CLOCK_COLUMNS)
        rows = t.select(columns).to_pylist()
        out[str(path.relative_to(folder))] = sorted(
            tuple((k, repr(r[k])) for k in columns) for r in rows
        )
    return out


def study_content(folder: Path) -> dict[str, Any]:
    """What a finished study folder holds, for comparing two runs of one study."""
    return {
        **{table: table_rows(folder, table) for table in SHARD_TABLES},
        "tables": final_tables(folder),
        "mcap": sorted(str(p.relative_to(folder)) for p in (folder / "mcap").rglob("*.mcap")),
    }


@pytest.fixture
def no_ray_address(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """In-process CLI tests must not join a cluster named in the environment."""
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    yield
