"""Integrity: does the study folder still hold what its records say it committed?

docs/architecture.md, "Store". Every committed segment's record
(`checkpoints/<batch>/segment-<k>.json`) and every finished reduction's record
(`checkpoints/reduced/<stage>`) names each file it wrote with its size, rows and sha256, and is
sealed with a hash of itself (`pipeline.store.folder.sealed`).
`inspect` compares the folder with them:

- a *problem* is damage to something recorded: a record that cannot be read, a recorded file
  missing, of another size, or (with `hashes`) of other content. Its segment or reduction counts as
  not done, and `pipeline run` rebuilds it (a segment's bits come back identical: every draw is
  keyed by run and trial, docs/architecture.md "Randomness and determinism").
- a *stray* is a file no record names: a temporary left by a crash, a file an interrupted commit
  left (a driver killed between writing a commit's files and its record: the commit's intent,
  `Store.declare_writes`, names them), an orphaned shard or replay (a copy from elsewhere, or a
  crash that left no intent), a batch state that no longer matches its record. `pipeline run`
  removes strays.

Readers (`pipeline query`, `tables`) refuse a folder with either (`check_readable`), naming the
files and the command that repairs them. While a driver holds the folder, files in the making are
expected, so only the recorded files are checked.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.store import arrow_schemas
from pipeline.store.folder import (
    LOCK_FILE,
    MANIFEST_FILE,
    RUN_LOG,
    STUDY_FILE,
    TEMPORARY_SUFFIX,
    CorruptRecord,
    Store,
    StoreError,
    unseal,
)

DATA_DIRS = (*arrow_schemas.SHARD_TABLES, "mcap", "tables")
"""Top-level folders holding recorded data files."""

DERIVED_DIRS = ("report",)
"""Top-level folders of files derived from the tables and rewritten whole on demand (`pipeline
report`): no record names them, and they are neither strays nor damage."""

HASH_CHUNK = 1 << 22
"""Bytes read per hashlib update (hashlib releases the GIL for large updates)."""

LISTED = 12
"""Problems a message lists before it says how many more there are."""


@dataclass(frozen=True)
class Finding:
    """One damaged or unrecorded file. path: relative to the store; owner: what recorded it
    (`segment 3 of <batch>`, `reduction study`) or `no record`."""

    path: str
    problem: str
    owner: str

    def to_json(self) -> dict[str, str]:
        return {"path": self.path, "problem": self.problem, "owner": self.owner}


@dataclass
class SegmentHealth:
    """One planned segment: `done` when its record is intact and every file it names is as
    recorded; `state_ok` when its batch state is present and as recorded (to run the next)."""

    done: bool = False
    state_ok: bool = False
    record: dict[str, Any] | None = None


@dataclass
class Inspection:
    """What `inspect` found. segments: per batch id, one entry per planned segment."""

    hashed: bool
    segments: dict[str, list[SegmentHealth]] = field(default_factory=dict)
    broken_reductions: set[str] = field(default_factory=set)
    problems: list[Finding] = field(default_factory=list)
    strays: list[Finding] = field(default_factory=list)
    files_checked: int = 0
    bytes_checked: int = 0

    @property
    def clean(self) -> bool:
        return not self.problems and not self.strays

    def damaged_segments(self) -> list[tuple[str, int]]:
        """(batch id, segment) of every segment with a record that is not intact."""
        owners = {f.owner for f in self.problems}
        return [(b, k) for b, health in self.segments.items() for k in range(len(health))
                if segment_owner(b, k) in owners]

    def recorded_files(self, table: str) -> list[dict[str, Any]]:
        """Records (path relative to the store, size, rows, sha256) of the shards of `table`
        that done segments committed, sorted by path."""
        prefix = f"{table}/"
        return sorted((f for health in self.segments.values() for h in health
                       if h.done and h.record
                       for f in h.record["files"] if f["path"].startswith(prefix)),
                      key=lambda f: f["path"])

    def to_json(self) -> dict[str, Any]:
        return {
            "verified_hashes": self.hashed,
            "files_checked": self.files_checked,
            "damaged": [f.to_json() for f in self.problems],
            "stray": [f.to_json() for f in self.strays],
        }


def segment_owner(batch_id: str, segment: int) -> str:
    return f"segment {segment} of {batch_id}"


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(HASH_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


Hashes = bool | tuple[str, ...]
"""Which recorded files `inspect` hashes: all (True), none (False), or those whose path starts
with one of these prefixes (what a reader is about to read)."""


def _hashed(hashes: Hashes, path: str) -> bool:
    return hashes if isinstance(hashes, bool) else path.startswith(hashes)


def _file_problem(root: Path, entry: dict[str, Any], hashes: Hashes) -> str | None:
    """What is wrong with one recorded file, or None."""
    try:
        size = (root / entry["path"]).stat().st_size
    except FileNotFoundError:
        return "missing"
    if size != entry["size"]:
        return f"size {size:,} bytes, recorded {entry['size']:,}"
    if _hashed(hashes, entry["path"]) and sha256_file(root / entry["path"]) != entry["sha256"]:
        return "content differs from its record (sha256)"
    return None


def _well_formed(record: dict[str, Any]) -> bool:
    files = record.get("files")
    return isinstance(files, list) and all(
        isinstance(f, dict) and {"path", "size", "sha256"} <= f.keys() for f in files)


def inspect(store: Store, batches: Iterable[tuple[str, int]] | None = None,
            hashes: Hashes = False, strays: bool = True) -> Inspection:
    """Check every planned segment (`batches`: (batch id, segments); default: the batches the
    folder holds records of) and every reduction record against the folder; with `strays`, also
    list the files no record names."""
    root = store.root
    if batches is None:
        batches = recorded_batches(store)
    found = Inspection(hashed=hashes is True)
    expected = {STUDY_FILE, MANIFEST_FILE, LOCK_FILE, RUN_LOG}

    def check(entries: list[dict[str, Any]], owner: str) -> bool:
        intact = True
        for entry in entries:
            expected.add(entry["path"])
            problem = _file_problem(root, entry, hashes)
            found.files_checked += 1
            found.bytes_checked += entry["size"]
            if problem:
                found.problems.append(Finding(entry["path"], problem, owner))
                intact = False
        return intact

    for batch_id, count in batches:
        health = found.segments.setdefault(batch_id, [])
        for k in range(count):
            h = SegmentHealth()
            health.append(h)
            owner = segment_owner(batch_id, k)
            rel = str(store.checkpoint_path(batch_id, k, "json").relative_to(root))
            try:
                record = store.segment_record(batch_id, k)
            except CorruptRecord as e:
                expected.add(rel)
                found.problems.append(Finding(rel, f"checkpoint record damaged: {e}", owner))
                continue
            if record is None:
                continue
            expected.add(rel)
            if not _well_formed(record) or not isinstance(record.get("state"), dict):
                found.problems.append(Finding(rel, "checkpoint record names no files", owner))
                continue
            h.record = record
            h.done = check(record["files"], owner)
            state_rel = str(store.checkpoint_path(batch_id, k).relative_to(root))
            state = {"path": state_rel, **record["state"]}
            if (root / state_rel).exists():
                problem = _file_problem(root, state, hashes)
                if problem:
                    found.strays.append(Finding(state_rel, f"batch state damaged: {problem}",
                                                owner))
                else:
                    h.state_ok = True
                    expected.add(state_rel)

    reduced = store.checkpoints / "reduced"
    for path in sorted(reduced.iterdir()) if reduced.is_dir() else []:
        if path.name.startswith("."):
            continue
        rel = str(path.relative_to(root))
        expected.add(rel)
        owner = f"reduction {path.name}"
        try:
            record = unseal(path.read_bytes())
            if not _well_formed(record):
                raise CorruptRecord("names no files")
        except CorruptRecord as e:
            found.problems.append(Finding(rel, f"reduction record damaged: {e}", owner))
            found.broken_reductions.add(path.name)
            continue
        if not check(record["files"], owner):
            found.broken_reductions.add(path.name)

    if strays:
        found.strays += _unrecorded(root, expected, _interrupted(store))
    return found


INTERRUPTED = "left by an interrupted commit; the next run removes it"
"""The problem of a file that a commit's intent names and no record does."""


def _interrupted(store: Store) -> dict[str, str]:
    """Path relative to the store -> owner, of every file a left intent names and of the
    intents themselves (`Store.declare_writes`)."""
    out = {}
    for rel, record in store.intents():
        owner = record.get("owner", "no record") if record else "no record"
        out[rel] = owner
        for path in record.get("files", []) if record else []:
            out.setdefault(path, owner)
    return out


def _unrecorded(root: Path, expected: set[str], interrupted: dict[str, str]) -> list[Finding]:
    """Files under the folder that no record names; `interrupted`: those an interrupted
    commit's intent names (path -> owner)."""
    out = []
    for directory, subdirs, names in os.walk(root):
        if directory == str(root):
            subdirs[:] = [d for d in subdirs if d not in DERIVED_DIRS]
        for name in names:
            rel = os.path.relpath(os.path.join(directory, name), root)
            if rel in expected:
                continue
            owner = "no record"
            if name.startswith(".") and name.endswith(TEMPORARY_SUFFIX):
                problem = "temporary left by an interrupted write"
            elif rel in interrupted:
                problem, owner = INTERRUPTED, interrupted[rel]
            else:
                problem = "orphaned: no checkpoint or reduction records it"
            out.append(Finding(rel, problem, owner))
    return sorted(out, key=lambda f: f.path)


def planned_batches(store: Store) -> list[tuple[str, int]]:
    """(batch id, segments) of the plan in the folder's manifest."""
    return [(b["id"], len(b["segments"])) for b in store.read_manifest()["plan"]["batches"]]


def recorded_batches(store: Store) -> list[tuple[str, int]]:
    """(batch id, 1 + the highest segment with a record) of every batch folder of checkpoints/."""
    out = []
    for folder in sorted(store.checkpoints.iterdir()) if store.checkpoints.is_dir() else []:
        numbers = [int(p.stem.split("-")[1]) for p in folder.glob("segment-*.json")
                   if p.stem.split("-")[1].isdigit()]
        if folder.name != "reduced" and numbers:
            out.append((folder.name, max(numbers) + 1))
    return out


def repair_command(store: Store) -> str:
    """The command that rebuilds this folder's damage: its own resolved study, run again."""
    return f"pipeline run {store.root / STUDY_FILE} --out {store.root.parent}"


def describe(found: Inspection, limit: int = LISTED) -> list[str]:
    """One line per finding (the first `limit`), then how many more."""
    findings = found.problems + found.strays
    lines = [f"  {f.path}: {f.problem} ({f.owner})" for f in findings[:limit]]
    if len(findings) > limit:
        lines.append(f"  ... and {len(findings) - limit} more (pipeline status --json lists all)")
    return lines


class StoreDamaged(StoreError):
    """A reader met a damaged folder (exit 2); the message names the files and the repair."""


def check_readable(store: Store, hashes: Hashes = False) -> Inspection:
    """Inspect the folder before reading it (sizes of everything; `hashes`: the files about to
    be read); StoreDamaged when anything is wrong. While another driver holds the folder only
    recorded files are checked (its files in the making are not strays)."""
    running = store.locked_by_other()
    found = inspect(store, planned_batches(store), hashes=hashes, strays=not running)
    if not found.clean:
        raise StoreDamaged(damage_message(store, found))
    return found


def damage_message(store: Store, found: Inspection) -> str:
    n = len(found.problems) + len(found.strays)
    return "\n".join([
        f"{store.root}: the study folder is damaged ({n} file{'s' if n != 1 else ''}):",
        *describe(found),
        f"Fix: `{repair_command(store)}` rebuilds exactly the damaged segments (same bits) and "
        "removes the stray files; `pipeline status --verify` checks every file's hash.",
    ])


def prepare_repair(store: Store, found: Inspection,
                   experiments: dict[str, list[str]]) -> list[str]:
    """Make the folder ready for the driver to rebuild what `found` names: delete the strays,
    forget the reductions whose records or outputs are damaged or whose experiments have
    segments left to run (`experiments`: batch ids per experiment). Returns what it did, as
    lines for the user. Only a driver holding the lock may call this."""
    lines = []
    if found.problems:
        segments = found.damaged_segments()
        lines.append(f"Found {len(found.problems)} damaged file(s) in {len(segments)} segment(s) "
                     f"and {len(found.broken_reductions)} reduction(s):")
        lines += [f"  {f.path}: {f.problem} ({f.owner})" for f in found.problems[:LISTED]]
        if len(found.problems) > LISTED:
            lines.append(f"  ... and {len(found.problems) - LISTED} more")
        if segments:
            named = ", ".join(segment_owner(b, k) for b, k in segments[:LISTED])
            lines.append(f"Rebuilding: {named}" + (" ..." if len(segments) > LISTED else ""))
    if found.strays:
        for f in found.strays:
            (store.root / f.path).unlink(missing_ok=True)
        lines.append(f"Removed {len(found.strays)} stray file(s) no record names:")
        lines += [f"  {f.path}: {f.problem}" for f in found.strays[:LISTED]]
        if len(found.strays) > LISTED:
            lines.append(f"  ... and {len(found.strays) - LISTED} more")
    stale = set(found.broken_reductions)
    for name, batch_ids in experiments.items():
        if any(not h.done for b in batch_ids for h in found.segments.get(b, [])):
            stale.add(f"experiment-{name}")
    if stale:
        stale.add("study")
    for stage in sorted(stale):
        if store.is_reduced(stage):
            store.unmark_reduced(stage)
            if stage not in found.broken_reductions and found.problems:
                lines.append(f"Reducing again: {stage}")
    return lines
