"""Cooperative movement teams and rewards (thesis 8.4, 8.5.1): homogeneous fixed teams, one
learning state, terminal rewards in milliseconds only at the cycle a trial ends."""

from __future__ import annotations

import numpy as np

from learners import movement as teams
from sim.tasks import movement as m


def test_fixed_teams_are_homogeneous_and_hold_their_formation():
    for name in teams.HAND_CODED:
        team = teams.make_team(name, 5, None, m.BEHAVIOURS, m.FEATURES)
        start = team.initial(3)
        assert start.shape == (3, 5) and (start == m.BEHAVIOURS.index(name)).all()
        assert np.array_equal(team.act(start, np.zeros((3, 5), int)), start)
        assert (team.roles == 0).all()
    assert teams.LEARNING_ACTIONS == m.BEHAVIOURS
    assert teams.N_LEARNING_STATES == 1 == m.N_STATES
    assert (teams.learning_state(np.full((2, 3), 7)) == 0).all()


def test_terminal_rewards_in_ms_at_the_ending_cycle_only():
    ended = np.array([True, False])
    ev = m.StepEvents(
        crossed=np.zeros((2, 3), bool),
        crossing_ms=np.array([[41_000.0, 52_500.0, 47_200.0], [40_000.0, np.inf, np.inf]]),
        ended=ended,
        team_ms=np.array([52_500.0, np.inf]),
        own_ms=np.array([[41_000.0, 52_500.0, 47_200.0], [40_000.0, 600_000.0, 600_000.0]]),
    )
    local = teams.REWARD_FUNCTIONS["local"](ev, 3, None)
    glob = teams.REWARD_FUNCTIONS["global"](ev, 3, None)
    assert local.tolist() == [[-41_000.0, -52_500.0, -47_200.0], [0.0, 0.0, 0.0]]
    assert glob.tolist() == [[-52_500.0] * 3, [0.0] * 3]
    assert set(teams.REWARD_CLASSIFICATION) == {"local", "global"}


def test_a_timeout_rewards_the_cap():
    p = m.MovementParams(cap_s=4.0)
    lay = [m.make_layout(p, np.random.default_rng(0), None, 2)]
    w = m.MovementWorlds(p, lay, [np.random.default_rng(0)])
    for _ in range(m.max_steps(p)):
        ev = w.step(np.zeros((1, 2), int))
    assert ev.ended[0]
    assert teams.reward_local(ev, 2, p).tolist() == [[-4000.0, -4000.0]]
    assert teams.reward_global(ev, 2, p).tolist() == [[-4000.0, -4000.0]]
