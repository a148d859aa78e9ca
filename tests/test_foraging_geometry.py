"""Foraging geometry as the thesis's text gives it: avoid distances measured from the robot's
centre (Appendix A) and the shapes of Figure 6.1 (disc obstacles of 1 m^2, square delivery
areas)."""

import numpy as np
import pytest

from sim.physics import PhysicsBatch, PhysicsParams
from sim.tasks import foraging
from tests.foraging_scenes import scene

P = foraging.ForagingParams()
AVOID_OBSTACLES = foraging.SCHEMAS.index("avoid_static_obstacles")
AVOID_ROBOTS = foraging.SCHEMAS.index("avoid_robots")
RED = foraging.RED


def schema(w, column):
    w.observe()
    return w.schema_vectors()[0, :, column]


def appendix_a(r):
    """(S - r) / (S - M) with the foraging sphere of influence and safety margin."""
    return (P.avoid_sphere - r) / (P.avoid_sphere - P.avoid_margin)


def test_avoid_wall_takes_the_distance_from_the_robots_centre():
    """A robot whose centre is 1.0 m from the left wall: r = 1.0 (surface to surface would be
    0.753 and give 0.534)."""
    v = schema(scene([(1.0, 5.0)]), AVOID_OBSTACLES)[0]
    assert v == pytest.approx(appendix_a(1.0))  # 0.357, pointing away from the wall (+x)


def test_avoid_obstacle_takes_the_distance_from_the_centre_to_the_discs_closest_point():
    """The robot's centre 0.8 m from the disc's edge: magnitude (1.5 - 0.8) / 1.4 = 0.5, along
    the line from the disc's centre to the robot."""
    centre = 5.0 + 8.0j
    robot = centre + (P.obstacle_radius + 0.8) * np.exp(1j * 0.3)
    w = scene([(robot.real, robot.imag)], obstacles=[(centre.real, centre.imag, P.obstacle_radius)])
    v = schema(w, AVOID_OBSTACLES)[0]
    assert abs(v) == pytest.approx(0.5)
    assert np.angle(v) == pytest.approx(0.3)


def test_avoid_robots_takes_the_distance_to_the_other_robots_body():
    """Centres 1.2 m apart: r = 1.2 - 0.247 = 0.953 (from one centre to the other robot's
    edge), so each is pushed away with 0.391 (surface to surface: 0.706 and 0.567)."""
    v = schema(scene([(3.0, 5.0), (4.2, 5.0)]), AVOID_ROBOTS)
    assert v == pytest.approx([-appendix_a(1.2 - P.robot_radius), appendix_a(1.2 - P.robot_radius)])


@pytest.mark.parametrize("apart, repelled", [(1.74, True), (1.76, False), (1.8, False)])
def test_robot_repulsion_reaches_1_75_m_between_centres(apart, repelled):
    """Sphere 1.5 m + robot radius 0.247 m: repulsion starts 1.747 m between centres (not
    1.994 m, as surface-to-surface distances gave)."""
    v = schema(scene([(3.0, 5.0), (3.0 + apart, 5.0)]), AVOID_ROBOTS)
    assert bool(abs(v[0]) > 0) is repelled


def test_layout_obstacles_are_discs_of_one_square_metre():
    """Five discs of 1 m^2 (thesis 6.3, 5 % of the arena; Figure 6.1's gray circles), inside the
    arena, apart from one another and 1.5 m clear of the homebase; nothing placed inside one."""
    for seed in range(5):
        lay = foraging.make_layout(
            P, np.random.default_rng(seed), np.random.default_rng(seed + 1), 8
        )
        discs = lay.discs
        assert discs.shape == (P.obstacles, 3)
        assert (discs[:, 2] == P.obstacle_radius).all()
        assert np.pi * discs[:, 2] ** 2 == pytest.approx(np.ones(P.obstacles), abs=1e-3)
        c, r = discs[:, 0] + 1j * discs[:, 1], discs[:, 2]
        assert (c.real - r >= 0).all() and (c.real + r <= P.arena_width).all()
        assert (c.imag - r >= 0).all() and (c.imag + r <= P.arena_height).all()
        apart = np.abs(c[:, None] - c[None, :]) + np.eye(len(c)) * 10
        assert (apart >= 2 * P.obstacle_radius).all()
        assert (np.abs(c - complex(*P.home)) - r >= P.obstacle_clear_of_home).all()
        for pts, clearance in ((lay.attractors, P.attractor_radius), (lay.starts, P.robot_radius)):
            z = pts[:, 0] + 1j * pts[:, 1]
            assert (np.abs(z[:, None] - c[None, :]) - r > clearance).all()
        # The replay scene (foraging.scene) draws the discs themselves.
        assert foraging.scene(P, lay)["obstacles"] == pytest.approx(discs)
    bins = [z for z in foraging.scene(P, lay)["zones"] if z["name"].endswith("_bin")]
    assert [(z["shape"], z["side"], "radius" in z) for z in bins] == [("square", 1.0, False)] * 2


def test_a_robot_stops_on_the_round_obstacle():
    """Driven diagonally at a disc obstacle, a robot stops one obstacle radius plus one robot
    radius from its centre (0.811 m); the corner of a 1 m square would stop it at 0.95 m."""
    disc = np.array([[5.0, 5.0, P.obstacle_radius]])
    w = PhysicsBatch((10.0, 10.0), [disc], np.array([[[3.0, 3.0]]]), PhysicsParams(P.robot_radius))
    closest = np.inf
    for _ in range(400):
        w.drive(np.array([[0.07 + 0.07j]]), 0.2)
        closest = min(closest, abs(w.read()[0, 0] - (5 + 5j)))
    end = abs(w.read()[0, 0] - (5 + 5j))
    assert closest > P.obstacle_radius + P.robot_radius - 0.01
    assert end == pytest.approx(P.obstacle_radius + P.robot_radius, abs=0.01)


def test_the_delivery_area_is_a_square():
    """An attractor dropped 0.45 m right of and above the red area's centre (0.64 m from it:
    outside a 0.5 m disc) lies in the 1 m square and is delivered; one dropped 0.55 m right of
    it is not."""
    red_bin = complex(*P.bins[RED])
    for offset, delivered in ((0.45 + 0.45j, True), (0.55 + 0.0j, False)):
        spot = red_bin + offset
        start = spot - (P.robot_radius + P.attractor_radius)  # the gripper reaches the spot
        w = scene([(start.real, start.imag)], [(spot.real, spot.imag)], [RED])
        # Place the carried attractor by hand: the robot holds it at the spot.
        w.status[0, 0], w.holding[0, 0], w.held_colour[0, 0] = foraging.CARRIED, 0, RED
        w.observe()
        ev = w.step(np.array([[foraging.WANDER]]))
        assert bool(ev.delivered[0, 0]) is delivered and bool(ev.dropped[0, 0]) is not delivered
        assert w.attractors[0, 0] == spot
        assert w.delivered_count()[0] == int(delivered)
