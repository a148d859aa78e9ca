"""Foraging's default readings on hand-computed scenes: the territorial scope in the roamers'
percepts (thesis 6.2.3, Clay's capture node), the gripper point and turn rates (TeamBots
SimpleN150), the turret (6.6.1) and the step selector (6.4)."""

from dataclasses import replace

import numpy as np
import pytest

import learners.foraging as teams
from learners.foraging import HandCodedTeam
from learners.qlearning import QLearners
from pipeline import tasks
from pipeline.contract import RunSpec
from sim.tasks import foraging
from tests.foraging_scenes import bit, scene

P = foraging.ForagingParams()
HOME = complex(*P.home)
RED, BLUE = foraging.RED, foraging.BLUE
SNH, AR, AB = foraging.STAY_NEAR_HOME, foraging.ACQUIRE_RED, foraging.ACQUIRE_BLUE


def _territorial_scene(starts, attractors, colours, headings):
    """A territorial team of len(starts) robots (robot 0 the sorter) in a constructed scene,
    with the worlds' options the engine gives it."""
    team = HandCodedTeam("territorial", len(starts), foraging.BEHAVIOURS, foraging.FEATURES)
    options = teams.world_options(P, len(starts), team)
    w = scene(starts, attractors, colours, headings=headings, **{
        k: options[k] for k in ("outside_only", "inside_only", "blind_within")})
    return team, w


def test_a_sorter_in_the_zone_goes_for_an_attractor_inside_and_one_outside():
    """Sorter at (6, 5), 1 m from the homebase, facing +x: red at (7, 5) lies 2 m from home
    (inside the 3 m zone) 1 m ahead, blue at (8.6, 5) 3.6 m from home (outside) 2.6 m ahead.
    It sees both, red inside and blue outside, steers to each (unscoped) and, searching with
    stay_near_home, goes for red (red first) as a homogeneous forager would."""
    team, w = _territorial_scene([(6.0, 5.0)], [(7.0, 5.0), (8.6, 5.0)], [RED, BLUE], [0.0])
    state = w.observe()[0, 0]
    assert bit(state, "red_visible") and bit(state, "blue_visible")
    assert not bit(state, "red_visible_outside_homezone")
    assert bit(state, "blue_visible_outside_homezone")
    assert w._to_red[0, 0] == pytest.approx(1.0) and w._to_blue[0, 0] == pytest.approx(2.6)
    assert team.initial(1).tolist() == [[SNH]]
    assert team.act(team.initial(1), np.array([[state]])).tolist() == [[AR]]
    # only blue in view (outside the zone): it goes for it too (the old reading did not)
    only_blue = state & ~(1 << foraging.FEATURE_BIT["red_visible"])
    assert team.act(team.initial(1), np.array([[only_blue]])).tolist() == [[AB]]
    old = HandCodedTeam("territorial", 1, foraging.BEHAVIOURS, foraging.FEATURES, "gripper")
    assert old.act(old.initial(1), np.array([[only_blue]])).tolist() == [[SNH]]


def test_a_roamer_does_not_see_attractors_within_the_zone_plus_the_margin():
    """Roamer at (9.5, 5) facing -x; the sorter far off at (5, 2) facing -y. Blue at (8.6, 5):
    3.6 m from home, past 3 + 0.5 m: seen 0.9 m ahead. Red at (8.3, 5): 3.3 m from home, outside
    the zone but within the margin, and red at (7, 5), 2 m from home: both ignored. So the
    roamer's state has blue (outside) and no red, and it goes for blue."""
    team, w = _territorial_scene([(5.0, 2.0), (9.5, 5.0)], [(7.0, 5.0), (8.3, 5.0), (8.6, 5.0)],
                                 [RED, RED, BLUE], [-np.pi / 2, np.pi])
    assert w.blind_within[0].tolist() == [-1.0, P.home_zone_radius + P.roamer_margin]
    state = w.observe()[0, 1]
    assert not bit(state, "red_visible") and not bit(state, "red_visible_outside_homezone")
    assert bit(state, "blue_visible") and bit(state, "blue_visible_outside_homezone")
    assert w._to_red[0, 1] == 0 and w._to_blue[0, 1] == pytest.approx(-0.9)
    assert team.act(team.initial(1), w.observe())[0, 1] == AB


def test_a_roamers_gripper_is_unscoped():
    """A roamer acquiring red with a red attractor 2.5 m from home (inside the zone) at its
    gripper point captures it: the scope is in what it sees, not in the gripper."""
    robot = HOME + 2.5 - P.robot_radius
    team, w = _territorial_scene([(5.0, 2.0), (robot.real, robot.imag)], [(7.5, 5.0)], [RED],
                                 [0.0, 0.0])
    w.observe()
    ev = w.step(np.array([[SNH, AR]]))
    assert ev.picked[0, 1] and ev.attractor[0, 1] == 0


def _capture(capture, attractor):
    """Whether a robot at (2, 2) facing +x, acquiring red, captures a red attractor at
    `attractor` in one cycle."""
    w = scene([(2.0, 2.0)], [attractor], [RED], capture=capture)
    w.observe()
    return bool(w.step(np.array([[AR]])).picked[0, 0])


def test_a_capture_behind_the_robot_is_refused():
    """The gripper point is (2.247, 2). An attractor 0.2 m behind the centre, at (1.8, 2), is
    0.447 m from it: refused (the disc reading, r <= 0.247 + 0.1 of the centre, took it). One at
    (2.28, 2), 0.033 m from the point (the robot moves at most 0.02 m a cycle): captured."""
    assert not _capture("gripper_point", (1.8, 2.0))
    assert _capture("disc", (1.8, 2.0))
    assert _capture("gripper_point", (2.28, 2.0))
    # beside the robot, within the disc but 0.35 m from the point: refused
    assert not _capture("gripper_point", (2.0, 2.3))
    assert _capture("disc", (2.0, 2.3))


def test_the_wheels_turn_at_most_max_steer_a_cycle():
    """A robot at (4.25, 8) facing +x delivering red: the red bin (4.25, 5) lies straight below,
    3 m off, so the command (bin attraction 1, noise 0.2) points within 12 deg of -y. The
    wheels turn 0.7854 rad/s x 0.2 s = 0.157 rad a cycle towards it and it drives along them."""
    w = scene([(4.25, 8.0)], headings=[0.0])
    w.observe()
    w.step(np.array([[foraging.DELIVER_RED]]))
    assert np.angle(w.heading[0, 0]) == pytest.approx(-P.max_steer * P.dt)
    assert np.angle(w._velocity[0, 0]) == pytest.approx(-P.max_steer * P.dt)


def test_a_turret_keeps_a_wobbling_target_in_view():
    """Wheels pointing +y (90 deg); the target's bearing wobbles +30, -30, +30 ... deg. The turret,
    starting at 0 and turning at most 0.157 rad a cycle, goes 0.157, 0, 0.157, ...: at most
    0.524 + 0.157 = 0.681 rad off the target, inside the +-45 deg (0.785 rad) field of view;
    the wheels are 60 deg or more off it, outside it."""
    robots = np.array([1])
    heading = np.full((1, 1), 1j)
    turret = np.ones((1, 1), complex)
    bins = np.array([0j, 1 + 0j])
    step = P.max_turret * P.dt
    for k in range(8):
        bearing = np.radians(30.0 if k % 2 == 0 else -30.0)
        target = np.exp(1j * bearing)
        foraging._aim_turrets_kernel(robots, np.array([[AR]]), np.zeros((1, 1), complex), heading,
                                     turret, np.array([[target]]), np.zeros((1, 1), complex),
                                     bins, True, step)
        assert np.angle(turret[0, 0]) == pytest.approx(step if k % 2 == 0 else 0.0)
        assert abs(np.angle(target / turret[0, 0])) < P.field_of_view / 2
        assert abs(np.angle(target / heading[0, 0])) > P.field_of_view / 2
    # and vision follows it: an attractor 1 m off at +30 deg from a robot whose wheels face +y
    # and whose turret faces 0.157 rad is seen (red_visible)
    w = scene([(5.0, 2.0)], [(5.0 + np.cos(np.pi / 6), 2.0 + np.sin(np.pi / 6))], [RED],
              headings=[np.pi / 2])
    assert not bit(w.observe()[0, 0], "red_visible")
    w.turret[:] = np.exp(1j * step)
    assert bit(w.observe()[0, 0], "red_visible")


def test_a_delivering_turret_points_at_its_bin():
    """Deliver_blue from (7, 5), wheels facing +y: the blue bin at (5.75, 5) is at 180 deg; the
    turret turns 0.157 rad a cycle towards it; with max_turret 0 it is there at once."""
    for limit, angle in ((P.max_turret, P.max_turret * P.dt), (0.0, np.pi)):
        w = scene([(7.0, 5.0)], headings=[np.pi / 2], max_turret=limit)
        w.observe()
        w.step(np.array([[foraging.DELIVER_BLUE]]))
        assert abs(np.angle(w.turret[0, 0])) == pytest.approx(
            np.pi / 2 + angle if limit else angle)


def test_foragers_learn_with_the_step_selector_and_every_robot_feels_a_global_delivery():
    """Thesis 6.4, "feedback at each movement step", and 6.4.1, "all agents are rewarded when
    any agent delivers": under R_global, one robot's delivery turns every robot's reward from
    -1 to +1, so the step selector queries all three, in an unchanged state; each updates
    Q <- 0.5 * 0 + 0.5 * 1 (alpha 0.5, gamma 0) where the change selector updates none."""
    _, q_p, _ = tasks.split_params(RunSpec("foraging", "e", "global", True, 3, 0, 1, ()))
    assert q_p.query == "step"
    ev = foraging.StepEvents(np.zeros((1, 3), bool), np.zeros((1, 3), bool),
                             np.zeros((1, 3), bool), np.full((1, 3), -1), np.zeros((1, 3), np.int8))
    quiet = teams.reward_global(ev)
    ev.delivered[0, 1] = True
    delivery = teams.reward_global(ev)
    assert quiet.tolist() == [[-1.0] * 3] and delivery.tolist() == [[1.0] * 3]
    for query, updated in (("step", 0.5), ("change", 0.0)):
        lrn = QLearners(np.zeros((1, 3, 1, 2)), np.zeros((1, 3)),
                        replace(q_p, query=query, alpha=0.5, gamma=0.0, query_max_steps=50))
        lrn.begin_trial(np.ones((4, 1, 3)), np.zeros((4, 1, 3), dtype=np.int64))
        s = np.zeros((1, 3), dtype=np.int64)
        lrn.act(0, s, quiet)  # the first query selects only
        lrn.act(1, s, quiet)  # same state, same reward: no query
        assert lrn.q[0, :, 0, 0].tolist() == [0.0] * 3
        lrn.act(2, s, delivery)
        assert lrn.q[0, :, 0, 0].tolist() == [updated] * 3
