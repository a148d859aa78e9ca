"""The progress display: plain log lines when stdout is not a terminal, time-left arithmetic
(docs/architecture.md, "The pipeline": Executor)."""

from __future__ import annotations

import io

import pytest

from pipeline.run import progress as progress_module
from pipeline.run.progress import Progress, format_duration
from pipeline.study.estimate import BatchWork, TimeLeft, shape

SHAPE = shape("foraging", [2], True)


@pytest.mark.parametrize(
    ("seconds", "text"),
    [(None, "?"), (0.4, "0s"), (59, "59s"), (61, "1m 01s"), (3600, "1h 00m"), (7325, "2h 02m")],
)
def test_format_duration(seconds: float | None, text: str) -> None:
    assert format_duration(seconds) == text


def test_plain_lines_when_not_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = [100.0]
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: clock[0])
    # one worker; e1: batch a, segments of 10 and 20 cost units (10 trials each); e2: b, 30
    estimate = TimeLeft({"a": BatchWork("e1", SHAPE, [10.0, 20.0], [0, 1]),
                         "b": BatchWork("e2", SHAPE, [30.0], [0])}, workers=1)
    out = io.StringIO()
    with Progress(estimate, {"e1": (0, 20), "e2": (0, 10)}, stream=out) as p:
        clock[0] += 10
        p.advance("a", 0, trials=10, seconds=20.0)  # twice the model: a1 40 s, b 60 s
        assert p.time_left() == (100.0, {"e1": 40.0, "e2": 100.0})
        assert len(out.getvalue().splitlines()) == 3
        clock[0] += progress_module.PLAIN_EVERY_S - 10
        p.tick({"a": 15.0})  # a1 has run 15 s of its 40
        p.log("reduced e1")
    lines = out.getvalue().splitlines()
    assert "\x1b" not in out.getvalue()
    assert lines[0].endswith("0/30 trials (0 %), 1m 00s left")  # the model: 60 s on one worker
    assert lines[1:3] == ["  e1: 0/20 trials, 30s left", "  e2: 0/10 trials, 1m 00s left"]
    assert lines[3].endswith("10/30 trials (33 %), 1m 25s left")
    assert lines[4:6] == ["  e1: 10/20 trials, 25s left", "  e2: 0/10 trials, 1m 25s left"]
    assert lines[6].endswith("reduced e1")
    assert lines[7].endswith("10/30 trials (33 %), 1m 25s left")
