"""Tests of analysis.convergence on constructed policy-change records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.convergence import learning_curve, run_convergence, trials_to_convergence


def test_convergence_is_one_past_the_last_changing_trial():
    assert trials_to_convergence(np.array([5, 3, 0, 2, 0, 0])) == 4
    assert trials_to_convergence(np.array([5, 3, 1, 0])) == 3


def test_a_run_that_never_changes_has_converged_at_trial_zero():
    assert trials_to_convergence(np.zeros(10)) == 0


def test_a_run_still_changing_in_its_last_trial_has_not_converged():
    assert trials_to_convergence(np.array([0, 0, 0, 1])) is None
    assert trials_to_convergence(np.array([2])) is None


def test_shaped_reinforcement_example_of_6_5_2():
    # "converges to and remains at zero after 220 trials" (300 trials in all).
    changes = np.concatenate((np.linspace(40, 1, 220), np.zeros(80)))
    assert trials_to_convergence(changes) == 220


def test_mean_curves_converge_like_runs():
    assert trials_to_convergence(np.array([1.5, 0.25, 0.0])) == 2


def test_trials_to_convergence_rejects_bad_inputs():
    for bad in (np.zeros((2, 3)), np.zeros(0), np.array([1.0, -1.0]), np.array([np.nan, 0.0])):
        with pytest.raises(ValueError):
            trials_to_convergence(bad)


def test_run_convergence_of_every_run():
    changes = np.array([[3, 0, 0, 0], [1, 1, 1, 0], [0, 0, 0, 0], [0, 0, 0, 4]])
    assert run_convergence(changes) == [1, 3, 0, None]


def test_learning_curve_means_and_intervals_per_trial():
    changes = np.array([[10, 4, 0], [6, 2, 0], [8, 3, 0]], dtype=float)
    mean, half = learning_curve(changes)
    assert mean == pytest.approx([8.0, 3.0, 0.0])
    t = 4.302652729911275  # t_{0.975, 2}
    assert half == pytest.approx([t * 2.0 / math.sqrt(3), t * 1.0 / math.sqrt(3), 0.0])


def test_learning_curve_of_one_run_has_no_interval():
    mean, half = learning_curve(np.array([[4.0, 1.0, 0.0]]))
    assert mean == pytest.approx([4.0, 1.0, 0.0])
    assert np.all(np.isnan(half))


def test_learning_curve_needs_runs_by_trials():
    with pytest.raises(ValueError):
        learning_curve(np.zeros(5))
    with pytest.raises(ValueError):
        run_convergence(np.zeros((0, 5)))
