"""Vectorised Q-learner (thesis 2.3.2, SPEC.md section 6) on hand-computed updates."""

import numpy as np
import pytest

from learners.qlearning import QLearners, QParams


def learners(q, epsilon=0.0, **kw):
    q = np.array(q, dtype=float)
    eps = np.full(q.shape[:2], epsilon)
    lrn = QLearners(q, eps, QParams(**kw))
    T = 10
    lrn.begin_trial(np.ones((T,) + eps.shape), np.zeros((T,) + eps.shape, dtype=np.int64))
    return lrn


def test_greedy_ties_go_to_the_lowest_index():
    lrn = learners([[[[0.0, 1.0, 1.0], [2.0, 2.0, 0.0]]]])
    a, _ = lrn.act(0, np.array([[0]]), np.zeros((1, 1)))
    assert a[0, 0] == 1
    assert lrn.greedy_policy()[0, 0].tolist() == [1, 0]


def test_update_formula_and_query_on_state_change():
    lrn = learners(np.zeros((1, 1, 2, 2)))
    lrn.act(0, np.array([[0]]), np.zeros((1, 1)))  # first query: select only
    a, ch = lrn.act(1, np.array([[0]]), np.full((1, 1), 5.0))  # same state: no query
    assert ch is None and lrn.q.sum() == 0
    lrn.q[0, 0, 1] = [0.0, 10.0]
    a, ch = lrn.act(2, np.array([[1]]), np.full((1, 1), -1.0))
    # Q(0, 0) <- 0.8 * 0 + 0.2 * (-1 + 0.8 * 10) = 1.4
    assert lrn.q[0, 0, 0, 0] == pytest.approx(1.4)
    assert a[0, 0] == 1
    assert ch is None or len(ch.b) == 0  # greedy action of state 0 stayed 0 (1.4 > 0)


def test_policy_change_is_counted_when_the_greedy_action_flips():
    lrn = learners([[[[0.0, 0.1], [0.0, 0.0]]]])
    lrn.act(0, np.array([[0]]), np.zeros((1, 1)))
    assert lrn.action[0, 0] == 1
    _, ch = lrn.act(1, np.array([[1]]), np.full((1, 1), -1.0))
    # Q(0, 1) <- 0.8 * 0.1 + 0.2 * (-1) = -0.12 < 0: greedy action of state 0 becomes 0
    assert ch.state.tolist() == [0] and ch.action.tolist() == [0]
    assert lrn.changes[0, 0] == 1


def test_terminal_update_uses_the_last_reward_only():
    lrn = learners([[[[0.0, 0.0], [0.0, 9.0]]]])
    lrn.act(0, np.array([[1]]), np.zeros((1, 1)))
    lrn.end_trial(np.full((1, 1), 2.0))
    # Q(1, 1) <- 0.8 * 9 + 0.2 * 2 = 7.6 (no bootstrap)
    assert lrn.q[0, 0, 1, 1] == pytest.approx(7.6)


def test_epsilon_decays_at_every_query_and_explores():
    q = np.zeros((1, 2, 3, 4))
    lrn = QLearners(q, np.full((1, 2), 0.1), QParams())
    u = np.zeros((5, 1, 2))
    u[:, 0, 1] = 0.5  # robot 1 never explores
    explore = np.full((5, 1, 2), 3)
    lrn.begin_trial(u, explore)
    a, _ = lrn.act(0, np.array([[0, 0]]), np.zeros((1, 2)))
    assert a.tolist() == [[3, 0]]
    assert lrn.epsilon == pytest.approx(np.array([[0.099, 0.099]]))
    lrn.act(1, np.array([[0, 1]]), np.zeros((1, 2)))  # only robot 1 queried
    assert lrn.epsilon == pytest.approx(np.array([[0.099, 0.099 * 0.99]]))


def test_query_every_step_option():
    lrn = learners(np.zeros((1, 1, 2, 2)), query="every")
    lrn.act(0, np.array([[0]]), np.zeros((1, 1)))
    lrn.act(1, np.array([[0]]), np.full((1, 1), 1.0))
    assert lrn.q[0, 0, 0, 0] == pytest.approx(0.2)


def test_uniform_initial_tables_are_in_range():
    rngs = [np.random.default_rng(i) for i in range(3)]
    q = QLearners.initial_tables(rngs, 2, 4, 3, "uniform")
    assert q.shape == (3, 2, 4, 3) and q.min() >= -1 and q.max() < 1
    assert not np.array_equal(q[0], q[1])
    assert QLearners.initial_tables(rngs, 2, 4, 3, "zero").sum() == 0
