"""Store: the folder that holds one study's results, and what makes it safe to resume.

ARCHITECTURE.md, "The pipeline": Store. Layout of ``DIR/<study name>/``:

    study.toml        the resolved study, headed by its sha256 (its identity)
    manifest.json     code version, plan, one entry per driver start
    .lock             held (fcntl.flock) by the driver writing here; freed by the kernel on death
    checkpoints/<batch>/segment-<k>.pkl   batch state after segment k: written last, marks it done
    checkpoints/<batch>/segment-<k>.json  that segment's summary (timings, counts)
    checkpoints/reduced/experiment-<name>, checkpoints/reduced/study   reductions finished
    runs/ trials/ events/ steps/ policies/ mcap/ tables/   written by the sinks and reductions

Every file is written under a dot-prefixed temporary name and renamed into place.
"""

from __future__ import annotations

import fcntl
import json
import os
import pickle
import shutil
import socket
import subprocess
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from pipeline.study import Study

STUDY_FILE = "study.toml"
MANIFEST_FILE = "manifest.json"
LOCK_FILE = ".lock"
HASH_PREFIX = "# sha256: "


class StoreError(Exception):
    """The folder cannot be used as asked; `exit_code` is what the CLI exits with."""

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def write_atomic(path: Path, data: bytes) -> None:
    """Write `data` to a dot-prefixed temporary name beside `path`, then rename it into place."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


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
        first = path.read_text().split("\n", 1)[0]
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
        return json.loads((self.root / MANIFEST_FILE).read_text())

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

    def save_checkpoint(
        self, batch_id: str, segment: int, state: Any, summary: dict[str, Any]
    ) -> None:
        """Record segment `segment` of a batch as done: its summary, then (last) its state.
        The previous segment's state is then no longer needed and is removed."""
        folder = self.checkpoints / batch_id
        folder.mkdir(parents=True, exist_ok=True)
        write_atomic(self.checkpoint_path(batch_id, segment, "json"), json.dumps(summary).encode())
        write_atomic(
            self.checkpoint_path(batch_id, segment),
            pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL),
        )
        if segment > 0:
            self.checkpoint_path(batch_id, segment - 1).unlink(missing_ok=True)

    def load_state(self, batch_id: str, segment: int) -> Any:
        """The batch state after segment `segment` (to run segment + 1)."""
        return pickle.loads(self.checkpoint_path(batch_id, segment).read_bytes())

    def segments_done(self, batch_id: str) -> int:
        """How many leading segments of the batch are committed."""
        folder = self.checkpoints / batch_id
        if not folder.is_dir():
            return 0
        done = [int(p.stem.split("-")[1]) for p in folder.glob("segment-*.pkl")]
        return max(done) + 1 if done else 0

    def summaries(self, batch_id: str) -> list[dict[str, Any]]:
        """Summaries of the batch's committed segments, in order."""
        return [
            json.loads(self.checkpoint_path(batch_id, k, "json").read_text())
            for k in range(self.segments_done(batch_id))
        ]

    def mark_reduced(self, stage: str) -> None:
        """Record that a reduction stage (`experiment-<name>` or `study`) finished."""
        folder = self.checkpoints / "reduced"
        folder.mkdir(parents=True, exist_ok=True)
        write_atomic(folder / stage, b"")

    def is_reduced(self, stage: str) -> bool:
        return (self.checkpoints / "reduced" / stage).is_file()
