"""The movement table (analysis.movement): last-50-trial windows in seconds, timeouts,
compositions of the formations held (thesis 8.4-8.6)."""

from __future__ import annotations

import json

from analysis import movement
from sim.tasks import movement as task


def test_formation_names_follow_the_task() -> None:
    assert movement.FORMATIONS == task.BEHAVIOURS


def test_the_last_fifty_trials_in_seconds_and_the_mixes_held() -> None:
    runs = [{"run_id": f"r{i}", "experiment": "e", "condition": "local", "sweep": "{}",
             "learning": True, "team_size": 2} for i in range(2)]
    trials = [{"run_id": f"r{i}", "trial": k, "team_time_ms": 200_000.0 if k < 10 else 100_000.0,
               "timeouts": int(k == 59), "collisions": 2,
               "robot_metrics_json": json.dumps({"formation": [2, 3 if i else 2]})}
              for i in range(2) for k in range(60)]
    (row,) = movement.table_rows(runs, trials, {"r0": 0.0, "r1": 1.0})
    assert row["window"] == "last 50 trials of each run"
    assert row["team_time_s"] == 100.0 and row["timeout_share"] == 0.02
    assert row["timeouts"] == 2  # trial 59 of each of the two runs
    assert row["entropy"] == 0.5 and row["collisions"] == 2.0
    assert row["compositions"] == "1 column + 1 no_formation (1 runs); 2 column (1 runs)"
