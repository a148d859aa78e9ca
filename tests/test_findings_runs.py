"""Runs as the unit of the findings, each robot's policy changes from the event log, the
control team's few games, magnitude beside direction, and replications (issue: findings a
researcher can trust)."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import result_tables as rt

from pipeline.results import findings, reduce
from pipeline.results.verdicts import (
    NOT_REPRODUCED,
    REPRODUCED,
    UNDETERMINED,
    Estimate,
    Magnitude,
    Scale,
    magnitude_summary,
    order,
)
from pipeline.store import arrow_schemas
from pipeline.study import spec


def _runs_and_trials(cells: dict[str, list[list[float]]]) -> tuple[pa.Table, pa.Table]:
    """`runs` and `trials` rows of hand-coded foraging runs of 2 robots: per condition, per
    run (world), its trials' performances."""
    runs, trials = [], []
    for condition, worlds in cells.items():
        for w, values in enumerate(worlds):
            rid = f"foraging.hand-coded.{condition}.n2.w{w}"
            common = {"run_id": rid, "task": "foraging", "experiment": "hand-coded",
                      "condition": condition, "sweep": "{}", "learning": False,
                      "team_size": 2, "world": w}
            runs.append({**common, "trials": len(values), "params_json": "{}",
                         "behaviour_names": [], "roles": [0, 0], "scene_json": "{}",
                         "extra_json": "{}"})
            trials += [{**common, "trial": k, "performance": v, "robot_metrics_json": "{}"}
                       for k, v in enumerate(values)]
    return (pa.Table.from_pylist(runs, schema=arrow_schemas.RUNS),
            pa.Table.from_pylist(trials, schema=arrow_schemas.TRIALS))


def test_two_runs_whose_trials_would_order_them_do_not():
    """Two worlds a condition, 100 trials each: homogeneous's worlds give 10 and 16, colour's
    11 and 13. Counted as 200 independent trials the means (13 against 12) lie apart; counted
    as two runs each, as the thesis's five worlds are (6.3.1), they overlap."""
    rng = np.random.default_rng(0)

    def world(level):
        return list(level + rng.normal(0.0, 0.1, 100))

    runs, trials = _runs_and_trials({"homogeneous": [world(10.0), world(16.0)],
                                     "colour": [world(11.0), world(13.0)]})
    policies = arrow_schemas.POLICIES.empty_table()
    tables = reduce.experiment_tables(runs, trials, policies)
    perf = {r["condition"]: r for r in tables["performance"].to_pylist()}
    by_trial = {c: Estimate(c, r["mean"], r["trial_ci95"], r["trials"]) for c, r in perf.items()}
    trial_level = order(by_trial["homogeneous"], by_trial["colour"], Scale(200))
    assert trial_level.verdict == REPRODUCED  # the rule this replaces would say so

    data = findings.Data(tables)
    a, b = (data.perf(findings.HAND, c, 2) for c in ("homogeneous", "colour"))
    assert (a.n, b.n) == (2, 2)
    assert a.half == perf["homogeneous"]["ci95"] > 10 * perf["homogeneous"]["trial_ci95"]
    run_level = order(a, b, findings.FORAGING_HAND)
    assert run_level.verdict == UNDETERMINED and "n 2, the thesis on n 5" in run_level.reason
    summary = {r["world"]: r["performance"] for r in tables["run_summary"].to_pylist()
               if r["condition"] == "homogeneous"}
    assert abs(summary[0] - 10.0) < 0.05 and abs(summary[1] - 16.0) < 0.05


def test_each_robots_policy_changes_are_counted_from_the_event_log():
    """Three trials of a team of three: robot 0 changes twice in trial 0 and once in trial 2,
    robot 2 once in trial 0, robot 1 never."""
    events = pa.Table.from_pylist(
        [{"run_id": "r", "trial": t, "step": 99, "robot": robot, "kind": "policy_change",
          "a": state, "b": 1}
         for t, robot, state in ((0, 0, 4), (0, 0, 7), (0, 2, 4), (2, 0, 1))],
        schema=arrow_schemas.EVENTS)
    counts = reduce.policy_changes_by_robot(events, trials=3, robots=3)
    assert counts.tolist() == [[2, 0, 1], [0, 0, 0], [1, 0, 0]]
    # per robot per trial: trial 0 3 / 3 robots, then 0, then 1 / 3
    assert counts.mean(axis=1).tolist() == [1.0, 0.0, 1 / 3]


def test_the_curves_and_runs_carry_each_robots_changes():
    runs, trials = _runs_and_trials({"local": [[1.0, 2.0, 3.0]]})
    runs = runs.set_column(runs.column_names.index("learning"), "learning",
                           pa.array([True]))
    totals = [3, 0, 1]
    trials = trials.set_column(trials.column_names.index("learning"), "learning",
                               pa.array([True] * 3))
    trials = trials.set_column(trials.column_names.index("policy_changes"), "policy_changes",
                               pa.array(totals, pa.int64()))
    rid = runs["run_id"][0].as_py()
    events = pa.Table.from_pylist(
        [{"run_id": rid, "trial": t, "step": 0, "robot": robot, "kind": "policy_change",
          "a": 0, "b": 0} for t, robot in ((0, 0), (0, 0), (0, 1), (2, 1))],
        schema=arrow_schemas.EVENTS)
    policy = pa.Table.from_pylist(
        [{"run_id": rid, "task": "foraging", "robot": r, "state": s, "action": 0, "visits": 1}
         for r in range(2) for s in range(2)], schema=arrow_schemas.POLICIES)
    tables = reduce.experiment_tables(runs, trials, policy, events)
    curve = tables["learning_curve"].to_pylist()
    assert [r["policy_changes"] for r in curve] == [3.0, 0.0, 1.0]
    assert [r["policy_changes_per_robot"] for r in curve] == [1.5, 0.0, 0.5]
    (row,) = tables["convergence"].to_pylist()
    assert row["policy_changes_total"] == 4 and row["policy_changes_per_robot"] == 2.0
    (run,) = tables["run_summary"].to_pylist()
    assert run["final_policy_changes_per_robot"] == 0.5
    assert run["policy_changes_per_robot"] == (1.5 + 0.0 + 0.5) / 3

    wrong = events.slice(0, 3)
    try:
        reduce.experiment_tables(runs, trials, policy, wrong)
    except ValueError as error:
        assert "do not add up" in str(error)
    else:
        raise AssertionError("events that miss a change were accepted")


def _control_team(rows, perf, div, domain, size):
    """The control team against itself: 10 runs of 20 games, not learning (7.4)."""
    row = rt.soccer_row("control", "control", domain, 1.0, 0.0, 0.3, 0.0, 0.0,
                        experiment=f"control-{domain}", learning=False)
    rows.append(row)
    perf.append(rt.perf_row("control", size, 0.0, 0.3, 200, task="soccer",
                            experiment=row["experiment"], runs=10))
    div += rt.diversity_rows("control", size, [0.0] * 10, task="soccer",
                             experiment=row["experiment"])


def test_the_control_teams_twenty_games_are_no_short_learning_run():
    """T3 pools R_touch at every gamma with the control team; the control team does not
    learn, so its 20 games a run must not make the claim 'undetermined: learning runs of 20
    trials'. (This failed before: the games were taken for a learning run's length.)"""
    rows, perf, conv, div = rt.soccer()
    _control_team(rows, perf, div, "robocup", 4)
    got = {r["id"]: r for r in findings.evaluate(
        rt.bundle(perf, div, conv, soccer=rows)).to_pylist()}
    assert "learning runs" not in got["T3"]["reason"], got["T3"]
    # the five systems reach Spearman's test: r = 0.54, p = 0.22, short of the thesis's N = 11
    assert got["T3"]["measured"].startswith("r = 0.54") and "N = 5" in got["T3"]["measured"]
    assert got["T3"]["reason"] == "not significant on N = 5; the thesis had N = 11"


def test_magnitude_beside_direction():
    inside = Magnitude("R_global", Estimate("R_global", 1.8, 0.5, 10), 2.0)
    outside = Magnitude("vs dteam", Estimate("vs dteam", 0.13, 0.05, 10), 0.5)
    assert inside.inside and not outside.inside
    assert "thesis outside our CI" in outside.text() and "0.26 of it" in outside.text()
    assert magnitude_summary([inside], REPRODUCED) == "matches"
    assert magnitude_summary([inside, outside], REPRODUCED) == "direction only"
    assert magnitude_summary([outside], NOT_REPRODUCED) == "misses"
    assert magnitude_summary([], REPRODUCED) == ""


def test_every_claim_has_a_thesis_value_and_a_window():
    got = findings.evaluate(rt.everything()).to_pylist()
    assert all(r["thesis_value"] for r in got)
    assert {r["id"] for r in got if r["thesis_value"] == findings.NO_NUMBER} >= {"F1", "M1"}
    assert all(r["trials_judged"] for r in got), [r["id"] for r in got if not r["trials_judged"]]
    s7 = next(r for r in got if r["id"] == "S7")
    assert "last 10 trials" in s7["trials_judged"]
    assert s7["magnitude"].count("/ thesis") == 3


def test_replications_are_judged_apart_and_counted():
    """Two replications: the second's experiments carry `.rep2`; a claim that holds in the
    first and fails in the second is reproduced in 1 of 2."""
    good = rt.bundle(*rt.hand_coded())
    bad = rt.bundle(*rt.hand_coded(swap_at=5))
    renamed = {}
    for name in good:
        second = bad[name]
        if second.num_rows:
            names = [spec.replica_name(e, 2) for e in second["experiment"].to_pylist()]
            second = second.set_column(second.column_names.index("experiment"), "experiment",
                                       pa.array(names, pa.string())).cast(good[name].schema)
        renamed[name] = pa.concat_tables([good[name], second])
    assert findings.replications(renamed) == [1, 2]
    got = {r["id"]: r for r in findings.evaluate(renamed).to_pylist()}
    assert got["F1"]["verdict"] == REPRODUCED
    assert got["F1"]["replication_verdicts"] == "1: reproduced, 2: not reproduced"
    assert got["F1"]["reproduced_in"] == "1 of 2"
    assert got["F2"]["reproduced_in"] == "2 of 2"


def test_replicas_have_their_own_names_and_seeds():
    study = spec.load("smoke", replications=3)
    names = [(e.name, seed) for e, seed in study.replicas()]
    assert names[0] == ("hand-coded", 7) and ("hand-coded.rep2", spec.replica_seed(7, 2)) in names
    assert len({seed for _, seed in names}) == 3
    assert spec.replica_of("learning.rep3") == ("learning", 3)
    assert spec.replica_of("learning") == ("learning", 1)
    assert study.total_trials() == 3 * spec.load("smoke").total_trials()
    assert "replications = 3" in study.to_toml()
    assert "replications" not in spec.load("smoke").to_toml()  # unreplicated digests unchanged
    assert json.loads(json.dumps(spec.load("replicated-study").replications)) == 5


def test_no_column_is_a_duckdb_reserved_word_and_old_folders_still_read(tmp_path):
    """`window` (reserved: `SELECT window` is a parser error) is now `trial_window`; an older
    folder's table with a `window` column is read under the new name."""
    import duckdb
    import pyarrow.parquet as pq

    import analysis.movement
    import analysis.soccer
    from pipeline.results import query

    reserved = {k for (k,) in duckdb.sql("SELECT keyword_name FROM duckdb_keywords() "
                                         "WHERE keyword_category = 'reserved'").fetchall()}
    schemas = [*arrow_schemas.RESULT_TABLES.values(), *arrow_schemas.SHARD_TABLES.values(),
               reduce.task_schema(analysis.soccer), reduce.task_schema(analysis.movement)]
    assert not {name for s in schemas for name in s.names} & reserved
    (tmp_path / "tables").mkdir()
    pq.write_table(pa.table({"condition": ["homogeneous"], "window": ["all 3 trials"]}),
                   tmp_path / "tables" / "performance.parquet")
    got = query.run_query(str(tmp_path), "SELECT trial_window FROM performance", "csv")
    assert got.splitlines() == ["trial_window", "all 3 trials"]
