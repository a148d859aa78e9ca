"""The report as a reader's browser shows it: rendered in a real headless Chromium (Debian's
`chromium`, which `.ci/run` installs), the page loads with no console error, no failed load, no
broken or blank image, and every figure holds data; first a page built to fail shows that the
check can fail."""

from __future__ import annotations

import base64
import re
import textwrap

import headless_chromium
import pytest
import result_tables as rt
from conftest import run_pipeline

from pipeline.results import findings
from pipeline.results.report import write_report
from pipeline.results.verdicts import VERDICTS

pytestmark = pytest.mark.skipif(
    headless_chromium.executable() is None,
    reason="Chromium is not installed (Debian: apt-get install -y chromium; .ci/run installs it)")

TINY_STUDY = """
[study]
name = "report-tiny"
seed = 5
trace = "none"
segment_trials = 3

[[experiment]]
name = "hand-coded"
task = "foraging"
teams = ["homogeneous", "territorial", "colour"]
team_sizes = [1, 2]
worlds = 2
trials = 2
params = { trial_steps = 300 }

[[experiment]]
name = "learning"
task = "foraging"
rewards = ["local", "global", "shaped"]
team_sizes = [2]
worlds = 2
trials = 3
params = { trial_steps = 300 }

[[experiment]]
name = "soccer-simplified"
task = "soccer"
rewards = ["local", "global"]
team_sizes = [4]
worlds = 2
trials = 2
params = { domain = "simplified", goals_to_end = 2, step_cap = 600 }

[[experiment]]
name = "soccer-robocup-gamma"
task = "soccer"
rewards = ["touch"]
team_sizes = [5]
worlds = 2
trials = 2
params = { trial_seconds = 5.0 }

[experiment.sweep]
touch_gamma = [0.1, 1.0]

[[experiment]]
name = "movement-fixed"
task = "movement"
teams = ["line", "column"]
team_sizes = [2]
worlds = 1
trials = 2

[[experiment]]
name = "movement-learning"
task = "movement"
rewards = ["local"]
team_sizes = [1, 2]
worlds = 2
trials = 3
"""
"""Every task, hand-coded and learning, in some 20 s of simulation: the slow test's study."""


def _check_page(rendered: headless_chromium.Rendered) -> None:
    """The checks a reader's eye makes, on what Chromium showed."""
    assert rendered.errors == []
    page = rendered.page
    assert page["title"].startswith("Report: ")
    assert page["images"], "no figure on the page"
    for image in page["images"]:
        assert image["complete"] and image["width"] > 0 and image["height"] > 0, image["alt"]
        assert image["ink"] > 0.01, f"{image['alt']}: blank"
    assert len(page["figures"]) == len(page["images"])
    for figure in page["figures"]:
        assert figure["images"] == 1 and figure["points"] > 0 and figure["nonempty"], figure
        assert "Thesis:" in figure["caption"] and "Measured:" in figure["caption"]
    assert len(page["verdicts"]) == len(findings.CLAIMS)
    assert set(page["verdicts"]) <= set(VERDICTS)


def test_a_broken_page_fails_the_checks(tmp_path):
    blank = base64.b64encode(bytes.fromhex(
        "89504e470d0a1a0a0000000d4948445200000001000000010806000000"
        "1f15c4890000000d49444154789c63f8ffffff7f0009fb03fd2a86e38a0000000049454e44ae426082"
    )).decode()
    page = tmp_path / "broken.html"
    page.write_text(textwrap.dedent(f"""\
        <!DOCTYPE html><html><head><title>Report: broken</title></head><body>
        <figure data-figure="1" data-points="0" data-nonempty="false">
        <img alt="blank" src="data:image/png;base64,{blank}"></figure>
        <img alt="missing" src="missing.png">
        <script>console.error("boom")</script></body></html>"""))
    rendered = headless_chromium.render(page)
    assert any("boom" in e for e in rendered.errors)
    assert any("missing.png" in e for e in rendered.errors)
    images = {i["alt"]: i for i in rendered.page["images"]}
    assert images["missing"]["width"] == 0
    assert images["blank"]["width"] == 1 and images["blank"]["ink"] == 0.0
    with pytest.raises(AssertionError):
        _check_page(rendered)


def test_the_report_of_a_small_study_in_chromium(tmp_path):
    rt.small_study(tmp_path)
    written = write_report(str(tmp_path))
    rendered = headless_chromium.render(written.html)
    _check_page(rendered)
    numbers = {f["number"] for f in rendered.page["figures"]}
    assert {"6.7", "6.9", "6.12"} <= numbers


@pytest.mark.slow
def test_the_report_of_a_real_run_in_chromium(tmp_path):
    study = tmp_path / "report-tiny.toml"
    study.write_text(TINY_STUDY)
    done = run_pipeline("run", str(study), "--out", str(tmp_path), "--workers", "2",
                        timeout=600)
    assert done.returncode == 0, done.stdout
    (path,) = re.findall(r"^Report: (.+index\.html)$", done.stdout, re.M)
    rendered = headless_chromium.render(tmp_path / "report-tiny" / "report" / "index.html")
    assert path == str(tmp_path / "report-tiny" / "report" / "index.html")
    _check_page(rendered)
    numbers = {f["number"] for f in rendered.page["figures"]}
    assert {"6.7", "6.9", "6.10", "6.12", "7.2", "7.4", "7.7", "8.8", "8.9", "8.10"} <= numbers
    assert any(n.startswith("castes soccer") for n in numbers)
