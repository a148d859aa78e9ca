"""The report: every thesis figure redrawn with its data (checked through matplotlib's own
objects), what a partial study lacks, the castes over h, and the page and Markdown written into
a study folder (`pipeline report`)."""

from __future__ import annotations

import base64
import json
import re
import shutil

import numpy as np
import pytest
import result_tables as rt
from matplotlib.collections import LineCollection
from matplotlib.container import ErrorbarContainer
from typer.testing import CliRunner

from analysis import diversity
from pipeline.cli import app
from pipeline.results import figures, findings
from pipeline.results.report import write_report
from pipeline.store import integrity
from pipeline.store.folder import Store

FIGURE_6_15 = np.array([[0.000, 0.196, 0.203, 0.571], [0.196, 0.000, 0.378, 0.586],
                        [0.203, 0.378, 0.000, 0.199], [0.571, 0.586, 0.199, 0.000]])


@pytest.fixture(scope="module")
def drawn() -> dict[str, figures.Drawn]:
    return {d.number: d for d in figures.draw_all(rt.everything())}


def test_every_thesis_figure_is_drawn_with_data(drawn):
    for spec in figures.CATALOGUE:
        d = drawn[spec.number]
        assert d.figure is not None, (spec.number, d.missing)
        held = figures.figure_data(d.figure)
        assert held["points"] > 0 and held["nonempty"], spec.number
        for ax in d.figure.axes:
            assert ax.get_xlabel() and ax.get_ylabel(), spec.number
            assert ax.get_legend() is not None, spec.number
    assert drawn["6.7"].png()[:8] == b"\x89PNG\r\n\x1a\n"
    castes = [n for n in drawn if n.startswith("castes")]
    assert len(castes) == 9  # three foraging rewards, two movement, four soccer experiments


def test_figure_6_7_plots_the_means_with_their_intervals(drawn):
    ax = drawn["6.7"].figure.axes[0]
    series = {c.get_label(): c for c in ax.containers if isinstance(c, ErrorbarContainer)}
    assert set(series) == {"homogeneous", "territorial", "colour"}
    x, y = (np.asarray(v, dtype=float) for v in series["territorial"].lines[0].get_data())
    assert np.allclose(np.round(x), range(2, 9)) and np.allclose(y, [20.0 + n for n in range(2, 9)])
    bars = series["territorial"].lines[2][0].get_segments()
    assert [seg[1, 1] - seg[0, 1] for seg in bars] == pytest.approx([2.0] * 7)  # +- 1.0
    assert ax.get_xlabel() == "robots per team"
    lo, hi = ax.get_ylim()
    assert lo < 21.0 and hi > 38.0


def test_gamma_and_movement_figures_use_their_axes(drawn):
    ax = drawn["7.4"].figure.axes[0]
    (bars,) = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert list(bars.lines[0].get_xdata()) == [0.1, 0.4, 0.7, 1.0]
    assert ax.get_xlabel() == "gamma"
    ax = drawn["8.9"].figure.axes[0]
    labels = {c.get_label() for c in ax.containers}
    assert labels == {"R_local", "R_global", "column (fixed)"}
    assert len(drawn["8.10"].figure.axes) == 3  # 1, 2 and 8 robots, as the thesis
    curve = drawn["6.12"].figure.axes[0].lines
    assert {ln.get_label() for ln in curve} == {
        "R_local, 8 robots", "R_global, 8 robots", "R_shaped, 8 robots",
        "thesis: 0 after 220 (R_shaped), 290 (R_global)", "thesis: R_local about 5"}
    assert len(curve[0].get_xdata()) == 300
    marks = [ln for ln in curve if ln.get_label().startswith("thesis: 0")]
    assert list(marks[0].get_xdata()) == [220, 290] and list(marks[0].get_ydata()) == [0, 0]
    assert drawn["6.12"].figure.axes[0].get_ylabel() == "policy changes per robot per trial"
    gamma = {ln.get_label(): ln for ln in drawn["7.4"].figure.axes[0].lines}
    assert list(gamma["thesis: 0.0 at 0.1, 0.72 at 1.0"].get_ydata()) == [0.0, 0.72]


def test_a_counts_band_stops_at_zero(drawn):
    """Policy changes per robot: the fixture's curve falls to 0 with a +-0.5 interval, whose
    band must not reach below 0 (a count is never negative)."""
    ax = drawn["6.12"].figure.axes[0]
    lows = [p.get_paths()[0].vertices[:, 1].min() for p in ax.collections]
    assert lows and min(lows) >= 0.0


def test_a_partial_study_says_what_is_missing():
    hand_perf, hand_div = rt.hand_coded()
    got = {d.number: d for d in figures.draw_all(rt.bundle(hand_perf, hand_div))}
    assert got["6.7"].figure is not None and got["6.9"].figure is not None
    assert got["7.4"].figure is None
    assert got["7.4"].missing == "no RoboCup R_touch rows against the control team"
    assert got["6.12"].missing == "no foraging learning rows"
    assert not [n for n in got if n.startswith("castes")]


def test_castes_over_h_of_the_thesis_example():
    levels = {round(h, 3): (castes, H) for h, castes, H in figures.caste_levels(FIGURE_6_15)}
    assert levels[0.0] == ([[0], [1], [2], [3]], 2.0)
    assert levels[0.199] == ([[0, 1], [2, 3]], 1.0)  # h = 0.2 (docs/model.md section 7, erratum 3)
    assert levels[0.203][0] == [[0, 1], [0, 2], [2, 3]]
    run = {"run_id": "foraging.learning.shaped.n4.w0", "task": "foraging",
           "experiment": "learning", "condition": "shaped", "team_size": 4,
           "hierarchic_entropy": diversity.hierarchic_social_entropy(FIGURE_6_15),
           "difference_json": json.dumps(FIGURE_6_15.tolist()), "policy_names_json": None}
    d = figures.dendrogram(run)
    top, bottom = d.figure.axes
    (links,) = [c for c in top.collections if isinstance(c, LineCollection)]
    assert len(links.get_segments()) == 3  # four robots join in three links
    heights = sorted(max(seg[:, 1]) for seg in links.get_segments())
    assert heights == pytest.approx([0.196, 0.199, 0.586])  # complete linkage
    (step, _) = bottom.patches
    values, edges = step.get_data().values, step.get_data().edges
    assert float(np.sum(values * np.diff(edges))) == pytest.approx(run["hierarchic_entropy"])
    assert "h 0.199: {0,1} {2,3} (H 1)" in d.measured


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """A small study folder with its report written."""
    root = tmp_path_factory.mktemp("tiny")
    rt.small_study(root)
    return root, write_report(str(root))


def test_the_report_of_a_small_study(study):
    root, written = study
    page = written.html.read_text()
    assert page.startswith("<!DOCTYPE html>") and "<h1>Report: tiny</h1>" in page
    assert page.index("id='findings'") < page.index("id='foraging'")
    for claim in findings.CLAIMS:
        assert f"<td>{claim.id}</td>" in page
    assert "<td class='reproduced'>reproduced</td>" in page  # F2: 0 and 1.0 at 2 robots
    assert "experiments not reduced yet (the run has not finished them): soccer-x" in page
    assert "Figure 7.4 (RoboCup soccer: score difference by gamma): not drawn" in page
    sources = re.findall(r"(?:src|href)=['\"]([^'\"]+)", page)
    assert sources and all(s.startswith("data:image/png;base64,") for s in sources)
    figures_on_page = re.findall(r"<figure data-figure='([^']+)' data-points='(\d+)' "
                                 r"data-nonempty='true'>", page)
    assert {n for n, _ in figures_on_page} >= {"6.7", "6.9", "6.12", "6.13"}
    assert all(int(points) > 0 for _, points in figures_on_page)
    for src in sources:
        assert base64.b64decode(src.split(",", 1)[1])[:4] == b"\x89PNG"

    markdown = written.markdown.read_text()
    linked = re.findall(r"!\[[^\]]*\]\((figures/[^)]+)\)", markdown)
    assert len(linked) == len(figures_on_page) == len(written.figures)
    assert all((written.markdown.parent / path).is_file() for path in linked)
    assert "| F1 |" in markdown and "## Table 9.2" in markdown
    # derived files are neither strays nor damage
    store = Store(root)
    assert integrity.inspect(store, integrity.planned_batches(store), hashes=True).clean


def test_the_report_command(study, tmp_path):
    root, _ = study
    result = CliRunner().invoke(app, ["report", str(root)])
    assert result.exit_code == 0, result.output
    assert f"Report: {root / 'report' / 'index.html'}" in result.output
    result = CliRunner().invoke(app, ["report", str(tmp_path)])
    assert result.exit_code == 2
    assert f"{tmp_path}: not a study folder (no manifest.json)" in result.output
    damaged = tmp_path / "damaged"
    shutil.copytree(root, damaged)
    (damaged / "tables" / "parts" / "hand-coded" / "diversity.parquet").unlink()
    result = CliRunner().invoke(app, ["report", str(damaged)])
    assert result.exit_code == 2 and "diversity.parquet: missing" in result.output


def test_an_unfinished_study_is_reported_from_its_parts(study, tmp_path):
    """Before the study's last reduction only the experiments' parts exist: the report is
    built from them."""
    root, _ = study
    unfinished = tmp_path / "unfinished"
    shutil.copytree(root, unfinished)
    Store(unfinished).unmark_reduced("study")
    for path in (unfinished / "tables").glob("*.*"):
        path.unlink()
    page = write_report(str(unfinished)).html.read_text()
    assert "<td class='reproduced'>reproduced</td>" in page
    assert "<figure data-figure='6.7'" in page
    assert "experiments not reduced yet (the run has not finished them): soccer-x" in page
