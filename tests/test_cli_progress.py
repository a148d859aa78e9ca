"""The progress display: plain log lines when stdout is not a terminal, time-left arithmetic
(ARCHITECTURE.md, "The pipeline": Executor)."""

from __future__ import annotations

import io

import pytest

from pipeline.run import progress as progress_module
from pipeline.run.progress import Progress, format_duration


@pytest.mark.parametrize(
    ("seconds", "text"),
    [(None, "?"), (0.4, "0s"), (59, "59s"), (61, "1m 01s"), (3600, "1h 00m"), (7325, "2h 02m")],
)
def test_format_duration(seconds: float | None, text: str) -> None:
    assert format_duration(seconds) == text


def test_plain_lines_when_not_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = [100.0]
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: clock[0])
    out = io.StringIO()
    with Progress(
        total_trials=100, total_cost=200.0, done_trials=20, done_cost=40.0, stream=out
    ) as p:
        clock[0] += 10
        p.advance(trials=10, cost=40.0)
        assert p.rate() == pytest.approx(1.0)
        assert p.time_left() == pytest.approx(120 * 10 / 40)
        assert len(out.getvalue().splitlines()) == 1
        clock[0] += progress_module.PLAIN_EVERY_S - 10
        p.tick()
        p.log("reduced hand-coded")
    lines = out.getvalue().splitlines()
    assert "\x1b" not in out.getvalue()
    assert "20/100 trials (20 %)" in lines[0] and "? left" in lines[0]
    assert "30/100 trials (30 %), 0.3 trials/s, 1m 30s left" in lines[1]
    assert lines[2].endswith("reduced hand-coded")
    assert "30/100 trials" in lines[3]
