"""The `pipeline` command line (typer): docs/architecture.md, "The command line".

Exit status: 0 done, 1 a failure while running (or the folder is in use), 2 a bad command line,
study file or output folder (nothing written), 130 interrupted (run the same command to resume).
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from pipeline.bench import bench
from pipeline.results import status as status_report
from pipeline.store import integrity
from pipeline.store.folder import Store, StoreError
from pipeline.study import spec as studies

app = typer.Typer(
    help="Re-run the experiments of Balch's 'Behavioral Diversity in Learning Robot Teams'.",
    no_args_is_help=True,
    add_completion=False,
)


@app.callback()
def main() -> None:
    """Plan, run, resume, reduce and query studies of learning robot teams."""


def _fail(message: str, code: int) -> typer.Exit:
    typer.echo(message, err=True)
    return typer.Exit(code)


def _study_folder(folder: Path) -> Store:
    store = Store(folder)
    if not store.exists():
        raise _fail(
            f"{folder}: not a study folder (no manifest.json). Fix: give the folder "
            "`pipeline run` wrote, e.g. results/quick-study.",
            2,
        )
    try:
        store.read_manifest()
    except StoreError as e:
        raise _fail(str(e), e.exit_code) from None
    return store


def _readable_folder(folder: Path, reads: tuple[str, ...]) -> tuple[Store, integrity.Inspection]:
    """A study folder that its records say is intact, and its inspection: every recorded file
    present with its size, and the files under the folders `reads` (what the command reads) with
    their hashes. Exit 2 naming the damage otherwise."""
    store = _study_folder(folder)
    try:
        return store, integrity.check_readable(store, hashes=tuple(f"{r}/" for r in reads))
    except StoreError as e:
        raise _fail(str(e), e.exit_code) from None


def _read_failure(store: Store, error: Exception) -> typer.Exit:
    """A reader failed on the folder's files: check every hash; name the damage if any (exit 2),
    else report the error itself (exit 1). Never a traceback."""
    found = integrity.inspect(store, integrity.planned_batches(store), hashes=True,
                              strays=not store.locked_by_other())
    if not found.clean:
        return _fail(integrity.damage_message(store, found), 2)
    return _fail(f"{store.root}: reading the study failed: {type(error).__name__}: {error}", 1)


@app.command()
def run(
    study: Annotated[
        str, typer.Argument(help="A built-in study name or a study TOML file.", metavar="STUDY")
    ],
    out: Annotated[Path, typer.Option(help="Parent folder of the study folder.")] = Path("results"),
    scale: Annotated[float, typer.Option(help="Shrink trials and worlds by this factor.")] = 1.0,
    workers: Annotated[
        int | None,
        typer.Option(min=1, help="CPUs to use (default: all cores, or the whole cluster)."),
    ] = None,
    address: Annotated[
        str | None,
        typer.Option(
            help="Join the Ray cluster at this address (default: $RAY_ADDRESS, else embedded).",
            show_default=False,
        ),
    ] = None,
    trace: Annotated[
        str | None,
        typer.Option(
            help="Traced trials: none, first-last, every:K or all (default: the study's).",
            show_default=False,
        ),
    ] = None,
    fresh: Annotated[
        bool, typer.Option("--fresh", help="Wipe the study folder and start over.")
    ] = False,
    replications: Annotated[
        int | None,
        typer.Option(
            help="Run K independent copies of the study (derived seeds) into one folder "
                 "(default: the study's `replications`, else 1).",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Run a study (or resume it: run the same command again)."""
    try:
        resolved = studies.load(study, scale=scale, trace=trace, replications=replications)
    except studies.StudyError as e:
        raise _fail("\n".join(e.errors), 2) from None
    store = Store(out / resolved.name)
    try:
        store.open_for_run(resolved, fresh=fresh)
    except StoreError as e:
        raise _fail(str(e), e.exit_code) from None
    except OSError as e:
        store.release()
        raise _fail(f"{store.root}: cannot write the study folder: {e}. Fix: free space or "
                    "choose another --out, then run the same command.", 1) from None
    from pipeline.run.runner import run_study

    resume = ["pipeline", "run", study, "--out", str(out)]
    resume += ["--scale", str(scale)] if scale != 1.0 else []
    resume += ["--workers", str(workers)] if workers else []
    resume += ["--address", address] if address else []
    resume += ["--trace", trace] if trace else []
    resume += ["--replications", str(replications)] if replications else []
    try:
        code = run_study(
            store,
            resolved,
            source=study,
            workers=workers,
            address=address,
            resume_command=shlex.join(resume),
        )
    finally:
        store.release()
    raise typer.Exit(code)


@app.command()
def status(
    folder: Annotated[Path, typer.Argument(help="A study folder written by `pipeline run`.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
    verify: Annotated[
        bool, typer.Option("--verify", help="Also check every recorded file's sha256.")
    ] = False,
) -> None:
    """What is done, what is left, an estimate of the time left, and any damaged files (exit 1
    when some are found)."""
    report = status_report.report(_study_folder(folder), verify=verify)
    if as_json:
        print(json.dumps(report, indent=2))
    else:
        print(status_report.render(report))
    if report["state"] == "damaged":
        raise typer.Exit(1)


@app.command()
def query(
    folder: Annotated[Path, typer.Argument(help="A study folder.")],
    sql: Annotated[str, typer.Argument(help="SQL over the study's tables (DuckDB, read-only).")],
    fmt: Annotated[str, typer.Option("--format", help="table, csv or json.")] = "table",
) -> None:
    """Query the study's tables with SQL (DuckDB); a bad or writing query exits 2."""
    from pipeline.results.query import FORMATS, QueryError, run_query

    if fmt not in FORMATS:
        raise _fail(f"--format: unknown format {fmt!r}. Fix: use one of {', '.join(FORMATS)}.", 2)
    store, found = _readable_folder(folder, _tables_named(sql))
    try:
        answer = run_query(str(store.root), sql, fmt, found)
    except QueryError as e:
        if isinstance(e.__cause__, duckdb_read_errors()):
            raise _read_failure(store, e) from None
        raise _fail(f"query refused: {e}", 2) from None
    print(answer, end="")  # the answer ends with its own newline


@app.command()
def tables(
    folder: Annotated[Path, typer.Argument(help="A study folder.")],
    names: Annotated[
        list[str] | None,
        typer.Argument(help="Tables to print (e.g. findings performance); default: all.",
                       show_default=False),
    ] = None,
) -> None:
    """Print the study's final tables (only those named, if any)."""
    store, _ = _readable_folder(folder, ("tables",))
    from pipeline.results.reduce import render_tables

    try:
        text = render_tables(str(store.root), names or ())
    except KeyError as e:
        raise _fail(f"{store.root}: {e.args[0]}", 2) from None
    except Exception as e:  # a file that changed behind its record: name it, no traceback
        raise _read_failure(store, e) from None
    print(text)


@app.command()
def report(folder: Annotated[Path, typer.Argument(help="A study folder.")]) -> None:
    """Write the study's report: FOLDER/report/index.html (one self-contained page: the findings,
    the thesis's figures redrawn, its tables beside the measured ones) and report.md."""
    store, _ = _readable_folder(folder, ("tables",))
    from pipeline.results.report import write_report

    try:
        written = write_report(str(store.root))
    except Exception as e:  # a file that changed behind its record: name it, no traceback
        raise _read_failure(store, e) from None
    print(f"Report: {written.html}\nMarkdown: {written.markdown} "
          f"({len(written.figures)} figures in {written.markdown.parent / 'figures'})")


@app.command()
def replay(
    folder: Annotated[Path, typer.Argument(help="A study folder.")],
    run_id: Annotated[str, typer.Argument(help="A run id, e.g. foraging.hand-coded.homogeneous"
                                               ".n4.w0.", metavar="RUN")],
    trial: Annotated[int | None, typer.Option(help="A traced trial (default: the run's first).",
                                              show_default=False)] = None,
    out: Annotated[Path | None, typer.Option(
        help="A .gif, .mp4 (needs ffmpeg) or .png (a strip of key frames); default "
             "replays/RUN/trial-K.gif.", show_default=False)] = None,
    every: Annotated[int | None, typer.Option(
        min=1, help="Animations: draw every Nth step (default: at most 200 frames).",
        show_default=False)] = None,
    fps: Annotated[float, typer.Option(min=0.1, help="Animation frames per second.")] = 10.0,
    frames: Annotated[int, typer.Option(min=1, help="PNG: key frames in the strip.")] = 6,
) -> None:
    """Draw a traced trial from its MCAP replay: a GIF, MP4 or PNG strip.

    Prints the MCAP's path and how to open it in Foxglove. An untraced trial or unknown run
    exits 2, writing nothing."""
    from pipeline.results import replay as replays

    store, found = _readable_folder(folder, (f"mcap/{run_id}",))
    try:
        done = replays.render_trial(store.root, found, run_id, trial, out, every, fps, frames)
    except replays.ReplayError as e:
        raise _fail(f"replay refused: {e}", 2) from None
    print(replays.summary(done))


def _tables_named(sql: str) -> tuple[str, ...]:
    """The folders of the store a query may read: each shard table whose name occurs in it as a
    word, and `tables` if any result table does (an over-estimate is harmless)."""
    from pipeline import tasks
    from pipeline.store import arrow_schemas

    words = set(re.findall(r"[a-z_]+", sql.lower()))
    named = tuple(t for t in arrow_schemas.SHARD_TABLES if t in words)
    results = {*arrow_schemas.RESULT_TABLES, *tasks.result_tables()}
    return named + (("tables",) if words & results else ())


def duckdb_read_errors() -> tuple[type[Exception], ...]:
    """DuckDB's errors for files it cannot read (a damaged Parquet file)."""
    import duckdb

    return (duckdb.IOException, duckdb.InvalidInputException, duckdb.InternalException)


@app.command("studies")
def list_studies() -> None:
    """The built-in studies with their trial counts."""
    table = Table("study", "experiments", "runs", "trials", "description")
    for name in studies.builtin_names():
        s = studies.load(name)
        runs = sum(len(e.conditions()) * len(e.variants()) * len(e.team_sizes) * e.worlds
                   for e in s.experiments)
        table.add_row(
            name,
            ", ".join(e.name for e in s.experiments),
            f"{runs:,}",
            f"{s.total_trials():,}",
            s.description,
        )
    Console().print(table)


app.command("bench")(bench)
