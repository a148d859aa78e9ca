"""Reductions on a store of hand-built records: means and CIs, entropies, convergence, ranks,
Spearman's correlation, Table 9.2 summary, files, incremental parts and determinism."""

from __future__ import annotations

import json
import math
import os
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest
import record_factory as f
from scipy import stats as scipy_stats

from pipeline.contract import RunSpec
from pipeline.results import query, reduce
from pipeline.store.sinks import ShardSink

HAND = {"homogeneous": 40.0, "territorial": 20.0, "colour": 0.0}
LEARN = {"local": 25.0, "shaped": 24.5, "global": 0.0}
"""Conditions 20 apart: two runs a cell give run-level 95 % half widths of 6.4 (t = 12.7)."""
CHANGES = {"local": [5, 2, 0, 0], "global": [3, 1, 1, 0], "shaped": [4, 0, 0, 1]}
STATES = 8


def _roles(condition: str, n: int) -> list[int]:
    """Caste labels of the hand-coded teams (docs/model.md section 3)."""
    if condition == "homogeneous":
        return [0] * n
    if condition == "territorial":
        return [0] + [1] * (n - 1)
    return [0] * math.ceil(n / 2) + [1] * (n // 2)


def _policy(condition: str, n: int) -> np.ndarray:
    """(N, S) final policies: local identical, global all different, shaped one deviant robot
    differing from the others in 2 of 8 states."""
    policy = np.zeros((n, STATES), dtype=int)
    if condition == "global":
        policy += np.arange(n)[:, None]
    elif condition == "shaped":
        policy[-1, :2] = 1
    return policy


def _hand_batch(root, condition: str, n: int, segment_trials: int = 3) -> None:
    """A hand-coded batch of 2 worlds x 3 trials, committed as segments of segment_trials."""
    runs = [f.spec(condition, False, n, world=w, trials=3) for w in (0, 1)]
    for segment, start in enumerate(range(0, 3, segment_trials)):
        sink = ShardSink(str(root), f"hand-coded-{condition}-n{n}", segment, "foraging")
        for k in range(start, min(3, start + segment_trials)):
            for run in runs:
                sink.trial(f.trial(run, k, HAND[condition] + n + k + run.world, steps=100))
        if start + segment_trials >= 3:
            for run in runs:
                sink.run_end(f.run_end(run, roles=_roles(condition, n), states=STATES))
        f.commit(sink)


def _learn_batch(root, condition: str, n: int) -> None:
    """A learning batch of 2 worlds x 4 trials with the policy changes of CHANGES."""
    runs = [f.spec(condition, True, n, world=w, trials=4) for w in (0, 1)]
    sink = ShardSink(str(root), f"learning-{condition}-n{n}", 0, "foraging")
    for k in range(4):
        for run in runs:
            sink.trial(f.trial(run, k, LEARN[condition] + k + run.world,
                               policy_changes=CHANGES[condition][k] * (run.world + 1), steps=100))
    for run in runs:
        sink.run_end(f.run_end(run, policy=_policy(condition, n),
                               visits=np.ones((n, STATES), dtype=np.int64), states=STATES))
    f.commit(sink)


def _populate(root) -> None:
    for condition in HAND:
        for n in (1, 2, 3, 4):
            _hand_batch(root, condition, n)
    for condition in LEARN:
        for n in (2, 3):
            _learn_batch(root, condition, n)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A reduced study folder."""
    root = tmp_path_factory.mktemp("study")
    _populate(root)
    reduce.reduce_study(str(root))
    return root


def _table(root, name: str) -> list[dict]:
    return pq.read_table(root / "tables" / f"{name}.parquet").to_pylist()


def _row(rows: list[dict], **key) -> dict:
    (match,) = [r for r in rows if all(r[k] == v for k, v in key.items())]
    return match


def test_performance_means_and_cis(store):
    rows = _table(store, "performance")
    assert len(rows) == 3 * 4 + 3 * 2
    row = _row(rows, condition="territorial", team_size=3)
    values = np.array([20.0 + 3 + k + w for w in (0, 1) for k in range(3)])
    trial_half = scipy_stats.t.ppf(0.975, 5) * values.std(ddof=1) / math.sqrt(6)
    run_means = np.array([24.0, 25.0])  # each world's 3 trials, one number per run
    half = scipy_stats.t.ppf(0.975, 1) * run_means.std(ddof=1) / math.sqrt(2)
    assert (row["runs"], row["trials"], row["trial_window"]) == (2, 6, "all 3 trials")
    assert row["mean"] == pytest.approx(24.5) and row["ci95"] == pytest.approx(half)
    assert row["trial_ci95"] == pytest.approx(trial_half) and half > 3 * trial_half
    assert row["low"] == pytest.approx(24.5 - half) and row["high"] == pytest.approx(24.5 + half)
    assert [r["condition"] for r in rows[:4]] == ["colour"] * 4
    assert [r["team_size"] for r in rows[:4]] == [1, 2, 3, 4]


def test_diversity_of_hand_coded_and_learning_teams(store):
    rows = _table(store, "diversity")
    assert len(rows) == 2 * 3 * 4 + 2 * 3 * 2
    territorial = _row(rows, condition="territorial", team_size=4, world=1)
    h = -(0.25 * math.log2(0.25) + 0.75 * math.log2(0.75))
    assert territorial["simple_entropy"] == pytest.approx(h)
    assert territorial["hierarchic_entropy"] == pytest.approx(h)
    assert territorial["meyer_index"] == pytest.approx(1 - 0.25**2 - 0.75**2)
    assert json.loads(territorial["castes_json"]) == [[0], [1, 2, 3]]
    assert json.loads(territorial["difference_json"])[0] == [0.0, 1.0, 1.0, 1.0]
    assert territorial["snd"] == pytest.approx(6 / 12)
    colour = _row(rows, condition="colour", team_size=3, world=0)
    assert colour["simple_entropy"] == pytest.approx(0.9183, abs=1e-4)
    homogeneous = _row(rows, condition="homogeneous", team_size=4, world=0)
    assert (homogeneous["simple_entropy"], homogeneous["castes"]) == (0.0, 1)
    assert _row(rows, condition="homogeneous", team_size=1, world=0)["hierarchic_entropy"] == 0

    shaped = _row(rows, condition="shaped", team_size=3, world=0)
    assert json.loads(shaped["difference_json"])[0] == [0.0, 0.0, 0.25]
    assert shaped["castes"] == 2 and shaped["simple_entropy"] == pytest.approx(0.9183, abs=1e-4)
    assert shaped["hierarchic_entropy"] == pytest.approx(0.25 * 0.91830, abs=1e-5)
    assert shaped["snd"] == pytest.approx(4 * 0.25 / 6)
    global_ = _row(rows, condition="global", team_size=3, world=1)
    assert global_["hierarchic_entropy"] == pytest.approx(math.log2(3))
    assert _row(rows, condition="local", team_size=2, world=0)["hierarchic_entropy"] == 0.0


def test_learning_curve_and_convergence(store):
    curve = _table(store, "learning_curve")
    assert len(curve) == 3 * 2 * 4
    row = _row(curve, condition="local", team_size=2, trial=1)
    assert row["runs"] == 2 and row["policy_changes"] == pytest.approx((2 + 4) / 2)
    assert row["policy_changes_per_robot"] == pytest.approx(3 / 2)
    assert row["performance"] == pytest.approx(25 + 1 + 0.5)
    converge = _table(store, "convergence")
    got = {(r["condition"], r["team_size"], r["world"]): r["trials_to_convergence"]
           for r in converge}
    assert got[("local", 2, 0)] == 2 and got[("global", 3, 1)] == 3
    assert got[("shaped", 2, 0)] is None
    assert _row(converge, condition="global", team_size=2, world=1)["policy_changes_total"] == 10


def test_ranking_and_spearman_correlation(store):
    ranking = _table(store, "ranking")
    hand = [r for r in ranking if r["family"] == "hand-coded"]
    assert {r["team_size"] for r in hand} == {2, 3, 4}
    n4 = {r["condition"]: (r["performance_rank"], r["diversity_rank"])
          for r in hand if r["team_size"] == 4}
    assert n4 == {"colour": (1.0, 3.0), "homogeneous": (3.0, 1.0), "territorial": (2.0, 2.0)}
    n2 = {r["condition"]: r["diversity_rank"] for r in hand if r["team_size"] == 2}
    assert n2 == {"colour": 2.5, "homogeneous": 1.0, "territorial": 2.5}
    learn = {(r["condition"], r["team_size"]): r["performance_rank"]
             for r in ranking if r["family"] == "learning"}
    assert learn[("local", 2)] == learn[("shaped", 2)] == 2.5 and learn[("global", 3)] == 1.0

    correlation = {r["family"]: r for r in _table(store, "correlation")}
    for family, rows in (("hand-coded", hand),
                         ("learning", [r for r in ranking if r["family"] == "learning"])):
        div = [r["diversity_rank"] for r in rows]
        perf = [r["performance_rank"] for r in rows]
        expected = scipy_stats.spearmanr(div, perf).statistic
        got = correlation[family]
        assert got["r"] == pytest.approx(expected)
        assert got["p"] == pytest.approx(math.erfc(abs(expected) * math.sqrt(len(rows)) / 2**0.5))
        assert got["pairs"] == len(rows) and got["domain"] == "foraging"
    assert correlation["hand-coded"]["team_sizes"] == "2,3,4"
    assert correlation["hand-coded"]["r"] < 0
    assert correlation["hand-coded"]["finding"].startswith("yes, negatively")


def test_summary_in_table_9_2_form(store):
    summary = {r["item"]: r for r in _table(store, "summary")}
    assert {r["domain"] for r in summary.values()} == {"foraging"}
    assert summary["classification"]["thesis"].split()[:2] == ["TIME_LIM", "OBJECT_BASED"]
    assert summary["best fixed strategy"]["measured"] == "homogeneous"
    assert summary["best reward(s)"]["measured"] == "R_local, R_shaped"
    assert summary["best reward(s)"]["thesis"] == "R_local, R_shaped"
    assert summary["learning R_global"]["thesis"] == (
        "INTERNAL_SOURCE PERFORMANCE DELAYED GLOBAL DISCRETE")
    assert summary["diversity/perf. correlated? (hand-coded)"]["thesis"] == "yes, negatively"
    assert "-0.92" in summary["thesis findings"]["thesis"]


def test_files_markdown_and_index(store):
    tables = store / "tables"
    for name in reduce.TITLES:
        assert (tables / f"{name}.parquet").exists() and (tables / f"{name}.csv").exists()
        markdown = (tables / f"{name}.md").read_text()
        assert markdown.startswith(f"## {reduce.TITLES[name]}")
    assert (tables / "performance.csv").read_text().splitlines()[0].startswith(
        '"task","experiment","condition"')
    assert "difference_json" not in (tables / "diversity.md").read_text()
    index = (tables / "index.md").read_text()
    assert "[Performance by condition and team size (mean, 95 % CI)](performance.md): 18 rows" in (
        index)
    assert not [p for p in os.listdir(tables) if p.startswith(".")]
    rendered = reduce.render_tables(str(store))
    assert rendered.count("## ") == len(reduce.TITLES)
    row = "| foraging | hand-coded | homogeneous | no | 4 | 2 | 6 | all 3 trials | 45.5 |"
    assert row in rendered


def test_resumed_and_incremental_reductions_are_identical(store, tmp_path, monkeypatch):
    """Segments of one trial instead of three, an early per-experiment reduction, then the
    study: the same bytes as the uninterrupted store's tables."""
    for condition in HAND:
        for n in (1, 2, 3, 4):
            _hand_batch(tmp_path, condition, n, segment_trials=1)
    reduce.reduce_experiment(str(tmp_path), "hand-coded")
    assert "No tables" not in reduce.render_tables(str(tmp_path))
    for condition in LEARN:
        for n in (2, 3):
            _learn_batch(tmp_path, condition, n)
    calls = []
    real = reduce._reduce_part
    monkeypatch.setattr(reduce, "_reduce_part", lambda *a: calls.append(a[2]) or real(*a))
    reduce.reduce_study(str(tmp_path))
    assert calls == ["learning"]
    for name in reduce.TITLES:
        for ext in ("parquet", "csv", "md"):
            assert (tmp_path / "tables" / f"{name}.{ext}").read_bytes() == (
                store / "tables" / f"{name}.{ext}").read_bytes(), f"{name}.{ext}"
    calls.clear()
    reduce.reduce_study(str(tmp_path))
    assert calls == []


def test_temporaries_and_unfinished_runs_are_ignored(store, tmp_path):
    shutil.copytree(store, tmp_path / "s")
    root = tmp_path / "s"
    trials = root / "trials" / "task=foraging"
    shutil.copy(next(trials.glob("*.parquet")), trials / ".leftover.parquet.tmp")
    shutil.copy(next(trials.glob("*.parquet")), trials / "_ignored.parquet")
    sink = ShardSink(str(root), "learning-local-n5", 0, "foraging")
    sink.trial(f.trial(f.spec("local", True, 5, trials=4), 0, 1.0, policy_changes=1, steps=10))
    f.commit(sink)
    before = (store / "tables" / "performance.parquet").read_bytes()
    reduce.reduce_study(str(root))
    assert (root / "tables" / "performance.parquet").read_bytes() == before


def test_a_finished_run_with_missing_trials_is_an_error(tmp_path):
    _hand_batch(tmp_path, "homogeneous", 2, segment_trials=1)
    os.remove(tmp_path / "trials/task=foraging/hand-coded-homogeneous-n2-s00001.parquet")
    with pytest.raises(ValueError, match="should have trials 0..2"):
        reduce.reduce_study(str(tmp_path))
    with pytest.raises(ValueError, match="no finished runs"):
        reduce.reduce_experiment(str(tmp_path), "learning")


def test_performance_windows(tmp_path):
    """Evaluation trials (lab calibration) and cooperative movement's last 50 trials."""
    lab = RunSpec("foraging", "lab", "local", True, 1, 0, 6, (("evaluation_trials", 2),))
    movement = RunSpec("movement", "fixed", "line", False, 2, 0, 60)
    for run, roles in ((lab, None), (movement, [0, 0])):
        sink = ShardSink(str(tmp_path), f"{run.experiment}-b", 0, run.task)
        for k in range(run.trials):
            sink.trial(f.trial(run, k, float(k), policy_changes=1 if run.learning else None,
                               steps=5))
        sink.run_end(f.run_end(run, roles=roles, states=STATES,
                               policy=np.zeros((1, STATES), int) if run.learning else None))
        f.commit(sink)
    reduce.reduce_study(str(tmp_path))
    rows = {r["experiment"]: r for r in _table(tmp_path, "performance")}
    assert rows["lab"]["trial_window"] == "evaluation: last 2 trials"
    assert (rows["lab"]["trials"], rows["lab"]["mean"]) == (2, 4.5)
    assert rows["fixed"]["trial_window"] == "last 50 trials"
    assert (rows["fixed"]["trials"], rows["fixed"]["mean"]) == (50, np.mean(np.arange(10, 60)))
    assert _table(tmp_path, "ranking") == []
    summary = [(r["domain"], r["item"]) for r in _table(tmp_path, "summary")]
    assert summary == [("foraging", "classification"), ("foraging", "thesis findings"),
                       ("movement", "classification"), ("movement", "thesis findings")]


def test_domains_and_findings():
    assert reduce.domain_of("foraging", "lab") == "foraging"
    assert reduce.domain_of("soccer", "simplified") == "soccer_simplified"
    assert reduce.domain_of("soccer", "robocup-gamma") == "soccer_robocup"
    assert reduce.domain_of("soccer", "friendly") == "soccer"
    assert reduce.correlation_finding(-0.92, 4.3e-5) == "yes, negatively (r = -0.92, p = 4.3e-05)"
    assert reduce.correlation_finding(0.5, 0.2) == "no (r = 0.50, p = 0.2)"
    assert reduce.correlation_finding(math.nan, math.nan).startswith("undetermined")


def test_swept_values_become_columns_of_the_final_tables(tmp_path):
    for gamma in (0.1, 1.0):
        run = RunSpec("foraging", "sweep", "local", True, 2, 0, 2,
                      (("gamma", gamma), ("trial_steps", 3000)), (("gamma", gamma),))
        sink = ShardSink(str(tmp_path), f"sweep-g{gamma}", 0, "foraging")
        for k in range(2):
            sink.trial(f.trial(run, k, 10 * gamma + k, policy_changes=1, steps=10))
        sink.run_end(f.run_end(run, policy=np.zeros((2, STATES), int), states=STATES))
        f.commit(sink)
    reduce.reduce_study(str(tmp_path))
    rows = _table(tmp_path, "performance")
    assert [(r["sweep"], r["gamma"], r["mean"]) for r in rows] == [
        ('{"gamma": 0.1}', 0.1, 1.5), ('{"gamma": 1.0}', 1.0, 10.5)]
    curve = _table(tmp_path, "learning_curve")
    assert {r["gamma"] for r in curve} == {0.1, 1.0}
    assert "| gamma |" in (tmp_path / "tables" / "performance.md").read_text()
    answer = query.run_query(str(tmp_path), "SELECT gamma, count(*) AS n FROM trials "
                             "GROUP BY gamma ORDER BY gamma", fmt="json")
    assert json.loads(answer) == [{"gamma": 0.1, "n": 2}, {"gamma": 1.0, "n": 2}]


def _in_the_way(path) -> None:
    """A folder (not empty) where a reduction's file must go: its rename there fails."""
    path.mkdir(parents=True)
    (path / "kept").write_text("in the way")


def test_a_reduction_that_fails_leaves_no_file_behind(tmp_path):
    """A part's write fails half way (its last table's path taken): the tables written before
    it are deleted again, no sources.json, nothing no record names; with the path free the
    same call writes every part."""
    for condition in HAND:
        _hand_batch(tmp_path, condition, 1)
    parts = tmp_path / "tables" / "parts" / "hand-coded"
    _in_the_way(parts / "diversity.parquet")
    with pytest.raises(OSError):
        reduce.reduce_experiment(str(tmp_path), "hand-coded")
    assert [p.name for p in parts.iterdir()] == ["diversity.parquet"]
    shutil.rmtree(parts / "diversity.parquet")
    written = reduce.reduce_experiment(str(tmp_path), "hand-coded")
    assert sorted(p.name for p in parts.iterdir()) == sorted(
        [f"{name}.parquet" for name in reduce.PART_TABLES] + ["sources.json"])
    assert len(written) == len(reduce.PART_TABLES) + 1


def test_a_stage_whose_record_cannot_be_written_deletes_its_tables(tmp_path):
    """The reduction's files are written but its record is not (here `checkpoints/reduced` is
    a file, as a full disk fails the record's write): the files go, so that no file is left
    without a record, and the stage counts as not reduced."""
    from pipeline.run.executor import reduce_stage
    from pipeline.store.folder import Store

    for condition in HAND:
        _hand_batch(tmp_path, condition, 1)
    (tmp_path / "checkpoints").mkdir(exist_ok=True)
    (tmp_path / "checkpoints" / "reduced").write_text("not a folder")
    store = Store(tmp_path)
    with pytest.raises(OSError):
        reduce_stage(store, "hand-coded")
    assert list((tmp_path / "tables" / "parts" / "hand-coded").iterdir()) == []
    assert not store.is_reduced("experiment-hand-coded")


def test_a_driver_killed_before_a_reductions_record_leaves_no_orphan(tmp_path):
    """The driver dies (os._exit, no cleanup) once an experiment's part tables are written and
    before their record: integrity names each part as left by the reduction's interrupted
    commit, the repair removes them, and the stage reduces again to the same files."""
    from conftest import run_until_killed

    from pipeline.run.executor import reduce_stage
    from pipeline.store import integrity
    from pipeline.store.folder import Store

    for condition in HAND:
        _hand_batch(tmp_path, condition, 1)
    run_until_killed(f"""
        import os
        from pipeline.run.executor import reduce_stage
        from pipeline.store.folder import Store
        Store.mark_reduced = lambda self, stage, files: os._exit(137)
        reduce_stage(Store({str(tmp_path)!r}), "hand-coded")
    """)
    store = Store(tmp_path)
    found = integrity.inspect(store)
    assert not found.problems and not store.is_reduced("experiment-hand-coded")
    parts = sorted(f"tables/parts/hand-coded/{name}.parquet" for name in reduce.PART_TABLES)
    assert {f.path: (f.problem, f.owner) for f in found.strays} == {
        path: (integrity.INTERRUPTED, "reduction experiment-hand-coded") for path in [
            *parts, "tables/parts/hand-coded/sources.json",
            "checkpoints/intents/reduction.experiment-hand-coded.intent"]}
    integrity.prepare_repair(store, found, {})
    assert integrity.inspect(store).clean

    assert reduce_stage(store, "hand-coded") == "experiment-hand-coded"
    assert store.is_reduced("experiment-hand-coded") and store.intents() == []
    assert integrity.inspect(store, hashes=True).clean
