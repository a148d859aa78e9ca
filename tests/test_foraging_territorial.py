"""The territorial team as chapter 6 describes it: the sorter collects inside the home zone and
alone "starves" (6.2, 6.3.2); roamers search outside the zone and hand each attractor off on its
boundary once (6.2.2). These test the "gripper" reading of the zone scope with the disc body
(`territorial_scope`, `DISC_BODY`); tests/test_foraging_readings.py tests the defaults."""

import numpy as np
import pytest

from learners.foraging import HandCodedTeam
from sim.tasks import foraging
from tests.foraging_scenes import DISC_BODY, bit
from tests.foraging_scenes import scene as _scene

OLD = {**DISC_BODY, "territorial_scope": "gripper"}
P = foraging.ForagingParams(**OLD)
HOME = complex(*P.home)
RED = foraging.RED
MOVE_TO_RED = foraging.SCHEMAS.index("move_to_red_attractor")


def scene(*args, **kwargs):
    """A constructed scene (`tests.foraging_scenes.scene`) with these readings."""
    return _scene(*args, **{**OLD, **kwargs})


def trial(team_name, n_robots, seed):
    """One full trial of a hand-coded team in a drawn world: the world, the team, the attractors'
    starting positions and a log of (kind, robot, attractor, where it lay before the cycle,
    where it lies after it)."""
    layout = foraging.make_layout(
        P, np.random.default_rng(seed), np.random.default_rng(seed + 100), n_robots
    )
    team = HandCodedTeam(team_name, n_robots, foraging.BEHAVIOURS, foraging.FEATURES,
                         "gripper")
    w = foraging.ForagingWorlds(
        P, [layout], [np.random.default_rng(seed)], team.outside_only, team.inside_only
    )
    start = w.attractors[0].copy()
    behaviour = team.initial(1)
    log = []
    for _ in range(P.trial_steps):
        behaviour = team.act(behaviour, w.observe())
        before = w.attractors[0].copy()
        ev = w.step(behaviour)
        for kind in ("picked", "dropped", "delivered"):
            for n in np.nonzero(getattr(ev, kind)[0])[0]:
                k = int(ev.attractor[0, n])
                log.append((kind, int(n), k, before[k], w.attractors[0, k]))
    return w, team, start, log


def test_an_outside_only_robot_neither_steers_to_nor_captures_inside_the_zone():
    """A robot 3.1 m from the homebase sees a red attractor 0.32 m away just inside the zone
    (within its 0.35 m reach) and one 1.5 m away outside it. Unflagged, it steers to the nearer
    and captures it; as a roamer (outside_only) it steers to the outside one and captures
    nothing."""
    robot, near, far = HOME + 3.1j, HOME + 0.25 + 2.9j, HOME + 1.5 + 3.3j
    assert abs(near - HOME) < P.home_zone_radius < abs(robot - HOME) < abs(far - HOME)
    picked = []
    for roamer in (False, True):
        w = scene(
            [(robot.real, robot.imag)],
            [(near.real, near.imag), (far.real, far.imag)],
            [RED, RED],
            outside_only=[roamer],
        )  # facing +x: both in view
        state = w.observe()[0, 0]
        assert bit(state, "red_visible") and bit(state, "red_visible_outside_homezone")
        towards = w.schema_vectors()[0, 0, MOVE_TO_RED]
        target = far if roamer else near
        assert np.angle(towards) == pytest.approx(np.angle(target - robot))
        ev = w.step(np.array([[foraging.ACQUIRE_RED]]))
        picked.append(int(ev.attractor[0, 0]) if ev.picked[0, 0] else None)
        assert abs(w.attractors[0, 0] - w.pos[0, 0]) <= P.robot_radius + P.grip_reach
    assert picked == [0, None]


def test_each_attractor_a_roamer_hands_off_is_dropped_once():
    """Four territorial robots for a full trial: every roamer drop is a hand-off just inside the
    zone's boundary, one per attractor, and no roamer picks up an attractor lying in the zone
    (before this rule a roamer re-grabbed what it had just dropped 0.32 m ahead of it, within
    its 0.35 m reach: 113 roamer drops of 19 attractors with these seeds)."""
    w, team, start, log = trial("territorial", 4, seed=0)
    roamer = team.roles == 1
    drops = [(k, after) for kind, n, k, _, after in log if kind == "dropped" and roamer[n]]
    handed = {k for k, _ in drops}
    assert len(handed) >= 10
    assert len(drops) == len(handed)  # one drop per hand-off
    radius = np.abs(np.array([at for _, at in drops]) - HOME)
    reach = P.robot_radius + P.grip_reach
    assert (radius <= P.home_zone_radius).all() and (radius > P.home_zone_radius - reach).all()
    lay = [abs(before - HOME) for kind, n, _, before, _ in log if kind == "picked" and roamer[n]]
    assert min(lay) > P.home_zone_radius
    delivered = {k for kind, n, k, _, _ in log if kind == "delivered"}
    assert {n for kind, n, *_ in log if kind == "delivered"} == {0}  # only the sorter delivers
    assert len(delivered & handed) >= 5  # the sorter, overworked, delivers some of them


def test_a_lone_sorter_starves():
    """6.3.2: "in the 1:0 case, the sorting agent 'starves' because it quickly finds all the
    nearby attractors". Alone, it picks up only attractors lying in the home zone and delivers
    fewer than one homogeneous robot in the same world (4 against 10 with these seeds; 12 and 12
    when it took any attractor it saw)."""
    w, team, start, log = trial("territorial", 1, seed=1)
    picked = [k for kind, _, k, _, _ in log if kind == "picked"]
    assert picked and (np.abs(start[picked] - HOME) <= P.home_zone_radius).all()
    sorter = int(w.delivered_count()[0])
    homogeneous = int(trial("homogeneous", 1, seed=1)[0].delivered_count()[0])
    assert sorter <= int((np.abs(start - HOME) <= P.home_zone_radius).sum())
    assert sorter < homogeneous
