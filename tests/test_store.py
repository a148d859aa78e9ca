"""Store: lock, study identity, --fresh, checkpoints, manifest (docs/architecture.md, "Store")."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.store.folder import STUDY_FILE, CorruptRecord, Store, StoreError
from pipeline.study import spec as studies
from pipeline.study.plan import make_plan

HOLD_LOCK = """
import sys, time
from pipeline.study import spec as study
from pipeline.store.folder import Store
Store(sys.argv[1]).open_for_run(study.load("smoke"), fresh=False)
print("locked", flush=True)
time.sleep(600)
"""


def _opened(root: Path, study: studies.Study | None = None, fresh: bool = False) -> Store:
    store = Store(root)
    store.open_for_run(study or studies.load("smoke"), fresh=fresh)
    return store


def test_second_driver_is_refused_while_the_first_holds_the_lock(tmp_path: Path) -> None:
    first = _opened(tmp_path / "smoke")
    with pytest.raises(StoreError) as info:
        _opened(tmp_path / "smoke")
    assert info.value.exit_code == 1 and "in use by another driver" in str(info.value)
    assert f"pid {os.getpid()}" in str(info.value)
    assert first.locked_by_other()
    first.release()
    _opened(tmp_path / "smoke").release()


def test_cli_refuses_a_locked_folder_without_starting(tmp_path: Path) -> None:
    holder = _opened(tmp_path / "smoke")
    result = CliRunner().invoke(app, ["run", "smoke", "--out", str(tmp_path)])
    holder.release()
    assert result.exit_code == 1, result.output
    assert "in use by another driver" in result.output
    assert not (tmp_path / "smoke" / "manifest.json").exists()


def test_a_killed_driver_leaves_no_stale_lock(tmp_path: Path) -> None:
    root = tmp_path / "smoke"
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD_LOCK, str(root)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        with pytest.raises(StoreError):
            _opened(root)
        assert Store(root).locked_by_other()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not Store(root).locked_by_other()
    _opened(root).release()


def test_a_different_study_is_refused_unless_fresh(tmp_path: Path) -> None:
    root = tmp_path / "smoke"
    _opened(root).release()
    (root / "trials").mkdir()
    (root / "trials" / "old.parquet").write_bytes(b"x")
    other = studies.load("smoke", scale=2.0)
    with pytest.raises(StoreError) as info:
        _opened(root, other)
    assert info.value.exit_code == 2 and "holds a different study" in str(info.value)
    assert "--fresh" in str(info.value)
    assert (root / "trials" / "old.parquet").exists()
    _opened(root, other, fresh=True).release()
    assert not (root / "trials").exists()
    assert Store(root).stored_digest() == other.digest()


def test_cli_refuses_a_different_study_and_writes_nothing(tmp_path: Path) -> None:
    root = tmp_path / "smoke"
    _opened(root).release()
    before = sorted(p.name for p in root.iterdir())
    result = CliRunner().invoke(app, ["run", "smoke", "--out", str(tmp_path), "--trace", "all"])
    assert result.exit_code == 2, result.output
    assert "holds a different study" in result.output
    assert sorted(p.name for p in root.iterdir()) == before


def test_a_folder_of_other_files_is_refused(tmp_path: Path) -> None:
    root = tmp_path / "smoke"
    root.mkdir()
    (root / "notes.txt").write_text("mine")
    with pytest.raises(StoreError) as info:
        _opened(root)
    assert "not a study folder" in str(info.value)
    assert (root / "notes.txt").read_text() == "mine"
    assert not (root / ".lock").exists()


def test_study_file_holds_the_resolved_study_and_its_hash(tmp_path: Path) -> None:
    s = studies.load("smoke", scale=0.5)
    store = _opened(tmp_path / "smoke", s)
    store.release()
    text = (store.root / STUDY_FILE).read_text()
    assert text.startswith(f"# sha256: {s.digest()}\n")
    assert studies.load(str(store.root / STUDY_FILE)).digest() == s.digest()


def test_a_committed_segment_records_every_file_and_its_state(
    tmp_path: Path,
) -> None:
    store = Store(tmp_path)
    assert store.segment_record("b", 0) is None
    files = [("trials/task=foraging/b-s00000.parquet", b"rows", 3),
             ("mcap/r/trial-0.mcap", b"m", None)]
    store.commit_segment("b", 0, files, b"state0", {"segment": 0, "seconds": 1.0})
    record = store.commit_segment("b", 1, files[:1], b"state1", {"segment": 1, "seconds": 2.0})
    assert store.segment_record("b", 1) == record
    assert record["files"] == [{"path": "trials/task=foraging/b-s00000.parquet", "size": 4,
                                "rows": 3, "sha256": hashlib.sha256(b"rows").hexdigest()}]
    assert record["state"] == {"size": 6, "sha256": hashlib.sha256(b"state1").hexdigest()}
    assert (tmp_path / "mcap/r/trial-0.mcap").read_bytes() == b"m"
    assert store.state_bytes("b", 1) == b"state1"
    assert store.state_bytes("b", 0) == b"state0"
    assert store.checkpoint_path("b", 0, "json").exists()
    leftovers = [p for p in tmp_path.rglob(".*") if p.is_file()]
    assert not leftovers


def test_a_segment_that_cannot_be_written_leaves_nothing_half_committed(tmp_path: Path) -> None:
    store = Store(tmp_path)
    (tmp_path / "events").mkdir()
    (tmp_path / "events" / "blocked").mkdir()  # a folder where a file must go: the write fails
    files = [("trials/t.parquet", b"rows", 1), ("events/blocked", b"x", 1)]
    with pytest.raises(OSError):
        store.commit_segment("b", 0, files, b"state", {"segment": 0})
    assert not (tmp_path / "trials/t.parquet").exists()
    assert store.segment_record("b", 0) is None
    assert not store.checkpoint_path("b", 0).exists()
    assert not [p for p in tmp_path.rglob(".*") if p.is_file()]


def test_a_changed_byte_in_a_record_is_noticed(tmp_path: Path) -> None:
    store = Store(tmp_path)
    store.commit_segment("b", 0, [("trials/t.parquet", b"rows", 1)], b"s", {"segment": 0})
    path = store.checkpoint_path("b", 0, "json")
    path.write_text(path.read_text().replace('"size": 4', '"size": 5'))
    with pytest.raises(CorruptRecord, match="seal"):
        store.segment_record("b", 0)
    path.write_bytes(b"{not json")
    with pytest.raises(CorruptRecord, match="JSON"):
        store.segment_record("b", 0)


def test_manifest_keeps_the_first_plan_and_records_every_start(tmp_path: Path) -> None:
    s = studies.load("smoke")
    store = _opened(tmp_path / "smoke", s)
    first = make_plan(s, 2).to_json()
    store.record_start(s, first, "smoke", workers=2, address=None)
    store.record_start(s, make_plan(s, 1).to_json(), "smoke", workers=1, address=None)
    store.release()
    manifest = json.loads((store.root / "manifest.json").read_text())
    assert manifest["plan"] == first
    assert manifest["study_sha256"] == s.digest()
    assert [start["workers"] for start in manifest["starts"]] == [2, 1]
    assert manifest["code_version"]


def test_status_of_a_planned_study(tmp_path: Path) -> None:
    s = studies.load("smoke")
    store = _opened(tmp_path / "smoke", s)
    plan = make_plan(s, 2)
    store.record_start(s, plan.to_json(), "smoke", workers=2, address=None)
    b = plan.batches[0]
    store.commit_segment(b.batch_id, 0, [], b"", {"segment": 0, "seconds": 4.0})
    assert (
        json.loads(CliRunner().invoke(app, ["status", str(store.root), "--json"]).output)["state"]
        == "running"
    )
    store.release()
    result = CliRunner().invoke(app, ["status", str(store.root), "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["state"] == "stopped"
    assert report["trials"] == s.total_trials()
    assert report["trials_done"] == b.trials(0)
    assert report["time_left_s"] > 0
    text = CliRunner().invoke(app, ["status", str(store.root)]).output
    assert "hand-coded" in text and "time left" in text
