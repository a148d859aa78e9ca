"""The report's glossary (`pipeline.results.glossary`): every event kind and soccer
abbreviation explained, in the words the replays and tables use."""

from __future__ import annotations

from pathlib import Path

from learners import soccer as soccer_learner
from pipeline.contract import EVENT_KINDS
from pipeline.results import glossary
from pipeline.store.mcap_writer import _event_text
from sim.tasks import foraging, soccer


def test_every_event_kind_is_explained_once_in_its_written_form() -> None:
    assert [kind for kind, _, _ in glossary.EVENTS] == list(EVENT_KINDS)
    behaviours, kinds = list(foraging.BEHAVIOURS), ["red", "blue"]
    written = {"pickup": (3, 0), "drop": (3, 0), "delivery": (3, 0), "switch": (0, 2),
               "policy_change": (5, 4), "goal": (1, 0), "own_goal": (-1, 0), "kick": (0, 0),
               "shot_clock_reset": (0, 0), "stall_reset": (0, 0), "crossing": (41250, 0)}
    for kind, text, meaning in glossary.EVENTS:
        assert _event_text(kind, *written[kind], behaviours, kinds) == text
        assert meaning


def test_the_soccer_abbreviations_are_the_policy_names_assemblages() -> None:
    names = {short: full for short, full, _ in glossary.ABBREVIATIONS}
    for k, short in enumerate(("mtb", "gbb", "mtbf")):
        assert names[short] == soccer.BEHAVIOURS[k]
    for policy in ((1, 0), (1, 2), (1, 1)):  # forward, goalie, mid-back
        assert soccer_learner.policy_name(policy) in names
    assert soccer_learner.policy_name((0, 2)) == "mtb/mtbf"  # the X/Y form


def test_add_to_puts_it_before_the_pages_end_and_after_the_markdown(tmp_path: Path) -> None:
    page, md = tmp_path / "index.html", tmp_path / "report.md"
    page.write_text("<html><body><h1>R</h1></body></html>")
    md.write_text("# R\n")
    glossary.add_to(page, md)
    text = page.read_text()
    assert text.startswith("<html><body><h1>R</h1><h2 id='glossary'>Glossary</h2>")
    assert text.endswith("</body></html>") and "<td>kick a=0 b=0</td>" in text
    assert md.read_text().startswith("# R\n\n## Glossary\n")
    assert "| mtbf | move_to_backfield |" in md.read_text()
