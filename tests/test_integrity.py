"""Integrity checks on a hand-made store, and which segments a repair runs
(`pipeline.store.integrity`, `pipeline.run.executor.segments_to_run`)."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import run_until_killed

from pipeline.run.executor import segments_to_run
from pipeline.store import integrity
from pipeline.store.folder import Store
from pipeline.store.integrity import SegmentHealth


def _health(done: str, state: str) -> list[SegmentHealth]:
    """'1' per done segment / stored state, '0' otherwise."""
    return [SegmentHealth(done=d == "1", state_ok=s == "1") for d, s in zip(done, state,
                                                                             strict=True)]


def test_a_repair_runs_exactly_the_damaged_segments_when_their_states_are_stored() -> None:
    assert segments_to_run(_health("1111", "1111")) == []
    assert segments_to_run(_health("1011", "1011")) == [1]
    assert segments_to_run(_health("0110", "0110")) == [0, 3]
    assert segments_to_run(_health("0000", "0000")) == [0, 1, 2, 3]


def test_a_lost_state_is_rebuilt_by_running_forward_from_the_nearest_stored_one() -> None:
    assert segments_to_run(_health("1110", "1001")) == [1, 2, 3]
    assert segments_to_run(_health("1101", "0001")) == [0, 1, 2]
    assert segments_to_run(_health("1100", "0000")) == [0, 1, 2, 3]


def _store(tmp_path: Path) -> Store:
    store = Store(tmp_path)
    for k in range(2):
        files = [(f"trials/task=t/b-s{k:05d}.parquet", b"trial rows %d" % k, 2),
                 (f"mcap/r/trial-{k}.mcap", b"replay", None)]
        store.commit_segment("b", k, files, b"state", {"segment": k})
    (tmp_path / "tables").mkdir()
    (tmp_path / "tables" / "performance.csv").write_text("a,b\n")
    store.mark_reduced("study", ["tables/performance.csv"])
    return store


def test_an_intact_store_is_clean(tmp_path: Path) -> None:
    found = integrity.inspect(_store(tmp_path), [("b", 2)], hashes=True)
    assert found.clean and found.files_checked == 5
    assert [h.done and h.state_ok for h in found.segments["b"]] == [True, True]
    assert [f["path"] for f in found.recorded_files("trials")] == [
        "trials/task=t/b-s00000.parquet", "trials/task=t/b-s00001.parquet"]


def test_each_damage_is_found_and_attributed(tmp_path: Path) -> None:
    store = _store(tmp_path)
    (tmp_path / "trials/task=t/b-s00000.parquet").write_bytes(b"trial rows X")  # same size
    (tmp_path / "mcap/r/trial-1.mcap").unlink()
    (tmp_path / "tables/performance.csv").write_text("a,b,c\n")
    (tmp_path / "trials/task=t/.b-s00002.parquet.tmp").write_bytes(b"half")
    (tmp_path / "trials/task=t/copy-s00000.parquet").write_bytes(b"orphan")

    fast = integrity.inspect(store, [("b", 2)], hashes=False)
    assert {(f.path, f.owner) for f in fast.problems} == {
        ("mcap/r/trial-1.mcap", "segment 1 of b"),
        ("tables/performance.csv", "reduction study")}
    assert [f.path for f in fast.strays] == ["trials/task=t/.b-s00002.parquet.tmp",
                                             "trials/task=t/copy-s00000.parquet"]
    assert fast.strays[0].problem.startswith("temporary")
    assert fast.strays[1].problem.startswith("orphaned")

    full = integrity.inspect(store, [("b", 2)], hashes=True)
    assert ("trials/task=t/b-s00000.parquet", "content differs from its record (sha256)") in {
        (f.path, f.problem) for f in full.problems}
    assert full.damaged_segments() == [("b", 0), ("b", 1)]
    assert full.broken_reductions == {"study"}
    scoped = integrity.inspect(store, [("b", 2)], hashes=("mcap/",))
    assert "trials/task=t/b-s00000.parquet" not in {f.path for f in scoped.problems}


def test_repair_preparation_removes_strays_and_forgets_stale_reductions(tmp_path: Path) -> None:
    store = _store(tmp_path)
    (tmp_path / "mcap/r/trial-1.mcap").unlink()
    (tmp_path / "trials/task=t/copy-s00000.parquet").write_bytes(b"orphan")
    found = integrity.inspect(store, [("b", 2)], hashes=True)
    lines = integrity.prepare_repair(store, found, {"e": ["b"]})
    assert not (tmp_path / "trials/task=t/copy-s00000.parquet").exists()
    assert not store.is_reduced("study")
    assert any("segment 1 of b" in line for line in lines)


def test_a_driver_killed_between_a_segments_files_and_its_record_leaves_no_orphan(
        tmp_path: Path) -> None:
    """The commit of segment 2 dies as its record is written: its files, batch state and intent
    are strays an interrupted commit left, attributed to segment 2 (not orphans of unknown
    origin); a file no intent names is still an orphan; the repair removes them all."""
    store = _store(tmp_path)
    (tmp_path / "trials/task=t/copy-s00000.parquet").write_bytes(b"orphan")
    run_until_killed(f"""
        import os
        from pipeline.store import folder
        real = folder.write_atomic
        def killed_at_the_record(path, data):
            if path.suffix == ".json":
                os._exit(137)
            real(path, data)
        folder.write_atomic = killed_at_the_record
        files = [("trials/task=t/b-s00002.parquet", b"trial rows 2", 2),
                 ("mcap/r/trial-2.mcap", b"replay", None)]
        folder.Store({str(tmp_path)!r}).commit_segment("b", 2, files, b"state", {{"segment": 2}})
    """)
    found = integrity.inspect(store, [("b", 3)], hashes=True)
    assert not found.problems
    assert [h.done for h in found.segments["b"]] == [True, True, False]
    left = {f.path: (f.problem, f.owner) for f in found.strays}
    assert left.pop("trials/task=t/copy-s00000.parquet")[0].startswith("orphaned")
    assert left == {path: (integrity.INTERRUPTED, "segment 2 of b") for path in [
        "checkpoints/b/segment-0002.pkl", "checkpoints/intents/segment.b.0002.intent",
        "mcap/r/trial-2.mcap", "trials/task=t/b-s00002.parquet"]}

    integrity.prepare_repair(store, found, {})
    assert integrity.inspect(store, [("b", 3)], hashes=True).clean
    store.commit_segment("b", 2, [("mcap/r/trial-2.mcap", b"replay", None)], b"state",
                         {"segment": 2})
    again = integrity.inspect(store, [("b", 3)], hashes=True)
    assert again.clean and [h.done for h in again.segments["b"]] == [True, True, True]
    assert store.intents() == []


def _failed_commit_of_segment_2(store: Store) -> str:
    """The error of committing segment 2 of batch b (one replay), which must fail."""
    with pytest.raises(OSError) as failed:
        store.commit_segment("b", 2, [("mcap/r/trial-2.mcap", b"replay", None)], b"state",
                             {"segment": 2})
    return str(failed.value)


def test_a_commit_that_finishes_or_fails_leaves_no_intent(tmp_path: Path) -> None:
    store = _store(tmp_path)
    assert store.intents() == []
    (tmp_path / "checkpoints" / "b" / "segment-0002.pkl").mkdir()  # the state's rename fails
    assert "segment 2 of b" in _failed_commit_of_segment_2(store)
    assert store.intents() == []
    assert not (tmp_path / "mcap/r/trial-2.mcap").exists()


def test_a_commit_whose_intent_cannot_be_written_writes_nothing_and_says_where(
        tmp_path: Path) -> None:
    store = _store(tmp_path)
    (tmp_path / "checkpoints" / "intents").rmdir()  # empty: the commits before cleared theirs
    (tmp_path / "checkpoints" / "intents").write_text("not a folder")
    error = _failed_commit_of_segment_2(store)
    assert "checkpoints/intents/segment.b.0002.intent (segment 2 of b)" in error
    assert not (tmp_path / "mcap/r/trial-2.mcap").exists()
    assert store.segment_record("b", 2) is None
