"""Vectorised Q-learner (thesis 2.3.2, docs/model.md section 6) on hand-computed updates."""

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


def test_step_selector_queries_on_reward_change_and_after_max_steps():
    """Clay's i_StepLearner_id: same state, but a changed reward or too long in one state."""
    lrn = learners([[[[0.0, 0.0]]]], query="step", query_max_steps=3, alpha=0.5, gamma=0.0)
    s = np.array([[0]])
    lrn.act(0, s, np.zeros((1, 1)))  # first query: select only
    lrn.act(1, s, np.zeros((1, 1)))  # same state, same reward, 1 <= 0 + 3: no query
    assert lrn.q[0, 0, 0, 0] == 0.0
    lrn.act(2, s, np.full((1, 1), 4.0))  # the reward changed: query, Q <- 0.5 * 4
    assert lrn.q[0, 0, 0, 0] == pytest.approx(2.0)
    lrn.act(3, s, np.full((1, 1), 4.0))  # unchanged, 3 <= 2 + 3
    lrn.act(4, s, np.full((1, 1), 4.0))
    lrn.act(5, s, np.full((1, 1), 4.0))
    assert lrn.q[0, 0, 0, 0] == pytest.approx(2.0)
    lrn.act(6, s, np.full((1, 1), 4.0))  # 6 > 2 + 3: queried again, Q <- 0.5 * 2 + 0.5 * 4
    assert lrn.q[0, 0, 0, 0] == pytest.approx(3.0)


def test_change_selector_never_requeries_a_robot_stuck_in_one_state():
    lrn = learners([[[[0.0, 0.0]]]], alpha=0.5, gamma=0.0)
    for t in range(6):
        lrn.act(t, np.array([[0]]), np.full((1, 1), 4.0))
    assert lrn.q[0, 0, 0, 0] == 0.0


def test_accumulated_reward_is_the_sum_since_the_last_query():
    lrn = learners([[[[0.0, 0.0], [0.0, 0.0]]]], alpha=1.0, gamma=0.0, query_reward="accumulated")
    lrn.act(0, np.array([[0]]), np.full((1, 1), 1.0))  # first query: the 1 came before it
    lrn.act(1, np.array([[0]]), np.full((1, 1), 2.0))
    lrn.act(2, np.array([[1]]), np.full((1, 1), 3.0))  # queried: target 2 + 3
    assert lrn.q[0, 0, 0, 0] == pytest.approx(5.0)
    lrn.act(3, np.array([[0]]), np.full((1, 1), 5.0))  # the sum restarted at the last query
    assert lrn.q[0, 0, 1, 0] == pytest.approx(5.0)


@pytest.mark.parametrize(("terminal", "expected"),
                         [("zero", -0.5), ("bootstrap", 0.5 * (-1 + 0.8 * 2.0)), ("none", 0.0)])
def test_terminal_update_variants(terminal, expected):
    """End of trial from state 0 (action 0 taken, Q(0) = [0, 2]) with last reward -1 and alpha 0.5:
    zero: 0.5 * -1; bootstrap: 0.5 * (-1 + gamma max Q(s_T)) with s_T = 0; none: untouched."""
    lrn = learners([[[[0.0, 2.0]]]], alpha=0.5, gamma=0.8, terminal=terminal)
    lrn.action[:] = 0
    lrn.prev_state[:] = 0
    lrn.end_trial(np.full((1, 1), -1.0))
    assert lrn.q[0, 0, 0, 0] == pytest.approx(expected)


def test_epsilon_decays_per_trial_when_asked():
    lrn = learners([[[[0.0, 0.0], [0.0, 0.0]]]], epsilon=0.1, epsilon_decay_per="trial")
    for t, s in enumerate([0, 1, 0, 1]):
        lrn.act(t, np.array([[s]]), np.zeros((1, 1)))
    assert lrn.epsilon[0, 0] == pytest.approx(0.1)  # four queries, no decay
    lrn.end_trial(np.zeros((1, 1)))
    assert lrn.epsilon[0, 0] == pytest.approx(0.099)
    lrn.learning[:] = False
    lrn.end_trial(np.zeros((1, 1)))  # frozen evaluation trials do not decay it
    assert lrn.epsilon[0, 0] == pytest.approx(0.099)


def test_normalised_vector_sum_always_drives_at_full_speed():
    from sim import schemas
    v = np.array([[0.3 + 0.0j, 0.0 + 0.4j]])
    g = np.array([[1.0, 1.0]])
    assert abs(schemas.combine(v, g, 0.1)[0]) == pytest.approx(0.05)  # |0.3 + 0.4i| = 0.5 <= 1
    assert abs(schemas.combine(v, g, 0.1, "normalise")[0]) == pytest.approx(0.1)
    assert schemas.combine(v * 0, g, 0.1, "normalise")[0] == 0
