"""ShardSink: streams a batch segment's records into Parquet shards and MCAP files.

docs/architecture.md, "Store" and "Per-step streams". One sink serves one segment of one batch (the
trials between two commits). Rows go straight to one `pyarrow.parquet.ParquetWriter` per table,
through small buffers, so memory stays flat however many trials the segment has; every file is
written under a dot-prefixed temporary name in its final directory, invisible to readers
(`pyarrow.dataset` skips names starting with `.` or `_`, and `*.parquet` globs, DuckDB's included,
do not match `.<name>.tmp`):

    <store>/<table>/task=<task>/.<batch_id>-s<segment:05d>.parquet.tmp
    <store>/mcap/<run_id>/.trial-<k>.mcap.tmp

`commit()` closes the writers and renames every temporary into place; `abort()` deletes them.
Names are deterministic, so re-running a segment (after a crash, or a Ray retry) overwrites its
earlier files instead of adding to them. Each rename is atomic on a local filesystem but the set
of them is not: the executor's segment checkpoint, written after `commit()` returns, is what marks
a segment done (docs/architecture.md, "Store").
"""

from __future__ import annotations

from typing import Any

import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from pipeline.contract import RunRecord, TrialRecord
from pipeline.store import arrow_schemas, mcap_writer

BUFFER_ROWS = 65_536
"""Rows a table buffers before they are written as one Parquet row group."""


def mcap_path(base: str, run_id: str, trial: int) -> str:
    """`<base>/mcap/<run_id>/trial-<trial>.mcap`: the replay of one traced trial."""
    return f"{base}/mcap/{run_id}/trial-{trial}.mcap"


def _temporary(path: str) -> str:
    """The dot-prefixed temporary name of `path`, in the same directory."""
    directory, _, name = path.rpartition("/")
    return f"{directory}/.{name}.tmp"


class ShardSink:
    """A `pipeline.contract.Sink` writing one segment of one batch into the store.

    store_root: the study folder (local path, or a URI `pyarrow.fs` understands).
    batch_id, segment: name the shard files (`arrow_schemas.shard_path`). task: the partition; every
    record must be of this task. A traced trial's replay draws the scene and behaviour names its
    trace carries.

    Usable as a context manager: leaving the block by an exception aborts, otherwise the caller
    commits.
    """

    def __init__(
        self,
        store_root: str,
        batch_id: str,
        segment: int,
        task: str,
    ) -> None:
        self._fs, self._base = arrow_schemas.resolve_store(store_root)
        self._batch_id, self._segment, self._task = batch_id, segment, task
        self._final = {
            table: arrow_schemas.shard_path(self._base, table, task, batch_id, segment)
            for table in arrow_schemas.SHARD_TABLES
        }
        self._writers: dict[str, pq.ParquetWriter] = {}
        self._streams: dict[str, Any] = {}
        self._buffers: dict[str, list[pa.Table]] = {
            table: [] for table in arrow_schemas.SHARD_TABLES}
        self._buffered = dict.fromkeys(arrow_schemas.SHARD_TABLES, 0)
        self._rows = dict.fromkeys(arrow_schemas.SHARD_TABLES, 0)
        self._mcaps: list[str] = []
        self._committed: list[str] = []
        self._closed = False

    @property
    def store_root(self) -> str:
        """The folder (or URI path) the sink writes under."""
        return self._base

    def __enter__(self) -> ShardSink:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is not None and not self._closed:
            self.abort()

    def trial(self, record: TrialRecord) -> None:
        """Append a trial's `trials` and `events` rows; a traced trial also gets `steps` rows
        and its MCAP replay."""
        self._check(record.run.task)
        self._append("trials", arrow_schemas.trials_rows(record))
        self._append("events", arrow_schemas.events_rows(record))
        if record.trace is not None:
            self._append("steps", arrow_schemas.steps_rows(record))
            final = mcap_path(self._base, record.run.run_id, record.trial)
            self._fs.create_dir(final.rpartition("/")[0], recursive=True)
            self._mcaps.append(final)
            with self._fs.open_output_stream(_temporary(final)) as stream:
                mcap_writer.write_trial(
                    stream, record, record.trace.scene, record.trace.behaviour_names
                )

    def run_end(self, record: RunRecord) -> None:
        """Append a finished run's `runs` row and its `policies` rows."""
        self._check(record.run.task)
        self._append("runs", arrow_schemas.runs_rows(record))
        self._append("policies", arrow_schemas.policies_rows(record))

    def commit(self) -> dict[str, Any]:
        """Close every writer and rename every temporary into place.

        A table that got no rows in this segment has no file; one left by an earlier attempt at
        the same segment is removed. Returns a small summary: batch_id, segment, task, rows per
        table, the files (relative to the store) and their total bytes.
        """
        self._open_check()
        for table in arrow_schemas.SHARD_TABLES:
            self._flush(table)
        self._close_writers()
        files = []
        for table, final in self._final.items():
            if table in self._writers:
                self._fs.move(_temporary(final), final)
                files.append(final)
            elif self._fs.get_file_info(final).type == pafs.FileType.File:
                self._fs.delete_file(final)
        for final in self._mcaps:
            self._fs.move(_temporary(final), final)
            files.append(final)
        self._closed = True
        self._committed = files
        return {
            "batch_id": self._batch_id,
            "segment": self._segment,
            "task": self._task,
            "rows": dict(self._rows),
            "files": [path[len(self._base) + 1:] for path in files],
            "bytes": sum(info.size for info in self._fs.get_file_info(files)),
        }

    def committed_files(self) -> list[tuple[str, bytes, int | None]]:
        """After `commit`: every file written, as (path relative to the store, content, rows of
        a Parquet shard or None for a replay), for `Store.commit_segment`."""
        out = []
        for path in self._committed:
            table = path[len(self._base) + 1:].split("/", 1)[0]
            with self._fs.open_input_stream(path) as stream:
                data = stream.read()
            rows = self._rows[table] if table in arrow_schemas.SHARD_TABLES else None
            out.append((path[len(self._base) + 1:], data, rows))
        return out

    def abort(self) -> None:
        """Close the writers and delete every temporary; the store is as before the segment."""
        self._open_check()
        self._close_writers()
        temporaries = [_temporary(self._final[table]) for table in self._writers]
        temporaries += [_temporary(path) for path in self._mcaps]
        for path in temporaries:
            if self._fs.get_file_info(path).type == pafs.FileType.File:
                self._fs.delete_file(path)
        self._closed = True

    def _check(self, task: str) -> None:
        """Refuse records of another task and use after commit or abort."""
        self._open_check()
        if task != self._task:
            raise ValueError(f"record of task {task!r} given to the sink of task {self._task!r}")

    def _open_check(self) -> None:
        """Refuse use after commit or abort."""
        if self._closed:
            raise RuntimeError("the sink was already committed or aborted")

    def _append(self, table: str, rows: pa.Table) -> None:
        """Buffer rows of a table, writing a row group once BUFFER_ROWS are waiting."""
        if rows.num_rows == 0:
            return
        self._buffers[table].append(rows)
        self._buffered[table] += rows.num_rows
        self._rows[table] += rows.num_rows
        if self._buffered[table] >= BUFFER_ROWS:
            self._flush(table)

    def _flush(self, table: str) -> None:
        """Write a table's buffered rows, opening its writer on first use."""
        if not self._buffers[table]:
            return
        if table not in self._writers:
            final = self._final[table]
            self._fs.create_dir(final.rpartition("/")[0], recursive=True)
            stream = self._fs.open_output_stream(_temporary(final))
            self._streams[table] = stream
            schema = arrow_schemas.SHARD_TABLES[table]
            self._writers[table] = pq.ParquetWriter(
                stream, schema, compression=arrow_schemas.COMPRESSION,
                use_dictionary=arrow_schemas.dictionary_columns(schema))
        self._writers[table].write_table(pa.concat_tables(self._buffers[table]))
        self._buffers[table] = []
        self._buffered[table] = 0

    def _close_writers(self) -> None:
        """Close every open Parquet writer and its output stream."""
        for table, writer in self._writers.items():
            writer.close()
            self._streams[table].close()
