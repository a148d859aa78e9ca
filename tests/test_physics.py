"""Robots cannot pass through walls, obstacles or each other (docs/model.md section 1)."""

import numpy as np

from sim.physics import PhysicsBatch, PhysicsParams

R = 0.247
PARAMS = PhysicsParams(radius=R)


def drive(world, velocity, cycles=500):
    for _ in range(cycles):
        world.drive(np.asarray(velocity, dtype=complex)[None, :], 0.2)
        yield world.read()[0]


def test_robot_driven_into_a_wall_stays_outside():
    w = PhysicsBatch((10.0, 10.0), [np.zeros((0, 4))], np.array([[[5.0, 1.0]]]), PARAMS)
    ys = [pos[0].imag for pos in drive(w, [-0.1j])]
    assert min(ys) > R - 0.01
    assert ys[-1] < R + 0.01  # it did reach the wall


def test_robot_driven_into_an_obstacle_stays_outside():
    box = np.array([[4.0, 4.0, 5.0, 5.0]])
    w = PhysicsBatch((10.0, 10.0), [box], np.array([[[3.0, 4.5]]]), PARAMS)
    xs = [pos[0].real for pos in drive(w, [0.1])]
    assert max(xs) < 4.0 - R + 0.01
    assert xs[-1] > 4.0 - R - 0.01


def test_robot_driven_into_an_obstacle_corner_stays_outside():
    box = np.array([[4.0, 4.0, 5.0, 5.0]])
    w = PhysicsBatch((10.0, 10.0), [box], np.array([[[3.0, 3.0]]]), PARAMS)
    for pos in drive(w, [0.1 + 0.1j]):
        p = pos[0]
        gap = abs(p - complex(np.clip(p.real, 4, 5), np.clip(p.imag, 4, 5)))
        assert gap > R - 0.01


def test_robots_pushed_together_do_not_overlap():
    w = PhysicsBatch((10.0, 10.0), [np.zeros((0, 4))], np.array([[[4.0, 5.0], [6.0, 5.0]]]), PARAMS)
    for pos in drive(w, [0.1, -0.1]):
        assert abs(pos[0] - pos[1]) > 2 * R - 0.01


def test_worlds_in_a_batch_are_independent():
    starts = np.array([[[5.0, 1.0]], [[2.0, 2.0]]])
    both = PhysicsBatch((10.0, 10.0), [np.zeros((0, 4))] * 2, starts, PARAMS)
    alone = PhysicsBatch((10.0, 10.0), [np.zeros((0, 4))], starts[1:], PARAMS)
    for _ in range(50):
        both.drive(np.array([[-0.1j], [0.1 + 0.05j]]), 0.2)
        alone.drive(np.array([[0.1 + 0.05j]]), 0.2)
    assert both.read()[1, 0] == alone.read()[0, 0]


def test_no_robot_sinks_into_anything_during_a_crowded_trial():
    """Eight foragers for a full 10-minute trial: every gap stays above -1 cm."""
    from learners.foraging import HandCodedTeam
    from pipeline.simulate import seeding
    from sim.tasks import foraging

    p = foraging.ForagingParams()
    layout = foraging.make_layout(
        p, seeding.world_rng(0, "foraging", 0), seeding.start_rng(0, "foraging", 0, 8), 8
    )
    w = foraging.ForagingWorlds(p, [layout], [np.random.default_rng(0)])
    team = HandCodedTeam("homogeneous", 8, foraging.BEHAVIOURS, foraging.FEATURES)
    behaviour = team.initial(1)
    worst_static, worst_robot, fine = np.inf, np.inf, 0
    for _ in range(p.trial_steps):
        behaviour = team.act(behaviour, w.observe())
        w.step(behaviour)
        fine += int(w._fine[0])
        gap = w.static_gap
        worst_static = min(worst_static, gap.min())
        d = np.abs(w.pos[0, :, None] - w.pos[0, None, :]) + np.eye(8) * 10
        worst_robot = min(worst_robot, d.min() - 2 * R)
    assert worst_static > -0.01 and worst_robot > -0.01
    assert w.delivered_count()[0] > 10
