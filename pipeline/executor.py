"""Executor: runs a plan on Ray, one task per (batch, segment), and reduces as it goes.

ARCHITECTURE.md, "The pipeline": Executor. A worker loads the batch's state after the previous
segment from the store, runs the segment's trials through `engine.run_batch` into a
`ShardSink`, commits the shards, and writes the segment's checkpoint last: that file marks the
segment done. Re-running a segment rewrites the same shard names, so Ray may retry a task whose
worker died (`max_retries`). The driver chains segment k + 1 of a batch after segment k, keeps a
bounded window of tasks in flight with `ray.wait` (`plan.next_batches` says which), and
receives only small summaries. An experiment's reduction starts as soon as its batches are
done; the study's reduction runs last.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import ray

from pipeline import engine
from pipeline.plan import BatchPlan, Plan, next_batches
from pipeline.progress import Progress
from pipeline.reduce import reduce_experiment, reduce_study
from pipeline.sinks import ShardSink
from pipeline.store import Store
from pipeline.study import trace_selector

OBJECT_STORE_BYTES = 256 * 1024**2
"""The embedded Ray's object store: tasks exchange only small summaries (ARCHITECTURE)."""
TASK_RETRIES = 3
CONNECT_TIMEOUT_S = 10


@contextmanager
def ray_session(workers: int | None, address: str | None) -> Iterator[int]:
    """Start an embedded Ray (all cores, or `workers`), or join the cluster at `address` (or
    RAY_ADDRESS); yields the number of CPUs to plan for, and shuts Ray down afterwards."""
    address = address or os.environ.get("RAY_ADDRESS") or None
    if address:
        _check_reachable(address)
        ray.init(address=address, configure_logging=False)
        cpus = workers or int(ray.cluster_resources().get("CPU", 1))
    else:
        cpus = workers or os.cpu_count() or 1
        ray.init(
            address="local",
            num_cpus=cpus,
            include_dashboard=False,
            object_store_memory=OBJECT_STORE_BYTES,
            configure_logging=False,
        )
    try:
        yield cpus
    finally:
        ray.shutdown()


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


@ray.remote(num_cpus=1, max_retries=TASK_RETRIES)
def run_segment(
    root: str, batch: engine.Batch, batch_id: str, segment: int, bounds: tuple[int, int], trace: str
) -> dict[str, Any]:
    """Run one segment of one batch and commit it; returns its summary.

    Idempotent: a segment whose checkpoint exists is not run again (its worker may have died
    after committing), and a re-run overwrites the same shards.
    """
    store = Store(root)
    if store.segments_done(batch_id) > segment:
        return store.summaries(batch_id)[segment]
    started = time.perf_counter()
    state = store.load_state(batch_id, segment - 1) if segment > 0 else None
    runs = batch.runs
    sink = ShardSink(root, batch_id, segment, runs[0].task)
    try:
        state = engine.run_batch(
            batch,
            sink,
            start=bounds[0],
            stop=bounds[1],
            state=state,
            trace=trace_selector(trace, runs[0].trials),
        )
        counts = sink.commit()
    except BaseException:
        sink.abort()
        raise
    trials = (bounds[1] - bounds[0]) * len(runs)
    summary = {
        "batch": batch_id,
        "segment": segment,
        "trials": trials,
        "seconds": time.perf_counter() - started,
        "host": os.uname().nodename,
        "node": ray.get_runtime_context().get_node_id(),
        "rows": counts["rows"],
        "bytes": counts["bytes"],
    }
    store.save_checkpoint(batch_id, segment, state, summary)
    return summary


@ray.remote(num_cpus=1, max_retries=TASK_RETRIES)
def run_reduction(root: str, experiment: str | None) -> str:
    """Reduce one experiment's shards into its tables, or (None) the whole study's."""
    if experiment is None:
        reduce_study(root)
        stage = "study"
    else:
        reduce_experiment(root, experiment)
        stage = f"experiment-{experiment}"
    Store(root).mark_reduced(stage)
    return stage


class Driver:
    """Submits segments and reductions, and follows them to the end of the study."""

    def __init__(self, store: Store, plan: Plan, trace: str, slots: int) -> None:
        self.store, self.plan, self.trace = store, plan, trace
        self.window = max(1, slots)
        self.root = str(store.root)
        self.next = {b.batch_id: store.segments_done(b.batch_id) for b in plan.batches}
        self.in_flight: dict[ray.ObjectRef, tuple[BatchPlan | None, str | None]] = {}

    def done_trials_and_cost(self) -> tuple[int, float]:
        """Trials and work already committed (by earlier sessions)."""
        trials = cost = 0.0
        for b in self.plan.batches:
            for k in range(self.next[b.batch_id]):
                trials += b.trials(k)
                cost += b.cost(k)
        return int(trials), cost

    def pending(self) -> bool:
        """Whether any segment or reduction is left to run."""
        stages = [f"experiment-{name}" for name in self.plan.experiments()] + ["study"]
        unfinished = any(not self._finished(b) for b in self.plan.batches)
        return unfinished or not all(self.store.is_reduced(s) for s in stages)

    def _finished(self, b: BatchPlan) -> bool:
        return self.next[b.batch_id] >= len(b.segments)

    def _submit_segments(self) -> None:
        busy = {b.batch_id for b, _ in self.in_flight.values() if b is not None}
        for b in next_batches(self.plan, self.next, busy, self.window - len(busy)):
            k = self.next[b.batch_id]
            ref = run_segment.remote(
                self.root,
                engine.Batch(runs=b.runs, study_seed=self.plan.seed),
                b.batch_id,
                k,
                b.segments[k],
                self.trace,
            )
            self.in_flight[ref] = (b, None)

    def _submit_reductions(self) -> None:
        pending = {stage for _, stage in self.in_flight.values() if stage is not None}
        experiments = self.plan.experiments()
        all_reduced = True
        for name, batches in experiments.items():
            stage = f"experiment-{name}"
            if self.store.is_reduced(stage):
                continue
            all_reduced = False
            if stage not in pending and all(self._finished(b) for b in batches):
                self.in_flight[run_reduction.remote(self.root, name)] = (None, stage)
        if all_reduced and "study" not in pending and not self.store.is_reduced("study"):
            self.in_flight[run_reduction.remote(self.root, None)] = (None, "study")

    def run(self, progress: Progress, stop: Callable[[], bool]) -> bool:
        """Run everything that is not done yet; raises the first task failure. Returns False
        when `stop()` turned true first (checked about once a second); tasks in flight are then
        cancelled and their segments simply run again next time."""
        while True:
            if stop():
                self.cancel()
                return False
            self._submit_segments()
            self._submit_reductions()
            if not self.in_flight:
                return True
            ready, _ = ray.wait(list(self.in_flight), num_returns=1, timeout=1.0)
            progress.tick()
            for ref in ready:
                batch, stage = self.in_flight.pop(ref)
                result = ray.get(ref)
                if batch is not None:
                    self.next[batch.batch_id] += 1
                    progress.advance(result["trials"], batch.cost(result["segment"]))
                else:
                    progress.log(f"reduced {stage.removeprefix('experiment-')}")

    def cancel(self) -> None:
        """Stop every task in flight (on Ctrl-C or a failure)."""
        for ref in self.in_flight:
            ray.cancel(ref, force=True)
        self.in_flight.clear()
