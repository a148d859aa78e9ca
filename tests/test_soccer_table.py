"""Table 7.3's reduction (analysis.soccer): the thesis's windows, means and intervals, game
statistics and the thesis's own numbers beside (thesis 7.4-7.6)."""

from __future__ import annotations

import json

import pytest

from analysis import soccer


def _run(run_id: str, condition: str, opponent: str, domain: str, gamma: float,
         trials: int) -> dict:
    params = {"opponent": opponent, "domain": domain, "touch_gamma": gamma, "dt": 0.1}
    return {"run_id": run_id, "experiment": "e", "condition": condition, "sweep": "{}",
            "learning": True, "trials": trials, "params_json": json.dumps(params)}


def _trial(run_id: str, k: int, gf: int, ga: int, steps: int = 1200) -> dict:
    return {"run_id": run_id, "trial": k, "performance": float(gf - ga), "steps": steps,
            "goals_for": gf, "goals_against": ga, "own_goals_for": 0, "own_goals_against": 1,
            "shot_clock_resets": 2, "stall_resets": 0, "capped": 0}


def test_against_a_human_designed_team_only_the_last_ten_trials_count() -> None:
    runs = [_run(f"r{i}", "touch", "dteam", "robocup", 1.0, 30) for i in range(2)]
    trials = [_trial(f"r{i}", k, 1 if k >= 20 else 0, 0 if k >= 20 else 3)
              for i in range(2) for k in range(30)]
    (row,) = soccer.table_rows(runs, trials, {"r0": 1.0, "r1": 2.0})
    assert row["window"] == "last 10 trials of each run"
    assert row["performance"] == 1.0 and row["performance_ci95"] == 0.0
    assert row["entropy"] == 1.5
    assert (row["thesis_performance"], row["thesis_entropy"]) == (0.5, 1.9)
    assert row["goals_per_minute"] == pytest.approx(1 / 2)  # one goal per 2-minute trial
    assert row["own_goals"] == 1.0 and row["shot_clock_resets"] == 2.0


def test_the_gamma_sweep_and_simplified_games_average_every_trial() -> None:
    runs = [_run("g", "touch", "control", "robocup", 0.1, 4),
            _run("s", "local", "control", "simplified", 1.0, 4)]
    trials = [_trial("g", k, k % 2, 0) for k in range(4)]
    trials += [_trial("s", k, 4, 6, steps=2400) for k in range(4)]
    rows = {r["condition"]: r for r in soccer.table_rows(runs, trials, {})}
    assert rows["touch"]["window"] == "all 4 games" and rows["touch"]["performance"] == 0.5
    assert rows["touch"]["thesis_performance"] == 0.0  # Table 7.3: R_touch, gamma = 0.1
    assert rows["local"]["performance"] == -2.0 and rows["local"]["thesis_performance"] == -2.0
    assert rows["local"]["goals_per_minute"] == pytest.approx(10 / 4)
    assert rows["local"]["entropy"] is None  # no diversity given
