"""Real TrialRecord / RunRecord objects with realistic shapes, built by hand for the sink, MCAP,
reduction and query tests (foraging-like: N robots, T steps, M attractors, S states, A
behaviours; pipeline.contract)."""

from __future__ import annotations

import numpy as np

from pipeline.contract import EVENT_KINDS, RunRecord, RunSpec, Scene, TrialRecord, TrialTrace
from pipeline.store.folder import Store
from pipeline.store.sinks import ShardSink

BEHAVIOURS = ["wander", "stay_near_home", "acquire_red", "acquire_blue", "deliver_red",
              "deliver_blue"]


def spec(condition: str = "homogeneous", learning: bool = False, team_size: int = 4,
         world: int = 0, trials: int = 3, task: str = "foraging",
         experiment: str | None = None) -> RunSpec:
    """A RunSpec; the experiment defaults to "learning" or "hand-coded"."""
    experiment = experiment or ("learning" if learning else "hand-coded")
    return RunSpec(task, experiment, condition, learning, team_size, world, trials,
                   (("trial_steps", 3000),))


def scene() -> Scene:
    """The foraging arena: 10 x 10 m, five 1 x 1 m obstacles, home zone and two bins."""
    obstacles = np.array([[1.0, 1.0, 2.0, 2.0], [7.0, 1.0, 8.0, 2.0], [1.0, 7.0, 2.0, 8.0],
                          [7.0, 7.0, 8.0, 8.0], [4.5, 8.0, 5.5, 9.0]])
    zones = [
        {"name": "home_zone", "x": 5.0, "y": 5.0, "radius": 3.0, "color": (0.6, 0.6, 0.6, 0.15)},
        {"name": "red_bin", "x": 4.25, "y": 5.0, "radius": 0.5, "color": (0.9, 0.1, 0.1, 0.4)},
        {"name": "blue_bin", "x": 5.75, "y": 5.0, "radius": 0.5, "color": (0.1, 0.2, 0.9, 0.4)},
    ]
    return Scene((10.0, 10.0), obstacles, zones, 0.247, 0.076, ["red", "blue"])


def events(rng: np.random.Generator, n_events: int, steps: int, robots: int) -> dict:
    """n_events random events over the trial (columns as in TrialRecord.events)."""
    return {
        "step": np.sort(rng.integers(0, steps, n_events)).astype(np.int32),
        "robot": rng.integers(0, robots, n_events).astype(np.int16),
        "kind": rng.integers(0, len(EVENT_KINDS), n_events).astype(np.int8),
        "a": rng.integers(0, 40, n_events).astype(np.int32),
        "b": rng.integers(0, 2, n_events).astype(np.int32),
    }


def trace(rng: np.random.Generator, steps: int = 3000, robots: int = 4,
          objects: int = 40) -> TrialTrace:
    """A random-walk trace; object j leaves play at step 10 * (j + 1)."""
    xy = np.clip(5.0 + np.cumsum(rng.normal(0, 0.02, (steps, robots, 2)), axis=0), 0.3, 9.7)
    active = np.arange(steps)[:, None] < 10 * (np.arange(objects)[None, :] + 1)
    return TrialTrace(
        dt=0.2,
        robot_xy=xy,
        robot_heading=rng.uniform(-np.pi, np.pi, (steps, robots)),
        behaviour=rng.integers(0, len(BEHAVIOURS), (steps, robots)),
        state=rng.integers(0, 512, (steps, robots)),
        reward=rng.choice([-1.0, 1.0], (steps, robots)),
        object_xy=np.broadcast_to(rng.uniform(0, 10, (1, objects, 2)), (steps, objects, 2)),
        object_active=active,
        object_kind=np.arange(objects) % 2,
    )


def trial(run: RunSpec, k: int, performance: float, traced: bool = False,
          policy_changes: int | None = None, seed: int = 0, steps: int = 3000) -> TrialRecord:
    """A TrialRecord with 50 events, optionally traced."""
    rng = np.random.default_rng([seed, k, run.world, run.team_size])
    metrics = {"steps": float(steps), "pickups": 12.0, "drops": 3.0,
               "deliveries": float(int(performance)), "reward_mean": -0.9}
    if policy_changes is not None:
        metrics["policy_changes"] = float(policy_changes)
        metrics["policy_changes_mean"] = policy_changes / run.team_size
    log = events(rng, 50, steps, run.team_size)
    if policy_changes is not None:
        log = _with_policy_changes(log, policy_changes, run.team_size)
    return TrialRecord(run, k, float(performance), metrics, log,
                       trace(rng, steps, run.team_size) if traced else None)


def _with_policy_changes(log: dict, count: int, robots: int) -> dict:
    """The random events with exactly `count` (<= 50) of them policy changes: the first
    `count` events become policy_change events of robots in turn (0, 1, ..., 0, 1, ...), the
    others keep their kinds, a random policy_change among them becoming a kick."""
    change, kick = EVENT_KINDS.index("policy_change"), EVENT_KINDS.index("kick")
    kind = np.where(log["kind"] == change, kick, log["kind"]).astype(np.int8)
    robot = log["robot"].copy()
    kind[:count] = change
    robot[:count] = np.arange(count) % robots
    return {**log, "kind": kind, "robot": robot}


def run_end(run: RunSpec, roles: list[int] | None = None, policy: np.ndarray | None = None,
            visits: np.ndarray | None = None, states: int = 512) -> RunRecord:
    """A RunRecord: roles for hand-coded teams, or a final policy (N, S) for learning ones."""
    n = run.team_size
    if visits is None:
        visits = np.ones((n, states), dtype=np.int64)
    return RunRecord(
        run,
        final_policy=policy,
        visits=visits,
        roles=None if roles is None else np.asarray(roles),
        behaviour_names=list(BEHAVIOURS),
        scene=scene(),
    )


def commit(sink: ShardSink) -> dict:
    """Commit a sink written straight into a store, and record the segment there as the driver
    does (`Store.commit_segment`), so that readers and reductions see it."""
    summary = sink.commit()
    Store(sink.store_root).commit_segment(summary["batch_id"], summary["segment"],
                                          sink.committed_files(), b"",
                                          {"segment": summary["segment"]})
    return summary
