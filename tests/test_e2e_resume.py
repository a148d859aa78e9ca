"""Resume: a driver killed with SIGKILL part-way and run again (on another number of workers,
which keeps the study's first plan), a driver stopped with Ctrl-C, and a Ray worker killed in the
middle of a segment all end with exactly what an uninterrupted run writes: no trial missing or
duplicated (docs/architecture.md, "Randomness and determinism" and "Store")."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import kill_group, run_pipeline, start_pipeline, study_content

from pipeline.store.folder import RUN_LOG, Store
from pipeline.store.integrity import INTERRUPTED

pytestmark = pytest.mark.slow


def _wait_for(condition: Any, proc: Any, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert proc.poll() is None, f"pipeline ended early:\n{proc.stdout.read()}"
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _checkpoints(folder: Path) -> int:
    return len(list((folder / "checkpoints").glob("*/segment-*.json")))


def _segment_workers(session: int) -> list[int]:
    """Pids of the Ray workers of session `session` (a driver's) now running a segment."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes()
            if cmdline.startswith(b"ray::run_segment") and os.getsid(int(entry.name)) == session:
                pids.append(int(entry.name))
        except (OSError, ProcessLookupError):
            continue
    return pids


def test_driver_killed_then_resumed_on_one_worker_gives_the_uninterrupted_result(
    resume_study: Path, reference: dict[str, Any], tmp_path: Path
) -> None:
    folder = tmp_path / "resume"
    command = ("run", str(resume_study), "--out", str(tmp_path), "--workers", "2")
    proc = start_pipeline(*command)
    try:
        _wait_for(lambda: _checkpoints(folder) >= 1, proc)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait() == -signal.SIGKILL
    finally:
        kill_group(proc)
    left = json.loads(run_pipeline("status", str(folder), "--json").stdout)
    # a kill that lands mid-write leaves that write's temporary, and one between a commit's
    # files and its record leaves files its intent names: status names both as strays (the next
    # run removes them); anything else found (an orphan of unknown origin) would be damage
    found = left["integrity"]["damaged"] + left["integrity"]["stray"]
    assert left["state"] == ("damaged" if found else "stopped"), left
    assert all(f["problem"].startswith("temporary") or f["problem"] == INTERRUPTED
               for f in found), found
    assert not left["integrity"]["damaged"], found
    assert not Store(folder).is_reduced("study")

    again = run_pipeline(*command[:-1], "1")
    assert again.returncode == 0, again.stdout
    assert "already done" in again.stdout
    manifest = json.loads((folder / "manifest.json").read_text())
    assert [start["workers"] for start in manifest["starts"]] == [2, 1]
    assert manifest["plan"]["batch_size"] == 2  # the first start's plan (2 workers), kept
    assert study_content(folder) == reference


def test_worker_killed_mid_segment_is_retried(
    resume_study: Path, reference: dict[str, Any], tmp_path: Path
) -> None:
    proc = start_pipeline("run", str(resume_study), "--out", str(tmp_path), "--workers", "2")
    try:
        victims: list[int] = []
        _wait_for(lambda: victims.extend(_segment_workers(proc.pid)) or victims, proc)
        os.kill(victims[0], signal.SIGKILL)
        out, _ = proc.communicate(timeout=300)
    finally:
        kill_group(proc)
    assert proc.returncode == 0, out
    assert not Path(f"/proc/{victims[0]}").exists()
    assert "will be retried" not in out  # Ray's message, in the run log
    assert "will be retried" in (tmp_path / "resume" / RUN_LOG).read_text()
    assert study_content(tmp_path / "resume") == reference


def test_ctrl_c_stops_cleanly_and_says_how_to_resume(
    resume_study: Path, reference: dict[str, Any], tmp_path: Path
) -> None:
    folder = tmp_path / "resume"
    command = ("run", str(resume_study), "--out", str(tmp_path), "--workers", "2")
    proc = start_pipeline(*command)
    try:
        _wait_for(lambda: _checkpoints(folder) >= 1, proc)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=120)
    finally:
        kill_group(proc)
    assert proc.returncode == 130, out
    assert f"Resume with:\n  pipeline run {resume_study} --out {tmp_path} --workers 2" in out
    assert not Store(folder).locked_by_other()
    again = run_pipeline(*command)
    assert again.returncode == 0, again.stdout
    assert study_content(folder) == reference
