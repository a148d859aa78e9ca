"""Soccer physics and rules against hand calculation (thesis 7.1, docs/model.md section 4).

Real pymunk worlds; scripted scenes place the bodies with `SoccerWorlds.place` and drive robots
with explicit commands (`step(behaviour, command)`), so each rule is seen alone.
"""

import numpy as np
import pytest

from learners import soccer as teams
from sim.tasks import soccer

GBB, MTB, WAIT = soccer.GBB, soccer.MTB, soccer.WAIT
FAR = [1.0 + 0.6j, 1.2 - 0.6j]  # parking spots for robots a scene does not use


EARLIER = dict(dt=0.1, physics_substeps=3, kick_reach=0.04, kick_rule="assemblage",
               deflection_deg=10.0, deflection_sides="both", push_rule="faster",
               ball_contact="surface", move_rule="forces")
"""The earlier reading of the soccer mechanics, kept as parameter values: the scenes below that
use it (`worlds(earlier=True)`) check that it still plays as it did."""


def worlds(n_team=1, n_opp=1, seed=0, B=1, earlier=True, **kw):
    p = soccer.SoccerParams(**{**(EARLIER if earlier else {}), **kw})
    lay = soccer.make_layout(p, None, None, n_team, n_opp)
    rngs = [np.random.default_rng([seed, b]) for b in range(B)]
    return soccer.SoccerWorlds(p, [lay] * B, rngs, n_team, n_opp)


def hold(w, behaviour=GBB, command=None):
    """One cycle with every robot in `behaviour` and the given commands (default: stand)."""
    beh = np.full((w.B, w.n_robots), behaviour)
    cmd = np.zeros((w.B, w.n_robots), complex) if command is None else command
    return w.step(beh, np.broadcast_to(cmd, (w.B, w.n_robots)))


def test_bump_stopping_distance_matches_hand_calculation():
    # A robot at 0.3 m/s bumps a resting ball: the ball leaves at 0.3 m/s and rolls
    # v^2 / (2 a) = 0.09 / 0.2 = 0.45 m under the constant deceleration of 0.1 m/s^2.
    w = worlds(stall_reset=False)
    w.place(0, robots=[-0.6, FAR[0]], ball=-0.3 + 0j, heading=np.array([0.0, 0.0]))
    start = None
    for _ in range(60):
        ev = hold(w, GBB, np.array([0.3 if start is None else 0.0, 0.0]))
        if start is None and ev.touched[0, 0]:
            start = w.ball[0]
            speed = abs(w.ball_vel[0])
    assert start is not None
    assert speed == pytest.approx(0.3, abs=0.015)
    assert abs(w.ball_vel[0]) == 0.0
    # from where it lay: 0.45 m, give or take the robot's push through the rest of the bump's
    # cycle (it stops driving the cycle after) and the physics step's integration (measured 0.458)
    rolled = abs(w.ball[0] - (-0.3 + 0j))
    assert rolled == pytest.approx(0.45, abs=0.015)
    assert abs(np.degrees(np.angle(w.ball[0] - start))) <= 10.0


def test_kick_stopping_distance_and_deflection():
    # mtb kicks a ball within 0.04 m of its kick spot at 0.5 m/s: 0.25 / 0.2 = 1.25 m.
    w = worlds(stall_reset=False)
    kicked_from = -0.83 + 0j
    w.place(0, robots=[-0.9, FAR[0]], ball=kicked_from, heading=np.array([0.0, 0.0]))
    ev = hold(w, MTB)
    assert ev.kicked[0].tolist() == [True, False]
    assert w.touches()[0].tolist() == [1, 0]
    for _ in range(80):
        hold(w, GBB)
    d = w.ball[0] - kicked_from
    assert abs(d) == pytest.approx(1.25, abs=0.01)
    assert abs(np.degrees(np.angle(d))) <= 10.0
    assert w.since_touch[0, 0] == pytest.approx(8.0)
    assert np.isinf(w.since_touch[0, 1])


def test_wall_reflection_angle():
    # 45 deg into the top wall, away from every robot: leaves at -45 deg, speed kept
    w = worlds(stall_reset=False)
    v0 = 0.4 * np.exp(1j * np.pi / 4)
    w.place(0, robots=[-1.2 - 0.6j, 1.2 - 0.6j], ball=-0.2 + 0.5j, ball_velocity=v0)
    angles = []
    for _ in range(15):
        hold(w)
        angles.append(np.degrees(np.angle(w.ball_vel[0])))
    assert angles[0] == pytest.approx(45.0, abs=0.01)
    assert angles[-1] == pytest.approx(-45.0, abs=0.5)
    assert w.ball[0].imag < 0.7625 - 0.02 + 0.003  # never in the wall
    assert abs(w.ball_vel[0]) == pytest.approx(0.4 - 0.1 * 1.5, abs=0.01)


@pytest.mark.parametrize("domain", ["robocup", "simplified"])
def test_kick_at_open_goal_scores_for_the_right_side(domain):
    w = worlds(n_team=2, n_opp=2, domain=domain, stall_reset=False)
    # west robot 1 kicks east at the open goal; the east robots are out of the way
    w.place(0, robots=[-1.2, 0.8, 1.0 + 0.6j, 1.0 - 0.6j], ball=0.87 + 0j, heading=np.zeros(4))
    ev = w.step(np.array([[GBB, MTB, GBB, GBB]]), np.zeros((1, 4)))
    assert ev.kicked[0, 1]
    goal, cycles = None, 0
    while goal is None and cycles < 30:
        ev = hold(w)
        cycles += 1
        goal = ev if ev.scored[0] else None
    assert goal is not None and cycles < 15  # 0.48 m at <= 0.5 m/s
    assert goal.scored[0] == 1 and not goal.own_goal[0]
    assert goal.closest[0] == 1
    assert (w.goals_for[0], w.goals_against[0]) == (1, 0)
    assert w.ball[0] == 0
    if domain == "robocup":
        # kick-off positions: east conceded, so east kicks off and west receives (SPEC 4)
        expect = [-1.2, -0.5 + 0.25j, 1.2, 0.5]
    else:
        expect = None  # continuous play: players stay
    if expect is not None:
        np.testing.assert_allclose(w.pos[0], expect, atol=1e-12)
        np.testing.assert_allclose(w.heading[0], [0, 0, np.pi, np.pi])
    else:
        assert abs(w.pos[0, 1] - 0.8) < 0.2


@pytest.mark.parametrize("domain", ["robocup", "simplified"])
def test_kick_beside_the_goal(domain):
    # the same kick 0.5 m off the axis: a goal only where the whole end wall is the goal
    w = worlds(domain=domain, stall_reset=False)
    w.place(0, robots=[0.8 + 0.5j, -1.2], ball=0.87 + 0.5j, heading=np.zeros(2))
    w.step(np.array([[MTB, GBB]]), np.zeros((1, 2)))
    scored = sum(int(hold(w).scored[0]) for _ in range(30))
    assert scored == (1 if domain == "simplified" else 0)


def test_own_goal_is_recorded_apart():
    w = worlds(n_team=2, n_opp=1, stall_reset=False)
    w.place(
        0, robots=[-0.8 + 0.5j, -0.8, 1.0], ball=-0.87 + 0j, heading=np.array([np.pi, np.pi, 0])
    )
    w.step(np.array([[GBB, MTB, GBB]]), np.zeros((1, 3)))
    ev = None
    for _ in range(30):
        ev = hold(w)
        if ev.scored[0]:
            break
    assert ev.scored[0] == -1 and ev.own_goal[0]
    m = w.trial_metrics()[0]
    assert (m["goals_against"], m["own_goals_against"], m["own_goals_for"]) == (1.0, 1.0, 0.0)
    # kick-off: west conceded, so west kicks off
    np.testing.assert_allclose(w.pos[0], [-1.2, -0.5, 1.2], atol=1e-12)


@pytest.mark.parametrize("domain", ["robocup", "simplified"])
def test_shot_clock_returns_the_ball_after_60_s(domain):
    w = worlds(n_team=2, n_opp=2, domain=domain, stall_reset=False)
    robots = np.array([-1.0, -0.5 + 0.5j, 1.0, 0.5 - 0.5j])
    w.place(0, robots=robots, ball=0.4 + 0.3j)
    resets = []
    for k in range(700):
        ev = hold(w)
        if ev.shot_clock_reset[0]:
            resets.append(k + 1)
            assert w.ball[0] == 0
    assert resets == [600]  # 60 s of 0.1 s cycles, once in 70 s
    np.testing.assert_allclose(w.pos[0], robots, atol=1e-9)  # players stay
    assert w.trial_metrics()[0]["shot_clock_resets"] == 1.0


def test_stall_reset_returns_a_resting_ball():
    w = worlds()
    w.place(0, robots=[-1.0, 1.0], ball=0.4 + 0.3j)
    k = next(k for k in range(100) if hold(w).stall_reset[0])
    assert w.ball[0] == 0 and k < 5  # it never moved: the decayed sum is 0 at once
    for _ in range(100):
        assert not hold(w).stall_reset[0]  # at rest on the centre spot: nothing to do
    assert w.trial_metrics()[0]["stall_resets"] == 1.0


def test_standing_robot_reflects_the_ball():
    w = worlds(stall_reset=False, deflection_deg=0.0)
    # head-on: straight back at the same speed (less the deceleration)
    w.place(0, robots=[0.0, FAR[0]], ball=0.3 + 0j, ball_velocity=-0.4 + 0j)
    for _ in range(10):
        hold(w)
    assert w.ball_vel[0].real == pytest.approx(0.4 - 0.1, abs=0.01)
    assert abs(w.ball_vel[0].imag) < 1e-9
    assert abs(w.pos[0, 0]) < 0.005  # the robot was not shoved
    # oblique, through the contact normal at 30 deg: the ball leaves mirrored about it
    w = worlds(stall_reset=False, deflection_deg=0.0)
    normal = np.exp(1j * np.radians(30))
    contact = 0.08 * normal
    v = -0.4 + 0j
    w.place(0, robots=[0.0, FAR[0]], ball=contact - 0.06 * v / abs(v) * 1.0, ball_velocity=v)
    for _ in range(6):
        hold(w)
    out = w.ball_vel[0]
    expect = v - 2 * (v.real * normal.real + v.imag * normal.imag) * normal
    # (contact is found after up to one physics step of overlap, which turns the normal a few
    # degrees: measured 4.2 deg here)
    assert np.degrees(np.angle(out / expect)) == pytest.approx(0.0, abs=8.0)
    assert abs(out) == pytest.approx(0.4 - 0.06, abs=0.01)


def test_moving_robot_propels_the_ball_at_its_speed():
    w = worlds(stall_reset=False, deflection_deg=0.0)
    w.place(0, robots=[-0.5, FAR[0]], ball=0.0j, heading=np.array([0.0, 0.0]))
    for _ in range(40):
        ev = hold(w, GBB, np.array([0.2, 0.0]))
        if ev.touched[0, 0]:
            break
    hold(w, GBB, np.array([0.0, 0.0]))
    assert abs(w.ball_vel[0]) == pytest.approx(0.2, abs=0.015)
    assert abs(np.angle(w.ball_vel[0])) < 1e-6


def test_one_robot_cannot_push_another():
    w = worlds()
    w.place(0, robots=[-0.3, 0.0], ball=0.5 + 0.5j, heading=np.array([0.0, np.pi]))
    for _ in range(50):  # 5 s driving into a robot that holds still
        hold(w, GBB, np.array([0.3, 0.0]))
    assert abs(w.pos[0, 1]) < 0.015
    assert abs(w.pos[0, 0] + 0.12) < 0.01  # the driver stands against it (2 radii)


def test_kick_off_layout():
    p = soccer.SoccerParams()
    lay = soccer.make_layout(p, None, None, 5, 5)
    np.testing.assert_allclose(lay.starts[:5], -soccer.KICK_OFF * [1, -1])
    np.testing.assert_allclose(lay.starts[5:], soccer.RECEIVE)
    assert lay.team.tolist() == [0] * 5 + [1] * 5
    with pytest.raises(ValueError):
        soccer.make_layout(p, None, None, 6, 5)
    scene = soccer.scene_dict(p, lay)
    assert scene["origin"] == (-1.37, -0.7625)
    assert scene["obstacles"].shape == (2, 4)


def play(p, n, seeds, opponent="control", steps=None):
    lays = [soccer.make_layout(p, None, None, n, n)] * len(seeds)
    w = soccer.SoccerWorlds(p, lays, [np.random.default_rng(s) for s in seeds], n, n)
    a = teams.SoccerTeam("control", n, soccer.BEHAVIOURS, soccer.FEATURES)
    o = teams.SoccerTeam(opponent, n, soccer.BEHAVIOURS, soccer.FEATURES)
    cur = np.concatenate((a.initial(w.B), o.initial(w.B)), 1)
    k = 0
    while not w.done.all() and (steps is None or k < steps):
        s = w.observe()
        cur = np.concatenate((a.act(cur[:, :n], s[:, :n]), o.act(cur[:, n:], s[:, n:])), 1)
        w.step(cur)
        k += 1
    return w


def test_simplified_game_ends_at_exactly_ten_goals():
    p = soccer.SoccerParams(domain="simplified")
    w = play(p, 4, [11])
    m = w.trial_metrics()[0]
    assert m["goals_for"] + m["goals_against"] == 10
    assert m["capped"] == 0.0 and w.done[0]
    steps = w.steps[0]
    ev = w.step(np.zeros((1, 8), int))  # a finished world is not advanced
    assert w.steps[0] == steps and ev.scored[0] == 0 and not ev.touched.any()


def test_step_cap_ends_a_simplified_game():
    p = soccer.SoccerParams(domain="simplified", step_cap=50)
    w = play(p, 4, [1])
    m = w.trial_metrics()[0]
    assert m["steps"] == 50 and m["capped"] == 1.0
    assert soccer.max_steps(p) == 50
    assert soccer.max_steps(soccer.SoccerParams()) == 2400


def test_determinism_batch_of_three_equals_three_alone():
    p = soccer.SoccerParams(trial_seconds=20.0)
    seeds = [5, 6, 7]
    together = play(p, 5, seeds)
    for b, s in enumerate(seeds):
        alone = play(p, 5, [s])
        assert alone.trial_metrics()[0] == together.trial_metrics()[b]
        np.testing.assert_array_equal(alone.pos[0], together.pos[b])
        np.testing.assert_array_equal(alone.ball[0], together.ball[b])
        np.testing.assert_array_equal(alone.touches()[0], together.touches()[b])


def test_mirror_symmetry_control_against_control():
    # RoboCup halves of a minute: the mean of goals for - against has a 95 % CI holding 0
    # (noise turning both ways: SoccerBots' counter-clockwise turn is not mirror-symmetric)
    p = soccer.SoccerParams(trial_seconds=60.0, deflection_sides="both")
    w = play(p, 5, list(range(100, 124)))
    perf = w.performance()
    m = perf.mean()
    half = 1.96 * perf.std(ddof=1) / np.sqrt(len(perf))
    assert (w.goals_for + w.goals_against).sum() > 0
    assert m - half <= 0.0 <= m + half


# --- SoccerBots' mechanics (the defaults; docs/model.md section 4, TeamBots 2.0e) ---------------


def test_standing_robot_touched_by_a_rolling_ball():
    # GolfBallSim 145-160: the ball's step into a standing robot's disc bounces it back at its
    # own speed, unturned (the robots' push comes after and needs the ball inside the disc);
    # the "robot_speed" reading stops it instead (the push of a standing robot, speed 0)
    for rule, expect in (("soccerbots", 0.4 - 0.1 * 1.0), ("robot_speed", 0.0)):
        w = worlds(earlier=False, stall_reset=False, push_rule=rule)
        w.place(0, robots=[0.0, FAR[0]], ball=0.3 + 0j, ball_velocity=-0.4 + 0j,
                heading=np.array([np.pi, 0.0]))  # facing away: its kick spot is behind
        for _ in range(10):  # 0.5 s: it meets the robot (0.06 m from its centre) at 0.65 s
            hold(w)
        assert w.touches()[0, 0] == 0
        for _ in range(10):
            hold(w)
        assert w.touches()[0, 0] == 1
        assert w.ball_vel[0].real == pytest.approx(expect, abs=0.011)
        assert abs(w.ball_vel[0].imag) < 1e-9
        assert w.ball[0].real >= 0.06 - 0.003  # it met the robot at its own centre
        assert abs(w.pos[0, 0]) < 1e-4  # the robot was not shoved (the ball weighs 10 g)


def test_moving_robot_pushes_at_its_speed_turned_counter_clockwise():
    # SocSmallSim 264-277 and GolfBallNoiseSim 42: the ball leaves at the robot's speed along
    # the robot-ball line, turned by a uniform [0, 0.1) rad, never clockwise
    turns = []
    for seed in range(8):
        w = worlds(earlier=False, seed=seed, stall_reset=False, kick_rule="assemblage")
        w.place(0, robots=[-0.5, FAR[0]], ball=0.0j, heading=np.array([0.0, 0.0]))
        for _ in range(80):
            if hold(w, GBB, np.array([0.2, 0.0])).touched[0, 0]:
                break
        hold(w, GBB, np.array([0.0, 0.0]))
        assert abs(w.ball_vel[0]) == pytest.approx(0.2 - 0.1 * 0.05, abs=0.006)
        turns.append(np.angle(w.ball_vel[0]))
    # (a push in two successive physics steps may add a second turn: measured 0.105 rad)
    assert min(turns) >= 0.0 and max(turns) < 0.12
    assert max(turns) - min(turns) > 0.02  # drawn, not fixed


def test_kick_needs_the_ball_within_two_centimetres_of_the_spot():
    # canKick: the ball's centre within KICKER_SPOT_RADIUS 0.02 m of the spot one robot radius
    # (0.06 m) ahead; any assemblage kicks (SchemaDemo kicks whenever it can)
    w = worlds(earlier=False, stall_reset=False)
    w.place(0, robots=[0.0, FAR[0]], ball=0.06 + 0.03 + 0j, heading=np.array([0.0, 0.0]))
    assert not hold(w, GBB).kicked[0].any()
    assert w.ball_vel[0] == 0
    w = worlds(earlier=False, stall_reset=False)
    w.place(0, robots=[0.0, FAR[0]], ball=0.06 + 0.015 + 0j, heading=np.array([0.0, 0.0]))
    ev = hold(w, GBB)
    assert ev.kicked[0].tolist() == [True, False]
    assert abs(w.ball_vel[0]) == pytest.approx(0.5 - 0.1 * 0.05, abs=1e-9)
    assert 0.0 <= np.angle(w.ball_vel[0]) < 0.1
    # the earlier reading kicked only in mtb and mtbf
    w = worlds(earlier=False, stall_reset=False, kick_rule="assemblage")
    w.place(0, robots=[0.0, FAR[0]], ball=0.06 + 0.015 + 0j, heading=np.array([0.0, 0.0]))
    assert not hold(w, GBB).kicked[0].any()


def test_stall_rule_resets_a_ball_that_has_stopped():
    # GolfBallSim 219-220, avg = 0.9 avg + |step| per 50 ms step, reset below 0.01 m. A ball
    # sent at 0.5 m/s stops after 0.5 / 0.1 = 5.0 s; hand-stepping the rule: reset 0.45 s later
    w = worlds(earlier=False)
    w.place(0, robots=[-1.2 - 0.6j, 1.2 - 0.6j], ball=-0.6 + 0j, ball_velocity=0.5 + 0j)
    avg, v, k_hand = 1.0, 0.5, 0
    while avg >= 0.01:
        k_hand += 1
        step = v * 0.05 - 0.5 * 0.1 * 0.05 ** 2 if v > 0 else 0.0
        v = max(v - 0.1 * 0.05, 0.0)
        avg = 0.9 * avg + step
    stopped = reset = None
    for k in range(1, 200):
        ev = hold(w)
        if stopped is None and w.ball_vel[0] == 0:
            stopped = k
        if ev.stall_reset[0]:
            reset = k
            break
    assert stopped * 0.05 == pytest.approx(5.0, abs=0.06)
    assert reset == pytest.approx(k_hand, abs=1)
    assert (reset - stopped) * 0.05 == pytest.approx(0.45, abs=0.06)
    assert w.ball[0] == 0 and w.stall_resets[0] == 1 and w.shot_clock_resets[0] == 0
    # a ball at rest pushed slower than 0.2 m/s moves under 0.01 m a step: reset at once
    w = worlds(earlier=False)
    w.place(0, robots=[-1.2 - 0.6j, 1.2 - 0.6j], ball=-0.6 + 0j, ball_velocity=0.15 + 0j)
    assert hold(w).stall_reset[0]


def test_a_blocked_move_does_not_happen():
    # SocSmallSim 227-261: a step that would bring the robot within 2 radii (0.12 m) of
    # another does not move it at all; at a wall only that axis is lost
    w = worlds(earlier=False, stall_reset=False)
    w.place(0, robots=[-0.13, 0.0], ball=0.5 + 0.5j, heading=np.array([0.0, np.pi]))
    for _ in range(5):
        hold(w, GBB, np.array([0.3, 0.0]))  # 0.015 m a step: 0.115 m apart would overlap
    assert w.pos[0].tolist() == [-0.13 + 0j, 0j]
    w = worlds(earlier=False, stall_reset=False)
    w.place(0, robots=[0.0, -0.125], ball=0.5 + 0.5j, heading=np.array([0.0, np.pi]))
    hold(w, GBB, np.array([0.3, 0.0]))  # 0.015 m apart from 0.125 to 0.14: free to move
    assert w.pos[0, 0].real == pytest.approx(0.015, abs=0.002)
    w = worlds(earlier=False, stall_reset=False)
    start = 1.37 - 0.06 - 0.005 + 0j
    w.place(0, robots=[start, FAR[1]], ball=-0.5 + 0.5j, heading=np.array([np.pi / 4, 0.0]))
    for _ in range(4):
        hold(w, GBB, np.array([0.3 * np.exp(1j * np.pi / 4), 0.0]))
    assert w.pos[0, 0].real == pytest.approx(start.real, abs=1e-4)  # x lost at the wall
    assert w.pos[0, 0].imag > 0.02  # y kept
