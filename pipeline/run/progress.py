"""Progress of a running study: a rich bar on a terminal, plain log lines otherwise.

ARCHITECTURE.md, "The pipeline": Executor (trials done / total, trials per second, time left).
Trials differ in cost (an eight-robot trial takes longer than a one-robot one), so time left is
estimated from work units (`BatchPlan.cost`) done this session, not from trial counts.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from rich.console import Console
from rich.progress import BarColumn, TaskID, TextColumn
from rich.progress import Progress as RichProgress

from pipeline.results.status import format_duration

PLAIN_EVERY_S = 30.0
"""Seconds between plain progress lines (when stdout is not a terminal)."""


class Progress:
    """Counts trials and work as segments commit, and shows them."""

    def __init__(
        self,
        total_trials: int,
        total_cost: float,
        done_trials: int,
        done_cost: float,
        stream: TextIO | None = None,
    ) -> None:
        self.stream = stream or sys.stdout
        self.total_trials, self.total_cost = total_trials, total_cost
        self.trials, self.cost = done_trials, done_cost
        self.session_trials, self.session_cost = 0, 0.0
        self.started = time.monotonic()
        self.last_line = 0.0
        self.console = Console(file=self.stream)
        self.bar: RichProgress | None = None
        self.task: TaskID | None = None

    def __enter__(self) -> Progress:
        if self.console.is_terminal:
            self.bar = RichProgress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                TextColumn("{task.fields[trials]}"),
                TextColumn("{task.fields[rate]}"),
                TextColumn("{task.fields[left]}"),
                console=self.console,
            )
            self.bar.start()
            self.task = self.bar.add_task(
                "trials", total=self.total_cost, completed=self.cost, **self._fields()
            )
        else:
            self.line()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()
        else:
            self.line()

    def rate(self) -> float:
        """Trials per second in this session."""
        return self.session_trials / max(time.monotonic() - self.started, 1e-9)

    def time_left(self) -> float | None:
        """Seconds left at this session's pace, None before anything finished."""
        if self.session_cost <= 0:
            return None
        per_cost = (time.monotonic() - self.started) / self.session_cost
        return (self.total_cost - self.cost) * per_cost

    def _fields(self) -> dict[str, str]:
        return {
            "trials": f"{self.trials:,}/{self.total_trials:,} trials",
            "rate": f"{self.rate():.1f} trials/s",
            "left": f"{format_duration(self.time_left())} left",
        }

    def advance(self, trials: int, cost: float) -> None:
        """A segment of `trials` trials and `cost` work units committed."""
        self.trials += trials
        self.cost += cost
        self.session_trials += trials
        self.session_cost += cost
        self.tick()

    def tick(self) -> None:
        """Refresh the rate and time left (the driver calls this about once a second): the bar
        at once, plain lines every PLAIN_EVERY_S seconds."""
        if self.bar is not None and self.task is not None:
            self.bar.update(self.task, completed=self.cost, **self._fields())
        elif time.monotonic() - self.last_line >= PLAIN_EVERY_S:
            self.line()

    def line(self) -> None:
        """One plain progress line."""
        self.last_line = time.monotonic()
        f = self._fields()
        pct = 100 * self.trials / max(self.total_trials, 1)
        stamp = time.strftime("%H:%M:%S")
        print(
            f"{stamp} {f['trials']} ({pct:.0f} %), {f['rate']}, {f['left']}",
            file=self.stream,
            flush=True,
        )

    def log(self, message: str) -> None:
        """A message above the bar (or a plain line)."""
        if self.bar is not None:
            self.bar.console.print(message)
        else:
            print(f"{time.strftime('%H:%M:%S')} {message}", file=self.stream, flush=True)
