"""Reductions: fold a study's shards into the tables of `<store>/tables/` (docs/architecture.md,
"Reductions"; docs/model.md section 7; thesis 6.3, 6.5, 7.4-7.6, 8.4-8.5, Table 9.2).

Two stages, so that reduction overlaps simulation:

- `reduce_experiment(store, experiment)`, as soon as an experiment's batches are done: its
  per-experiment tables `performance`, `learning_curve`, `convergence` and `diversity`, written to
  `tables/parts/<experiment>/` with a `sources.json` naming (path, size, sha256) of every shard
  they were computed from, written last.
- `reduce_study(store)`, at the end: re-reduces only the experiments whose shards differ from
  their `sources.json`, concatenates the parts and adds the cross-experiment tables `ranking`,
  `correlation` and `summary`. Every table is written as `tables/<name>.parquet`, `.csv` and
  `.md`, with `tables/index.md`.

Only finished runs (those with a row in `runs`) enter the tables, and each must have all its
trials. Every table is sorted by its key columns, holds no wall-clock value, and is computed from
inputs read in a fixed order, so resumed and uninterrupted studies give identical files.

Choices where the thesis leaves room (each also visible in the tables):

- Performance is the mean over all trials of all worlds (or runs) of a condition and team size,
  with a Student-t 95 % interval over those trials (thesis 6.3.1 averages "the teams in each of
  the five randomly generated environments over 100 trials"). Window: all trials, except the last
  `evaluation_trials` of runs that set it (the lab calibration, docs/model.md section 9) and the
  last 50 trials of cooperative-movement runs (docs/model.md section 5); column `window` says which.
- Diversity of learning teams: D = `behavioral_difference(final policy, visit profile)` (eq. 5.8);
  of hand-coded teams: D[i, j] = 0 when robots i and j have the same role, else 1, whose
  hierarchic social entropy is the simple social entropy of the roles (thesis 6.3.3). Castes,
  simple entropy and the Meyer index are taken at h = 0.
- Diversity-performance correlation (thesis 6.3.3 and 6.5.3, footnotes 2 and 3): within each
  experiment and team size >= 2, the conditions are ranked by mean hierarchic social entropy and by
  mean performance, overlapping 95 % intervals tied (`analysis.stats.rank_conditions`); the pairs
  of ranks of all team sizes (and of all experiments of the same task column of Table 9.2 and the
  same family, hand-coded or learning) are pooled into one Spearman test
  (`analysis.stats.spearman`, Appendix B). A group with one condition carries no comparison and
  is left out. With 7 team sizes x 3 conditions this is the thesis's N = 21.
"""

from __future__ import annotations

import io
import json
import math
from collections import defaultdict
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.dataset as ds
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from analysis import convergence, diversity, stats, taxonomy
from pipeline import tasks
from pipeline.results import findings, sensitivity
from pipeline.store import arrow_schemas, integrity
from pipeline.store.folder import Store

FAMILY = {False: "hand-coded", True: "learning"}
"""Family of a condition by RunSpec.learning."""


PART_TABLES = ("performance", "learning_curve", "convergence", "diversity", "run_summary")
"""Tables computed per experiment; the rest of `arrow_schemas.RESULT_TABLES` are
cross-experiment."""

SIGNIFICANCE = 0.05
"""p below which a correlation counts as found (thesis Appendix B)."""

CURVE_MARKDOWN_EVERY = 10
"""The Markdown rendering of `learning_curve` shows every 10th trial and the last one."""

MARKDOWN_OMIT = ("difference_json", "sweep")
"""Columns left out of the Markdown renderings (in the Parquet and CSV files only; the swept
values show as a column per parameter)."""

TITLES = {
    "performance": "Performance by condition and team size (mean, 95 % CI)",
    "learning_curve": "Learning curves: policy changes and performance per trial",
    "convergence": "Trials to convergence per learning run",
    "diversity": "Diversity per run (social entropy, hierarchic entropy, SND, castes)",
    "run_summary": "Each run as one number per measure (the unit of the findings' intervals)",
    "ranking": "Ranks by diversity and performance per team size (ties: overlapping CIs)",
    "correlation": "Spearman's diversity-performance correlation",
    "summary": "Summary in the form of thesis Table 9.2",
    "findings": "The thesis's findings judged from the data (verdicts computed, never typed)",
    "sensitivity": "Per variant: early and late performance, trial to 90 %, policy changes, "
                   "entropy, findings held",
}
"""Headings of the rendered tables."""

_GROUP_KEYS = ("task", "experiment", "condition", "sweep", "learning", "team_size")
_SORT = {
    "performance": [*_GROUP_KEYS],
    "learning_curve": [*_GROUP_KEYS, "trial"],
    "convergence": [*_GROUP_KEYS, "world", "run_id"],
    "diversity": [*_GROUP_KEYS, "world", "run_id"],
    "run_summary": [*_GROUP_KEYS, "world", "run_id"],
}

TABLES_VERSION = 2
"""The shape of the per-experiment tables; a part written by another version is reduced again
(runs became the unit of every interval, the per-robot policy changes joined from `events`)."""

RENAMED_COLUMNS = {"window": "trial_window"}
"""Columns renamed from DuckDB reserved words (`SELECT window` is a parser error): a table of a
task's own, or an older folder's, is read with the new name."""

LAST_TRIALS = 10
"""`run_summary.performance_last_10`: the window of the games against the human-designed teams,
"the last 10 trials of each run" (7.6)."""


Declare = Callable[[list[str]], None]
"""Called with the files a reduction is about to write (relative to the store) before it writes
the first: `pipeline.run.executor.reduce_stage` names them in the stage's intent
(`Store.declare_writes`), so that a driver killed mid-reduction leaves files integrity can place."""


def _declare_nothing(files: list[str]) -> None:
    """The default `Declare`: a reduction called outside a driver names its files to no one."""


def reduce_experiment(store_root: str, experiment: str,
                      declare: Declare = _declare_nothing) -> list[str]:
    """Write the per-experiment tables of `experiment` to `tables/parts/<experiment>/`; returns
    the files written, relative to the store.

    Safe to call while other experiments are still running, and concurrently for different
    experiments. Raises ValueError when the experiment has no finished runs.
    """
    fs, base = arrow_schemas.resolve_store(store_root)
    sources = _sources(fs, base)
    if experiment not in sources:
        raise ValueError(f"experiment {experiment!r} has no finished runs in {store_root}")
    return _reduce_part(fs, base, experiment, sources[experiment], declare)


def reduce_study(store_root: str, declare: Declare = _declare_nothing) -> list[str]:
    """Bring every experiment's part up to date, then write the final tables and `index.md`;
    returns the final tables' files, relative to the store."""
    fs, base = arrow_schemas.resolve_store(store_root)
    sources = _sources(fs, base)
    for experiment, source in sorted(sources.items()):
        if _stored_fingerprint(fs, base, experiment) != source["fingerprint"]:
            _reduce_part(fs, base, experiment, source, declare)
    tables = _study_tables(fs, base, sorted(sources))
    files = []
    for name, table in tables.items():
        table = arrow_schemas.swept_columns(table)
        files += [(f"tables/{name}.{suffix}", data) for suffix, data in (
            ("parquet", _parquet_bytes(table)), ("csv", _csv_bytes(table)),
            ("md", to_markdown(name, table).encode()))]
    files.append(("tables/index.md", _index(tables).encode()))
    declare([rel for rel, _ in files])
    _write_files(fs, [(f"{base}/{rel}", data) for rel, data in files])
    return [rel for rel, _ in files]


def render_tables(store_root: str, names: Iterable[str] = ()) -> str:
    """Markdown of the tables reduced so far (`pipeline tables`), from the experiments' parts;
    only the `names` given, if any. A part written by an older version is recomputed in
    memory (nothing is written)."""
    fs, base = arrow_schemas.resolve_store(store_root)
    sources = _sources(fs, base)
    stored = {e: _stored_fingerprint(fs, base, e) for e in sorted(sources)}
    experiments = [e for e, found in stored.items() if found is not None]
    if not experiments:
        return "No tables yet: no experiment of this study has been reduced.\n"
    fresh = {e: _part_tables(fs, base, e, sources[e]) for e in experiments
             if stored[e][:1] != sources[e]["fingerprint"][:1]}
    tables = _study_tables(fs, base, experiments, fresh)
    wanted = list(names) or list(tables)
    unknown = [n for n in wanted if n not in tables]
    if unknown:
        raise KeyError(f"no table named {', '.join(unknown)}; the tables are "
                       f"{', '.join(tables)}")
    return "\n".join(to_markdown(name, arrow_schemas.swept_columns(tables[name]))
                     for name in wanted)


def domain_of(task: str, experiment: str) -> str:
    """The task's column of thesis Table 9.2 (a key of `analysis.taxonomy.TASKS`).

    A task that is a key is its own domain; otherwise the key `<task>_<variant>` whose variant
    occurs in the experiment's name (soccer: "simplified", "robocup"); else the task itself.
    """
    if task in taxonomy.TASKS:
        return task
    matches = [key for key in taxonomy.TASKS
               if key.startswith(f"{task}_") and key[len(task) + 1:] in experiment]
    return matches[0] if len(matches) == 1 else task


# --- inputs ---------------------------------------------------------------------------------

def _sources(fs: pafs.FileSystem, base: str) -> dict[str, dict[str, Any]]:
    """Per experiment with finished runs: its shard files per table and their fingerprint.

    Only the shards that committed segments recorded count (`pipeline.store.integrity`), so a stray
    file never enters a table. A batch's shards share its batch id; the batches of an experiment
    are those whose `runs` shards hold a run of it. fingerprint: sorted [path relative to the
    store, size, sha256].
    """
    found = integrity.inspect(Store(base), hashes=False, strays=False)
    batches: dict[str, set[str]] = defaultdict(set)
    for entry in found.recorded_files("runs"):
        path = f"{base}/{entry['path']}"
        column = pq.read_table(path, filesystem=fs, columns=["experiment"])["experiment"]
        batch = arrow_schemas.SHARD_FILE.match(path.rpartition("/")[2])["batch"]
        batches[batch].update(column.to_pylist())
    sources: dict[str, dict[str, Any]] = {}
    for table in ("runs", "trials", "policies", "events"):
        for entry in found.recorded_files(table):
            path = f"{base}/{entry['path']}"
            batch = arrow_schemas.SHARD_FILE.match(path.rpartition("/")[2])["batch"]
            for experiment in sorted(batches.get(batch, ())):
                source = sources.setdefault(
                    experiment, {"files": {"runs": [], "trials": [], "policies": [],
                                           "events": []},
                                 "fingerprint": []})
                source["files"][table].append(path)
                source["fingerprint"].append([entry["path"], entry["size"], entry["sha256"]])
    for source in sources.values():
        source["fingerprint"].sort()
        source["fingerprint"].insert(0, ["tables_version", TABLES_VERSION, ""])
    return sources


def _read(fs: pafs.FileSystem, paths: list[str], table: str,
          where: ds.Expression) -> pa.Table:
    """Rows of a shard table from these files that satisfy `where`."""
    schema = arrow_schemas.SHARD_TABLES[table]
    if not paths:
        return schema.empty_table()
    return ds.dataset(paths, schema=schema, filesystem=fs, format="parquet").to_table(
        filter=where)


def _stored_fingerprint(fs: pafs.FileSystem, base: str, experiment: str) -> list | None:
    """The fingerprint a part was computed from, None when the part is missing."""
    path = f"{_part_dir(base, experiment)}/sources.json"
    if fs.get_file_info(path).type != pafs.FileType.File:
        return None
    with fs.open_input_stream(path) as stream:
        return json.loads(stream.read())["fingerprint"]


def _part_dir(base: str, experiment: str) -> str:
    """`<store>/tables/parts/<experiment>`."""
    return f"{base}/tables/parts/{experiment}"


# --- per-experiment tables ------------------------------------------------------------------

def _reduce_part(fs: pafs.FileSystem, base: str, experiment: str,
                 source: dict[str, Any], declare: Declare) -> list[str]:
    """Compute an experiment's part tables from its shards and write them, sources.json last;
    returns the files written, relative to the store."""
    tables = _part_tables(fs, base, experiment, source)
    directory = _part_dir(base, experiment)
    files = [(f"{directory}/{name}.parquet", _parquet_bytes(table))
             for name, table in tables.items()]
    files.append((f"{directory}/sources.json",
                  json.dumps({"fingerprint": source["fingerprint"]}, indent=1).encode()))
    declare([path[len(base) + 1:] for path, _ in files])
    _write_files(fs, files)
    return [path[len(base) + 1:] for path, _ in files]


def _part_tables(fs: pafs.FileSystem, base: str, experiment: str,
                 source: dict[str, Any]) -> dict[str, pa.Table]:
    """An experiment's part tables computed from its shards."""
    files = source["files"]
    runs = _read(fs, files["runs"], "runs", ds.field("experiment") == experiment)
    runs = runs.sort_by("run_id")
    run_ids = pa.array(runs["run_id"].to_pylist(), pa.string())
    trials = _read(fs, files["trials"], "trials",
                   (ds.field("experiment") == experiment) & ds.field("run_id").isin(run_ids))
    policies = _read(fs, files["policies"], "policies", ds.field("run_id").isin(run_ids))
    events = _read(fs, files.get("events", []), "events",
                   (ds.field("kind") == "policy_change") & ds.field("run_id").isin(run_ids))
    return experiment_tables(runs, trials, policies, events)


def experiment_tables(runs: pa.Table, trials: pa.Table, policies: pa.Table,
                      events: pa.Table | None = None) -> dict[str, pa.Table]:
    """`performance`, `learning_curve`, `convergence`, `diversity` and `run_summary` of
    finished runs.

    runs, trials, policies, events: rows of the shard tables (`arrow_schemas.RUNS`, `TRIALS`,
    `POLICIES`, `EVENTS`: its `policy_change` rows) of the runs to reduce; every run in `runs`
    must have exactly its trials 0 .. trials-1. Without events, each robot's policy changes are
    unknown and the per-robot columns come from the team's count over its size.
    """
    meta = {row["run_id"]: row for row in runs.to_pylist()}
    per_run = _per_run_trials(meta, trials)
    robot_changes = _robot_changes(meta, per_run, events)
    groups: dict[tuple, list[str]] = defaultdict(list)
    for run_id in sorted(meta):
        groups[tuple(meta[run_id][k] for k in _GROUP_KEYS)].append(run_id)

    performance, curve, converge, divers, summary = [], [], [], [], []
    for key, ids in sorted(groups.items()):
        group = dict(zip(_GROUP_KEYS, key, strict=True))
        start, window = _window(meta[ids[0]])
        performance.append(_performance_row(group, window, [per_run[r]["performance"][start:]
                                                            for r in ids]))
        for r in ids:
            summary.append(_run_summary_row(meta[r], group, per_run[r], start, window,
                                            robot_changes.get(r)))
        if group["learning"]:
            curve += _curve_rows(group, [per_run[r] for r in ids],
                                 [robot_changes[r] for r in ids])
            for r in ids:
                changes = per_run[r]["policy_changes"]
                converge.append({"run_id": r, **group, "world": meta[r]["world"],
                                 "trials": meta[r]["trials"],
                                 "trials_to_convergence":
                                     convergence.trials_to_convergence(changes),
                                 "policy_changes_total": int(changes.sum()),
                                 "policy_changes_per_robot":
                                     float(robot_changes[r].sum(axis=0).mean())})
    policy_rows = _policies_by_run(policies)
    for run_id in sorted(meta):
        divers.append(_diversity_row(meta[run_id], policy_rows.get(run_id)))
    rows = {"performance": performance, "learning_curve": curve, "convergence": converge,
            "diversity": divers, "run_summary": summary}
    out = {name: pa.Table.from_pylist(rows[name], schema=arrow_schemas.RESULT_TABLES[name])
           .sort_by([(k, "ascending") for k in _SORT[name]]) for name in PART_TABLES}
    return {**out, **_task_tables(meta, trials, divers)}


def _performance_row(group: dict[str, Any], window: str, windows: list[np.ndarray]) -> dict:
    """The `performance` row of one condition and team size: the mean over its runs, each run
    one number (the mean of its window's trials), with a Student-t interval over the runs; the
    trial-level interval beside it (`trial_ci95`) for comparison."""
    run_means = np.array([w.mean() for w in windows])
    values = np.concatenate(windows)
    mean, half = stats.mean_ci(run_means)
    _, trial_half = stats.mean_ci(values)
    half = _finite(half)
    return {**group, "runs": len(windows), "trials": int(values.size), "trial_window": window,
            "mean": float(mean), "ci95": half,
            "low": None if half is None else mean - half,
            "high": None if half is None else mean + half,
            "trial_ci95": _finite(trial_half)}


def _run_summary_row(run: dict[str, Any], group: dict[str, Any], columns: dict[str, np.ndarray],
                     start: int, window: str, robot_changes: np.ndarray | None) -> dict:
    """One run as one number per measure (the unit of every interval of the findings): its
    mean performance over its window and over its last `LAST_TRIALS` trials, its mean time to
    cross (movement, seconds), and its policy changes per robot per trial (whole run and last
    trial)."""
    time_ms = columns["team_time_ms"][start:].astype(float)
    time_ms = time_ms[~np.isnan(time_ms)]
    per_robot = None if robot_changes is None else robot_changes.mean(axis=1)
    return {"run_id": run["run_id"], **group, "world": run["world"], "trials": run["trials"],
            "trial_window": window,
            "performance": float(columns["performance"][start:].mean()),
            "performance_last_10": float(columns["performance"][-LAST_TRIALS:].mean()),
            "team_time_s": float(time_ms.mean() / 1000) if time_ms.size else None,
            "policy_changes_per_robot": None if per_robot is None else float(per_robot.mean()),
            "final_policy_changes_per_robot":
                None if per_robot is None else float(per_robot[-1])}


def policy_changes_by_robot(events: pa.Table, trials: int, robots: int) -> np.ndarray:
    """(trials, robots) counts of one run's `policy_change` events: how many times each
    agent's policy changed in each trial, a change being "a revision of the agent's Q-table
    such that it will select a different action in some perceptual state" (6.5.2)."""
    counts = np.zeros((trials, robots), np.int64)
    if events.num_rows:
        trial = events["trial"].to_numpy().astype(np.int64)
        robot = events["robot"].to_numpy().astype(np.int64)
        if trial.min() < 0 or trial.max() >= trials or robot.min() < 0 or robot.max() >= robots:
            raise ValueError(f"policy_change events outside {trials} trials x {robots} robots")
        np.add.at(counts, (trial, robot), 1)
    return counts


def _robot_changes(meta: dict[str, dict], per_run: dict[str, dict[str, np.ndarray]],
                   events: pa.Table | None) -> dict[str, np.ndarray]:
    """Per learning run, its (trials, robots) policy changes (`policy_changes_by_robot`),
    checked against the trials' team totals; without events, the team total spread evenly."""
    out = {}
    by_run = _events_by_run(events) if events is not None else None
    for rid, row in meta.items():
        if not row["learning"]:
            continue
        n = int(row["team_size"])
        totals = per_run[rid]["policy_changes"].astype(float)
        if by_run is None:
            out[rid] = np.repeat(totals[:, None] / n, n, axis=1)
            continue
        counts = policy_changes_by_robot(by_run.get(rid, _NO_EVENTS), int(row["trials"]), n)
        if not np.array_equal(counts.sum(axis=1), totals):
            raise ValueError(f"run {rid}: its policy_change events do not add up to the "
                             "trials' policy_changes")
        out[rid] = counts.astype(float)
    return out


_NO_EVENTS = arrow_schemas.EVENTS.empty_table()


def _events_by_run(events: pa.Table) -> dict[str, pa.Table]:
    """`policy_change` events split by run."""
    events = events.take(pc.sort_indices(events, [("run_id", "ascending")]))
    run_id = events["run_id"].to_numpy(zero_copy_only=False)
    return {run_id[lo]: events.slice(lo, hi - lo) for lo, hi in _runs_of(run_id)}


def _task_tables(meta: dict[str, dict], trials: pa.Table,
                 divers: list[dict]) -> dict[str, pa.Table]:
    """The tables of the runs' task's own (`pipeline.tasks`, a results module), if it has any."""
    names = {row["task"] for row in meta.values()}
    out = {}
    for name in sorted(names):
        modules = tasks.TASKS[name].results_modules if name in tasks.TASKS else ()
        if not modules:
            continue
        runs = [row for row in meta.values() if row["task"] == name]
        ids = pa.array([row["run_id"] for row in runs], pa.string())
        rows = trials.filter(pc.is_in(trials["run_id"], ids)).to_pylist()
        entropy = {row["run_id"]: row["hierarchic_entropy"] for row in divers}
        for results in modules:
            out[results.TABLE] = _task_table(results, results.table_rows(runs, rows, entropy))
    return out


def _task_table(results: Any, rows: list[dict]) -> pa.Table:
    """A task's table with the Arrow schema its results module declares (reserved-word
    columns renamed, `RENAMED_COLUMNS`)."""
    table = pa.Table.from_pylist(rows, schema=_declared_schema(results)).sort_by(
        [(k, "ascending") for k in results.SORT])
    return renamed(table)


def _declared_schema(results: Any) -> pa.Schema:
    return pa.schema([pa.field(name, pa.type_for_alias(kind))
                      for name, kind in results.COLUMNS.items()])


def task_schema(results: Any) -> pa.Schema:
    """The Arrow schema of a task's table as stored: its COLUMNS (name -> Arrow type name),
    reserved words renamed (`RENAMED_COLUMNS`)."""
    return pa.schema([f.with_name(RENAMED_COLUMNS.get(f.name, f.name))
                      for f in _declared_schema(results)])


def renamed(table: pa.Table) -> pa.Table:
    """The table with its reserved-word columns renamed (`RENAMED_COLUMNS`)."""
    return table.rename_columns([RENAMED_COLUMNS.get(c, c) for c in table.column_names])


def _per_run_trials(meta: dict[str, dict], trials: pa.Table) -> dict[str, dict[str, np.ndarray]]:
    """Per run, its trial columns as (T,) arrays in trial order; checks that all T are there."""
    order = pc.sort_indices(trials, [("run_id", "ascending"), ("trial", "ascending")])
    trials = trials.take(order)
    run_id = trials["run_id"].to_numpy(zero_copy_only=False)
    columns = {name: trials[name].to_numpy(zero_copy_only=False)
               for name in ("trial", "performance", "policy_changes", "policy_changes_mean",
                            "team_time_ms")}
    out = {}
    for lo, hi in _runs_of(run_id):
        out[run_id[lo]] = {name: values[lo:hi] for name, values in columns.items()}
    for rid, row in meta.items():
        got = out.get(rid, {"trial": np.zeros(0)})["trial"]
        if not np.array_equal(got, np.arange(row["trials"])):
            raise ValueError(f"run {rid} should have trials 0..{row['trials'] - 1} once each, "
                             f"the store has {len(got)} trial rows")
        if row["learning"] and np.any(np.isnan(out[rid]["policy_changes"].astype(float))):
            raise ValueError(f"learning run {rid} lacks policy_changes in some trial")
    return out


def _window(run: dict[str, Any]) -> tuple[int, str]:
    """First trial of the performance window of a run, and the window's description."""
    trials = run["trials"]
    evaluation = int(json.loads(run["params_json"]).get("evaluation_trials", 0))
    if evaluation > 0:
        return trials - evaluation, f"evaluation: last {_trials(evaluation)}"
    task = tasks.TASKS.get(run["task"])
    last = task.sim.PERFORMANCE_LAST_TRIALS if task else None
    if last is not None and last < trials:
        return trials - last, f"last {_trials(last)}"
    return 0, f"all {_trials(trials)}"


def _trials(count: int) -> str:
    """"1 trial", "5 trials"."""
    return f"{count} trial{'' if count == 1 else 's'}"


def _curve_rows(group: dict[str, Any], runs: list[dict[str, np.ndarray]],
                robot_changes: list[np.ndarray]) -> list[dict]:
    """Learning-curve rows of one condition and team size (thesis Figures 6.12, 6.13): per
    trial the means over runs, with 95 % intervals over runs, of the team's policy changes, of
    one robot's (6.5.2: "the number of times an agent's policy changes") and of performance."""
    lengths = {len(r["trial"]) for r in runs}
    if len(lengths) != 1:
        raise ValueError(f"runs of {group} have different numbers of trials: {sorted(lengths)}")
    changes = np.stack([r["policy_changes"].astype(float) for r in runs])
    per_robot = np.stack([c.mean(axis=1) for c in robot_changes])
    performance = np.stack([r["performance"] for r in runs])
    change_mean, change_half = convergence.learning_curve(changes)
    robot_mean, robot_half = convergence.learning_curve(per_robot)
    perf_mean, perf_half = convergence.learning_curve(performance)
    return [{**group, "trial": t, "runs": len(runs),
             "policy_changes": float(change_mean[t]),
             "policy_changes_ci95": _finite(change_half[t]),
             "policy_changes_per_robot": float(robot_mean[t]),
             "policy_changes_per_robot_ci95": _finite(robot_half[t]),
             "performance": float(perf_mean[t]), "performance_ci95": _finite(perf_half[t])}
            for t in range(changes.shape[1])]


def _finite(value: float) -> float | None:
    """value, or None (a null cell) when it is NaN."""
    return None if math.isnan(value) else float(value)


def _policies_by_run(policies: pa.Table) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per run, (actions, visits) as (N, S) arrays; actions hold -1 where null."""
    order = pc.sort_indices(policies, [("run_id", "ascending"), ("robot", "ascending"),
                                       ("state", "ascending")])
    policies = policies.take(order)
    run_id = policies["run_id"].to_numpy(zero_copy_only=False)
    robot = policies["robot"].to_numpy()
    actions = policies["action"].fill_null(-1).to_numpy().astype(np.int64)
    visits = policies["visits"].to_numpy()
    out = {}
    for lo, hi in _runs_of(run_id):
        n = int(robot[hi - 1]) + 1
        out[run_id[lo]] = (actions[lo:hi].reshape(n, -1), visits[lo:hi].reshape(n, -1))
    return out


def _runs_of(run_id: np.ndarray) -> list[tuple[int, int]]:
    """[lo, hi) row ranges of equal run ids in an array sorted by run id."""
    if len(run_id) == 0:
        return []
    bounds = np.flatnonzero(np.r_[True, run_id[1:] != run_id[:-1], True])
    return list(zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True))


def difference_matrix(run: dict[str, Any],
                      policy: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """(N, N) behavioural difference of a run's robots (see the module docstring).

    run: its `runs` row; policy: (actions, visits), each (N, S), from `policies` (learning).
    """
    if run["learning"]:
        if policy is None or np.any(policy[0] < 0):
            raise ValueError(f"learning run {run['run_id']} has no complete final policy")
        return diversity.behavioral_difference(*policy)
    if run["roles"] is None:
        raise ValueError(f"hand-coded run {run['run_id']} has no roles")
    roles = np.asarray(run["roles"])
    return (roles[:, None] != roles[None, :]).astype(float)


def _diversity_row(run: dict[str, Any], policy: tuple[np.ndarray, np.ndarray] | None) -> dict:
    """The `diversity` row of one run (thesis chapter 5)."""
    D = difference_matrix(run, policy)
    groups = diversity.castes(D, 0.0)
    sizes = [len(c) for c in groups]
    return {
        "run_id": run["run_id"],
        **{k: run[k] for k in _GROUP_KEYS},
        "world": run["world"],
        "simple_entropy": diversity.social_entropy(sizes),
        "hierarchic_entropy": diversity.hierarchic_social_entropy(D, upper=1.0),
        "snd": diversity.system_neural_diversity(D),
        "meyer_index": diversity.meyer_index(sizes),
        "castes": len(groups),
        "castes_json": json.dumps([sorted(c) for c in groups]),
        "policy_names_json": _policy_names(run, policy),
        "difference_json": json.dumps(D.tolist()),
    }


def _policy_names(run: dict[str, Any], policy: tuple[np.ndarray, np.ndarray] | None) -> str | None:
    """Each robot's learned policy by name (soccer: Table 7.2's forward, goalie, mid-back...), as
    a JSON list; None where the task names no policies or the team did not learn."""
    team = tasks.TASKS[run["task"]].team if run["task"] in tasks.TASKS else None
    namer = team.policy_name if team is not None else None
    if namer is None or policy is None or not run["learning"]:
        return None
    return json.dumps([namer(actions) for actions in policy[0]])


# --- cross-experiment tables ----------------------------------------------------------------

def _study_tables(fs: pafs.FileSystem, base: str, experiments: Iterable[str],
                  fresh: dict[str, dict[str, pa.Table]] | None = None) -> dict[str, pa.Table]:
    """Every result table from the parts of these experiments, in `RESULT_TABLES` order;
    `fresh`: part tables computed in memory, used in place of the stored ones."""
    parts: dict[str, list[pa.Table]] = {name: [] for name in PART_TABLES}
    extra: dict[str, list[pa.Table]] = defaultdict(list)
    own = tasks.result_tables()
    for experiment in experiments:
        if experiment in (fresh or {}):
            for name, table in fresh[experiment].items():
                (parts[name] if name in parts else extra[name]).append(table)
            continue
        for name in PART_TABLES:
            path = f"{_part_dir(base, experiment)}/{name}.parquet"
            parts[name].append(pq.read_table(path, filesystem=fs,
                                             schema=arrow_schemas.RESULT_TABLES[name]))
        for name, results in own.items():
            path = f"{_part_dir(base, experiment)}/{name}.parquet"
            if fs.get_file_info(path).type == pafs.FileType.File:
                extra[name].append(pq.read_table(path, filesystem=fs,
                                                 schema=task_schema(results)))
    empty = {name: arrow_schemas.RESULT_TABLES[name].empty_table() for name in PART_TABLES}
    tables = {name: pa.concat_tables(parts[name] or [empty[name]])
              .sort_by([(k, "ascending") for k in _SORT[name]]) for name in PART_TABLES}
    tables["ranking"] = ranking_table(tables["performance"], tables["diversity"])
    tables["correlation"] = correlation_table(tables["ranking"])
    tables["summary"] = summary_table(tables["performance"], tables["ranking"],
                                      tables["correlation"])
    for name, found in sorted(extra.items()):
        tables[name] = pa.concat_tables(found).sort_by(
            [(k, "ascending") for k in own[name].SORT])
    tables["findings"] = findings.evaluate(tables)
    tables["sensitivity"] = sensitivity.sensitivity_table(tables)
    return {name: tables[name] for name in [*arrow_schemas.RESULT_TABLES, *sorted(extra)]}


def ranking_table(performance: pa.Table, diversity_runs: pa.Table) -> pa.Table:
    """Ranks of the conditions of every (experiment, team size >= 2) by diversity and performance.

    Diversity of a condition: mean hierarchic social entropy of its runs with a 95 % interval.
    """
    entropy: dict[tuple, list[float]] = defaultdict(list)
    for row in diversity_runs.to_pylist():
        entropy[tuple(row[k] for k in _GROUP_KEYS)].append(row["hierarchic_entropy"])
    cells: dict[tuple, list[dict]] = defaultdict(list)
    for row in performance.to_pylist():
        key = tuple(row[k] for k in _GROUP_KEYS)
        if row["team_size"] < 2 or key not in entropy:
            continue
        div_mean, div_half = stats.mean_ci(entropy[key])
        cells[(row["task"], row["experiment"], row["sweep"], row["learning"],
               row["team_size"])].append(
            {**{k: row[k] for k in _GROUP_KEYS},
             "domain": domain_of(row["task"], row["experiment"]),
             "family": FAMILY[row["learning"]],
             "performance": row["mean"], "performance_ci95": row["ci95"],
             "diversity": div_mean, "diversity_ci95": _finite(div_half)})
    rows = []
    for _, members in sorted(cells.items()):
        if len(members) < 2:
            continue
        perf_rank = stats.rank_conditions([m["performance"] for m in members],
                                          [_nan(m["performance_ci95"]) for m in members])
        div_rank = stats.rank_conditions([m["diversity"] for m in members],
                                         [_nan(m["diversity_ci95"]) for m in members])
        for member, p, d in zip(members, perf_rank, div_rank, strict=True):
            rows.append({**member, "performance_rank": float(p), "diversity_rank": float(d)})
    return pa.Table.from_pylist(rows, schema=arrow_schemas.RANKING).sort_by(
        [(k, "ascending") for k in ("task", "domain", "family", "experiment", "team_size",
                                    "condition")])


def _nan(value: float | None) -> float:
    """A null cell as NaN (an unknown half width)."""
    return math.nan if value is None else value


def correlation_table(ranking: pa.Table) -> pa.Table:
    """Spearman's test on the pooled rank pairs of each (task, domain, family)."""
    pooled: dict[tuple, list[dict]] = defaultdict(list)
    for row in ranking.to_pylist():
        pooled[(row["task"], row["domain"], row["family"])].append(row)
    rows = []
    for (task, domain, family), members in sorted(pooled.items()):
        r, p = stats.spearman([m["diversity_rank"] for m in members],
                              [m["performance_rank"] for m in members])
        sizes = sorted({m["team_size"] for m in members})
        rows.append({"task": task, "domain": domain, "family": family, "pairs": len(members),
                     "team_sizes": ",".join(map(str, sizes)), "r": _finite(r), "p": _finite(p),
                     "finding": correlation_finding(r, p)})
    return pa.Table.from_pylist(rows, schema=arrow_schemas.CORRELATION)


def correlation_finding(r: float, p: float) -> str:
    """Table 9.2's answer to "diversity/performance correlated?" for a measured (r, p)."""
    if math.isnan(r):
        return "undetermined (no spread in the ranks)"
    if p < SIGNIFICANCE:
        return f"yes, {'positively' if r > 0 else 'negatively'} (r = {r:.2f}, p = {p:.2g})"
    return f"no (r = {r:.2f}, p = {p:.2g})"


def _symbol(task: str, condition: str) -> str:
    """The thesis's symbol of a reward condition (R_local), else the condition's name."""
    reward = taxonomy.REWARDS.get((task, condition))
    return reward.symbol if reward is not None else condition


def summary_table(performance: pa.Table, ranking: pa.Table, correlation: pa.Table) -> pa.Table:
    """Thesis Table 9.2 with the measured findings beside the thesis's, per domain measured.

    Measured from the ranked comparisons (team sizes >= 2, experiments with several conditions):
    per condition its mean performance and hierarchic entropy over the ranked team sizes; best
    strategy / reward(s): the conditions with the highest mean performance rank. A domain
    without such comparisons gets its classification and the thesis's findings only.
    """
    rows: list[dict[str, str]] = []
    by_domain: dict[str, list[dict]] = {
        domain_of(task, experiment): []
        for task, experiment in zip(performance["task"].to_pylist(),
                                    performance["experiment"].to_pylist(), strict=True)}
    for row in ranking.to_pylist():
        by_domain[row["domain"]].append(row)
    findings = defaultdict(dict)
    for row in correlation.to_pylist():
        findings[row["domain"]][row["family"]] = row["finding"]
    order = [d for d in taxonomy.TASKS if d in by_domain] + sorted(
        d for d in by_domain if d not in taxonomy.TASKS)
    for domain in order:
        known = taxonomy.TASKS.get(domain)
        thesis = taxonomy.FINDINGS.get(domain)

        def add(item: str, measured: str, entry: str, domain: str = domain) -> None:
            rows.append({"domain": domain, "item": item, "measured": measured, "thesis": entry})

        add("classification", "-", " ".join(known.tags) if known else "-")
        members = by_domain[domain]
        for family in ("hand-coded", "learning"):
            cells = [m for m in members if m["family"] == family]
            if not cells:
                continue
            means = _condition_means(cells)
            for (task, condition), (perf, div, _) in sorted(means.items()):
                reward = taxonomy.REWARDS.get((task, condition)) if family == "learning" else None
                add(f"{family} {_symbol(task, condition) if reward else condition}",
                    f"performance {perf:.4g}, hierarchic entropy {div:.3g}",
                    " ".join(reward.tags) if reward else "-")
            add(f"diversity/perf. correlated? ({family})", findings[domain].get(family, "-"),
                thesis.diversity_performance if thesis else "-")
            best_rank = max(rank for _, _, rank in means.values())
            best = [_symbol(task, c) if family == "learning" else c
                    for (task, c), (_, _, rank) in sorted(means.items())
                    if math.isclose(rank, best_rank)]
            if family == "learning":
                add("best reward(s)", ", ".join(best),
                    ", ".join(thesis.best_rewards) if thesis else "-")
            else:
                add("best fixed strategy", ", ".join(best), "-")
        if thesis:
            add("thesis findings", "-", f"{thesis.summary} ({thesis.reference})")
    return pa.Table.from_pylist(rows, schema=arrow_schemas.SUMMARY)


def _condition_means(cells: list[dict]) -> dict[tuple[str, str], tuple[float, float, float]]:
    """(task, condition) -> mean performance, mean diversity, mean performance rank."""
    acc: dict[tuple[str, str], list[tuple[float, float, float]]] = defaultdict(list)
    for m in cells:
        acc[(m["task"], m["condition"])].append((m["performance"], m["diversity"],
                                                 m["performance_rank"]))
    return {key: tuple(float(np.mean(col)) for col in zip(*values, strict=True))
            for key, values in acc.items()}


# --- files ----------------------------------------------------------------------------------

def _write_files(fs: pafs.FileSystem, files: list[tuple[str, bytes]]) -> None:
    """Write (path, bytes) pairs in order (each `_write_file`); where one fails (a full disk),
    delete those already written and re-raise, so that a failed reduction leaves no file that
    no record names (`pipeline.store.integrity` would call it orphaned) and runs again."""
    done: list[str] = []
    try:
        for path, data in files:
            _write_file(fs, path, data)
            done.append(path)
    except BaseException:
        for path in done:
            fs.delete_file(path)
        raise


def _write_file(fs: pafs.FileSystem, path: str, data: bytes) -> None:
    """Write bytes under a dot-prefixed temporary name, then rename into place."""
    directory, _, name = path.rpartition("/")
    fs.create_dir(directory, recursive=True)
    temporary = f"{directory}/.{name}.tmp"
    try:
        with fs.open_output_stream(temporary) as stream:
            stream.write(data)
        fs.move(temporary, path)
    except BaseException:
        if fs.get_file_info(temporary).type == pafs.FileType.File:
            fs.delete_file(temporary)
        raise


def _parquet_bytes(table: pa.Table) -> bytes:
    """A table as zstd Parquet."""
    sink = io.BytesIO()
    pq.write_table(table, sink, compression=arrow_schemas.COMPRESSION)
    return sink.getvalue()


def _csv_bytes(table: pa.Table) -> bytes:
    """A table as CSV with a header row."""
    sink = io.BytesIO()
    pacsv.write_csv(table, sink)
    return sink.getvalue()


def _cell(value: Any) -> str:
    """A Markdown table cell: floats to 4 significant digits, booleans yes / no, null empty,
    pipes escaped."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value).replace("|", "\\|")


def to_markdown(name: str, table: pa.Table) -> str:
    """A result table as a Markdown section (`learning_curve`: every 10th and the last trial)."""
    columns = [c for c in table.column_names if c not in MARKDOWN_OMIT]
    rows = table.to_pylist()
    if name == "learning_curve":
        last: dict[tuple, int] = {}
        for row in rows:
            key = tuple(row[k] for k in _GROUP_KEYS)
            last[key] = max(last.get(key, 0), row["trial"])
        rows = [row for row in rows if row["trial"] % CURVE_MARKDOWN_EVERY == 0
                or row["trial"] == last[tuple(row[k] for k in _GROUP_KEYS)]]
    lines = [f"## {title(name)}", "", "| " + " | ".join(columns) + " |",
             "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(row[c]) for c in columns) + " |" for row in rows]
    if not rows:
        lines.append("| " + " | ".join("" for _ in columns) + " |")
    return "\n".join(lines) + "\n"


def title(name: str) -> str:
    """The heading of a result table: a generic one's, or its task's (`pipeline.tasks`)."""
    own = tasks.result_tables()
    return own[name].TITLE if name in own else TITLES[name]


def _index(tables: dict[str, pa.Table]) -> str:
    """`tables/index.md`: every table with its files and row count."""
    lines = ["# Tables", ""]
    for name, table in tables.items():
        lines.append(f"- [{title(name)}]({name}.md): {table.num_rows} rows "
                     f"([Parquet]({name}.parquet), [CSV]({name}.csv))")
    return "\n".join(lines) + "\n"
