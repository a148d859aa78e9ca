"""DuckDB over the store: views, answers, output formats, and refusal of anything but reads."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
import record_factory as f

from pipeline.contract import EVENT_KINDS
from pipeline.results import query, reduce
from pipeline.store.sinks import ShardSink


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """Hand-coded foraging teams of 2 and 3 robots, 2 worlds x 2 trials, the first traced
    (T = 50), and learning teams of 2; reduced."""
    root = tmp_path_factory.mktemp("study")
    for condition, learning, n, base in (("homogeneous", False, 2, 20.0),
                                         ("territorial", False, 2, 10.0),
                                         ("homogeneous", False, 3, 24.0),
                                         ("territorial", False, 3, 12.0),
                                         ("local", True, 2, 15.0),
                                         ("global", True, 2, 5.0)):
        runs = [f.spec(condition, learning, n, world=w, trials=2) for w in (0, 1)]
        sink = ShardSink(str(root), f"{condition}-n{n}", 0, "foraging")
        for k in range(2):
            for run in runs:
                sink.trial(f.trial(run, k, base + k, traced=k == 0, steps=50,
                                   policy_changes=1 - k if learning else None))
        for run in runs:
            if learning:
                policy = np.arange(n * 8).reshape(n, 8) % 3 if condition == "global" else None
                sink.run_end(f.run_end(run, policy=np.zeros((n, 8), int) if policy is None
                                       else policy, states=8))
            else:
                sink.run_end(f.run_end(run, roles=[0] * n if condition == "homogeneous"
                                       else [0] + [1] * (n - 1), states=8))
        f.commit(sink)
    (root / "trials" / "task=foraging" / ".stale-s00000.parquet.tmp").write_bytes(b"junk")
    reduce.reduce_study(str(root))
    return root


def test_views_exist_for_every_table(store):
    names = {row[0] for row in query.connect(str(store)).execute("SHOW TABLES").fetchall()}
    assert names == {"runs", "trials", "events", "steps", "policies", "performance",
                     "learning_curve", "convergence", "diversity", "run_summary", "ranking",
                     "correlation",
                     "summary", "findings", "sensitivity"}


def test_answers_sql_over_shards_and_tables(store):
    out = query.run_query(str(store), "SELECT condition, team_size, count(*) AS n, "
                          "avg(performance) AS mean FROM trials WHERE NOT learning "
                          "GROUP BY ALL ORDER BY ALL", fmt="csv")
    assert list(csv.reader(io.StringIO(out))) == [
        ["condition", "team_size", "n", "mean"],
        ["homogeneous", "2", "4", "20.5"], ["homogeneous", "3", "4", "24.5"],
        ["territorial", "2", "4", "10.5"], ["territorial", "3", "4", "12.5"]]
    rows = json.loads(query.run_query(
        str(store), "SELECT task, count(*) AS n FROM steps GROUP BY task", fmt="json"))
    assert rows == [{"task": "foraging", "n": 8 * 50 * 2 + 4 * 50 * 3}]
    rows = json.loads(query.run_query(
        str(store), "WITH d AS (SELECT * FROM diversity) SELECT condition, team_size, "
        "avg(simple_entropy) AS h FROM d WHERE NOT learning GROUP BY ALL ORDER BY ALL",
        fmt="json"))
    assert [round(r["h"], 4) for r in rows] == [0.0, 0.0, 1.0, 0.9183]
    joined = json.loads(query.run_query(
        str(store), "SELECT r.roles, p.mean FROM runs r JOIN performance p USING "
        "(task, experiment, condition, team_size) WHERE r.run_id = "
        "'foraging.hand-coded.territorial.n3.w1'", fmt="json"))
    assert joined == [{"roles": [0, 1, 1], "mean": 12.5}]
    kinds = query.run_query(str(store), "SELECT DISTINCT kind FROM events ORDER BY kind",
                            fmt="json")
    assert {r["kind"] for r in json.loads(kinds)} <= set(EVENT_KINDS)


def test_table_format_and_describe(store):
    out = query.run_query(str(store), "SELECT family, pairs FROM correlation "
                          "WHERE family = 'hand-coded'")
    lines = out.splitlines()
    assert lines[0].split() == ["family", "pairs"] and set(lines[1]) <= {"-", " "}
    assert lines[2].split() == ["hand-coded", "4"] and lines[-1] == "(1 row)"
    described = json.loads(query.run_query(str(store), "DESCRIBE events", fmt="json"))
    assert [(c["column_name"], c["column_type"]) for c in described][:4] == [
        ("run_id", "VARCHAR"), ("trial", "INTEGER"), ("step", "INTEGER"), ("robot", "SMALLINT")]
    assert query.run_query(str(store), "SELECT 1 AS x WHERE false", fmt="json") == "[]\n"


@pytest.mark.parametrize("sql", [
    "CREATE TABLE x AS SELECT 1",
    "DROP VIEW trials",
    "INSERT INTO trials SELECT * FROM trials",
    "COPY (SELECT * FROM runs) TO 'out.csv'",
    "ATTACH 'other.db'",
    "SET enable_external_access = true",
    "PRAGMA version",
    "INSTALL httpfs",
    "SELECT 1; DROP VIEW runs",
])
def test_refuses_anything_but_one_query(store, sql):
    with pytest.raises(query.QueryError):
        query.run_query(str(store), sql)
    assert query.run_query(str(store), "SELECT count(*) AS n FROM runs", fmt="csv") == "n\n12\n"


def test_sandbox_keeps_reads_inside_the_store(store, tmp_path):
    outside = tmp_path / "secret.csv"
    outside.write_text("a\n1\n")
    with pytest.raises(query.QueryError, match="disabled|Permission"):
        query.run_query(str(store), f"SELECT * FROM read_csv('{outside}')")
    with pytest.raises(query.QueryError, match="unknown format"):
        query.run_query(str(store), "SELECT 1", fmt="xml")
    with pytest.raises(query.QueryError, match="no study folder"):
        query.connect(str(tmp_path / "missing"))
