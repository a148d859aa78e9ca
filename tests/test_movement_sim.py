"""Cooperative movement worlds (thesis chapter 8, Table A.3; docs/model.md section 5): attachment
sites, formations settling, crossing times, the cap, physics bounds and parameter checks, on
real pymunk worlds."""

from __future__ import annotations

import numpy as np
import pytest

from sim.tasks import movement as m

OPEN = m.MovementParams(obstacles=0)


def worlds(p, starts, seeds=(0,), discs=None):
    discs = np.zeros((0, 3)) if discs is None else discs
    layouts = [m.Layout(discs, np.asarray(starts, float)) for _ in seeds]
    return m.MovementWorlds(p, layouts, [np.random.default_rng(s) for s in seeds])


def run_to_end(w, behaviour):
    events = []
    while not w.done.all():
        ev = w.step(np.broadcast_to(behaviour, (w.B, w.N)))
        events.append((ev, w.step_events(ev)))
    return events


@pytest.mark.parametrize("formation, expected", [
    (m.COLUMN, [2j, -2j]),                        # ahead / behind along travel (+y here)
    (m.LINE, [-2, 2]),                            # left / right of travel
    (m.DIAMOND, [np.sqrt(2) * (-1 + 1j), np.sqrt(2) * (-1 - 1j),
                 np.sqrt(2) * (1 - 1j), np.sqrt(2) * (1 + 1j)]),  # the four diagonals
])
def test_attachment_sites_for_a_robot_heading_north(formation, expected):
    sites = m.attachment_sites(np.array([3 + 4j]), np.array([1j]), formation, 2.0)[0]
    assert sites - (3 + 4j) == pytest.approx(np.array(expected))
    assert np.abs(sites - (3 + 4j)) == pytest.approx(2.0)


def test_the_nearest_free_site_and_occupied_sites():
    # Robot 1 sits on robot 0's rear column site: robot 2 goes for the next nearest free one,
    # robot 1's own rear site (2 m behind it) rather than the occupied one.
    w = worlds(OPEN, [[10.0, 10.0], [8.0, 10.0], [7.5, 10.6]])
    site, has = w.formation_targets(np.full((1, 3), m.COLUMN))
    assert has.all()
    assert site[0, 2] == pytest.approx(6.0 + 10.0j, abs=0.01)  # goal 1 km ahead
    assert site[0, 1] == pytest.approx(8.0 + 10.0j, abs=0.01)  # on its site: no pull
    site, has = w.formation_targets(np.full((1, 3), m.NO_FORMATION))
    assert not has.any()
    alone = worlds(OPEN, [[10.0, 10.0]])
    assert not alone.formation_targets(np.zeros((1, 1), int))[1].any()


@pytest.mark.parametrize("formation", [m.DIAMOND, m.LINE, m.COLUMN])
def test_four_robots_started_near_each_other_settle_into_the_formation(formation):
    starts = [[2.0, 8.5], [2.0, 9.5], [2.0, 10.5], [2.0, 11.5]]  # 1 m apart
    w = worlds(OPEN, starts, seeds=(0, 1, 2))
    b = np.full((3, 4), formation)
    for _ in range(150):  # 30 simulated seconds
        w.step(b)
    err = w.site_error(b)
    assert np.nanmax(err) < 0.3, err
    assert not w.done.any() and (w.pos.real > 15).all()  # still travelling, 15 m on


def test_one_robot_alone_crosses_in_about_field_length_over_its_speed():
    # Table A.3: move_to_goal's gain 0.7 is the only steady pull, so a lone robot in the open
    # travels at 0.7 x speed; noise (0.1, redrawn every 5 s) spreads the times a little.
    seeds = range(6)
    w = worlds(OPEN, m.start_positions(OPEN, 1), seeds=seeds)
    run_to_end(w, m.NO_FORMATION)
    free = OPEN.field_length / (0.7 * OPEN.speed) * 1000.0
    t = w.crossing_ms[:, 0]
    assert ((t > free / 1.1) & (t < free * 1.1)).all(), t
    assert t.mean() == pytest.approx(free, rel=0.04)
    assert (-w.performance() == t).all()
    # Through a default obstacle field: a little longer, never stuck.
    p = m.MovementParams()
    lay = [m.make_layout(p, np.random.default_rng(s), None, 1) for s in seeds]
    w = m.MovementWorlds(p, lay, [np.random.default_rng(s) for s in seeds])
    run_to_end(w, m.NO_FORMATION)
    t = w.crossing_ms[:, 0]
    assert (t < 1.3 * free).all(), t
    # With the safety margin measured from the robot's centre (never reached by a robot of
    # radius 0.25 m > M) the robot of world 4 hovers in a pocket of discs until the cap.
    p = m.MovementParams(avoid_margin_from="centre")
    w = m.MovementWorlds(p, lay, [np.random.default_rng(s) for s in seeds])
    run_to_end(w, m.NO_FORMATION)
    assert w.timed_out.tolist() == [False, False, False, False, True, False]


def test_crossing_times_are_recorded_once_and_in_order():
    p = m.MovementParams()
    n = 6
    lay = [m.make_layout(p, np.random.default_rng(3), None, n)]
    w = m.MovementWorlds(p, lay, [np.random.default_rng(4)])
    history = run_to_end(w, m.DIAMOND)
    crossings = [(int(ni), int(a), int(place)) for _, evs in history for kind, bi, nis, a_s, places
                 in evs for ni, a, place in zip(nis, a_s, places, strict=True)]
    assert sorted(r for r, _, _ in crossings) == list(range(n))  # each robot once
    assert [place for _, _, place in crossings] == list(range(n))  # places in event order
    times = [a for _, a, _ in crossings]
    assert times == sorted(times)
    final = w.robot_metrics()[0]["crossing_ms"]
    assert np.rint(final[[r for r, _, _ in crossings]]).tolist() == times
    last, _ = history[-1]
    assert last.ended[0] and last.team_ms[0] == pytest.approx(final.max())
    assert w.trial_metrics()[0]["team_time_ms"] == pytest.approx(final.max())
    assert w.trial_metrics()[0]["crossed"] == n and w.trial_metrics()[0]["timeouts"] == 0
    assert sum(ev.ended[0] for ev, _ in history) == 1
    # the terminal step: the world no longer moves once done
    frozen = w.pos.copy()
    w.step(np.full((1, n), m.DIAMOND))
    assert np.array_equal(w.pos, frozen)


def test_the_cap_ends_a_stuck_trial_as_a_timeout():
    # A row of overlapping discs across the field: nobody can pass.
    p = m.MovementParams(cap_s=40.0)
    row = np.array([[30.0, y, 0.564] for y in np.arange(0.0, 20.5, 1.0)])
    w = worlds(p, m.start_positions(p, 4), discs=row)
    history = run_to_end(w, m.COLUMN)
    assert len(history) == m.max_steps(p) == 200
    ev = history[-1][0]
    assert ev.ended[0] and w.timed_out[0]
    assert ev.team_ms[0] == 40_000.0 and (ev.own_ms == 40_000.0).all()
    assert w.performance()[0] == -40_000.0
    metrics = w.trial_metrics()[0]
    assert metrics["timeouts"] == 1 and metrics["crossed"] == 0
    assert (w.robot_metrics()[0]["crossing_ms"] == -1).all()
    assert not any(evs for _, evs in history)  # no crossing events
    # Held off by avoid_static_obstacles, they never sink into it.
    assert w.static_gaps().min() > -0.01


def test_robots_stay_out_of_obstacles_and_each_other_in_a_default_world():
    p = m.MovementParams()
    lay = [m.make_layout(p, np.random.default_rng(5), None, 8)]
    w = m.MovementWorlds(p, lay, [np.random.default_rng(0)])
    worst_static, worst_robot = np.inf, np.inf
    while not w.done.all():
        w.step(np.full((1, 8), m.LINE))
        worst_static = min(worst_static, w.static_gaps().min())
        d = np.abs(w.pos[0][:, None] - w.pos[0][None]) + 99 * np.eye(8)
        worst_robot = min(worst_robot, d.min() - 2 * p.robot_radius)
    # a robot 0.37 m from a disc (just outside the margin) is driven in by its formation
    # within one 0.2 m cycle: 12 mm deep before the physics pushes it out
    assert worst_static > -0.015 and worst_robot > -0.015
    assert w.collisions[0] > 0  # the line formation does meet obstacles


def test_layouts_obstacles_in_the_zone_and_starts_line_abreast():
    p = m.MovementParams()
    lay = m.make_layout(p, np.random.default_rng(0), None, 8)
    assert lay.discs.shape == (30, 3)
    r = p.obstacle_radius
    assert np.pi * r * r == pytest.approx(1.0, abs=0.001)
    x, y = lay.discs[:, 0], lay.discs[:, 1]
    assert (x - r >= p.start_x + 20).all() and (x + r <= p.start_x + 50).all()
    assert (y - r >= 0).all() and (y + r <= p.field_width).all()
    d = np.abs((x + 1j * y)[:, None] - (x + 1j * y)[None]) + 99 * np.eye(30)
    assert d.min() >= 2 * r
    assert (lay.starts[:, 0] == p.start_x).all()
    assert np.diff(lay.starts[:, 1]) == pytest.approx(np.full(7, 2.0))
    assert lay.starts[:, 1].mean() == pytest.approx(10.0)
    again = m.make_layout(p, np.random.default_rng(0), None, 8)
    assert np.array_equal(lay.discs, again.discs)
    scene = m.scene(p, lay)
    assert scene["arena"] == (p.finish_x + p.overrun, 20.0)
    assert {z["name"] for z in scene["zones"]} == {"start_line", "finish_line"}
    assert all(z["x"] == p.finish_x for z in scene["zones"] if z["name"] == "finish_line")


def test_rerandomized_worlds_draw_obstacles_from_the_trial_stream():
    p = m.MovementParams(rerandomize_worlds=True)
    lay = m.make_layout(p, np.random.default_rng(0), None, 2)
    a = m.MovementWorlds(p, [lay], [np.random.default_rng(10)])
    b = m.MovementWorlds(p, [lay], [np.random.default_rng(11)])
    fixed = m.MovementWorlds(m.MovementParams(), [lay], [np.random.default_rng(10)])
    assert not np.array_equal(a.discs[0], b.discs[0])
    assert not np.array_equal(a.discs[0], lay.discs) and np.array_equal(fixed.discs[0], lay.discs)
    again = m.MovementWorlds(p, [lay], [np.random.default_rng(10)])
    assert np.array_equal(a.discs[0], again.discs[0])


def test_a_world_runs_the_same_alone_and_in_a_batch():
    p = m.MovementParams()
    lays = [m.make_layout(p, np.random.default_rng(s), None, 3) for s in range(3)]
    batch = m.MovementWorlds(p, lays, [np.random.default_rng(10 + s) for s in range(3)])
    run_to_end(batch, m.COLUMN)
    alone = m.MovementWorlds(p, lays[1:2], [np.random.default_rng(11)])
    run_to_end(alone, m.COLUMN)
    assert np.array_equal(batch.crossing_ms[1], alone.crossing_ms[0])
    assert batch.trial_metrics()[1] == alone.trial_metrics()[0]


def test_parameter_problems_name_each_bad_value():
    good = {f: getattr(m.MovementParams(), f) for f in m.MovementParams.__dataclass_fields__}
    assert m.parameter_problems(good) == []
    bad = {**good, "speed": 0.0, "site_frame": "compass", "unit_dead": 4.0,
           "obstacle_zone_end": 70.0, "physics_substeps": 0}
    names = [name for name, _, _ in m.parameter_problems(bad)]
    assert names == ["speed", "physics_substeps", "site_frame", "obstacle_zone_end", "unit_dead"]
    assert m.max_steps(m.MovementParams()) == 3000
    assert m.robots_per_world(5) == 5


def test_sites_that_tie_rank_the_one_ahead_first():
    # Robot 1 abreast of robot 0, 2 m to its left: robot 0's column sites ahead and behind are
    # equally near in the field's frame; the goal frame's tilt (robot 1 is 2 m off the centre
    # line, the goal 1 km past the finish) makes the rear one 3.8 mm nearer.
    starts = [[10.0, 10.0], [10.0, 12.0]]
    goal = OPEN.finish_x + OPEN.goal_beyond + 10j
    frame = (goal - (10 + 12j)) / abs(goal - (10 + 12j))
    front, rear = 10 + 10j + 2 * frame, 10 + 10j - 2 * frame
    here = 10 + 12j
    gap = abs(here - front) - abs(here - rear)
    tilt = np.angle(frame)
    assert 0.0037 < gap < 4 * 2 * np.sin(abs(tilt) / 2)  # within the tie (`_site_tie`)
    b = np.full((1, 2), m.COLUMN)
    site, has = worlds(OPEN, starts).formation_targets(b)
    assert has.all() and site[0, 1] == pytest.approx(front, abs=1e-12)
    nearest = m.MovementParams(obstacles=0, site_rank="nearest")
    site, _ = worlds(nearest, starts).formation_targets(b)
    assert site[0, 1] == pytest.approx(rear, abs=1e-12)
    # 5 cm behind robot 0 the rear site is 3.5 cm nearer, no tie: both readings take it.
    for p in (OPEN, nearest):
        site, _ = worlds(p, [[10.0, 10.0], [9.95, 12.0]]).formation_targets(b)
        assert site[0, 1].real < 9.0


def test_a_robot_at_the_fields_edge_is_clamped_not_repelled():
    # 5 cm from the side wall (centre 0.3 m from y = 0), no obstacles: with clamped edges
    # (docs/model.md section 5) avoid_static_obstacles is zero; with walls, the wall is inside the
    # margin.
    start = [[30.0, 0.3]]
    b = np.full((1, 1), m.NO_FORMATION)
    w = worlds(OPEN, start)
    assert w.schema_vectors(b)[0, 0, 0] == 0
    walls = worlds(m.MovementParams(obstacles=0, field_edges="walls"), start)
    avoid = walls.schema_vectors(b)[0, 0, 0]
    assert avoid.real == 0 and avoid.imag == pytest.approx(1e6)
    # Driven at full speed out of the field for 2 s, it stops at the edge and stays there.
    for _ in range(10):
        w.pos = w.physics.drive_read(np.full((1, 1), -1j), OPEN.dt)
    assert w.pos[0, 0].imag == pytest.approx(OPEN.robot_radius, abs=0.005)
    assert w.pos[0, 0].real == pytest.approx(30.0, abs=0.005)


@pytest.mark.parametrize("reading, inside, outside", [
    ("surface", 1e6, (2.0 - 0.36) / (2.0 - 0.35)),   # infinite within radius + M = 0.35 m
    ("centre", (2.0 - 0.34) / (2.0 - 0.1), (2.0 - 0.36) / (2.0 - 0.1)),  # never within 0.1 m
])
def test_the_safety_margin_is_measured_from_the_robots_surface(reading, inside, outside):
    # A disc's surface, then another robot's, 0.34 m and 0.36 m from the robot's centre.
    p = m.MovementParams(obstacles=0, avoid_margin_from=reading)
    b = np.full((1, 2), m.NO_FORMATION)
    for r, expected in ((0.34, inside), (0.36, outside)):
        disc = np.array([[30.0 + r + 0.564, 10.0, 0.564]])
        w = worlds(p, [[30.0, 10.0], [30.0, 15.0]], discs=disc)
        avoid = w.schema_vectors(b)[0, 0, 0]
        assert avoid == pytest.approx(-expected, rel=1e-12)
        w = worlds(p, [[30.0, 10.0], [30.0 + r + p.robot_radius, 10.0]])
        avoid = w.schema_vectors(b)[0, 0, 1]
        assert avoid == pytest.approx(-expected, rel=1e-12)
