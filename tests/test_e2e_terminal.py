"""What a user sees from a real `pipeline run` (embedded Ray, subprocesses): the pipeline's own
lines only (Ray's banner goes to the run log, which the folder check knows), a time left that
holds within a factor of 1.5 once a fifth of the run is behind, and Ctrl-C ending the driver
within a second with the resume command."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import cli_env, kill_group, run_pipeline, start_pipeline

from pipeline.store.folder import RUN_LOG

pytestmark = pytest.mark.slow

BANNER = "Token authentication is enabled"

PLAIN = re.compile(r"^(\d+\.\d+) \d\d:\d\d:\d\d [\d,]+/[\d,]+ trials \((\d+) %\), (.+) left$")


def _seconds(text: str) -> float:
    """`1h 02m`, `4m 05s` or `12s` (`format_duration`) in seconds."""
    parts = dict((unit, int(n)) for n, unit in re.findall(r"(\d+)([hms])", text))
    return 3600 * parts.get("h", 0) + 60 * parts.get("m", 0) + parts.get("s", 0)


def _stamped_run(study: str, out: Path) -> list[str]:
    """`pipeline run STUDY` with a plain progress line every second, each output line prefixed
    by the time it came (time.time())."""
    code = ("import sys; import pipeline.run.progress as p; p.PLAIN_EVERY_S = 1.0; "
            "from pipeline.cli import app; app(sys.argv[1:])")
    proc = subprocess.Popen([sys.executable, "-c", code, "run", study, "--out", str(out),
                             "--workers", "2"], env=cli_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines = []
    try:
        for line in proc.stdout:
            lines.append(f"{time.time():.3f} {line.rstrip()}")
        assert proc.wait(timeout=900) == 0, "\n".join(lines)
    finally:
        kill_group(proc)
    return lines


MIXED_STUDY = """
[study]
name = "eta"
seed = 5
trace = "none"
segment_trials = 8

[[experiment]]
name = "foraging-hand"
task = "foraging"
teams = ["homogeneous", "colour"]
team_sizes = [2, 8]
worlds = 2
trials = 64

[[experiment]]
name = "foraging-learn"
task = "foraging"
rewards = ["local", "shaped"]
team_sizes = [2, 8]
worlds = 2
trials = 160

[[experiment]]
name = "robocup-learn"
task = "soccer"
rewards = ["touch"]
team_sizes = [5]
worlds = 2
trials = 96

[[experiment]]
name = "robocup-control"
task = "soccer"
teams = ["control"]
team_sizes = [5]
worlds = 2
trials = 96

[[experiment]]
name = "simplified-learn"
task = "soccer"
rewards = ["local"]
team_sizes = [4]
worlds = 4
trials = 8
segment_trials = 2

[experiment.params]
domain = "simplified"
q_init = "zero"

[[experiment]]
name = "simplified-control"
task = "soccer"
teams = ["control"]
team_sizes = [4]
worlds = 2
trials = 8
segment_trials = 4

[experiment.params]
domain = "simplified"

[[experiment]]
name = "movement-fixed"
task = "movement"
teams = ["column", "line"]
team_sizes = [2, 6]
worlds = 2
trials = 48

[[experiment]]
name = "movement-learn"
task = "movement"
rewards = ["local"]
team_sizes = [2, 6]
worlds = 4
trials = 48
segment_trials = 16
"""
"""Every task and kind, whose trials differ in cost by two orders of magnitude (a foraging
trial of 2 robots against a simplified game of learners), on two workers: 10 batches of 2 to
20 segments, about 50 s on an idle machine with numba's cache warm. The learners whose trials'
times swing most (movement's timeouts, simplified games to 10 goals) play 4 worlds a run and
commit 16 or 2 trials at a time: a study's own batches (20-40 worlds, 25 trials a segment)
average far more of them, and one game's length is no rate the estimate could know."""


def test_the_time_left_holds_within_a_factor_of_1_5_after_a_fifth_of_the_run(tmp_path):
    """Every plain line from 20 % of the trials on, while at least 10 s remain, estimates the
    time until the driver is done (its last progress line, after the reductions) within a
    factor of 1.5 either way, on a study of every task and kind. The estimate covers the
    segments; the study's final reductions and report (2 to 4 s here) are outside it and
    dominate the last seconds. The banner is not among the lines."""
    study = tmp_path / "eta.toml"
    study.write_text(MIXED_STUDY)
    lines = _stamped_run(str(study), tmp_path)
    assert not any(BANNER in line for line in lines)
    points = [(float(m[1]), int(m[2]), _seconds(m[3])) for m in map(PLAIN.match, lines) if m]
    done = points[-1][0]
    checked = [(pct, left, done - t) for t, pct, left in points if pct >= 20 and done - t >= 10]
    assert len(checked) >= 3, lines
    for pct, left, actual in checked:
        assert actual / 1.5 <= left <= actual * 1.5, (pct, left, actual, lines)


def test_rays_banner_goes_to_the_run_log_which_the_folder_check_knows(tmp_path):
    result = run_pipeline("run", "smoke", "--out", str(tmp_path), "--workers", "2")
    assert result.returncode == 0, result.stdout
    assert BANNER not in result.stdout
    assert BANNER in (tmp_path / "smoke" / RUN_LOG).read_text()
    status = json.loads(run_pipeline("status", str(tmp_path / "smoke"), "--json").stdout)
    assert status["state"] == "complete" and not status["integrity"]["stray"], status


def _group_alive(pgid: int) -> list[int]:
    """Processes of process group `pgid` still running (zombies aside)."""
    alive = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                alive.append(int(entry.name))
    return alive


def test_ctrl_c_ends_the_driver_within_a_second_and_says_how_to_resume(tmp_path):
    """SIGINT once a segment is committed: the driver exits 130 within a second, printing the
    resume command, and the embedded Ray's processes end with it."""
    proc = start_pipeline("run", "smoke", "--out", str(tmp_path), "--workers", "2")
    try:
        records = tmp_path / "smoke" / "checkpoints"
        deadline = time.monotonic() + 300
        while not (records.is_dir() and any(records.rglob("*.json"))):
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        took = time.monotonic() - sent
        out = proc.stdout.read()
        deadline = time.monotonic() + 10
        while _group_alive(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = _group_alive(proc.pid)
    finally:
        kill_group(proc)
    assert proc.returncode == 130, out
    assert took < 1.0, took
    assert f"Resume with:\n  pipeline run smoke --out {tmp_path} --workers 2" in out
    assert BANNER not in out
    assert not left, [Path(f"/proc/{p}/cmdline").read_text() for p in left if os.path.exists(
        f"/proc/{p}")]
