"""Hand-coded FSAs (Figs. 6.3, 6.5, 6.6) and foraging rewards (thesis 6.4)."""

import numpy as np

from learners import foraging as team_mod
from sim.tasks import foraging
from sim.tasks.foraging import StepEvents

B = foraging.BEHAVIOURS
F = foraging.FEATURES
W, SNH, AR, AB, DR, DB = range(6)


def state(**on):
    return sum(1 << foraging.FEATURE_BIT[name] for name, v in on.items() if v)


def step(team, cur, **features):
    n = len(cur)
    s = np.full((1, n), state(**features))
    return team.act(np.array([cur]), s)[0].tolist()


def test_homogeneous_sequence():
    t = team_mod.HandCodedTeam("homogeneous", 1, B, F)
    assert t.initial(2).tolist() == [[W], [W]]
    assert step(t, [W], red_visible=True, blue_visible=True) == [AR]
    assert step(t, [W], blue_visible=True) == [AB]
    assert step(t, [AR], red_visible=True) == [AR]
    assert step(t, [AR], red_in_gripper=True) == [DR]
    assert step(t, [DR], red_in_gripper=True) == [DR]
    assert step(t, [DR], red_in_gripper=True, close_to_red_bin=True) == [W]
    assert step(t, [AB]) == [W]  # target lost


def test_colour_specialists_ignore_the_other_colour():
    t = team_mod.HandCodedTeam("colour", 3, B, F)
    assert not t.outside_only.any()
    assert t.roles.tolist() == [0, 0, 1]
    assert step(t, [W, W, W], blue_visible=True) == [W, W, AB]
    assert step(t, [W, W, W], red_visible=True) == [AR, AR, W]
    assert step(t, [DB, DB, DB], blue_in_gripper=True, close_to_blue_bin=True) == [W, W, W]


def test_territorial_sorter_runs_the_homogeneous_fsa_near_home():
    """Thesis 6.2.3 ("percept" reading): the sorter searches with stay_near_home and goes for
    any attractor in view, as a homogeneous forager; the roamers' scope is in what they see."""
    t = team_mod.HandCodedTeam("territorial", 3, B, F)
    assert t.outside_only.tolist() == t.inside_only.tolist() == [False] * 3
    assert t.roamers.tolist() == [False, True, True]
    outside = dict(red_visible=True, red_visible_outside_homezone=True)
    assert step(t, [SNH, W, W], **outside) == [AR, AR, AR]
    assert step(t, [SNH, W, W], red_visible=True) == [AR, W, W]
    assert step(t, [AR, AR, AR], **outside) == [AR, AR, AR]


def test_territorial_sorter_and_roamers():
    """The "gripper" reading of the zone scope."""
    t = team_mod.HandCodedTeam("territorial", 3, B, F, "gripper")
    assert t.roles.tolist() == [0, 1, 1]
    assert t.initial(1).tolist() == [[SNH, W, W]]
    assert t.outside_only.tolist() == [False, True, True]
    # Inside the zone only the sorter goes for it.
    assert step(t, [SNH, W, W], red_visible=True) == [AR, W, W]
    # Outside it only the roamers do (thesis 6.2: the sorter collects "within a three meter
    # circle"; with red outside in view Table 6.2 cannot say whether one is also inside).
    outside = dict(red_visible=True, red_visible_outside_homezone=True)
    assert step(t, [SNH, W, W], **outside) == [SNH, AR, AR]
    assert step(t, [SNH, W, W], blue_visible=True) == [AB, W, W]
    assert step(t, [AR, AR, AR], **outside) == [SNH, AR, AR]
    # Roamers drop at the zone boundary; the sorter delivers to the bin.
    carrying = dict(red_in_gripper=True, close_to_homezone=True)
    assert step(t, [DR, DR, DR], **carrying) == [DR, W, W]
    assert step(t, [AR, AR, AR], red_visible=True) == [AR, W, W]
    assert step(t, [DR, DR, DR], close_to_red_bin=True, **carrying) == [SNH, W, W]


def events(delivered, picked=None, dropped=None, progress=None):
    shape = np.shape(delivered)
    z = np.zeros(shape, bool)
    return StepEvents(
        picked=np.array(picked) if picked is not None else z,
        dropped=np.array(dropped) if dropped is not None else z,
        delivered=np.array(delivered),
        attractor=np.full(shape, -1),
        progress=np.array(progress, dtype=np.int8)
        if progress is not None
        else np.zeros(shape, np.int8),
    )


def test_reward_local_and_global():
    ev = events([[True, False, False], [False, False, False]])
    assert team_mod.reward_local(ev).tolist() == [[1, -1, -1], [-1, -1, -1]]
    assert team_mod.reward_global(ev).tolist() == [[1, 1, 1], [-1, -1, -1]]


def test_reward_shaped():
    ev = events(
        [[True, False, False, False, False]],
        picked=[[False, True, False, False, False]],
        dropped=[[False, False, True, False, False]],
        progress=[[0, 0, 0, 1, -1]],
    )
    assert team_mod.reward_shaped(ev).tolist() == [[1.0, 1.0, -3.0, -0.5, -1.5]]


def test_rewards_carry_their_table_4_2_classification():
    for name in ("local", "global", "shaped"):
        assert team_mod.REWARD_CLASSIFICATION[name].describe()
