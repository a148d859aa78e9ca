"""One `pipeline run` session: plan (or re-plan) the study, check the folder, start Ray,
execute, report.

docs/architecture.md, "The pipeline". The store is already open and locked (`Store.open_for_run`).
A study keeps the plan of its first start (manifest.json), so resuming with another number of
workers finds the same batches and checkpoints. Before anything runs, a resumed folder is checked
against its records, hashes included (`pipeline.store.integrity`): stray files are removed, damaged
segments and reductions are forgotten, and the driver rebuilds them.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from types import FrameType

import ray

from pipeline.results.report import write_report
from pipeline.run.executor import ClusterUnreachable, Driver, ReductionFailed, ray_session
from pipeline.run.progress import Progress, format_duration
from pipeline.store import integrity
from pipeline.store.folder import RUN_LOG, Store, StoreError
from pipeline.store.integrity import Inspection
from pipeline.study.plan import Plan, batch_size_for, make_plan
from pipeline.study.spec import Study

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
        plan, found = None, None
        if store.exists():
            try:
                stored = store.read_manifest()["plan"]
            except StoreError as e:
                print(e, file=sys.stderr)
                return e.exit_code
            plan = make_plan(study, stored["batch_size"])
            if not plan.matches(stored):
                print(
                    f"{store.root}: its manifest.json holds another plan of this study (made "
                    "by other code). Fix: rerun with --fresh to start over.",
                    file=sys.stderr,
                )
                return 2
            found = _check_and_prepare(store, plan)
            if not Driver(store, plan, study.trace, 1, found).pending():
                print(f"{study.name}: already complete in {store.root}.")
                return _write_report(store)
        with ray_session(workers, address, store.root / RUN_LOG) as slots:
            stop = StopRequest()
            previous = {s: signal.signal(s, stop) for s in STOP_SIGNALS}  # after Ray's own
            try:
                plan = plan or make_plan(study, batch_size_for(study, slots))
                if not _execute(store, study, plan, source, slots, address, stop, found):
                    _exit_at_once(store, resume_command)
            finally:
                for s, handler in previous.items():
                    signal.signal(s, handler)
    except KeyboardInterrupt:
        return _interrupted(resume_command)
    except ClusterUnreachable as e:
        print(e, file=sys.stderr)
        return 1
    except OSError as e:
        print(
            f"\nCould not write the study folder: {e}. The segment being written was not "
            "committed (its files were removed); everything committed before is kept. After "
            f"freeing space (or fixing the cause), resume with:\n  {resume_command}",
            file=sys.stderr,
            flush=True,
        )
        return 1
    except ReductionFailed as e:
        print(f"\n{e}\nCommitted segments are kept; resume with:\n  {resume_command}",
              file=sys.stderr, flush=True)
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
    return _write_report(store)


def _write_report(store: Store) -> int:
    """Write the finished study's report (`pipeline report`) and print where it is; 1 when that
    fails (the study itself stays complete)."""
    try:
        written = write_report(str(store.root))
    except Exception as e:  # the results are safe; say so, and how to retry
        print(f"The study is complete, but writing its report failed: {type(e).__name__}: {e}"
              f"\nRetry with:\n  pipeline report {store.root}", file=sys.stderr, flush=True)
        return 1
    print(f"Report: {written.html}", flush=True)
    return 0


def _interrupted(resume_command: str) -> int:
    print(
        f"\nInterrupted; everything committed so far is kept. Resume with:\n  {resume_command}",
        flush=True,
    )
    return 130


def _exit_at_once(store: Store, resume_command: str) -> None:
    """End the process on Ctrl-C once the driver has stopped (tasks cancelled, no commit or
    reduction under way): say how to resume, free the folder, end the embedded Ray's
    processes (the driver's descendants) with SIGKILL and exit 130, without Ray's graceful
    teardown or the interpreter's, which take seconds. A cluster drops a vanished driver's
    job."""
    code = _interrupted(resume_command)
    store.release()
    sys.stdout.flush()
    sys.stderr.flush()
    for pid in _descendants(os.getpid()):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    os._exit(code)


def _descendants(root: int) -> list[int]:
    """The processes descended from process `root`, from /proc (none where there is none)."""
    children: dict[int, list[int]] = {}
    for entry in os.scandir("/proc") if os.path.isdir("/proc") else []:
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat") as stat:
                parent = int(stat.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        children.setdefault(parent, []).append(int(entry.name))
    out, todo = [], [root]
    while todo:
        kids = children.get(todo.pop(), [])
        out += kids
        todo += kids
    return out


def _check_and_prepare(store: Store, plan: Plan) -> Inspection:
    """Check a resumed folder against its records (sizes and hashes), say what was found, remove
    the strays and forget the reductions whose inputs or outputs are damaged."""
    started = time.monotonic()
    batches = [(b.batch_id, len(b.segments)) for b in plan.batches]
    found = integrity.inspect(store, batches, hashes=True)
    took = time.monotonic() - started
    experiments = {name: [b.batch_id for b in bs] for name, bs in plan.experiments().items()}
    for line in integrity.prepare_repair(store, found, experiments):
        print(line, flush=True)
    if not found.clean:
        print(f"  (checked {found.files_checked:,} files, {found.bytes_checked / 1e6:,.1f} MB, "
              f"sha256, in {took:.1f} s)", flush=True)
    return found


def _execute(
    store: Store,
    study: Study,
    plan: Plan,
    source: str,
    slots: int,
    address: str | None,
    stop: StopRequest,
    found: Inspection | None,
) -> bool:
    """Record this start in the manifest and drive the plan to its end; False when stopped."""
    store.record_start(study, plan.to_json(), source, slots, address)
    driver = Driver(store, plan, study.trace, slots, found)
    done, _ = driver.done_trials_and_cost()
    already = f", {done:,} already done" if done else ""
    rerun = driver.rerun_segments()
    already += f", {rerun} committed segments to rebuild" if rerun else ""
    print(
        f"{study.name}: {plan.trials():,} trials in {len(plan.batches)} batches on {slots} "
        f"CPUs{already}; results in {store.root}",
        flush=True,
    )
    with Progress(driver.time_left(), driver.trials_by_experiment()) as progress:
        try:
            return driver.run(progress, stop=lambda: stop.requested)
        except BaseException:
            driver.cancel()
            raise
