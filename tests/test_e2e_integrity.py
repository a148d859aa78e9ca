"""Store integrity end to end (docs/architecture.md, "Store"; `pipeline.store.integrity`): each
kind of damage to a finished study folder is named by `pipeline status`, refused by `pipeline
query` and `pipeline tables` (exit 2, no traceback), and rebuilt by `pipeline run` to exactly the
bits of an undamaged run; a disk that fills up fails a run cleanly and the same command finishes it
once there is space."""

from __future__ import annotations

import json
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import run_pipeline, study_content

from pipeline.store import integrity
from pipeline.store.folder import Store
from pipeline.study import spec as studies

pytestmark = pytest.mark.slow

SMOKE_TRIALS = studies.load("smoke").total_trials()

ALL_SHARDS = ("SELECT (SELECT count(*) FROM runs) + (SELECT count(*) FROM trials) + "
              "(SELECT count(*) FROM events) + (SELECT count(*) FROM steps) + "
              "(SELECT count(*) FROM policies) AS n")
"""A query reading every shard table (readers hash what they read)."""


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The smoke study, run once, undamaged."""
    out = tmp_path_factory.mktemp("finished")
    result = run_pipeline("run", "smoke", "--out", str(out), "--workers", "2")
    assert result.returncode == 0, result.stdout
    return out / "smoke"


@pytest.fixture(scope="module")
def undamaged(finished: Path) -> dict[str, Any]:
    return study_content(finished)


def _shards(folder: Path, table: str) -> list[Path]:
    return sorted((folder / table / "task=foraging").glob("*.parquet"))


def _learning_checkpoints(folder: Path) -> Path:
    return next(folder.glob("checkpoints/foraging.learning.*"))


def delete_a_trials_shard(folder: Path) -> str:
    path = _shards(folder, "trials")[0]
    path.unlink()
    return path.name


def truncate_a_trials_shard(folder: Path) -> str:
    path = _shards(folder, "trials")[1]
    with open(path, "r+b") as f:
        f.truncate(100)
    return path.name


def flip_a_byte_of_an_events_shard(folder: Path) -> str:
    path = _shards(folder, "events")[2]
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    return path.name


def delete_the_last_checkpoint_of_a_learning_batch(folder: Path) -> str:
    """Its shards become orphans and its state a stray; the segment runs again from the state
    the segment before it stored."""
    path = sorted(_learning_checkpoints(folder).glob("segment-*.json"))[-1]
    path.unlink()
    return path.stem


def flip_a_byte_of_a_checkpoint_record(folder: Path) -> str:
    path = sorted(_learning_checkpoints(folder).glob("segment-*.json"))[0]
    path.write_text(path.read_text().replace('"seconds": ', '"seconds": 1'))
    return path.name


def leave_a_stray_temporary(folder: Path) -> str:
    path = folder / "trials" / "task=foraging" / ".half-written-s00000.parquet.tmp"
    path.write_bytes(b"PAR1 partial")
    return path.name


def leave_an_orphaned_shard(folder: Path) -> str:
    """A copy of a real shard under a name no checkpoint records: its rows would be counted
    twice by anything that globbed the folder."""
    source = _shards(folder, "trials")[0]
    orphan = source.with_name("foraging.hand-coded.copy-s00000.parquet")
    shutil.copy(source, orphan)
    return orphan.name


def delete_a_final_table(folder: Path) -> str:
    (folder / "tables" / "performance.parquet").unlink()
    return "performance.parquet"


DAMAGE: list[Callable[[Path], str]] = [
    delete_a_trials_shard,
    truncate_a_trials_shard,
    flip_a_byte_of_an_events_shard,
    delete_the_last_checkpoint_of_a_learning_batch,
    flip_a_byte_of_a_checkpoint_record,
    leave_a_stray_temporary,
    leave_an_orphaned_shard,
    delete_a_final_table,
]


@pytest.mark.parametrize("damage", DAMAGE, ids=lambda d: d.__name__)
def test_damage_is_named_refused_and_rebuilt_to_the_same_bits(
    damage: Callable[[Path], str], finished: Path, undamaged: dict[str, Any], tmp_path: Path
) -> None:
    folder = tmp_path / "smoke"
    shutil.copytree(finished, folder)
    name = damage(folder)

    status = run_pipeline("status", str(folder), "--verify", "--json")
    assert status.returncode == 1, status.stdout
    report = json.loads(status.stdout)
    assert report["state"] == "damaged"
    named = report["integrity"]["damaged"] + report["integrity"]["stray"]
    assert any(name in f["path"] for f in named), named
    assert report["repair"] == integrity.repair_command(Store(folder))

    readers = [("query", str(folder), ALL_SHARDS)]
    if damage is not flip_a_byte_of_an_events_shard:  # tables read no events: they are right
        readers.append(("tables", str(folder)))
    for reader in readers:
        refused = run_pipeline(*reader)
        assert refused.returncode == 2, refused.stdout
        assert "Traceback" not in refused.stdout
        assert name in refused.stdout and "pipeline run" in refused.stdout

    repaired = run_pipeline("run", str(folder / "study.toml"), "--out", str(tmp_path))
    assert repaired.returncode == 0, repaired.stdout
    assert name in repaired.stdout  # says what it found
    assert study_content(folder) == undamaged
    healthy = run_pipeline("status", str(folder), "--verify", "--json")
    assert healthy.returncode == 0, healthy.stdout
    assert json.loads(healthy.stdout)["state"] == "complete"
    answer = run_pipeline("query", str(folder), "SELECT count(*) AS n, count(DISTINCT run_id "
                          "|| '/' || trial) AS u FROM trials", "--format", "csv")
    assert answer.stdout.split() == ["n,u", f"{SMOKE_TRIALS},{SMOKE_TRIALS}"]


def test_a_damaged_manifest_is_reported_without_a_traceback(finished: Path,
                                                              tmp_path: Path) -> None:
    folder = tmp_path / "smoke"
    shutil.copytree(finished, folder)
    (folder / "manifest.json").write_text('{"plan": ')
    for command in (("status", str(folder)), ("query", str(folder), "SELECT 1"),
                    ("tables", str(folder)), ("run", "smoke", "--out", str(tmp_path))):
        result = run_pipeline(*command)
        assert result.returncode == 2, result.stdout
        assert "manifest.json" in result.stdout and "Traceback" not in result.stdout


@pytest.fixture
def tiny_disk(tmp_path: Path) -> Path:
    """A 1 MiB tmpfs mounted for the test (CI runs as root): the smoke study needs about 3."""
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_a_full_disk_fails_cleanly_and_the_same_command_then_finishes(
    tiny_disk: Path, undamaged: dict[str, Any]
) -> None:
    command = ("run", "smoke", "--out", str(tiny_disk), "--workers", "2")
    full = run_pipeline(*command)
    assert full.returncode == 1, full.stdout
    assert "No space left on device" in full.stdout and "Traceback" not in full.stdout
    assert "resume with" in full.stdout
    folder = tiny_disk / "smoke"
    store = Store(folder)
    found = integrity.inspect(store, integrity.planned_batches(store), hashes=True)
    assert found.clean, integrity.describe(found)  # nothing half-committed, no temporaries
    assert any(h.done for health in found.segments.values() for h in health)
    assert not all(h.done for health in found.segments.values() for h in health)

    subprocess.run(["mount", "-o", "remount,size=64m", str(tiny_disk)], check=True)
    resumed = run_pipeline(*command)
    assert resumed.returncode == 0, resumed.stdout
    assert "already done" in resumed.stdout
    assert study_content(folder) == undamaged
