"""Soccer teams (Table 7.1, 7.6), learner state, rewards (7.3.1) and policy names (Table 7.2)."""

import numpy as np
import pytest

from learners import soccer as teams
from sim.tasks import soccer

B = soccer.BEHAVIOURS
F = soccer.FEATURES
MTB, GBB, MTBF = 0, 1, 2


def state(**on):
    return sum(1 << soccer.FEATURE_BIT[name] for name, v in on.items() if v)


def act(team, **features):
    n = team.n_robots
    s = np.full((1, n), state(**features))
    return team.act(team.initial(1), s)[0].tolist()


def test_interface_constants():
    assert B[:3] == ("move_to_ball", "get_behind_ball", "move_to_backfield")
    assert teams.LEARNING_ACTIONS == B[:3]
    assert F[0] == "behind_ball" and soccer.N_STATES == 1 << len(F)
    assert teams.TASK_FEATURES == F
    assert teams.HAND_CODED == soccer.OPPONENTS
    assert soccer.NAME == "soccer"
    assert soccer.classification(soccer.SoccerParams()).key == "soccer_robocup"
    assert soccer.classification(soccer.SoccerParams(domain="simplified")).key == (
        "soccer_simplified"
    )
    g = soccer.gains_table(soccer.SoccerParams())
    assert g[MTB, soccer.S_AVOID] == 0.8 and g[GBB, soccer.S_SWIRL] == 1.2
    assert g[MTBF, soccer.S_DEFENDED] == 1.2 and g[MTBF, soccer.S_KICKSPOT] == 1.2
    assert (
        soccer.gains_table(soccer.SoccerParams(domain="simplified"))[:3, soccer.S_AVOID].sum() == 0
    )


def test_parameter_problems():
    from dataclasses import asdict

    ok = asdict(soccer.SoccerParams())
    assert soccer.parameter_problems(ok) == []
    bad = dict(ok, domain="indoor", opponent="x", touch_time_unit="h", touch_gamma=1.5, dt=0)
    names = {name for name, _, _ in soccer.parameter_problems(bad)}
    assert names == {"domain", "opponent", "touch_time_unit", "touch_gamma", "dt"}


def test_control_team_is_table_7_1():
    t = teams.SoccerTeam("control", 4, B, F)
    assert t.roles.tolist() == [1, 0, 0, 0]  # goalie, 3 forwards
    assert teams.SoccerTeam("control", 5, B, F).roles.tolist() == [1, 0, 0, 0, 0]
    assert act(t) == [GBB] * 4
    assert act(t, behind_ball=True) == [MTBF, MTB, MTB, MTB]


def test_brispec_roles():
    t = teams.SoccerTeam("brispec", 5, B, F)
    assert t.role_names == ("back", "mid", "mid", "front", "mid")
    g, sup, ahead = B.index("guard_goal"), B.index("support"), B.index("wait_ahead")
    assert act(t) == [g, GBB, GBB, ahead, GBB]
    assert act(t, behind_ball=True) == [g, sup, sup, MTB, sup]
    assert act(t, behind_ball=True, closest_to_ball=True) == [g, MTB, MTB, MTB, MTB]


def test_dteam_blocker_and_waiter():
    t = teams.SoccerTeam("dteam", 5, B, F)
    blk, wait = B.index("block_goalie"), B.index("wait_at_centre")
    assert act(t) == [GBB, blk, GBB, wait, GBB]
    assert act(t, behind_ball=True) == [MTBF, blk, MTB, wait, MTB]
    assert act(t, behind_ball=True, ball_near_centre=True) == [MTBF, blk, MTB, MTB, MTB]


def test_kechze_waits_only_late():
    t = teams.SoccerTeam("kechze", 5, B, F)
    wait = B.index("wait_at_centre")
    assert act(t, behind_ball=True) == [MTBF, MTB, MTB, MTB, MTB]  # waiter plays forward
    assert act(t, behind_ball=True, shot_clock_late=True) == [MTBF, MTB, MTB, wait, MTB]
    late_centre = act(t, behind_ball=True, shot_clock_late=True, ball_near_centre=True)
    assert late_centre[3] == MTB


def test_learning_state_is_behind_ball():
    s = np.array([[state(behind_ball=True, closest_to_ball=True), state(shot_clock_late=True)]])
    assert teams.learning_state(s).tolist() == [[1, 0]]


class Ev:
    def __init__(self, scored, closest, since):
        self.scored = np.array(scored, dtype=np.int8)
        self.closest = np.array(closest)
        self.since_touch_s = np.array(since, dtype=float)


EV = Ev([1, -1, 0], [2, 0, -1], [[0.0, 0.5, np.inf, 3.0]] * 3)


def test_global_and_local_rewards():
    g = teams.reward_global(EV, 3, soccer.SoccerParams())
    assert g.tolist() == [[1, 1, 1], [-1, -1, -1], [0, 0, 0]]
    loc = teams.reward_local(EV, 3, soccer.SoccerParams())
    assert loc.tolist() == [[0, 0, 1], [-1, 0, 0], [0, 0, 0]]


def test_touch_reward():
    p = soccer.SoccerParams(touch_gamma=1.0)
    np.testing.assert_array_equal(
        teams.reward_touch(EV, 4, p), teams.reward_global(EV, 4, p)
    )  # gamma = 1: R_touch = R_global, even for a robot that never touched (7.3.1)
    p = soccer.SoccerParams(touch_gamma=0.5, touch_time_unit="s")
    r = teams.reward_touch(EV, 4, p)
    assert r[0].tolist() == [1.0, pytest.approx(0.5**0.5), 0.0, 0.125]
    assert r[1].tolist() == [-1.0, pytest.approx(-(0.5**0.5)), 0.0, -0.125]
    p = soccer.SoccerParams(touch_gamma=0.999)  # milliseconds: 0.5 s = 500 ms
    assert teams.reward_touch(EV, 4, p)[0, 1] == pytest.approx(0.999**500)
    assert set(teams.REWARD_FUNCTIONS) == {"local", "global", "touch"}
    assert teams.REWARD_CLASSIFICATION["touch"].symbol == "R_touch"


def test_policy_names_of_table_7_2():
    assert teams.policy_name(np.array([GBB, MTB])) == "forward"
    assert teams.policy_name(np.array([GBB, MTBF])) == "goalie"
    assert teams.policy_name(np.array([GBB, GBB])) == "mid-back"
    names = {teams.policy_name(np.array([a, b])) for a in range(3) for b in range(3)}
    assert len(names) == 9


def test_team_sizes():
    with pytest.raises(ValueError):
        teams.SoccerTeam("control", 6, B, F)
    with pytest.raises(ValueError):
        teams.SoccerTeam("nobody", 4, B, F)
    t = teams.SoccerTeam("dteam", 4, B, F)
    assert t.role_names == ("goalie", "blocker", "forward", "waiter")


def run(opponent, seconds, seed=0):
    p = soccer.SoccerParams(opponent=opponent)
    steps = int(round(seconds / p.dt))
    lay = soccer.make_layout(p, None, None, 5, 5)
    w = soccer.SoccerWorlds(p, [lay], [np.random.default_rng(seed)], 5, 5)
    a = teams.SoccerTeam("control", 5, B, F)
    o = teams.SoccerTeam(opponent, 5, B, F)
    cur = np.concatenate((a.initial(1), o.initial(1)), 1)
    for _ in range(steps):
        s = w.observe()
        cur = np.concatenate((a.act(cur[:, :5], s[:, :5]), o.act(cur[:, 5:], s[:, 5:])), 1)
        w.step(cur)
    return w, cur


def test_dteam_waiter_and_blocker_take_their_places():
    w, cur = run("dteam", 15.0)
    # east team: the waiter (player 3) sits centre_wait_offset east of the centre spot unless
    # the ball is near the centre; the blocker (player 1) stands by the west goalie
    if abs(w.ball[0]) > w.p.centre_radius:
        assert abs(w.pos[0, 8] - w.p.centre_wait_offset) < 0.06
    goalie = w.pos[0, 0]
    assert abs(w.pos[0, 6] - goalie) < 2 * w.p.robot_radius + 0.08


def test_brispec_back_player_guards_its_goal():
    w, cur = run("brispec", 15.0)
    back = w.pos[0, 5]
    assert back.real > 1.37 - w.p.guard_distance - 0.1
    assert cur[0, 5] == B.index("guard_goal")


def test_soccer_learners_are_queried_on_a_reward_change_by_default():
    # Clay's i_StepLearner_id (docs/model.md section 6): a goal changes every learner's reward, so
    # every learner is updated with it; the state-change selector stays a value
    from dataclasses import fields

    from learners import qlearning
    from pipeline import tasks

    assert tasks.task_defaults("soccer")["query"] == "step"
    shared = {f.name: f.default for f in fields(qlearning.QParams)}["query"]
    assert shared == "change"
    assert tasks.task_defaults("movement")["query"] == shared
