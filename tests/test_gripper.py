"""Gripper rules of multi-foraging (docs/model.md section 3): capture, carry, drop, delivery,
hand-off, with the capture disc round the centre (`DISC_BODY`; tests/test_foraging_readings.py
tests the gripper point)."""

import numpy as np

from learners.foraging import HandCodedTeam
from sim.tasks import foraging
from tests.foraging_scenes import DISC_BODY
from tests.foraging_scenes import scene as _scene

RED, BLUE = foraging.RED, foraging.BLUE
AR, AB, DR, DB, WANDER = (
    foraging.ACQUIRE_RED,
    foraging.ACQUIRE_BLUE,
    foraging.DELIVER_RED,
    foraging.DELIVER_BLUE,
    foraging.WANDER,
)
P = foraging.ForagingParams(**DISC_BODY)
RED_BIN, BLUE_BIN = (complex(*b) for b in P.bins)


def scene(*args, **kwargs):
    """A constructed scene (`tests.foraging_scenes.scene`) with the disc body."""
    return _scene(*args, **{**DISC_BODY, "territorial_scope": "gripper", **kwargs})


def act(w, behaviour):
    w.observe()
    return w.step(np.array([behaviour]))


def test_capture_needs_the_acquired_colour_and_reach():
    w = scene([(2.0, 2.0)], [(2.3, 2.0), (2.0, 2.3)], [BLUE, RED])
    ev = act(w, [AR])
    assert ev.picked[0, 0] and ev.attractor[0, 0] == 1
    assert w.status[0].tolist() == [foraging.ON_FLOOR, foraging.CARRIED]
    far = scene([(2.0, 2.0)], [(2.6, 2.0)], [RED], headings=[np.pi])
    assert not act(far, [AR]).picked[0, 0]


def test_carried_attractor_follows_the_gripper():
    w = scene([(2.0, 2.0)], [(2.3, 2.0)], [RED])
    act(w, [AR])
    for _ in range(20):
        act(w, [DR])
    reach = P.robot_radius + P.attractor_radius
    assert w.attractors[0, 0] == w.pos[0, 0] + reach * w.heading[0, 0]
    assert abs(w.attractors[0, 0] - complex(2.3, 2.0)) > 0.3


def test_wrong_bin_drop_stays_on_the_floor_and_can_be_picked_again():
    start = BLUE_BIN + 0.5j  # a robot carrying red to the blue bin
    w = scene([(start.real, start.imag)], [(start.real + 0.3, start.imag)], [RED])
    assert act(w, [AR]).picked[0, 0]
    ev = act(w, [WANDER])
    assert ev.dropped[0, 0] and not ev.delivered[0, 0]
    assert w.status[0, 0] == foraging.ON_FLOOR and w.delivered_count()[0] == 0
    spot = w.attractors[0, 0]
    act(w, [WANDER])
    assert w.attractors[0, 0] == spot  # lies where it was dropped
    picked = False
    for _ in range(100):
        if act(w, [AR]).picked[0, 0]:
            picked = True
            break
    assert picked and w.holding[0, 0] == 0


def test_delivery_counts_once_and_removes_the_attractor():
    start = RED_BIN + 0.6  # right of the red bin, facing it
    w = scene([(start.real, start.imag)], [(start.real - 0.3, start.imag)], [RED], headings=[np.pi])
    assert act(w, [AR]).picked[0, 0]
    ev = act(w, [WANDER])
    assert ev.delivered[0, 0] and not ev.dropped[0, 0]
    assert w.status[0, 0] == foraging.DELIVERED and w.delivered_count()[0] == 1
    for _ in range(50):
        ev = act(w, [AR])
        assert not ev.picked.any() and not ev.delivered.any()
    assert w.delivered_count()[0] == 1
    assert not (w.observe()[0, 0] >> foraging.FEATURE_BIT["red_visible"]) & 1


def test_lower_numbered_robot_wins_a_shared_attractor():
    w = scene([(2.0, 2.0), (2.6, 2.0)], [(2.3, 2.0)], [RED], headings=[0.0, np.pi])
    ev = act(w, [AR, AR])
    assert ev.picked[0].tolist() == [True, False]


def _run(w, team, steps):
    behaviour = team.initial(1)
    log = []
    for t in range(steps):
        behaviour = team.act(behaviour, w.observe())
        ev = w.step(behaviour)
        for kind in ("picked", "dropped", "delivered"):
            for n in np.nonzero(getattr(ev, kind)[0])[0]:
                log.append((t, kind, int(n)))
    return log


def test_territorial_hand_off_at_the_home_zone_boundary():
    """A roamer drops a red attractor on the zone boundary and leaves it; the sorter delivers it."""
    home = complex(*P.home)
    roamer = home + 3.6j
    team = HandCodedTeam("territorial", 2, foraging.BEHAVIOURS, foraging.FEATURES, "gripper")
    w = scene(
        [(home.real + 2.0, home.imag - 2.0), (roamer.real, roamer.imag)],
        [(roamer.real, roamer.imag - 0.36)],
        [RED],
        headings=[0.0, -np.pi / 2],
    )
    log = _run(w, team, 600)
    assert [(k, n) for _, k, n in log] == [("picked", 1), ("dropped", 1)]
    spot = w.attractors[0, 0]
    assert P.home_zone_radius - 0.5 < abs(spot - home) <= P.home_zone_radius
    assert w.status[0, 0] == foraging.ON_FLOOR
    # The sorter, a little way inside the zone and facing the handed-off attractor, delivers it.
    start = spot + 1.0 * (home - spot) / abs(home - spot)
    facing = np.angle(spot - start)
    w = scene(
        [(start.real, start.imag), (home.real, home.imag + 4.5)],
        [(spot.real, spot.imag)],
        [RED],
        headings=[facing, 0.0],
    )
    log = _run(w, team, 1500)
    assert [(k, n) for _, k, n in log] == [("picked", 0), ("delivered", 0)]
    assert w.delivered_count()[0] == 1
