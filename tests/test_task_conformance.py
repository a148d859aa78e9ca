"""Every registered task against the task surface (`pipeline.tasks`): its modules and worlds
meet `SimModule`, `TeamModule` and `WorldsBatch`, its declared capabilities are what its modules
do, two worlds built from layouts and stepped a few cycles by a hand-coded team (and its
opponent) return the shapes and dtypes the surface names, the trace decodes, the cost model's
terms are sound, and the same seeds give the same numbers."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import tasks
from pipeline.contract import EVENT_KINDS
from pipeline.simulate import seeding
from sim.physics import PhysicsBatch, SpaceIO

CYCLES = 12
SEED = 3


def _members(protocol: type) -> list[str]:
    """A protocol's declared attributes and methods."""
    methods = [n for n, v in vars(protocol).items() if callable(v) and not n.startswith("_")]
    return [*protocol.__annotations__, *methods]


def _play(task: tasks.Task, team_size: int) -> dict[str, np.ndarray]:
    """Two worlds of the task's first hand-coded team, CYCLES cycles: what each call returned."""
    sim, team_module = task.sim, task.team
    p = task.make_params(dict(sim.steps_params(CYCLES)))
    names = (sim.BEHAVIOURS, sim.FEATURES)
    layouts = [sim.make_layout(p, seeding.world_rng(SEED, task.name, w),
                               seeding.start_rng(SEED, task.name, w, team_size), team_size)
               for w in range(2)]
    team = team_module.make_team(team_module.HAND_CODED[0], team_size, p, *names)
    rival = team_module.opponent(p, team_size, *names)
    worlds = sim.Worlds(p, layouts, [np.random.default_rng(SEED + w) for w in range(2)],
                        **team_module.world_options(p, team_size, team))
    assert isinstance(worlds, tasks.WorldsBatch)
    if task.physics == "spaces":
        assert isinstance(worlds.io, SpaceIO)
    else:
        assert task.physics == "batch" and isinstance(worlds.physics, PhysicsBatch)
        assert worlds.stepped_finely.shape == (2,)
    R = worlds.n_robots
    assert R == sim.robots_per_world(team_size)
    behaviour = team.initial(2)
    rivals = rival.initial(2) if rival is not None else None
    assert behaviour.shape == (2, team_size)
    raw, states, kinds = [], [], []
    for _ in range(CYCLES):
        observed = worlds.observe()
        assert observed.shape == (2, R) and np.issubdtype(observed.dtype, np.integer)
        assert ((0 <= observed) & (observed < sim.N_STATES)).all()
        learned = team_module.learning_state(observed[:, :team_size])
        assert ((0 <= learned) & (learned < team_module.N_LEARNING_STATES)).all()
        behaviour = team.act(behaviour, observed[:, :team_size])
        commands = behaviour
        if rival is not None:
            rivals = rival.act(rivals, observed[:, team_size:])
            commands = np.concatenate((behaviour, rivals), axis=1)
        assert commands.shape == (2, R)
        assert ((0 <= commands) & (commands < len(sim.BEHAVIOURS))).all()
        events = worlds.step(commands)
        for kind, *columns in worlds.step_events(events):
            kinds.extend([kind] if isinstance(kind, str) else list(kind[0]))
            assert len({np.size(c) for c in columns}) == 1
        for reward in team_module.REWARD_FUNCTIONS.values():
            assert np.shape(reward(events, team_size, p)) == (2, team_size)
        raw.append(tuple(np.array(a, copy=True) for a in worlds.trace_raw()))
        states.append(observed.copy())
        assert worlds.done.shape == (2,) and worlds.done.dtype == bool
    assert set(kinds) <= set(EVENT_KINDS)
    performance = np.asarray(worlds.performance())
    assert performance.shape == (2,)
    assert len(worlds.trial_metrics()) == len(worlds.robot_metrics()) == 2
    decoded = worlds.trace_decode(tuple(np.stack([r[k][0] for r in raw])
                                        for k in range(len(raw[0]))))
    assert decoded["robot_xy"].shape == (CYCLES, R, 2)
    assert decoded["robot_heading"].shape == (CYCLES, R)
    assert decoded["object_xy"].shape[::2] == (CYCLES, 2)
    assert decoded["object_active"].shape == decoded["object_xy"].shape[:2]
    assert np.isfinite(decoded["robot_xy"]).all()
    return {"states": np.stack(states), "xy": decoded["robot_xy"], "performance": performance}


@pytest.mark.parametrize("name", list(tasks.TASKS))
def test_every_task_gives_the_surface_and_declares_what_it_does(name: str) -> None:
    task = tasks.get(name)
    for module, protocol in ((task.sim, tasks.SimModule), (task.team, tasks.TeamModule)):
        missing = [n for n in _members(protocol) if not hasattr(module, n)]
        assert not missing and isinstance(module, protocol), (module.__name__, missing)
    assert task.sim.NAME == name
    assert task.restarts == callable(getattr(task.sim.Worlds, "restart", None))
    assert task.batch_worlds is None or task.batch_worlds >= 1
    assert (task.compiled_trial is None) == (name != "foraging")
    assert set(task.team.LEARNING_ACTIONS) <= set(task.sim.BEHAVIOURS)
    p = task.make_params({})
    assert task.sim.parameter_problems(task.defaults()) == []
    for learning in (False, True):
        terms = task.sim.cycle_cost(p, learning)
        assert len(terms) == 3 and all(t >= 0 for t in terms) and sum(terms) > 0
    assert 0 < task.sim.expected_steps(p) <= task.sim.max_steps(p)


@pytest.mark.parametrize("name", list(tasks.TASKS))
def test_every_task_steps_two_worlds_and_repeats_itself(name: str) -> None:
    task = tasks.get(name)
    size = 2
    first, again = _play(task, size), _play(task, size)
    for key, values in first.items():
        np.testing.assert_array_equal(values, again[key], err_msg=f"{name}: {key}")
    assert np.ptp(first["xy"], axis=0).max() > 0  # the robots moved
