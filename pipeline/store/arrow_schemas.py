"""Explicit Arrow schemas of every table of a study's store, and the records-to-rows conversion.

docs/architecture.md, "Store": `runs/`, `trials/`, `events/`, `steps/` and `policies/` are Parquet
datasets hive-partitioned by task, one file per (table, task, batch, segment):

    <store>/<table>/task=<task>/<batch_id>-s<segment:05d>.parquet      (zstd)

`tables/` holds the reductions (`pipeline.results.reduce`), whose schemas are also here. Nothing is
inferred from data: a record that does not fit its schema is an error, not a new column.

Column conventions: every per-trial table (`trials`, `events`, `steps`) carries `run_id` and
`trial`; `runs` and `trials` also carry the run's descriptors (task, experiment, condition, ...)
in the file so that a shard read on its own is self-describing; `sweep` holds a run's swept
parameter values as canonical JSON (`{}` when its experiment sweeps nothing), and the final
tables and query views add one typed column per swept parameter (`swept_columns`); `events`,
`steps` and `policies` get `task` from the partition directory only. Positions, headings and
rewards of `steps` are float32 (sub-millimetre precision in a 60 m field), which halves the
largest table.
"""

from __future__ import annotations

import json
import math
import os
import re
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.fs as pafs

from pipeline.contract import EVENT_KINDS, RunRecord, Scene, TrialRecord

COMPRESSION = "zstd"
"""Parquet compression of every shard and table."""


def dictionary_columns(schema: pa.Schema) -> list[str]:
    """The columns of a shard written dictionary-encoded: its strings (run ids, descriptors,
    event kinds: a few values each). Numbers are written plain and left to zstd: pyarrow's
    default, a dictionary for every column, tries one on positions and headings too (thousands
    of distinct values a trial) until it gives up, which made a traced foraging trial's `steps`
    rows (24,000) take 5.6 ms to write, for 414 KB, where plain they take 2.1 ms, for 269 KB."""
    return [f.name for f in schema if pa.types.is_string(f.type)]


PARTITIONING = pa.schema([pa.field("task", pa.string())])
"""Hive partitioning of the shard tables: one directory `task=<task>` per task."""

TRIAL_METRICS: dict[str, pa.DataType] = {
    "policy_changes": pa.int64(),
    "policy_changes_mean": pa.float64(),
    "steps": pa.int32(),
    "pickups": pa.int32(),
    "drops": pa.int32(),
    "deliveries": pa.int32(),
    "goals_for": pa.int32(),
    "goals_against": pa.int32(),
    "own_goals_for": pa.int32(),
    "own_goals_against": pa.int32(),
    "shot_clock_resets": pa.int32(),
    "stall_resets": pa.int32(),
    "capped": pa.int32(),
    "team_time_ms": pa.float64(),
    "timeouts": pa.int32(),
    "collisions": pa.int32(),
    "crossed": pa.int32(),
    "reward_mean": pa.float64(),
}
"""The per-trial scalar measures `TrialRecord.metrics` may carry, each one column of `trials`.

A task reports the ones it has; the others are null (e.g. `policy_changes` for hand-coded teams).
A metric not listed here is refused (`UnknownMetricError`): add it here, with its type, rather
than let it disappear or change the table's shape between shards.
"""


class UnknownMetricError(ValueError):
    """A TrialRecord carries a metric that `TRIAL_METRICS` does not list."""


def _run_columns() -> list[pa.Field]:
    """The run descriptors shared by `runs` and `trials` (RunSpec, thesis 3.7)."""
    return [
        pa.field("run_id", pa.string(), nullable=False),
        pa.field("task", pa.string(), nullable=False),
        pa.field("experiment", pa.string(), nullable=False),
        pa.field("condition", pa.string(), nullable=False),
        pa.field("sweep", pa.string(), nullable=False),
        pa.field("learning", pa.bool_(), nullable=False),
        pa.field("team_size", pa.int16(), nullable=False),
        pa.field("world", pa.int32(), nullable=False),
    ]


RUNS = pa.schema(
    [
        *_run_columns(),
        pa.field("trials", pa.int32(), nullable=False),
        pa.field("params_json", pa.string(), nullable=False),
        pa.field("behaviour_names", pa.list_(pa.string()), nullable=False),
        pa.field("roles", pa.list_(pa.int32()), nullable=True),
        pa.field("scene_json", pa.string(), nullable=False),
        pa.field("extra_json", pa.string(), nullable=False),
    ]
)
"""One row per finished run (RunRecord): written at the run's end, so a run is in `runs` only
once all its trials are committed. `roles` is null for learning teams."""

TRIALS = pa.schema(
    [
        *_run_columns(),
        pa.field("trial", pa.int32(), nullable=False),
        pa.field("performance", pa.float64(), nullable=False),
        *[pa.field(name, dtype, nullable=True) for name, dtype in TRIAL_METRICS.items()],
        pa.field("robot_metrics_json", pa.string(), nullable=False),
    ]
)
"""One row per trial (TrialRecord): performance (thesis 6.1.2, 7.3, 8.2) and the metrics."""

EVENTS = pa.schema(
    [
        pa.field("run_id", pa.string(), nullable=False),
        pa.field("trial", pa.int32(), nullable=False),
        pa.field("step", pa.int32(), nullable=False),
        pa.field("robot", pa.int16(), nullable=False),
        pa.field("kind", pa.string(), nullable=False),
        pa.field("a", pa.int32(), nullable=False),
        pa.field("b", pa.int32(), nullable=False),
    ]
)
"""Discrete events of every trial; `kind` is one of `pipeline.contract.EVENT_KINDS`, whose
docstring says what `a` and `b` mean."""

STEPS = pa.schema(
    [
        pa.field("run_id", pa.string(), nullable=False),
        pa.field("trial", pa.int32(), nullable=False),
        pa.field("step", pa.int32(), nullable=False),
        pa.field("robot", pa.int16(), nullable=False),
        pa.field("x", pa.float32(), nullable=False),
        pa.field("y", pa.float32(), nullable=False),
        pa.field("heading", pa.float32(), nullable=False),
        pa.field("behaviour", pa.int16(), nullable=False),
        pa.field("state", pa.int32(), nullable=False),
        pa.field("reward", pa.float32(), nullable=False),
    ]
)
"""Per-step, per-robot record of traced trials (TrialTrace), T * N rows per trial, step-major."""

POLICIES = pa.schema(
    [
        pa.field("run_id", pa.string(), nullable=False),
        pa.field("robot", pa.int16(), nullable=False),
        pa.field("state", pa.int32(), nullable=False),
        pa.field("action", pa.int16(), nullable=True),
        pa.field("visits", pa.int64(), nullable=False),
    ]
)
"""Final greedy policy and visit profile of every run (docs/model.md section 6), N * S rows per run;
`action` is null for hand-coded teams, which have no policy table."""

SHARD_TABLES: dict[str, pa.Schema] = {
    "runs": RUNS,
    "trials": TRIALS,
    "events": EVENTS,
    "steps": STEPS,
    "policies": POLICIES,
}
"""The tables the sinks write, by directory name."""

_GROUP = [
    pa.field("task", pa.string(), nullable=False),
    pa.field("experiment", pa.string(), nullable=False),
    pa.field("condition", pa.string(), nullable=False),
    pa.field("sweep", pa.string(), nullable=False),
    pa.field("learning", pa.bool_(), nullable=False),
    pa.field("team_size", pa.int16(), nullable=False),
]

PERFORMANCE = pa.schema(
    [
        *_GROUP,
        pa.field("runs", pa.int32(), nullable=False),
        pa.field("trials", pa.int32(), nullable=False),
        pa.field("trial_window", pa.string(), nullable=False),
        pa.field("mean", pa.float64(), nullable=False),
        pa.field("ci95", pa.float64(), nullable=True),
        pa.field("low", pa.float64(), nullable=True),
        pa.field("high", pa.float64(), nullable=True),
        pa.field("trial_ci95", pa.float64(), nullable=True),
    ]
)
"""Mean performance per condition and team size with its 95 % Student-t half width over the
runs (each run one number, the mean of the trials in `trial_window`); `trial_ci95` is the
half width that treats every trial as independent, for comparison only."""

LEARNING_CURVE = pa.schema(
    [
        *_GROUP,
        pa.field("trial", pa.int32(), nullable=False),
        pa.field("runs", pa.int32(), nullable=False),
        pa.field("policy_changes", pa.float64(), nullable=False),
        pa.field("policy_changes_ci95", pa.float64(), nullable=True),
        pa.field("policy_changes_per_robot", pa.float64(), nullable=False),
        pa.field("policy_changes_per_robot_ci95", pa.float64(), nullable=True),
        pa.field("performance", pa.float64(), nullable=False),
        pa.field("performance_ci95", pa.float64(), nullable=True),
    ]
)
"""Learning teams: mean over runs, per trial, of the team's policy changes and performance
(thesis Figures 6.12, 6.13, 7.2)."""

CONVERGENCE = pa.schema(
    [
        pa.field("run_id", pa.string(), nullable=False),
        *_GROUP,
        pa.field("world", pa.int32(), nullable=False),
        pa.field("trials", pa.int32(), nullable=False),
        pa.field("trials_to_convergence", pa.int32(), nullable=True),
        pa.field("policy_changes_total", pa.int64(), nullable=False),
        pa.field("policy_changes_per_robot", pa.float64(), nullable=False),
    ]
)
"""Learning runs: the first trial after which the policy never changes (null: not converged)."""

DIVERSITY = pa.schema(
    [
        pa.field("run_id", pa.string(), nullable=False),
        *_GROUP,
        pa.field("world", pa.int32(), nullable=False),
        pa.field("simple_entropy", pa.float64(), nullable=False),
        pa.field("hierarchic_entropy", pa.float64(), nullable=False),
        pa.field("snd", pa.float64(), nullable=False),
        pa.field("meyer_index", pa.float64(), nullable=False),
        pa.field("castes", pa.int32(), nullable=False),
        pa.field("castes_json", pa.string(), nullable=False),
        pa.field("policy_names_json", pa.string(), nullable=True),
        pa.field("difference_json", pa.string(), nullable=False),
    ]
)
"""Per-run diversity (thesis chapter 5): castes and simple entropy at h = 0, hierarchic social
entropy, SND, Meyer index, and the (N, N) difference matrix as JSON."""

RUN_SUMMARY = pa.schema(
    [
        pa.field("run_id", pa.string(), nullable=False),
        *_GROUP,
        pa.field("world", pa.int32(), nullable=False),
        pa.field("trials", pa.int32(), nullable=False),
        pa.field("trial_window", pa.string(), nullable=False),
        pa.field("performance", pa.float64(), nullable=False),
        pa.field("performance_last_10", pa.float64(), nullable=False),
        pa.field("team_time_s", pa.float64(), nullable=True),
        pa.field("policy_changes_per_robot", pa.float64(), nullable=True),
        pa.field("final_policy_changes_per_robot", pa.float64(), nullable=True),
    ]
)
"""One row per run, each measure one number per run (the independent samples of every
interval and ordering test of the findings): mean performance over `trial_window` and over
the last 10 trials, mean time to cross (movement), and each robot's policy changes per trial
averaged over the run and in its last trial (learning teams)."""

RANKING = pa.schema(
    [
        *_GROUP,
        pa.field("domain", pa.string(), nullable=False),
        pa.field("family", pa.string(), nullable=False),
        pa.field("performance", pa.float64(), nullable=False),
        pa.field("performance_ci95", pa.float64(), nullable=True),
        pa.field("performance_rank", pa.float64(), nullable=False),
        pa.field("diversity", pa.float64(), nullable=False),
        pa.field("diversity_ci95", pa.float64(), nullable=True),
        pa.field("diversity_rank", pa.float64(), nullable=False),
    ]
)
"""The pairs of ranks behind the diversity-performance correlation (thesis 6.3.3, 6.5.3): per
experiment and team size (>= 2) the conditions ranked by mean performance and by mean hierarchic
social entropy (1 = smallest), overlapping 95 % intervals tied. `domain` is the task's column of
Table 9.2 (`analysis.taxonomy.TASKS` key); `family` is "hand-coded" or "learning"."""

CORRELATION = pa.schema(
    [
        pa.field("task", pa.string(), nullable=False),
        pa.field("domain", pa.string(), nullable=False),
        pa.field("family", pa.string(), nullable=False),
        pa.field("pairs", pa.int32(), nullable=False),
        pa.field("team_sizes", pa.string(), nullable=False),
        pa.field("r", pa.float64(), nullable=True),
        pa.field("p", pa.float64(), nullable=True),
        pa.field("finding", pa.string(), nullable=False),
    ]
)
"""Spearman's rank-order correlation of diversity and performance per domain and family."""

SUMMARY = pa.schema(
    [
        pa.field("domain", pa.string(), nullable=False),
        pa.field("item", pa.string(), nullable=False),
        pa.field("measured", pa.string(), nullable=False),
        pa.field("thesis", pa.string(), nullable=False),
    ]
)
"""Table 9.2 of the thesis, one row per (domain, item), measured beside the thesis's entry."""

FINDINGS = pa.schema(
    [
        pa.field("id", pa.string(), nullable=False),
        pa.field("task", pa.string(), nullable=False),
        pa.field("section", pa.string(), nullable=False),
        pa.field("claim", pa.string(), nullable=False),
        pa.field("thesis_value", pa.string(), nullable=False),
        pa.field("ours", pa.string(), nullable=False),
        pa.field("measured", pa.string(), nullable=False),
        pa.field("magnitude", pa.string(), nullable=False),
        pa.field("magnitude_verdict", pa.string(), nullable=False),
        pa.field("trials_judged", pa.string(), nullable=False),
        pa.field("test", pa.string(), nullable=False),
        pa.field("verdict", pa.string(), nullable=False),
        pa.field("reason", pa.string(), nullable=False),
        pa.field("replication_verdicts", pa.string(), nullable=False),
        pa.field("reproduced_in", pa.string(), nullable=False),
    ]
)
"""One row per testable claim of the thesis (`pipeline.results.findings`): its statement and
section, the number it gives ("no number given" where it gives none), ours beside it, what the
study measured (means with 95 % half widths over runs), each thesis number against our interval
(`magnitude`, and "matches", "direction only" or "misses"), the trials judged, the test applied,
the verdict computed from the data (reproduced, not reproduced, undetermined) with its reason,
and over replications each one's verdict and "k of K" reproduced."""

SENSITIVITY = pa.schema(
    [
        *_GROUP,
        pa.field("variant", pa.string(), nullable=False),
        pa.field("runs", pa.int32(), nullable=False),
        pa.field("early", pa.float64(), nullable=True),
        pa.field("early_ci95", pa.float64(), nullable=True),
        pa.field("late", pa.float64(), nullable=False),
        pa.field("late_ci95", pa.float64(), nullable=True),
        pa.field("trial_90", pa.int32(), nullable=True),
        pa.field("late_policy_changes", pa.float64(), nullable=True),
        pa.field("hierarchic_entropy", pa.float64(), nullable=True),
        pa.field("hierarchic_entropy_ci95", pa.float64(), nullable=True),
        pa.field("findings_reproduced", pa.string(), nullable=True),
        pa.field("findings_not_reproduced", pa.string(), nullable=True),
        pa.field("findings_undetermined", pa.string(), nullable=True),
    ]
)
"""Per variant (experiment and swept values), condition and team size: early and late
performance, the trial reaching 90 % of the late level, late policy changes, hierarchic
entropy, and the foraging findings that hold under the variant (`pipeline.results.sensitivity`)."""

RESULT_TABLES: dict[str, pa.Schema] = {
    "performance": PERFORMANCE,
    "learning_curve": LEARNING_CURVE,
    "convergence": CONVERGENCE,
    "diversity": DIVERSITY,
    "run_summary": RUN_SUMMARY,
    "ranking": RANKING,
    "correlation": CORRELATION,
    "summary": SUMMARY,
    "findings": FINDINGS,
    "sensitivity": SENSITIVITY,
}
"""The reduction tables under `<store>/tables/`, in the order they are listed and rendered."""


def resolve_store(store_root: str) -> tuple[pafs.FileSystem, str]:
    """The filesystem and base path of a store given as a local path or a URI (`s3://...`).

    Local paths are made absolute; URIs go through `pyarrow.fs.FileSystem.from_uri`.
    """
    if "://" in store_root:
        return pafs.FileSystem.from_uri(store_root)
    return pafs.LocalFileSystem(), os.path.abspath(store_root)


SHARD_FILE = re.compile(r"^(?P<batch>[^./_][^/]*)-s(?P<segment>\d{5})\.parquet$")
"""A shard's file name; temporaries (`.<name>.tmp`) and `_`-files never match."""


def shard_name(batch_id: str, segment: int) -> str:
    """File name of a segment's shard, the same for every table: `<batch_id>-s<segment:05d>`."""
    name = f"{batch_id}-s{segment:05d}.parquet"
    if not SHARD_FILE.match(name):
        raise ValueError(f"batch id must be a file name not starting with . or _: {batch_id!r}")
    return name


def shard_path(base: str, table: str, task: str, batch_id: str, segment: int) -> str:
    """`<base>/<table>/task=<task>/<batch_id>-s<segment:05d>.parquet`."""
    return f"{base}/{table}/task={task}/{shard_name(batch_id, segment)}"


def swept_columns(table: pa.Table) -> pa.Table:
    """`table` with one column per swept parameter inserted after its `sweep` column, typed from
    the values (null where a row's run swept other parameters); unchanged when nothing is swept
    or the table has no `sweep` column."""
    if "sweep" not in table.column_names:
        return table
    values = [json.loads(text) for text in table["sweep"].to_pylist()]
    names = sorted({name for value in values for name in value} - set(table.column_names))
    at = table.column_names.index("sweep") + 1
    for offset, name in enumerate(names):
        table = table.add_column(at + offset, name, pa.array([v.get(name) for v in values]))
    return table


def to_json(value: Any) -> str:
    """Canonical JSON (sorted keys, numpy scalars and arrays as plain numbers and lists)."""
    return json.dumps(value, sort_keys=True, default=_plain, allow_nan=True)


def _plain(value: Any) -> Any:
    """JSON fallback for numpy values and tuples nested in dataclass fields."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot store {type(value).__name__} as JSON")


def scene_dict(scene: Scene) -> dict[str, Any]:
    """A Scene as plain JSON-ready data (obstacles as lists of [x0, y0, x1, y1])."""
    return {
        "arena": [float(v) for v in scene.arena],
        "obstacles": np.asarray(scene.obstacles, dtype=float).tolist(),
        "zones": [dict(zone) for zone in scene.zones],
        "robot_radius": float(scene.robot_radius),
        "object_radius": float(scene.object_radius),
        "object_kind_names": list(scene.object_kind_names),
        "origin": [float(v) for v in scene.origin],
        "robot_teams": [int(v) for v in scene.robot_teams],
        "team_names": list(scene.team_names),
    }


def _run_values(record: TrialRecord | RunRecord) -> dict[str, Any]:
    """The run-descriptor columns of `runs` and `trials` for one record."""
    run = record.run
    return {
        "run_id": run.run_id,
        "task": run.task,
        "experiment": run.experiment,
        "condition": run.condition,
        "sweep": run.sweep_json,
        "learning": run.learning,
        "team_size": run.team_size,
        "world": run.world,
    }


def runs_rows(record: RunRecord) -> pa.Table:
    """The single `runs` row of a finished run."""
    row = _run_values(record)
    row.update(
        trials=record.run.trials,
        params_json=to_json(dict(record.run.params)),
        behaviour_names=list(record.behaviour_names),
        roles=None if record.roles is None else np.asarray(record.roles).astype(int).tolist(),
        scene_json=to_json(scene_dict(record.scene)),
        extra_json=to_json(record.extra),
    )
    return pa.Table.from_pylist([row], schema=RUNS)


def trials_rows(record: TrialRecord) -> pa.Table:
    """The single `trials` row of a trial; raises UnknownMetricError on an unlisted metric."""
    unknown = sorted(set(record.metrics) - set(TRIAL_METRICS))
    if unknown:
        raise UnknownMetricError(
            f"trial metrics {unknown} of {record.run.run_id} are not in "
            "pipeline.store.arrow_schemas.TRIAL_METRICS; add them there with their Arrow type"
        )
    row = _run_values(record)
    row.update(trial=record.trial, performance=float(record.performance))
    for name, dtype in TRIAL_METRICS.items():
        value = record.metrics.get(name)
        if value is not None and pa.types.is_integer(dtype):
            if not float(value).is_integer():
                raise ValueError(f"metric {name} = {value} of {record.run.run_id} is not whole")
            value = int(value)
        elif value is not None:
            value = float(value)
            value = None if math.isnan(value) else value
        row[name] = value
    row["robot_metrics_json"] = to_json(record.robot_metrics)
    return pa.Table.from_pylist([row], schema=TRIALS)


def events_rows(record: TrialRecord) -> pa.Table:
    """`events` rows of a trial, in the order the task reported them.

    record.events: columns step, robot, kind (int index into EVENT_KINDS), a, b, each (E,).
    """
    events = record.events
    kind = np.asarray(events["kind"])
    n = kind.shape[0]
    if n and (kind.min() < 0 or kind.max() >= len(EVENT_KINDS)):
        raise ValueError(f"event kinds of {record.run.run_id} outside 0..{len(EVENT_KINDS) - 1}")
    kinds = pa.DictionaryArray.from_arrays(
        pa.array(kind.astype(np.int8), pa.int8()), pa.array(EVENT_KINDS, pa.string())
    ).cast(pa.string())
    return pa.Table.from_arrays(
        [
            pa.array([record.run.run_id] * n, pa.string()),
            pa.array(np.full(n, record.trial, dtype=np.int32)),
            pa.array(np.asarray(events["step"], dtype=np.int32)),
            pa.array(np.asarray(events["robot"], dtype=np.int16)),
            kinds,
            pa.array(np.asarray(events["a"], dtype=np.int32)),
            pa.array(np.asarray(events["b"], dtype=np.int32)),
        ],
        schema=EVENTS,
    )


def steps_rows(record: TrialRecord) -> pa.Table:
    """`steps` rows of a traced trial: T * N rows, step-major (row k * N + i is robot i at k),
    each column built whole from the trace's (T, N) arrays."""
    trace = record.trace
    if trace is None:
        raise ValueError(f"trial {record.trial} of {record.run.run_id} has no trace")
    t, n = trace.behaviour.shape
    xy = np.asarray(trace.robot_xy, dtype=np.float32).reshape(t * n, 2)
    return pa.Table.from_arrays(
        [
            pa.repeat(pa.scalar(record.run.run_id, pa.string()), t * n),
            pa.array(np.full(t * n, record.trial, dtype=np.int32)),
            pa.array(np.repeat(np.arange(t, dtype=np.int32), n)),
            pa.array(np.tile(np.arange(n, dtype=np.int16), t)),
            pa.array(xy[:, 0]),
            pa.array(xy[:, 1]),
            pa.array(np.asarray(trace.robot_heading, dtype=np.float32).reshape(-1)),
            pa.array(np.asarray(trace.behaviour, dtype=np.int16).reshape(-1)),
            pa.array(np.asarray(trace.state, dtype=np.int32).reshape(-1)),
            pa.array(np.asarray(trace.reward, dtype=np.float32).reshape(-1)),
        ],
        schema=STEPS,
    )


def policies_rows(record: RunRecord) -> pa.Table:
    """`policies` rows of a finished run: N * S rows, robot-major.

    record.visits: (N, S) int; record.final_policy: (N, S) int or None (hand-coded teams).
    """
    visits = np.asarray(record.visits, dtype=np.int64)
    n, s = visits.shape
    if record.final_policy is None:
        action = pa.nulls(n * s, pa.int16())
    else:
        policy = np.asarray(record.final_policy)
        if policy.shape != visits.shape:
            raise ValueError(f"final policy {policy.shape} and visits {visits.shape} differ")
        action = pa.array(policy.astype(np.int16).reshape(-1))
    return pa.Table.from_arrays(
        [
            pa.array([record.run.run_id] * (n * s), pa.string()),
            pa.array(np.repeat(np.arange(n, dtype=np.int16), s)),
            pa.array(np.tile(np.arange(s, dtype=np.int32), n)),
            action,
            pa.array(visits.reshape(-1)),
        ],
        schema=POLICIES,
    )
