"""Executor: runs a plan on Ray, one task per (batch, segment), and reduces as it goes.

docs/architecture.md, "The pipeline": Executor. The driver hands a worker the batch's state after
the previous segment; the worker runs the segment's trials through `engine.run_batch` into a
`ShardSink` in a scratch folder of its own and returns the files it wrote, with the new state,
through Ray's object store. Only the driver writes the study folder (`Store.commit_segment`: files,
state, and last the record that marks the segment done), so a cluster needs no shared file system
and a worker that dies mid-segment leaves nothing behind; Ray simply runs the task again
(`max_retries`). The driver chains segment k + 1 of a batch after segment k, keeps a bounded
window of tasks in flight with `ray.wait` (`plan.next_batches` says which), and reduces each
experiment in a thread of its own as soon as the experiment's batches are done; the study's
reduction runs last.

Repairs (`pipeline.store.integrity`): a segment that is not done is run again from the state the
segment before it stored; where that state is lost too, from the nearest earlier one that is
stored (`segments_to_run`), and the segments re-run only to rebuild a state rewrite their files
with the same bits.
"""

from __future__ import annotations

import gc
import logging
import os
import pickle
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor
from concurrent.futures import wait as wait_futures
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import ray

from pipeline.results.reduce import reduce_experiment, reduce_study
from pipeline.run.progress import Progress
from pipeline.simulate import engine
from pipeline.store.folder import Store, reduction_intent
from pipeline.store.integrity import Inspection, SegmentHealth
from pipeline.store.sinks import ShardSink
from pipeline.study import estimate
from pipeline.study.estimate import TimeLeft
from pipeline.study.plan import BatchPlan, Plan, next_batches
from pipeline.study.spec import trace_selector

OBJECT_STORE_BYTES = 256 * 1024**2
"""The embedded Ray's object store: tasks exchange only small summaries (docs/architecture.md)."""
TASK_RETRIES = 3
CONNECT_TIMEOUT_S = 10
STOP_POLL_S = 0.2
"""Longest wait for a task before the driver looks at a stop request again (Ctrl-C)."""


@contextmanager
def ray_session(workers: int | None, address: str | None,
                log: Path | None = None) -> Iterator[int]:
    """Start an embedded Ray (all cores, or `workers`), or join the cluster at `address` (or
    RAY_ADDRESS); yields the number of CPUs to plan for, and shuts Ray down afterwards. Ray's
    own output (its banners and log lines) goes to the run log `log` (`ray_output_to`)."""
    address = address or os.environ.get("RAY_ADDRESS") or None
    with ray_output_to(log):
        if address:
            _check_reachable(address)
            ray.init(address=address, configure_logging=False, log_to_driver=False)
            cpus = workers or int(ray.cluster_resources().get("CPU", 1))
        else:
            cpus = workers or os.cpu_count() or 1
            ray.init(
                address="local",
                num_cpus=cpus,
                include_dashboard=False,
                object_store_memory=OBJECT_STORE_BYTES,
                configure_logging=False,
                log_to_driver=False,
            )
        try:
            yield cpus
        finally:
            ray.shutdown()


@contextmanager
def ray_output_to(log: Path | None) -> Iterator[None]:
    """Send what Ray writes in this process to the file `log` (appended; nothing changes when
    None): its Python loggers' records, which `ray.init(configure_logging=False)` leaves
    without a handler, so `logging.lastResort` (the handler of last resort) takes them, and
    whatever its C++ core writes to file descriptor 2, which is pointed at the log while
    `sys.stderr` keeps the terminal, and the messages the cluster sends the driver
    (`_ray_messages_to`). The workers' own output stays in Ray's session logs
    (`log_to_driver=False`)."""
    if log is None:
        yield
        return
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a", buffering=1) as stream:
        stream.write(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} pipeline run, pid "
                     f"{os.getpid()}\n")
        handler = logging.StreamHandler(stream)
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        last_resort, logging.lastResort = logging.lastResort, handler
        printer = _ray_messages_to(stream)
        sys.stderr.flush()
        terminal = os.dup(2)
        os.dup2(stream.fileno(), 2)
        saved = sys.stderr
        if _writes_to_fd_2(saved):
            sys.stderr = open(os.dup(terminal), "w", buffering=1)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(terminal, 2)
            os.close(terminal)
            if sys.stderr is not saved:
                sys.stderr.close()
                sys.stderr = saved
            logging.lastResort = last_resort
            printer()


def _ray_messages_to(stream: Any) -> Callable[[], None]:
    """Print the messages the cluster sends the driver (a worker died and its task will be
    retried, ...) to `stream`: Ray prints them to `sys.stdout` through its module function
    `print_to_stdstream`, looked up at each message, with no public setting. Returns what
    undoes it (nothing where this Ray has no such function)."""
    from ray._private import worker as ray_worker

    original = getattr(ray_worker, "print_to_stdstream", None)
    if original is None or not hasattr(ray_worker, "print_worker_logs"):
        return lambda: None

    def to_log(data: dict[str, Any], ignore_prefix: bool = False) -> None:
        ray_worker.print_worker_logs(data, stream, ignore_prefix)

    ray_worker.print_to_stdstream = to_log

    def undo() -> None:
        ray_worker.print_to_stdstream = original

    return undo


def _writes_to_fd_2(stream: Any) -> bool:
    """Whether a text stream writes to file descriptor 2 (not so under a test's capture)."""
    try:
        return stream.fileno() == 2
    except (AttributeError, OSError, ValueError):
        return False


class ClusterUnreachable(ConnectionError):
    """Nothing answers at the cluster address (ray.init would retry for minutes)."""


def _check_reachable(address: str) -> None:
    """Fail fast when nothing listens at a `host:port` cluster address."""
    host, _, port = address.rpartition(":")
    if "://" in address or not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as e:
        raise ClusterUnreachable(
            f"no Ray cluster answers at {address} ({e}). Fix: check --address or RAY_ADDRESS, "
            "and that `ray start --head` runs there."
        ) from None


class ReductionFailed(RuntimeError):
    """A reduction raised; the segments it would have reduced stay committed."""


_imports_frozen = False
"""Whether this worker process has frozen what it held before its first segment."""


def _freeze_imports() -> None:
    """Take what the worker process holds before its first segment (its imports: Ray, pyarrow,
    numba's compiled kernels; about 200,000 objects) out of the garbage collector's sight
    (`gc.freeze`, after one collection): a full collection otherwise walks all of them each
    time, measured here 0.45 s of a 12.7 s stretch of foraging learning trials (3.6 %), 0.06 s
    frozen, the stretch 2 to 5 % faster. What the segments make is collected as before."""
    global _imports_frozen
    if not _imports_frozen:
        gc.collect()
        gc.freeze()
        _imports_frozen = True


_kinds_run: set[tuple[str, bool]] = set()
"""(task, learning) of the segments this worker process has run: its first of a kind also
compiles that kind's kernels (summary "warm" false)."""


@ray.remote(num_cpus=1, max_retries=TASK_RETRIES)
def run_segment(
    batch: engine.Batch,
    batch_id: str,
    segment: int,
    bounds: tuple[int, int],
    trace: str,
    state: bytes | None,
) -> dict[str, Any]:
    """Run one segment of one batch from `state` (the pickled state after the previous segment,
    None for the first); returns its summary, its files as [(path relative to the store,
    content, rows or None)] and the pickled new state. Touches no shared folder: a pure function
    of its arguments, so Ray may run it again anywhere."""
    _freeze_imports()
    started = time.perf_counter()
    runs = batch.runs
    kind = (runs[0].task, runs[0].learning)
    warm = kind in _kinds_run
    with tempfile.TemporaryDirectory(prefix="balch-segment-") as scratch:
        sink = ShardSink(scratch, batch_id, segment, runs[0].task)
        try:
            new_state = engine.run_batch(
                batch,
                sink,
                start=bounds[0],
                stop=bounds[1],
                state=pickle.loads(state) if state is not None else None,
                trace=trace_selector(trace, runs[0].trials),
            )
            counts = sink.commit()
        except BaseException:
            sink.abort()
            raise
        files = sink.committed_files()
    _kinds_run.add(kind)
    summary = {
        "batch": batch_id,
        "segment": segment,
        "trials": (bounds[1] - bounds[0]) * len(runs),
        "seconds": time.perf_counter() - started,
        "warm": warm,
        "host": os.uname().nodename,
        "node": ray.get_runtime_context().get_node_id(),
        "rows": counts["rows"],
        "bytes": counts["bytes"],
    }
    return {
        "summary": summary,
        "files": files,
        "state": pickle.dumps(new_state, protocol=pickle.HIGHEST_PROTOCOL),
    }


def reduce_stage(store: Store, experiment: str | None) -> str:
    """Reduce one experiment's shards into its tables, or (None) the whole study's, and record
    the files written (`Store.mark_reduced`); returns the stage name. The files are named in the
    stage's intent before they are written (`Store.declare_writes`): a driver killed before the
    record leaves files integrity knows an interrupted commit left. Where the record cannot be
    written (a full disk), the files are deleted again: nothing is left that no record names,
    and the next run reduces the stage anew (a reduction that fails removes its own files)."""
    stage = "study" if experiment is None else f"experiment-{experiment}"
    intent = reduction_intent(stage)

    def declare(files: list[str]) -> None:
        store.declare_writes(intent, f"reduction {stage}", files)

    files: list[str] = []
    try:
        if experiment is None:
            files = reduce_study(str(store.root), declare)
        else:
            files = reduce_experiment(str(store.root), experiment, declare)
        store.mark_reduced(stage, files)
    except BaseException:
        for rel in files:
            (store.root / rel).unlink(missing_ok=True)
        store.clear_intent(intent)
        raise
    return stage


def segments_to_run(health: list[SegmentHealth]) -> list[int]:
    """The segments of one batch to run, in order: every segment that is not done, each
    preceded by the segments since the nearest stored state before it (a state is rebuilt by
    running forward; those segments rewrite the same bits)."""
    have_state = {-1} | {k for k, h in enumerate(health) if h.done and h.state_ok}
    out: list[int] = []
    for k, h in enumerate(health):
        if h.done or (out and k <= out[-1]):
            continue
        start = max(j for j in have_state if j < k) + 1
        out.extend(range(start, k + 1))
        have_state.update(range(start, k + 1))
    return out


class Driver:
    """Submits segments and reductions, commits what comes back, and follows the study to its
    end. `found`: the folder's inspection (None for a new study: nothing is done)."""

    def __init__(
        self, store: Store, plan: Plan, trace: str, slots: int, found: Inspection | None = None
    ) -> None:
        self.store, self.plan, self.trace = store, plan, trace
        self.window = max(1, slots)
        self.queue: dict[str, list[int]] = {}
        self.health: dict[str, list[SegmentHealth]] = {}
        for b in plan.batches:
            health = found.segments[b.batch_id] if found else [
                SegmentHealth() for _ in b.segments]
            self.health[b.batch_id] = health
            self.queue[b.batch_id] = segments_to_run(health)
        self.in_flight: dict[ray.ObjectRef, BatchPlan] = {}
        self.submitted: dict[str, float] = {}  # batch id -> when its segment in flight was sent
        self.reductions: dict[Future[str], str] = {}
        self._reducer: ThreadPoolExecutor | None = None

    def done_trials_and_cost(self) -> tuple[int, float]:
        """Trials and work that need not run again (committed by earlier sessions)."""
        trials = cost = 0.0
        for b in self.plan.batches:
            queued = set(self.queue[b.batch_id])
            for k in range(len(b.segments)):
                if k not in queued:
                    trials += b.trials(k)
                    cost += b.cost(k)
        return int(trials), cost

    def time_left(self) -> TimeLeft:
        """The time-left estimate of what is queued (`pipeline.study.estimate`), its ratios
        of measured to predicted time seeded from the segments committed before."""
        seconds = {b: estimate.record_seconds(health) for b, health in self.health.items()}
        batches = [b.to_json() for b in self.plan.batches]
        return estimate.from_plan(batches, self.queue, seconds, self.window)

    def trials_by_experiment(self) -> dict[str, tuple[int, int]]:
        """Experiment -> (trials that need not run again, trials in all), in study order."""
        out = {}
        for name, batches in self.plan.experiments().items():
            total = sum(b.trials() for b in batches)
            left = sum(b.trials(k) for b in batches for k in self.queue[b.batch_id])
            out[name] = (total - left, total)
        return out

    def running(self) -> dict[str, float]:
        """Batch id -> seconds since its segment in flight was sent."""
        now = time.monotonic()
        return {bid: now - t for bid, t in self.submitted.items()}

    def rerun_segments(self) -> int:
        """Segments already committed once that will run again (repairs)."""
        return sum(self.health[b][k].record is not None for b, q in self.queue.items() for k in q)

    def pending(self) -> bool:
        """Whether any segment or reduction is left to run."""
        stages = [f"experiment-{name}" for name in self.plan.experiments()] + ["study"]
        unfinished = any(self.queue.values())
        return unfinished or not all(self.store.is_reduced(s) for s in stages)

    def _next(self) -> dict[str, int]:
        """The next segment to run per batch (its segment count when nothing is left)."""
        return {b.batch_id: (self.queue[b.batch_id] or [len(b.segments)])[0]
                for b in self.plan.batches}

    def _submit_segments(self) -> None:
        busy = {b.batch_id for b in self.in_flight.values()}
        for b in next_batches(self.plan, self._next(), busy, self.window - len(busy)):
            k = self.queue[b.batch_id][0]
            state = self.store.state_bytes(b.batch_id, k - 1) if k > 0 else None
            ref = run_segment.remote(
                engine.Batch(runs=b.runs, study_seed=b.seed),
                b.batch_id,
                k,
                b.segments[k],
                self.trace,
                state,
            )
            self.in_flight[ref] = b
            self.submitted[b.batch_id] = time.monotonic()

    def _submit_reductions(self) -> None:
        if self._reducer is None:
            self._reducer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="reduce")
        pending = set(self.reductions.values())
        experiments = self.plan.experiments()
        all_reduced = True
        for name, batches in experiments.items():
            stage = f"experiment-{name}"
            if self.store.is_reduced(stage):
                continue
            all_reduced = False
            if stage not in pending and not any(self.queue[b.batch_id] for b in batches):
                self.reductions[self._reducer.submit(reduce_stage, self.store, name)] = stage
        if all_reduced and "study" not in pending and not self.store.is_reduced("study"):
            self.reductions[self._reducer.submit(reduce_stage, self.store, None)] = "study"

    def _commit(self, b: BatchPlan, result: dict[str, Any], progress: Progress) -> None:
        """Write a finished segment into the store (driver only) and move its batch on."""
        summary = result["summary"]
        k = summary["segment"]
        before = self.health[b.batch_id][k].record
        record = self.store.commit_segment(
            b.batch_id, k, result["files"], result["state"], summary)
        sent = self.submitted.pop(b.batch_id, None)
        wall = None if sent is None else time.monotonic() - sent
        self.health[b.batch_id][k] = SegmentHealth(done=True, state_ok=True, record=record)
        self.queue[b.batch_id].remove(k)
        if before is not None and _hashes(before) != _hashes(record):
            progress.log(f"warning: segment {k} of {b.batch_id} came back with other bits "
                         "than its earlier commit (determinism broken?)")
        progress.advance(b.batch_id, k, summary["trials"], summary.get("seconds"),
                         summary.get("warm", True), wall)

    def run(self, progress: Progress, stop: Callable[[], bool]) -> bool:
        """Run everything that is not done yet; raises the first task failure. Returns False
        when `stop()` turned true first (checked every STOP_POLL_S seconds at most); tasks in
        flight are then cancelled and their segments simply run again next time."""
        try:
            while True:
                if stop():
                    self.cancel()
                    return False
                self._submit_segments()
                self._submit_reductions()
                if not self.in_flight and not self.reductions:
                    return True
                if self.in_flight:
                    timeout = 0.1 if self.reductions else STOP_POLL_S
                    ready, _ = ray.wait(list(self.in_flight), num_returns=1, timeout=timeout)
                else:
                    ready = []
                    wait_futures(list(self.reductions), timeout=STOP_POLL_S,
                                 return_when=FIRST_COMPLETED)
                progress.tick(self.running())
                for ref in ready:
                    self._commit(self.in_flight.pop(ref), ray.get(ref), progress)
                for future in [f for f in self.reductions if f.done()]:
                    stage = self.reductions.pop(future)
                    try:
                        future.result()
                    except OSError:
                        raise
                    except Exception as e:
                        raise ReductionFailed(f"reducing {stage} failed: {e!r}") from e
                    progress.log(f"reduced {stage.removeprefix('experiment-')}")
        finally:
            if self._reducer is not None:
                self._reducer.shutdown(wait=True, cancel_futures=True)
                self._reducer = None
                self.reductions.clear()

    def cancel(self) -> None:
        """Stop every task in flight (on Ctrl-C or a failure)."""
        for ref in self.in_flight:
            ray.cancel(ref, force=True)
        self.in_flight.clear()
        self.submitted.clear()


def _hashes(record: dict[str, Any]) -> list[tuple[str, str]]:
    return sorted((f["path"], f["sha256"]) for f in record["files"])
