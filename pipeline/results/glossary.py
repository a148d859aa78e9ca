"""The report's glossary: what the event texts of the replays and `events` table, and the
behaviour abbreviations of the soccer policies, mean (README, "Reading the results").

Event kinds and their columns a, b: `pipeline.contract.EVENT_KINDS`; texts as the replays' `/events`
log shows them: `pipeline.store.mcap_writer._event_text`; abbreviations: Table 7.2's mtb, gbb,
mtbf (`learners.soccer.policy_name`).
"""

from __future__ import annotations

import html as html_text
from pathlib import Path

from pipeline.store.folder import write_atomic

EVENTS = (
    ("pickup", "pickup object 3 (red)", "foraging: a robot grasped attractor 3, a red one "
     "(a: the attractor's index, b: its colour)"),
    ("drop", "drop object 3 (red)", "foraging: a robot let go of an attractor outside its bin"),
    ("delivery", "delivery object 3 (red)", "foraging: an attractor delivered into the bin of "
     "its colour (thesis 6.1.2's performance counts these)"),
    ("switch", "switch wander -> acquire_red", "a robot's active behaviour changed (a: the old "
     "behaviour, b: the new one)"),
    ("policy_change", "policy change: state 5 -> deliver_red", "a learner's greedy action in "
     "perceptual state a changed to behaviour b (thesis 6.3's policy changes)"),
    ("goal", "goal a=1 b=0", "soccer: a goal; a = +1 scored by the experimental team, -1 "
     "conceded (robot: the scorer's team-mate closest to the ball, -1 if none)"),
    ("own_goal", "own_goal a=-1 b=0", "soccer: a goal put into a team's own net; a as for goal"),
    ("kick", "kick a=0 b=0", "soccer: a robot kicked the ball (a kicking behaviour, the ball "
     "within reach of its kick spot); a and b unused"),
    ("shot_clock_reset", "shot_clock_reset a=0 b=0", "soccer: the ball put back on the centre "
     "after 60 s without a goal (robot -1)"),
    ("stall_reset", "stall_reset a=0 b=0", "soccer: the ball put back on the centre once it "
     "has all but stopped (robot -1)"),
    ("crossing", "crossing a=41250 b=0", "movement: a robot crossed the finish line (a: its "
     "crossing time in ms, b: its place, 0 = first across)"),
)
"""(kind, its text as written, what it means) of every event kind."""

ABBREVIATIONS = (
    ("mtb", "move_to_ball", "soccer assemblage (Table A.2): go to the ball; kicks"),
    ("gbb", "get_behind_ball", "soccer assemblage (Table A.2): get behind the ball (farther "
     "than the ball from the goal it attacks); never kicks"),
    ("mtbf", "move_to_backfield", "soccer assemblage (Table A.2): move towards the back of the "
     "field; kicks"),
    ("forward", "gbb / mtb", "a soccer policy (Table 7.1): gbb when not behind the ball, mtb "
     "when behind it"),
    ("goalie", "gbb / mtbf", "a soccer policy (Table 7.1): gbb when not behind the ball, mtbf "
     "when behind it"),
    ("mid-back", "gbb / gbb", "a soccer policy (7.4.3): always get_behind_ball"),
    ("always-X, X/Y", "", "other soccer policies: X in both perceptual states, or X when not "
     "behind the ball and Y when behind it"),
)
"""(abbreviation, what it stands for, what it does) of the behaviour and policy names."""


def markdown() -> str:
    """The glossary as a Markdown section."""
    lines = ["## Glossary", "", "Events (the `events` table's kinds, as the replays' `/events` "
             "log writes them):", "", "| kind | text | meaning |", "|---|---|---|"]
    lines += [f"| {k} | `{t}` | {m} |" for k, t, m in EVENTS]
    lines += ["", "Behaviour and policy names:", "", "| name | stands for | meaning |",
              "|---|---|---|"]
    lines += [f"| {k} | {t} | {m} |" for k, t, m in ABBREVIATIONS]
    return "\n".join(lines) + "\n"


def html() -> str:
    """The glossary as an HTML section."""
    e = html_text.escape

    def table(head: tuple[str, ...], rows: tuple[tuple[str, str, str], ...]) -> str:
        cells = "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>"
                        for row in rows)
        return ("<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in head)
                + f"</tr></thead><tbody>{cells}</tbody></table>")

    return ("<h2 id='glossary'>Glossary</h2><p>Events (the <code>events</code> table's kinds, "
            "as the replays' <code>/events</code> log writes them):</p>"
            + table(("kind", "text", "meaning"), EVENTS)
            + "<p>Behaviour and policy names:</p>"
            + table(("name", "stands for", "meaning"), ABBREVIATIONS))


def add_to(page: Path, markdown_file: Path) -> None:
    """Append the glossary to a written report: before the page's closing tags, at the end of
    its Markdown."""
    text = page.read_text()
    end = text.rfind("</body>")
    end = len(text) if end < 0 else end
    write_atomic(page, (text[:end] + html() + "\n" + text[end:]).encode())
    write_atomic(markdown_file, (markdown_file.read_text() + "\n" + markdown()).encode())
