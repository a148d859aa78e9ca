"""ShardSink: rows, schemas, hive layout, commit atomicity, abort and overwrite on re-run."""

from __future__ import annotations

import json
import os

import numpy as np
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
import record_factory as f
from mcap.reader import make_reader

from pipeline.contract import EVENT_KINDS, RunSpec
from pipeline.simulate import engine
from pipeline.store import arrow_schemas
from pipeline.store.protobuf_messages import dict_decoder
from pipeline.store.sinks import ShardSink


def _files(root) -> list[str]:
    """Every file under root, relative, sorted."""
    return sorted(os.path.relpath(os.path.join(d, n), root)
                  for d, _, names in os.walk(root) for n in names)


def _write_segment(root, segment: int = 0, traced: bool = True, steps: int = 3000) -> ShardSink:
    """Two learning runs of N=4, trials 0-1 (trial 0 traced) ending in this segment."""
    sink = ShardSink(str(root), "b0007", segment, "foraging")
    runs = [f.spec("local", True, 4, world=w, trials=2) for w in (0, 1)]
    for k in range(2):
        for run in runs:
            sink.trial(f.trial(run, k, 10 + k + run.world, traced=traced and k == 0,
                               policy_changes=7, steps=steps))
    rng = np.random.default_rng(3)
    for run in runs:
        sink.run_end(f.run_end(run, policy=rng.integers(0, 6, (4, 512)),
                               visits=rng.integers(0, 9, (4, 512))))
    return sink


def test_commit_writes_every_table_in_hive_layout(tmp_path):
    sink = _write_segment(tmp_path)
    summary = sink.commit()
    assert summary["rows"] == {"runs": 2, "trials": 4, "events": 200, "steps": 2 * 3000 * 4,
                               "policies": 2 * 4 * 512}
    parquet = [p for p in _files(tmp_path) if p.endswith(".parquet")]
    assert parquet == sorted(f"{t}/task=foraging/b0007-s00000.parquet"
                             for t in arrow_schemas.SHARD_TABLES)
    mcaps = [p for p in _files(tmp_path) if p.endswith(".mcap")]
    assert mcaps == [f"mcap/foraging.learning.local.n4.w{w}/trial-0.mcap" for w in (0, 1)]
    assert sorted(summary["files"]) == sorted(parquet + mcaps)
    assert summary["bytes"] == sum(os.path.getsize(tmp_path / p) for p in parquet + mcaps)
    assert not [p for p in _files(tmp_path) if os.path.basename(p).startswith(".")]
    for table, schema in arrow_schemas.SHARD_TABLES.items():
        path = tmp_path / table / "task=foraging" / "b0007-s00000.parquet"
        meta = pq.ParquetFile(path).metadata
        assert pq.read_schema(path).equals(schema, check_metadata=False)
        assert meta.row_group(0).column(0).compression == "ZSTD"


def test_rows_hold_the_records(tmp_path):
    _write_segment(tmp_path).commit()
    trials = ds.dataset(tmp_path / "trials", partitioning="hive").to_table().to_pylist()
    assert sorted((r["run_id"], r["trial"], r["performance"]) for r in trials) == [
        ("foraging.learning.local.n4.w0", 0, 10.0), ("foraging.learning.local.n4.w0", 1, 11.0),
        ("foraging.learning.local.n4.w1", 0, 11.0), ("foraging.learning.local.n4.w1", 1, 12.0)]
    first = trials[0]
    assert first["policy_changes"] == 7 and first["policy_changes_mean"] == 1.75
    assert first["steps"] == 3000 and first["deliveries"] == 10 and first["learning"]

    events = pq.read_table(tmp_path / "events/task=foraging/b0007-s00000.parquet")
    assert set(events.column("kind").to_pylist()) <= set(EVENT_KINDS)
    expected = f.trial(f.spec("local", True, 4, 0, 2), 0, 10, policy_changes=7).events
    got = events.filter(events["trial"].to_numpy() == 0).slice(0, 50)
    assert got.column("step").to_pylist() == expected["step"].tolist()
    assert got.column("kind").to_pylist() == [EVENT_KINDS[k] for k in expected["kind"]]

    steps = ds.dataset(tmp_path / "steps", partitioning="hive").to_table()
    assert set(steps.column("task").to_pylist()) == {"foraging"}
    w0 = steps.filter(ds.field("run_id") == "foraging.learning.local.n4.w0")
    assert w0.num_rows == 12000
    tr = f.trial(f.spec("local", True, 4, 0, 2), 0, 10, traced=True, policy_changes=7).trace
    row = w0.slice(4 * 1234 + 2, 1).to_pylist()[0]
    assert (row["step"], row["robot"]) == (1234, 2)
    assert row["x"] == pytest.approx(tr.robot_xy[1234, 2, 0], abs=1e-5)
    assert row["behaviour"] == tr.behaviour[1234, 2]

    runs = pq.read_table(tmp_path / "runs/task=foraging/b0007-s00000.parquet").to_pylist()
    assert runs[0]["roles"] is None and runs[0]["behaviour_names"] == f.BEHAVIOURS
    assert json.loads(runs[0]["params_json"]) == {"trial_steps": 3000}
    assert json.loads(runs[0]["scene_json"])["obstacles"][4] == [4.5, 8.0, 5.5, 9.0]

    policies = pq.read_table(tmp_path / "policies/task=foraging/b0007-s00000.parquet")
    rng = np.random.default_rng(3)
    policy, visits = rng.integers(0, 6, (4, 512)), rng.integers(0, 9, (4, 512))
    p0 = policies.slice(0, 4 * 512)
    assert np.array_equal(p0.column("action").to_numpy().reshape(4, 512), policy)
    assert np.array_equal(p0.column("visits").to_numpy().reshape(4, 512), visits)


def test_nothing_visible_before_commit_and_abort_leaves_nothing(tmp_path):
    sink = _write_segment(tmp_path, steps=300)
    sink._flush("steps")
    visible = [p for p in _files(tmp_path) if not os.path.basename(p).startswith(".")]
    assert visible == []
    assert ds.dataset(tmp_path / "steps", partitioning="hive").files == []
    sink.abort()
    assert _files(tmp_path) == []
    with pytest.raises(RuntimeError):
        sink.commit()


def test_context_manager_aborts_on_error(tmp_path):
    with pytest.raises(ZeroDivisionError), ShardSink(str(tmp_path), "b1", 3, "foraging") as sink:
        sink.trial(f.trial(f.spec(), 0, 5.0, traced=True))
        raise ZeroDivisionError
    assert _files(tmp_path) == []


def test_rerunning_a_segment_overwrites(tmp_path):
    first = _write_segment(tmp_path, steps=300).commit()
    before = {p: (tmp_path / p).read_bytes() for p in _files(tmp_path)}
    crashed = _write_segment(tmp_path, steps=300)
    crashed._flush("trials")
    second = _write_segment(tmp_path, steps=300).commit()
    assert second == first
    assert {p: (tmp_path / p).read_bytes() for p in _files(tmp_path)} == before
    assert ds.dataset(tmp_path / "trials", partitioning="hive").count_rows() == 4
    untraced = _write_segment(tmp_path, traced=False, steps=300).commit()
    assert untraced["rows"]["steps"] == 0
    assert not (tmp_path / "steps/task=foraging/b0007-s00000.parquet").exists()


def test_segments_without_run_end_and_mixed_hand_coded(tmp_path):
    hand = f.spec("territorial", False, 3, trials=4)
    sink = ShardSink(str(tmp_path), "h", 0, "foraging")
    sink.trial(f.trial(hand, 0, 4.0))
    assert sink.commit()["rows"] == {"runs": 0, "trials": 1, "events": 50, "steps": 0,
                                     "policies": 0}
    sink = ShardSink(str(tmp_path), "h", 1, "foraging")
    sink.trial(f.trial(hand, 3, 6.0))
    sink.run_end(f.run_end(hand, roles=[0, 1, 1]))
    sink.commit()
    trials = ds.dataset(tmp_path / "trials", partitioning="hive").to_table()
    assert sorted(trials.column("trial").to_pylist()) == [0, 3]
    assert trials.column("policy_changes").null_count == 2
    runs = ds.dataset(tmp_path / "runs", partitioning="hive").to_table().to_pylist()
    assert runs[0]["roles"] == [0, 1, 1]
    policies = ds.dataset(tmp_path / "policies", partitioning="hive").to_table()
    assert policies.num_rows == 3 * 512 and policies.column("action").null_count == 3 * 512


def test_refuses_unknown_metrics_and_foreign_tasks(tmp_path):
    sink = ShardSink(str(tmp_path), "x", 0, "foraging")
    record = f.trial(f.spec(), 0, 1.0)
    record.metrics["made_up"] = 1.0
    with pytest.raises(arrow_schemas.UnknownMetricError, match="made_up"):
        sink.trial(record)
    with pytest.raises(ValueError, match="soccer"):
        sink.trial(f.trial(f.spec(task="soccer"), 0, 1.0))
    sink.abort()
    assert _files(tmp_path) == []


def test_a_real_engine_batch_streams_into_the_store(tmp_path):
    """pipeline.simulate.engine.run_batch -> ShardSink: two segments, one trial, trial 1 traced."""
    runs = tuple(RunSpec("foraging", "learning", "local", True, 2, w, 2, (("trial_steps", 60),))
                 for w in (0, 1))
    batch = engine.Batch(runs, study_seed=7)
    first = ShardSink(str(tmp_path), "b-local-n2", 0, "foraging")
    state = engine.run_batch(batch, first, start=0, stop=1, trace=lambda k: k == 1)
    assert first.commit()["rows"]["runs"] == 0
    second = ShardSink(str(tmp_path), "b-local-n2", 1, "foraging")
    engine.run_batch(batch, second, start=1, stop=2, state=state, trace=lambda k: k == 1)
    summary = second.commit()
    assert summary["rows"]["steps"] == 2 * 60 * 2 and summary["rows"]["runs"] == 2
    assert summary["rows"]["policies"] == 2 * 2 * 512

    trials = ds.dataset(tmp_path / "trials", partitioning="hive").to_table()
    keys = zip(trials["run_id"].to_pylist(), trials["trial"].to_pylist(), strict=True)
    assert sorted(keys) == [(r.run_id, k) for r in runs for k in (0, 1)]
    assert trials["steps"].to_pylist() == [60] * 4
    assert trials["policy_changes"].null_count == 0
    events = ds.dataset(tmp_path / "events", partitioning="hive").to_table()
    assert set(events["kind"].to_pylist()) <= set(EVENT_KINDS)
    assert pc.max(events["step"]).as_py() < 60
    with open(tmp_path / f"mcap/{runs[0].run_id}/trial-1.mcap", "rb") as stream:
        counts = make_reader(stream).get_summary().statistics.channel_message_counts
    assert sorted(counts.values())[-2:] == [60, 60]
    with open(tmp_path / f"mcap/{runs[0].run_id}/trial-1.mcap", "rb") as stream:
        first = {c.topic: dict_decoder(s, c.message_encoding)(m.data)
                 for s, c, m in make_reader(stream).iter_messages(topics=["/layout", "/scene"])
                 if m.log_time == 200_000_000}
    ids = {topic: " ".join(e["id"] for e in scene["entities"]) for topic, scene in first.items()}
    assert "obstacles" in ids["/layout"] and "zones" in ids["/layout"]  # the world's layout
    assert "objects/red" in ids["/scene"]
