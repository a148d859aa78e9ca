"""Hand-coded teams as lookup tables (learners.fsa): the table gives the rules' own answers."""

import numpy as np
import pytest

from learners import foraging as forage_teams
from learners import soccer as soccer_teams
from sim.tasks import foraging, soccer


@pytest.mark.parametrize("module, sim, name, n", [
    (forage_teams, foraging, "homogeneous", 3),
    (forage_teams, foraging, "territorial", 4),
    (forage_teams, foraging, "colour", 5),
    *[(soccer_teams, soccer, team, 5) for team in soccer_teams.HAND_CODED],
])
def test_a_team_acts_as_its_rules_say(module, sim, name, n):
    team = module.make_team(name, n, None, sim.BEHAVIOURS, sim.FEATURES)
    rng = np.random.default_rng(5)
    cur = rng.integers(0, len(sim.BEHAVIOURS), (400, n))
    state = rng.integers(0, sim.N_STATES, (400, n))
    assert np.array_equal(team.act(cur, state), team._rules(cur, state))
    # and a row's answer does not depend on the other rows (each world acts alone)
    assert np.array_equal(team.act(cur[:7], state[:7]), team.act(cur, state)[:7])
