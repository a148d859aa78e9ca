"""Progress of a running study: a rich bar on a terminal, plain log lines otherwise.

docs/architecture.md, "The pipeline": Executor (trials done / total, time left). Time left comes
from the plan's cost model corrected by the segments' measured times (`pipeline.study.estimate`),
overall and per experiment: a bar per experiment under the overall one on a terminal, an
indented line per unfinished experiment under each plain line otherwise.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from typing import TextIO

from rich.console import Console
from rich.progress import BarColumn, TaskID, TextColumn
from rich.progress import Progress as RichProgress

from pipeline.results.status import format_duration
from pipeline.study.estimate import TimeLeft

PLAIN_EVERY_S = 30.0
"""Seconds between plain progress lines (when stdout is not a terminal)."""

BAR_EVERY_S = 1.0
"""Seconds between refreshes of the bars' time left (on a terminal)."""


class Progress:
    """Counts trials per experiment as segments commit, and shows them with the time left.

    trials: experiment -> (trials done, trials in all), in study order."""

    def __init__(
        self,
        estimate: TimeLeft,
        trials: Mapping[str, tuple[int, int]],
        stream: TextIO | None = None,
    ) -> None:
        self.stream = stream or sys.stdout
        self.estimate = estimate
        self.done = {name: done for name, (done, _) in trials.items()}
        self.total = {name: total for name, (_, total) in trials.items()}
        self.running: dict[str, float] = {}
        self.last_line = self.last_bar = 0.0
        self.console = Console(file=self.stream)
        self.bar: RichProgress | None = None
        self.tasks: dict[str, TaskID] = {}

    def __enter__(self) -> Progress:
        if self.console.is_terminal:
            self.bar = RichProgress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                TextColumn("{task.fields[trials]}"),
                TextColumn("{task.fields[left]}"),
                console=self.console,
            )
            self.bar.start()
            for name in [None, *self.total]:
                self.tasks[name or ""] = self.bar.add_task(
                    name and f"  {name}" or "trials", total=1.0, trials="", left="")
            self._update_bars()
        else:
            self.line()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()
        else:
            self.line()

    def time_left(self) -> tuple[float, dict[str, float]]:
        """Seconds left overall and per experiment (`TimeLeft.seconds_left`)."""
        return self.estimate.seconds_left(self.running)

    def advance(self, batch_id: str, segment: int, trials: int, seconds: float | None,
                warm: bool = True, wall: float | None = None) -> None:
        """Segment `segment` of `batch_id` committed: `trials` trials in `seconds` (`warm`:
        not its worker's first of its kind; `wall`: seconds from its sending to its commit,
        `TimeLeft.measured`)."""
        self.estimate.measured(batch_id, segment, seconds, warm, wall)
        self.done[self.estimate.batches[batch_id].experiment] += trials
        self.running.pop(batch_id, None)
        self.tick(now=True)

    def tick(self, running: Mapping[str, float] | None = None, now: bool = False) -> None:
        """Refresh the time left (the driver calls this several times a second, with the
        seconds each batch's segment in flight has run): the bars every BAR_EVERY_S seconds
        (`now`: at once), plain lines every PLAIN_EVERY_S seconds."""
        if running is not None:
            self.running = dict(running)
        if self.bar is not None:
            if now or time.monotonic() - self.last_bar >= BAR_EVERY_S:
                self._update_bars()
        elif time.monotonic() - self.last_line >= PLAIN_EVERY_S:
            self.line()

    def _texts(self) -> dict[str, tuple[float, str, str]]:
        """Per row ("" overall, else an experiment): (fraction done, trials, time left)."""
        overall, each = self.time_left()
        done, total = sum(self.done.values()), sum(self.total.values())
        rows = {"": (done, total, overall)}
        rows |= {n: (self.done[n], self.total[n], each.get(n, 0.0)) for n in self.total}
        return {name: (d / max(t, 1), f"{d:,}/{t:,} trials", f"{format_duration(s)} left")
                for name, (d, t, s) in rows.items()}

    def _update_bars(self) -> None:
        assert self.bar is not None
        self.last_bar = time.monotonic()
        for name, (fraction, trials, left) in self._texts().items():
            self.bar.update(self.tasks[name], completed=fraction, trials=trials, left=left)

    def line(self) -> None:
        """One plain progress line, and one per experiment not yet done."""
        self.last_line = time.monotonic()
        stamp = time.strftime("%H:%M:%S")
        texts = self._texts()
        fraction, trials, left = texts.pop("")
        lines = [f"{stamp} {trials} ({100 * fraction:.0f} %), {left}"]
        lines += [f"  {name}: {trials}, {left}" for name, (f, trials, left) in texts.items()
                  if f < 1]
        print("\n".join(lines), file=self.stream, flush=True)

    def log(self, message: str) -> None:
        """A message above the bar (or a plain line)."""
        if self.bar is not None:
            self.bar.console.print(message)
        else:
            print(f"{time.strftime('%H:%M:%S')} {message}", file=self.stream, flush=True)
