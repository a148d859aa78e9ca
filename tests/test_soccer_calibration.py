"""The soccer_calibration table (analysis.soccer_calibration): the fixed RoboCup teams beside
SoccerBots' numbers (analysis.soccer_oracle, teambots/reference/summary.txt), hand-computed."""

from __future__ import annotations

import json

import pytest

from analysis import soccer_calibration as cal
from analysis import soccer_oracle
from pipeline import tasks


def _run(run_id: str, team: str, learning: bool = False, domain: str = "robocup") -> dict:
    params = {"opponent": "control", "domain": domain, "touch_gamma": 1.0, "dt": 0.05}
    return {"run_id": run_id, "experiment": "cal", "condition": team, "sweep": "{}",
            "learning": learning, "trials": 2, "params_json": json.dumps(params)}


def _game(run_id: str, k: int, gf: int, ga: int, own: int = 0, stall: int = 0) -> dict:
    return {"run_id": run_id, "trial": k, "performance": float(gf - ga), "steps": 2400,
            "goals_for": gf, "goals_against": ga, "own_goals_for": own, "own_goals_against": 0,
            "shot_clock_resets": 0, "stall_resets": stall, "capped": 0}


def test_control_against_itself_per_minute_shares_and_the_oracles_interval() -> None:
    runs = [_run("c", "control"), _run("learner", "touch", learning=True),
            _run("s", "control", domain="simplified")]
    games = [_game("c", 0, 1, 0, own=1, stall=10), _game("c", 1, 0, 0, stall=12),
             _game("c", 2, 1, 1, stall=11), _game("c", 3, 0, 0, stall=9),
             _game("learner", 0, 5, 0), _game("s", 0, 5, 5)]
    rows = {r["measure"]: r for r in cal.table_rows(runs, games, {})}
    assert set(rows) == {"goals_per_minute_west", "goals_per_minute_east", "own_goal_share",
                         "nil_nil_share", "stall_resets_per_minute",
                         "shot_clock_resets_per_minute"}
    west = rows["goals_per_minute_west"]
    assert west["games"] == 4  # the learner and the simplified games are not calibration rows
    assert west["value"] == pytest.approx(2 / 8)  # 2 goals in 4 two-minute games
    assert west["soccerbots"] == 0.3299
    assert west["soccerbots_ci95"] == pytest.approx(1.96 * 0.034 / 2.0008)
    assert west["inside"] is False  # |0.25 - 0.3299| = 0.080, beyond 1.96 x 0.017 = 0.033
    assert rows["goals_per_minute_east"]["value"] == pytest.approx(1 / 8)
    assert rows["goals_per_minute_east"]["inside"] is False
    assert rows["own_goal_share"]["value"] == pytest.approx(1 / 3)
    assert rows["nil_nil_share"]["value"] == pytest.approx(2 / 4)
    assert rows["nil_nil_share"]["value_ci95"] == pytest.approx(1.96 * (0.25 / 4) ** 0.5)
    assert rows["stall_resets_per_minute"]["value"] == pytest.approx(42 / 8)
    assert rows["stall_resets_per_minute"]["inside"] is True  # 5.25 beside 5.225 +- 0.14
    assert west["source"] == soccer_oracle.SOURCE == "teambots/reference/summary.txt"


def test_a_team_against_control_is_its_difference_a_game() -> None:
    games = [_game("f", 0, 0, 2), _game("f", 1, 0, 1), _game("f", 2, 1, 2), _game("f", 3, 0, 1)]
    (row,) = cal.table_rows([_run("f", "all_forward")], games, {})
    assert (row["measure"], row["value"], row["soccerbots"]) == ("difference_per_game", -1.25,
                                                                  -1.16)
    assert row["inside"] is True  # |-1.25 + 1.16| = 0.09, within 1.96 x 0.061 = 0.12
    games[0] = _game("f", 0, 1, 1)  # -0.75: 0.41 away
    (row,) = cal.table_rows([_run("f", "all_forward")], games, {})
    assert row["inside"] is False


def test_the_table_is_one_of_soccers_and_the_pipelines() -> None:
    assert tasks.result_tables()[cal.TABLE] is cal
    assert tasks.TASKS["soccer"].results_modules[-1] is cal


def test_the_reports_rows_say_inside_or_outside() -> None:
    import pyarrow as pa

    games = [_game("f", 0, 0, 2), _game("f", 1, 0, 1), _game("f", 2, 1, 2), _game("f", 3, 0, 1)]
    rows = cal.table_rows([_run("f", "all_forward")], games, {})
    (text,) = cal.report_rows(pa.Table.from_pylist(rows))
    assert text[:3] == ["all_forward", "difference_per_game", "4"]
    assert text[4] == "-1.16 ± 0.12" and text[5] == "yes"
    assert cal.report_rows(None) == []
