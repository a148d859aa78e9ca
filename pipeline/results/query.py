"""Read-only SQL over a study's store with DuckDB (docs/architecture.md, "The command line":
`pipeline query DIR "SQL"`).

`connect` opens an in-memory DuckDB with one view per table that exists in the store: the shard
tables `runs`, `trials`, `events`, `steps`, `policies` (the shards that committed segments
recorded, `pipeline.store.integrity`; hive-partitioned by task, so every view has a `task` column)
and the reductions `performance`, `learning_curve`, `convergence`, `diversity`, `ranking`,
`correlation`, `summary` from `tables/*.parquet`.

Read-only twice over: `run_query` accepts exactly one statement and only a query (SELECT, WITH,
VALUES, FROM-first, DESCRIBE, SHOW, SUMMARIZE, EXPLAIN); and the connection is sandboxed: no file
outside the store can be read, no file written, and the configuration is locked. Local stores
only (DuckDB reads the files itself).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from typing import Any

import duckdb

from pipeline import tasks
from pipeline.results.reduce import RENAMED_COLUMNS
from pipeline.store import arrow_schemas, integrity
from pipeline.store.folder import Store

FORMATS = ("table", "csv", "json")
"""Output formats of `run_query`."""

_QUERY_TYPES = (duckdb.StatementType.SELECT, duckdb.StatementType.EXPLAIN)


class QueryError(ValueError):
    """A statement that is not a single read-only query, or a query DuckDB rejects."""


def _quote(text: str) -> str:
    """A SQL string literal."""
    return "'" + text.replace("'", "''") + "'"


def connect(store_root: str,
            found: integrity.Inspection | None = None) -> duckdb.DuckDBPyConnection:
    """An in-memory, sandboxed DuckDB connection with a view per table of the store; `found`:
    the store's inspection if the caller has one (else it is made here)."""
    if "://" in store_root:
        raise QueryError(f"queries need a local store, not {store_root}")
    fs, base = arrow_schemas.resolve_store(store_root)
    if not os.path.isdir(base):
        raise QueryError(f"no study folder at {store_root}")
    found = found or integrity.inspect(Store(base), hashes=False, strays=False)
    con = duckdb.connect(":memory:")
    for table in arrow_schemas.SHARD_TABLES:
        files = [f"{base}/{entry['path']}" for entry in found.recorded_files(table)]
        if files:
            listed = ", ".join(_quote(path) for path in files)
            source = f"read_parquet([{listed}], hive_partitioning = true)"
            con.execute(f"CREATE VIEW {table} AS SELECT *{_swept(con, source)} FROM {source}")
    for table in [*arrow_schemas.RESULT_TABLES, *tasks.result_tables()]:
        path = f"{base}/tables/{table}.parquet"
        if os.path.isfile(path):
            source = f"read_parquet({_quote(path)})"
            con.execute(f"CREATE VIEW {table} AS SELECT *{_renames(con, source)} FROM {source}")
    con.execute(f"SET allowed_directories = [{_quote(base)}]")
    con.execute("SET enable_external_access = false")
    con.execute("SET lock_configuration = true")
    return con


def _renames(con: duckdb.DuckDBPyConnection, source: str) -> str:
    """` RENAME (...)` of the reserved-word columns an older folder's table still has
    (`reduce.RENAMED_COLUMNS`), so that its view has today's names; "" when there are none."""
    columns = [d[0] for d in con.execute(f"SELECT * FROM {source} LIMIT 0").description]
    pairs = [f'"{old}" AS {new}' for old, new in RENAMED_COLUMNS.items() if old in columns]
    return f" RENAME ({', '.join(pairs)})" if pairs else ""


_SQL_TYPES = {bool: "BOOLEAN", int: "BIGINT", float: "DOUBLE", str: "VARCHAR"}


def _swept(con: duckdb.DuckDBPyConnection, source: str) -> str:
    """`, <expr> AS <name>` for each parameter swept in `source`'s `sweep` column (JSON), typed
    from its values, as in the final tables (`arrow_schemas.swept_columns`); "" when there is
    none."""
    if "sweep" not in [d[0] for d in con.execute(f"SELECT * FROM {source} LIMIT 0").description]:
        return ""
    kinds: dict[str, set[type]] = {}
    for (text,) in con.execute(f"SELECT DISTINCT sweep FROM {source}").fetchall():
        for name, value in json.loads(text).items():
            kinds.setdefault(name, set()).add(type(value))
    out = ""
    for name, types in sorted(kinds.items()):
        sql_type = "DOUBLE" if types == {int, float} else _SQL_TYPES.get(next(iter(types)),
                                                                          "VARCHAR")
        if len(types) > 1 and types != {int, float}:
            sql_type = "VARCHAR"
        path = _quote(f"$.{name}")
        out += f", CAST(json_extract_string(sweep, {path}) AS {sql_type}) AS \"{name}\""
    return out


def run_query(store_root: str, sql: str, fmt: str = "table",
              found: integrity.Inspection | None = None) -> str:
    """Run one read-only query over the store and render its result as table, CSV or JSON;
    `found` as for `connect`.

    Raises QueryError for anything but a single query, or when DuckDB rejects it.
    """
    if fmt not in FORMATS:
        raise QueryError(f"unknown format {fmt!r}; use one of {', '.join(FORMATS)}")
    con = connect(store_root, found)
    try:
        statements = con.extract_statements(sql)
    except duckdb.Error as error:
        raise QueryError(str(error)) from error
    if len(statements) != 1:
        raise QueryError(f"give exactly one statement, got {len(statements)}")
    statement = statements[0]
    if statement.type not in _QUERY_TYPES:
        raise QueryError(f"the store is read-only: {statement.type.name} statements are refused; "
                         "use SELECT, WITH, DESCRIBE, SHOW, SUMMARIZE or EXPLAIN")
    try:
        cursor = con.execute(statement.query)
        columns = [d[0] for d in cursor.description]
        rows = cursor.fetchall()
    except duckdb.Error as error:
        raise QueryError(str(error)) from error
    finally:
        con.close()
    return {"table": _as_table, "csv": _as_csv, "json": _as_json}[fmt](columns, rows)


def _text(value: Any) -> str:
    """A value as table text: NULL for null, floats to 6 significant digits."""
    if value is None:
        return "NULL"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _as_table(columns: list[str], rows: list[tuple]) -> str:
    """Aligned plain-text columns under a header, with a row count."""
    cells = [columns] + [[_text(v) for v in row] for row in rows]
    widths = [max(len(line[i]) for line in cells) for i in range(len(columns))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip()
             for line in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines.append(f"({len(rows)} row{'s' if len(rows) != 1 else ''})")
    return "\n".join(lines) + "\n"


def _as_csv(columns: list[str], rows: list[tuple]) -> str:
    """CSV with a header row; null is the empty field."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows([["" if v is None else v for v in row] for row in rows])
    return out.getvalue()


def _json_value(value: Any) -> Any:
    """A value JSON can hold: NaN and infinities as null, lists kept, others as text if need be."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list | tuple):
        return [_json_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def _as_json(columns: list[str], rows: list[tuple]) -> str:
    """A JSON array of row objects, one row per line."""
    objects = [json.dumps({c: _json_value(v) for c, v in zip(columns, row, strict=True)})
               for row in rows]
    return "[\n" + ",\n".join(objects) + "\n]\n" if objects else "[]\n"
