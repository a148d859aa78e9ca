"""The `sensitivity` table's measures (pipeline.results.sensitivity) on hand-made curves."""

import numpy as np
import pyarrow as pa

from pipeline.results import sensitivity
from pipeline.store import arrow_schemas


def test_trial_90_is_the_first_smoothed_trial_at_90_percent_of_the_late_level():
    curve = np.concatenate([np.zeros(20), np.full(80, 10.0)])
    # the 10-trial trailing mean first reaches 9 when nine of its ten trials are at 10
    assert sensitivity.trial_90(curve, 10.0) == 28
    assert sensitivity.trial_90(np.full(50, 10.0), 10.0) == 9  # there from the start
    assert sensitivity.trial_90(np.zeros(50), 10.0) is None
    assert sensitivity.trial_90(curve, 0.0) is None
    # a cost (movement's -ms): 200 s, then 100 s from trial 20; within 111.1 s of the late
    # 100 s when nine of ten trailing trials are at 100 s (mean 110 s)
    cost = np.concatenate([np.full(20, -200_000.0), np.full(80, -100_000.0)])
    assert sensitivity.trial_90(cost, -100_000.0) == 28
    assert sensitivity.trial_90(np.full(50, -200_000.0), -100_000.0) is None


def _group(condition, learning):
    return {"task": "foraging", "experiment": "e", "condition": condition, "sweep": "{}",
            "learning": learning, "team_size": 2}


def test_a_learning_group_gets_its_windows_and_a_hand_coded_one_its_mean():
    trials = 120
    perf = np.where(np.arange(trials) < 60, 2.0, 8.0)
    curve = [{**_group("local", True), "trial": t, "runs": 2, "policy_changes": 100.0 - t / 2,
              "policy_changes_ci95": None, "policy_changes_per_robot": 0.0,
              "performance": float(perf[t]), "performance_ci95": None} for t in range(trials)]
    performance = [
        {**_group("local", True), "runs": 2, "trials": 240, "window": "all", "mean": 5.0,
         "ci95": 0.5, "low": 4.5, "high": 5.5},
        {**_group("homogeneous", False), "runs": 2, "trials": 20, "window": "all", "mean": 30.0,
         "ci95": 1.0, "low": 29.0, "high": 31.0},
    ]
    tables = {
        "performance": pa.Table.from_pylist(performance, schema=arrow_schemas.PERFORMANCE),
        "learning_curve": pa.Table.from_pylist(curve, schema=arrow_schemas.LEARNING_CURVE),
        "convergence": arrow_schemas.CONVERGENCE.empty_table(),
        "diversity": arrow_schemas.DIVERSITY.empty_table(),
    }
    rows = {r["condition"]: r for r in sensitivity.sensitivity_table(tables).to_pylist()}
    local, hand = rows["local"], rows["homogeneous"]
    assert local["early"] == 2.0 and local["late"] == 8.0 and local["early_ci95"] == 0.0
    assert local["trial_90"] == 68  # 60 + 9 - 1: nine of ten trailing trials at 8
    assert local["late_policy_changes"] == np.mean(100.0 - np.arange(70, 120) / 2)
    assert hand["early"] is None and hand["late"] == 30.0 and hand["late_ci95"] == 1.0
    assert local["variant"] == "e" and local["hierarchic_entropy"] is None
    assert local["findings_reproduced"] is None or "F1" not in local["findings_reproduced"]
