"""One `pipeline run` session: plan (or re-plan) the study, start Ray, execute, report.

ARCHITECTURE.md, "The pipeline". The store is already open and locked (`Store.open_for_run`).
A study keeps the plan of its first start (manifest.json), so resuming with another number of
workers finds the same batches and checkpoints.
"""

from __future__ import annotations

import signal
import sys
import time
from types import FrameType

import ray

from pipeline.executor import ClusterUnreachable, Driver, ray_session
from pipeline.plan import Plan, batch_size_for, make_plan
from pipeline.progress import Progress, format_duration
from pipeline.store import Store
from pipeline.study import Study

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Ctrl-C or SIGTERM asks the driver to stop at its next turn (within a second), so that no
    exception is thrown into Ray's own code at a random point; a second one interrupts at once."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


def run_study(
    store: Store,
    study: Study,
    source: str,
    workers: int | None,
    address: str | None,
    resume_command: str,
) -> int:
    """Run what is left of `study` into `store`; returns the exit status (0, 1, 2 or 130)."""
    started = time.monotonic()
    try:
        plan = None
        if store.exists():
            stored = store.read_manifest()["plan"]
            plan = make_plan(study, stored["batch_size"])
            if not plan.matches(stored):
                print(
                    f"{store.root}: its manifest.json holds another plan of this study (made "
                    "by other code). Fix: rerun with --fresh to start over.",
                    file=sys.stderr,
                )
                return 2
            if not Driver(store, plan, study.trace, 1).pending():
                print(f"{study.name}: already complete in {store.root}.")
                return 0
        with ray_session(workers, address) as slots:
            stop = StopRequest()
            previous = {s: signal.signal(s, stop) for s in STOP_SIGNALS}  # after Ray's own
            try:
                plan = plan or make_plan(study, batch_size_for(study, slots))
                finished = _execute(store, study, plan, source, slots, address, stop)
            finally:
                for s, handler in previous.items():
                    signal.signal(s, handler)
        if not finished:
            return _interrupted(resume_command)
    except KeyboardInterrupt:
        return _interrupted(resume_command)
    except ClusterUnreachable as e:
        print(e, file=sys.stderr)
        return 1
    except ray.exceptions.RayError as e:
        print(
            f"\nA task failed; committed work is kept. After fixing the cause, resume with:\n"
            f"  {resume_command}\n\n{e}",
            file=sys.stderr,
            flush=True,
        )
        return 1
    print(
        f"Done in {format_duration(time.monotonic() - started)}. Tables: "
        f'pipeline tables {store.root}   SQL: pipeline query {store.root} "SELECT ..."'
    )
    return 0


def _interrupted(resume_command: str) -> int:
    print(
        f"\nInterrupted; everything committed so far is kept. Resume with:\n  {resume_command}",
        flush=True,
    )
    return 130


def _execute(
    store: Store,
    study: Study,
    plan: Plan,
    source: str,
    slots: int,
    address: str | None,
    stop: StopRequest,
) -> bool:
    """Record this start in the manifest and drive the plan to its end; False when stopped."""
    store.record_start(study, plan.to_json(), source, slots, address)
    driver = Driver(store, plan, study.trace, slots)
    done, done_cost = driver.done_trials_and_cost()
    already = f", {done:,} already done" if done else ""
    print(
        f"{study.name}: {plan.trials():,} trials in {len(plan.batches)} batches on {slots} "
        f"CPUs{already}; results in {store.root}",
        flush=True,
    )
    total_cost = sum(b.cost() for b in plan.batches)
    with Progress(plan.trials(), total_cost, done, done_cost) as progress:
        try:
            return driver.run(progress, stop=lambda: stop.requested)
        except BaseException:
            driver.cancel()
            raise
