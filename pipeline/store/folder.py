"""Store: the folder that holds one study's results, and what makes it safe to resume.

docs/architecture.md, "The pipeline": Store. Layout of ``DIR/<study name>/``:

    study.toml        the resolved study, headed by its sha256 (its identity)
    manifest.json     code version, plan, one entry per driver start
    .lock             held (fcntl.flock) by the driver writing here; freed by the kernel on death
    checkpoints/<batch>/segment-<k>.pkl   batch state after segment k (to run segment k + 1)
    checkpoints/<batch>/segment-<k>.json  segment k's record: summary, and every file it
                      committed (path, size, rows, sha256) and its state's sha256; written last,
                      it marks the segment done
    checkpoints/reduced/experiment-<name>, checkpoints/reduced/study   a finished reduction's
                      record of the files it wrote
    checkpoints/intents/<key>.intent   the files a commit is writing, named before the first is
                      written and removed once its record is: a driver killed in between
                      (SIGKILL, power loss) leaves files that integrity can say an interrupted
                      commit left, rather than orphans of unknown origin
    runs/ trials/ events/ steps/ policies/ mcap/ tables/   the data the records name

Only the driver writes here (workers hand a segment's files back through Ray's object store), so
the lock and the renames stay on one local disk. Every file is written under a dot-prefixed
temporary name, fsynced and renamed into place; a write that fails (a full disk) removes its
temporary. `pipeline.store.integrity` checks the folder against the records.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import socket
import subprocess
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from pipeline.study.spec import Study

STUDY_FILE = "study.toml"
MANIFEST_FILE = "manifest.json"
LOCK_FILE = ".lock"
RUN_LOG = "run.log"
"""Ray's own output during each `pipeline run` (`executor.ray_output_to`), appended per start:
no record names it, and it is neither a stray nor damage."""
INTENTS_DIR = "intents"
INTENT_SUFFIX = ".intent"
HASH_PREFIX = "# sha256: "


class StoreError(Exception):
    """The folder cannot be used as asked; `exit_code` is what the CLI exits with."""

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


TEMPORARY_SUFFIX = ".tmp"
"""Temporaries are `.<name>.<pid>.tmp` (store) or `.<name>.tmp` (sinks, reductions)."""


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def write_atomic(path: Path, data: bytes) -> None:
    """Write `data` to a dot-prefixed temporary name beside `path`, fsync it, then rename it into
    place. On failure (e.g. ENOSPC) the temporary is removed and the error re-raised."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}{TEMPORARY_SUFFIX}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def segment_intent(batch_id: str, segment: int) -> str:
    """The intent key of a segment's commit (`Store.declare_writes`)."""
    return f"segment.{batch_id}.{segment:04d}"


def reduction_intent(stage: str) -> str:
    """The intent key of a reduction stage's files (`Store.declare_writes`)."""
    return f"reduction.{stage}"


def file_record(rel: str, data: bytes, rows: int | None) -> dict[str, Any]:
    """What a record says of one committed file: path relative to the store, size, rows (Parquet
    shards) and sha256 of its content."""
    return {"path": rel, "size": len(data), "rows": rows, "sha256": sha256_hex(data)}


def sealed(record: dict[str, Any]) -> bytes:
    """A record as JSON bytes carrying the sha256 of its own canonical body (`record_sha256`),
    so that a changed byte in a checkpoint is noticed too (`unseal`)."""
    body = {k: v for k, v in record.items() if k != "record_sha256"}
    canonical = json.dumps(body, sort_keys=True).encode()
    return json.dumps({**body, "record_sha256": sha256_hex(canonical)}, sort_keys=True,
                      indent=1).encode()


class CorruptRecord(ValueError):
    """A checkpoint or reduction record that cannot be read or whose seal does not match."""


def unseal(data: bytes) -> dict[str, Any]:
    """The record sealed in `data`; raises CorruptRecord when it is not intact."""
    try:
        record = json.loads(data)
    except (ValueError, UnicodeDecodeError) as e:
        raise CorruptRecord(f"not valid JSON ({e})") from None
    if not isinstance(record, dict) or "record_sha256" not in record:
        raise CorruptRecord("no record_sha256 seal (written by an older version?)")
    body = {k: v for k, v in record.items() if k != "record_sha256"}
    if sha256_hex(json.dumps(body, sort_keys=True).encode()) != record["record_sha256"]:
        raise CorruptRecord("its content does not match its record_sha256 seal")
    return body


def study_text(study: Study) -> str:
    """Text of study.toml: a header with the hash, then the canonical resolved study."""
    return (
        f"{HASH_PREFIX}{study.digest()}\n"
        "# The resolved study: defaults filled in, --scale and --trace applied.\n"
        f"{study.to_toml()}"
    )


def code_version() -> str:
    """The package version, plus the git commit (and `-dirty`) when run from a checkout."""
    version = metadata.version("balch-teams")
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "-C", str(here), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}+{commit.stdout.strip()}"


class Store:
    """One study folder. `Store(root)` only reads; `open_for_run` takes the lock to write."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).resolve()
        self._lock_fd: int | None = None

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    def exists(self) -> bool:
        return (self.root / MANIFEST_FILE).is_file()

    def stored_digest(self) -> str | None:
        """The hash in study.toml, or None when there is none."""
        path = self.root / STUDY_FILE
        if not path.is_file():
            return None
        first = path.read_bytes().decode(errors="replace").split("\n", 1)[0]
        return first[len(HASH_PREFIX) :] if first.startswith(HASH_PREFIX) else ""

    def _refusal(self, study: Study) -> str | None:
        """Why this folder may not receive `study` (without --fresh), or None."""
        if not self.root.exists():
            return None
        if not self.root.is_dir():
            return f"{self.root} exists and is not a folder. Fix: choose another --out."
        digest = self.stored_digest()
        if digest is None:
            others = [p.name for p in self.root.iterdir() if p.name != LOCK_FILE]
            if not others:
                return None
            return (
                f"{self.root} holds files but no {STUDY_FILE}, so it is not a study folder. "
                "Fix: choose another --out, or add --fresh to wipe it."
            )
        if digest != study.digest():
            return (
                f"{self.root} holds a different study (its {STUDY_FILE} differs from this "
                "one: another --scale or --trace, an edited study file, or changed task "
                f"defaults). Fix: to resume it, rerun with the same study and options, or run "
                f"its own resolved study (pipeline run {self.root / STUDY_FILE} --out "
                f"{self.root.parent}); else choose another --out, or add --fresh to wipe it and "
                "start over."
            )
        return None

    def open_for_run(self, study: Study, fresh: bool) -> None:
        """Take the folder for a driver: refuse a different study (unless `fresh`, which wipes
        the folder), refuse while another driver holds the lock, write study.toml."""
        refusal = self._refusal(study)
        if refusal and not fresh:
            raise StoreError(refusal)
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock()
        refusal = self._refusal(study)
        if fresh:
            self._wipe()
        elif refusal:
            self.release()
            raise StoreError(refusal)
        if self.stored_digest() is None:
            write_atomic(self.root / STUDY_FILE, study_text(study).encode())

    def _lock(self) -> None:
        fd = os.open(self.root / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise StoreError(
                f"{self.root} is in use by another driver ({holder}). Fix: wait for it to "
                "finish (`pipeline status` shows its progress), or stop it first.",
                exit_code=1,
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        self._lock_fd = fd

    def locked_by_other(self) -> bool:
        """Whether a driver holds the folder now (status uses this; takes nothing)."""
        path = self.root / LOCK_FILE
        if not path.exists():
            return False
        fd = os.open(path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        finally:
            os.close(fd)
        return False

    def release(self) -> None:
        """Give up the lock (the kernel also frees it when the process dies)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def _wipe(self) -> None:
        for p in self.root.iterdir():
            if p.name == LOCK_FILE:
                continue
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()

    def read_manifest(self) -> dict[str, Any]:
        """manifest.json; StoreError (exit 2) when it is unreadable."""
        path = self.root / MANIFEST_FILE
        try:
            manifest = json.loads(path.read_text())
            manifest["plan"]["batches"]
            manifest["starts"]
        except (OSError, ValueError, UnicodeDecodeError, KeyError, TypeError) as e:
            raise StoreError(
                f"{path} is damaged or unreadable ({type(e).__name__}: {e}), so the study's "
                "plan is unknown. Fix: restore it from a copy, or rerun with --fresh to start "
                "over."
            ) from None
        return manifest

    def write_manifest(self, manifest: dict[str, Any]) -> None:
        write_atomic(self.root / MANIFEST_FILE, json.dumps(manifest, indent=2).encode())

    def record_start(
        self, study: Study, plan: dict[str, Any], source: str, workers: int, address: str | None
    ) -> dict[str, Any]:
        """Create manifest.json (first start) or append this start to it; returns it.
        A resumed study keeps its first plan (`plan` is only used the first time)."""
        start = {
            "at": datetime.now(UTC).isoformat(timespec="seconds"),
            "code_version": code_version(),
            "host": socket.gethostname(),
            "workers": workers,
            "address": address,
        }
        if self.exists():
            manifest = self.read_manifest()
            manifest["starts"].append(start)
        else:
            manifest = {
                "study": study.name,
                "study_sha256": self.stored_digest(),
                "source": source,
                "code_version": start["code_version"],
                "created": start["at"],
                "plan": plan,
                "starts": [start],
            }
        self.write_manifest(manifest)
        return manifest

    def checkpoint_path(self, batch_id: str, segment: int, suffix: str = "pkl") -> Path:
        return self.checkpoints / batch_id / f"segment-{segment:04d}.{suffix}"

    def commit_segment(
        self,
        batch_id: str,
        segment: int,
        files: list[tuple[str, bytes, int | None]],
        state: bytes,
        summary: dict[str, Any],
    ) -> dict[str, Any]:
        """Commit segment `segment` of a batch: its files (path relative to the store, content,
        rows or None), then its state, then (last) its record; returns the record.

        A segment committed before (a repair) loses its record first, so that it never counts
        as done while its files are being replaced. If anything fails (a full disk), the files
        written so far are removed again and the error re-raised: no half-committed segment is
        left. Every segment's state is kept (a few hundred kB for a learning batch), so that a
        damaged segment can be rebuilt on its own.
        """
        record_path = self.checkpoint_path(batch_id, segment, "json")
        record_path.unlink(missing_ok=True)
        intent = segment_intent(batch_id, segment)
        state_path = self.checkpoint_path(batch_id, segment)
        written: list[Path] = []
        rel = str(self.intent_path(intent).relative_to(self.root))
        try:
            self.declare_writes(intent, f"segment {segment} of {batch_id}",
                                [rel for rel, _, _ in files]
                                + [str(state_path.relative_to(self.root))])
            for rel, data, _ in files:
                path = self.root / rel
                path.parent.mkdir(parents=True, exist_ok=True)
                write_atomic(path, data)
                written.append(path)
            state_path.parent.mkdir(parents=True, exist_ok=True)
            rel = str(state_path.relative_to(self.root))
            write_atomic(state_path, state)
            written.append(state_path)
            record = {
                **summary,
                "files": [file_record(rel, data, rows) for rel, data, rows in files],
                "state": {"size": len(state), "sha256": sha256_hex(state)},
            }
            rel = str(record_path.relative_to(self.root))
            write_atomic(record_path, sealed(record))
        except BaseException as e:
            for path in written:
                path.unlink(missing_ok=True)
            self.clear_intent(intent)
            if isinstance(e, OSError) and e.errno is not None:
                raise OSError(e.errno, f"{e.strerror}, writing {rel} (segment {segment} of "
                              f"{batch_id})") from e
            raise
        self.clear_intent(intent)
        return record

    def segment_record(self, batch_id: str, segment: int) -> dict[str, Any] | None:
        """Segment `segment`'s record, None when it has none (not done); CorruptRecord when the
        record is damaged."""
        path = self.checkpoint_path(batch_id, segment, "json")
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            return None
        return unseal(data)

    def state_bytes(self, batch_id: str, segment: int) -> bytes:
        """The pickled batch state after segment `segment` (to run segment + 1)."""
        return self.checkpoint_path(batch_id, segment).read_bytes()

    def mark_reduced(self, stage: str, files: list[str]) -> None:
        """Record that a reduction stage (`experiment-<name>` or `study`) finished, with the
        files it wrote (paths relative to the store), read back for size and hash."""
        folder = self.checkpoints / "reduced"
        folder.mkdir(parents=True, exist_ok=True)
        records = [file_record(rel, (self.root / rel).read_bytes(), None) for rel in files]
        write_atomic(folder / stage, sealed({"stage": stage, "files": records}))
        self.clear_intent(reduction_intent(stage))

    def intent_path(self, key: str) -> Path:
        return self.checkpoints / INTENTS_DIR / f"{key}{INTENT_SUFFIX}"

    def declare_writes(self, key: str, owner: str, files: list[str]) -> None:
        """Name files (relative to the store) that the commit `key` is about to write, before
        the first is written; a second call adds to the first. `owner` says whose they are
        (`segment 3 of <batch>`, `reduction study`). The intent is removed (`clear_intent`)
        once the commit's record is written or its files deleted again."""
        path = self.intent_path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            named = unseal(path.read_bytes())["files"]
        except (FileNotFoundError, CorruptRecord, KeyError):
            named = []
        write_atomic(path, sealed({"owner": owner, "files": named + [f for f in files
                                                                     if f not in named]}))

    def clear_intent(self, key: str) -> None:
        """Remove a commit's intent. It never raises: it runs while a failed commit cleans up,
        whose error must be the one raised, and an intent it cannot remove is only a stray that
        integrity names and the next run removes."""
        with contextlib.suppress(OSError):
            self.intent_path(key).unlink(missing_ok=True)

    def intents(self) -> list[tuple[str, dict[str, Any] | None]]:
        """(path relative to the store, its record or None where it cannot be read) of every
        intent left in the folder."""
        folder = self.checkpoints / INTENTS_DIR
        out = []
        for path in sorted(folder.glob(f"*{INTENT_SUFFIX}")) if folder.is_dir() else []:
            try:
                record = unseal(path.read_bytes())
            except (OSError, CorruptRecord):
                record = None
            out.append((str(path.relative_to(self.root)), record))
        return out

    def reduced_path(self, stage: str) -> Path:
        return self.checkpoints / "reduced" / stage

    def is_reduced(self, stage: str) -> bool:
        return self.reduced_path(stage).is_file()

    def unmark_reduced(self, stage: str) -> None:
        """Forget a reduction (its inputs are being rebuilt, or its record is damaged)."""
        self.reduced_path(stage).unlink(missing_ok=True)
