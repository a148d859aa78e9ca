"""The study's report: `<store>/report/index.html`, one self-contained page (figures embedded as
PNG data), and `<store>/report/report.md` with the figures beside it in `report/figures/`
(`pipeline report FOLDER`; `pipeline run` writes it when a study finishes).

Top to bottom: the findings table (`pipeline.results.findings`: every claim's verdict, computed);
what is missing (experiments not yet reduced, figures the study has no rows for); then per task
the thesis's figures redrawn (`pipeline.results.figures`), each beside its caption and the values
the thesis states, the thesis's tables set beside the measured ones (6.3 and 6.4 for the lab
calibration, 7.3 for soccer, 9.2 for all tasks), and one learned team's castes over h per
learning condition. Built from the per-experiment parts the reductions wrote, so a study still
running, or stopped part-way, gets the part it has.
"""

from __future__ import annotations

import base64
import html
import re
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from analysis import soccer_calibration as calibration
from pipeline import tasks
from pipeline.results import figures, findings, glossary, reduce
from pipeline.results.verdicts import VERDICTS
from pipeline.store import arrow_schemas
from pipeline.store.folder import Store, write_atomic

REPORT_DIR = "report"
TASKS = (("foraging", "Multi-foraging (chapter 6)"), ("soccer", "Robot soccer (chapter 7)"),
         ("movement", "Cooperative movement (chapter 8)"))

FINDING_COLUMNS = ("id", "claim", "thesis", "ours", "verdict", "k of K")
"""The findings table a person reads: one line a claim; the full comparison folds under it."""

FINDING_DETAILS = (("claim", "claim"), ("section", "section"), ("thesis value", "thesis_value"),
                   ("measured", "measured"), ("magnitude", "magnitude"),
                   ("magnitude verdict", "magnitude_verdict"), ("trials judged", "trials_judged"),
                   ("test", "test"), ("reason", "reason"),
                   ("per replication", "replication_verdicts"))
"""The folded part of a finding's row: (heading, `findings` column)."""

CLAIM_LINE = 90
"""Characters of a claim shown in its one-line cell."""


def finding_line(row: Mapping[str, object]) -> list[str]:
    """A finding as the short table's cells (`FINDING_COLUMNS`); an older folder's row, which
    lacks the newer columns, gets its thesis value and "-" where nothing is known."""
    claim = str(row["claim"]).split("; ")[0]
    claim = claim if len(claim) <= CLAIM_LINE else claim[:CLAIM_LINE - 3].rstrip() + "..."
    magnitude = row.get("magnitude_verdict") or ""
    verdict = str(row["verdict"]) + (f" ({magnitude})" if magnitude == "direction only" else "")
    return [str(row["id"]), claim, str(row.get("thesis_value") or "no number given"),
            str(row.get("ours") or "-"), verdict, str(row.get("reproduced_in") or "-")]


@dataclass(frozen=True)
class Written:
    """The report's files: the page, the Markdown and its figure files."""

    html: Path
    markdown: Path
    figures: tuple[Path, ...]


def study_tables(store: Store) -> tuple[dict[str, pa.Table], list[str]]:
    """The result tables (findings included) and the experiments they hold: the final tables of
    a study whose last reduction is recorded, else those of every experiment reduced so far,
    from the reductions' per-experiment parts (as `pipeline tables` shows them)."""
    if store.is_reduced("study"):
        names = [*arrow_schemas.RESULT_TABLES, *tasks.result_tables()]
        paths = {name: store.root / "tables" / f"{name}.parquet" for name in names}
        tables = {name: pq.read_table(path) for name, path in paths.items() if path.is_file()}
        performance = tables.get("performance")
        return tables, sorted(set([] if performance is None
                                  else performance["experiment"].to_pylist()))
    fs, base = arrow_schemas.resolve_store(str(store.root))
    reduced = [e for e in sorted(reduce._sources(fs, base))
               if reduce._stored_fingerprint(fs, base, e) is not None]
    return (reduce._study_tables(fs, base, reduced) if reduced else {}), reduced


def write_report(store_root: str) -> Written:
    """Write the report of the study in `store_root`; returns its files."""
    store = Store(store_root)
    tables, reduced = study_tables(store)
    found = tables["findings"] if "findings" in tables else findings.evaluate(tables)
    drawn = figures.draw_all(tables)
    manifest = store.read_manifest()
    planned = sorted({b["experiment"] for b in manifest["plan"]["batches"]})
    missing = _missing(planned, reduced, drawn, store)
    folder = store.root / REPORT_DIR
    (folder / "figures").mkdir(parents=True, exist_ok=True)
    pngs = {d.number: d.png() for d in drawn if d.figure is not None}
    paths = []
    for number, data in pngs.items():
        paths.append(folder / "figures" / f"{_slug(number)}.png")
        write_atomic(paths[-1], data)
    for stale in (folder / "figures").glob("*.png"):
        if stale not in paths:
            stale.unlink()
    page = Page(manifest, found, drawn, pngs, missing, tables)
    write_atomic(folder / "index.html", page.html().encode())
    write_atomic(folder / "report.md", page.markdown().encode())
    glossary.add_to(folder / "index.html", folder / "report.md")
    return Written(folder / "index.html", folder / "report.md", tuple(paths))


def _slug(number: str) -> str:
    return "fig-" + re.sub(r"[^a-z0-9]+", "-", number.lower()).strip("-")


def _missing(planned: list[str], reduced: list[str], drawn: list[figures.Drawn],
             store: Store) -> list[str]:
    """What the report lacks, in words: experiments not reduced, figures without rows."""
    out = []
    absent = [e for e in planned if e not in reduced]
    if absent:
        out.append(f"experiments not reduced yet (the run has not finished them): "
                   f"{', '.join(absent)}. Finish with `pipeline run {store.root}/study.toml "
                   f"--out {store.root.parent}`, then `pipeline report {store.root}`.")
    for d in drawn:
        if d.figure is None:
            out.append(f"Figure {d.number} ({d.title}): not drawn, {d.missing}.")
    return out


def _lab_rows(tables: Mapping[str, pa.Table]) -> list[list[str]]:
    """Tables 6.3 and 6.4 beside the simulated lab arena: configuration, the robots' trials and
    average, the simulation's mean with its 95 % half width and trials."""
    d = findings.Data(tables)
    rows = []
    for (condition, n), trials in findings.ROBOT_TRIALS.items():
        sim = d.perf(findings.LABR, condition, n)
        table = "6.3" if condition == "homogeneous" else "6.4 (after training)"
        rows.append([table, f"{n} robot{'s' if n > 1 else ''}, "
                     f"{findings.condition_name(condition)}",
                     ", ".join(f"{t:g}" for t in trials), f"{sum(trials) / len(trials):.3g}",
                     "-" if sim is None else _pm(sim.mean, sim.half),
                     "-" if sim is None else str(sim.n)])
    return rows


def _soccer_rows(tables: Mapping[str, pa.Table]) -> list[list[str]]:
    """Table 7.3 beside the measured rows of every learning soccer team."""
    table = tables.get("soccer")
    rows = []
    for r in [] if table is None else table.to_pylist():
        if not r["learning"]:
            continue
        gamma = f", gamma = {r['touch_gamma']:g}" if r["condition"] == "touch" else ""
        rows.append([f"{findings.condition_name(r['condition'])}{gamma}", r["opponent"],
                     r["domain"], _num(r["thesis_performance"]),
                     _pm(r["performance"], r["performance_ci95"]), _num(r["thesis_entropy"]),
                     _pm(r["entropy"], r["entropy_ci95"]), str(r["runs"]),
                     r.get("trial_window") or r.get("window") or ""])
    return rows


def _pm(mean: float | None, half: float | None) -> str:
    if mean is None:
        return "-"
    return f"{mean:.3g}" + ("" if half is None else f" ± {half:.2g}")


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value:g}"


LAB_HEAD = ("table", "configuration", "robots' trials", "robots' average",
            "simulated (95 % CI)", "simulated trials")
SOCCER_HEAD = ("reward", "opponent", "domain", "thesis performance", "measured performance",
               "thesis entropy", "measured entropy", "runs", "trials used")
SUMMARY_HEAD = ("domain", "item", "measured", "thesis")


class Page:
    """The report's content, rendered as HTML or Markdown."""

    def __init__(self, manifest: dict, found: pa.Table, drawn: list[figures.Drawn],
                 pngs: Mapping[str, bytes], missing: list[str],
                 tables: Mapping[str, pa.Table]) -> None:
        self.manifest = manifest
        self.findings = found.to_pylist()
        self.drawn = drawn
        self.pngs = pngs
        self.missing = missing
        self.tables = tables
        summary = tables.get("summary")
        self.summary = [] if summary is None else [
            [r[k] for k in SUMMARY_HEAD] for r in summary.to_pylist()]

    def counts(self) -> str:
        tally = Counter(r["verdict"] for r in self.findings)
        return ", ".join(f"{tally.get(v, 0)} {v}" for v in VERDICTS)

    def task_tables(self, task: str) -> list[tuple[str, tuple[str, ...], list[list[str]]]]:
        """(title, header, rows) of the thesis tables set beside the measured ones."""
        if task == "foraging":
            return [("Tables 6.3 and 6.4: the laboratory (10 x 5 m, 20 attractors) against "
                     "the simulated lab arena", LAB_HEAD, _lab_rows(self.tables))]
        if task == "soccer":
            return [("Table 7.3: performance and diversity of the learning soccer teams",
                     SOCCER_HEAD, _soccer_rows(self.tables)),
                    (calibration.TITLE, calibration.REPORT_HEAD,
                     calibration.report_rows(self.tables.get(calibration.TABLE)))]
        return []

    # --- HTML ---------------------------------------------------------------------------------

    def html(self) -> str:
        e = html.escape
        parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
                 f"<title>Report: {e(self.title())}</title><style>{CSS}</style></head><body>",
                 f"<h1>Report: {e(self.title())}</h1>",
                 f"<p>{e(self.subtitle())}</p>",
                 f"<h2 id='findings'>Findings</h2><p>{e(self.counts())}. The verdicts are "
                 "computed from the data (rules: <code>pipeline/results/verdicts.py</code>); "
                 "query them with <code>pipeline query FOLDER \"SELECT * FROM findings\""
                 "</code>.</p>",
                 _findings_html(self.findings)]
        parts.append("<h2 id='missing'>Missing</h2>")
        parts.append("<ul>" + "".join(f"<li>{e(m)}</li>" for m in self.missing) + "</ul>"
                     if self.missing else "<p>Nothing: every figure is drawn.</p>")
        for task, heading in TASKS:
            parts.append(f"<h2 id='{task}'>{e(heading)}</h2>")
            for d in self._drawn(task):
                parts.append(self._html_figure(d))
            for title, head, rows in self.task_tables(task):
                parts.append(f"<h3>{e(title)}</h3>" + (_html_table(head, rows) if rows else
                                                       "<p>No rows in this study.</p>"))
        parts.append("<h2 id='table-9-2'>Table 9.2: the tasks and their key results</h2>")
        parts.append(_html_table(SUMMARY_HEAD, self.summary) if self.summary
                     else "<p>No rows in this study.</p>")
        parts.append("</body></html>")
        return "\n".join(parts)

    def _drawn(self, task: str) -> list[figures.Drawn]:
        return [d for d in self.drawn if d.task == task and d.figure is not None]

    def _html_figure(self, d: figures.Drawn) -> str:
        e = html.escape
        held = figures.figure_data(d.figure)
        data = base64.b64encode(self.pngs[d.number]).decode()
        label = d.number if d.number.startswith("castes") else f"Figure {d.number}"
        return (f"<figure data-figure='{e(d.number)}' data-points='{held['points']}' "
                f"data-nonempty='{str(held['nonempty']).lower()}'>"
                f"<img alt='{e(label)}: {e(d.title)}' src='data:image/png;base64,{data}'>"
                f"<figcaption><b>{e(label)}: {e(d.title)}.</b> Thesis: <i>{e(d.caption)}</i>"
                f"<br>Thesis states: {e(d.thesis)}<br>Measured: {e(d.measured)}"
                f"</figcaption></figure>")

    # --- Markdown -----------------------------------------------------------------------------

    def markdown(self) -> str:
        lines = [f"# Report: {self.title()}", "", self.subtitle(), "", "## Findings", "",
                 f"{self.counts()}. The verdicts are computed from the data (rules: "
                 "`pipeline/results/verdicts.py`).", "",
                 _md_table(FINDING_COLUMNS, [finding_line(r) for r in self.findings]), "",
                 "## Missing", ""]
        lines += [f"- {m}" for m in self.missing] or ["Nothing: every figure is drawn."]
        for task, heading in TASKS:
            lines += ["", f"## {heading}", ""]
            for d in self._drawn(task):
                label = d.number if d.number.startswith("castes") else f"Figure {d.number}"
                lines += [f"### {label}: {d.title}", "",
                          f"![{label}](figures/{_slug(d.number)}.png)", "",
                          f"Thesis: *{d.caption}*", "", f"Thesis states: {d.thesis}", "",
                          f"Measured: {d.measured}", ""]
            for title, head, rows in self.task_tables(task):
                lines += [f"### {title}", "", _md_table(head, rows) if rows
                          else "No rows in this study.", ""]
        lines += ["", "## Table 9.2: the tasks and their key results", "",
                  _md_table(SUMMARY_HEAD, self.summary) if self.summary
                  else "No rows in this study."]
        return "\n".join(lines) + "\n"

    def title(self) -> str:
        return str(self.manifest.get("study", "study"))

    def subtitle(self) -> str:
        plan = self.manifest["plan"]
        trials = sum(len(b["worlds"]) * b["trials"] for b in plan["batches"])
        return (f"{trials:,} trials planned in {len(plan['batches'])} batches; code "
                f"{self.manifest.get('code_version', '?')}; folder created "
                f"{self.manifest.get('created', '?')}.")


def _html_table(head: tuple[str, ...], rows: list[list], verdicts: bool = False) -> str:
    e = html.escape
    out = ["<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in head) +
           "</tr></thead><tbody>"]
    for row in rows:
        cells = []
        for h, value in zip(head, row, strict=True):
            css = f" class='{value.replace(' ', '-')}'" if verdicts and h == "verdict" else ""
            cells.append(f"<td{css}>{e(str(value))}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    return "".join(out) + "</tbody></table>"


def _findings_html(rows: list[dict]) -> str:
    """The findings table: a short row per claim, its full comparison folded in a details
    element in the row below."""
    e = html.escape
    out = ["<table class='findings'><thead><tr>" +
           "".join(f"<th>{e(h)}</th>" for h in FINDING_COLUMNS) + "</tr></thead><tbody>"]
    for row in rows:
        cells = finding_line(row)
        css = str(row["verdict"]).replace(" ", "-")
        out.append("<tr>" + "".join(
            f"<td class='{css}'>{e(v)}</td>" if h == "verdict" else f"<td>{e(v)}</td>"
            for h, v in zip(FINDING_COLUMNS, cells, strict=True)) + "</tr>")
        details = "".join(f"<dt>{e(label)}</dt><dd>{e(str(row[key]))}</dd>"
                          for label, key in FINDING_DETAILS if row.get(key))
        out.append(f"<tr class='details'><td colspan='{len(FINDING_COLUMNS)}'><details>"
                   f"<summary>{e(str(row['id']))}: the full comparison</summary><dl>{details}"
                   "</dl></details></td></tr>")
    return "".join(out) + "</tbody></table>"


def _md_table(head: tuple[str, ...], rows: list[list]) -> str:
    def cell(value: object) -> str:
        return str(value).replace("|", "\\|").replace("\n", " ")
    return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
                      *("| " + " | ".join(cell(v) for v in row) + " |" for row in rows)])


CSS = """
body { font-family: sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.5em; vertical-align: top; text-align: left; }
th { background: #f0f0f0; }
td.reproduced { background: #d8f0d8; }
td.not-reproduced { background: #f5d0d0; }
td.undetermined { background: #eeeeee; }
tr.details td { border-top: none; padding: 0 0.5em 0.3em; }
details summary { cursor: pointer; color: #555; }
dl { margin: 0.3em 0; } dt { font-weight: bold; } dd { margin: 0 0 0.3em 1em; }
figure { margin: 2em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; }
"""
