"""The engine: runs a batch of runs of one task and team size in lockstep and feeds a sink.

Wires a task (`pipeline.tasks`: its world from `sim.tasks`, its teams and rewards from
`learners`) and a sink (`pipeline.contract.Sink`) together (docs/architecture.md, "The simulation
core"); it names no task. Contract used by the executor:

    batch = Batch(runs=(RunSpec, ...), study_seed=...)   # same task/size/trials/world params
    state = run_batch(batch, sink, start=0, stop=K, state=None, trace=lambda trial: bool)
    state = run_batch(batch, sink, start=K, stop=2K, state=state, trace=...)

`state` is a picklable `BatchState` (learner Q-tables, exploration rates, visit counters): the
only thing carried between trials, so a batch committed at a segment boundary resumes with the
same bits. Every random draw comes from `numpy.random.SeedSequence` keyed by the study seed,
the run key and the trial index, so results do not depend on which batch a run is in.

A batch's runs share the task, experiment, team size, trial count, kind (learning or
hand-coded) and the world's and engine's parameters, except that learning runs of a task that
mixes team sizes (`MIXED_TEAM_SIZES`: foraging, movement) may have teams of several sizes: the
robot arrays are then (B, N) for the largest team, N below, and each run's records are cut to its
own team (`sizes`); their conditions (hand-coded team or
reward), learner parameters (`learners.qlearning.QParams`, e.g. the variants of a sweep) and
the task parameters its teams, rewards and opponent alone read (the task's per_world_params:
soccer's touch_gamma and opponent) may differ from world to world: each world is stepped with
its own team, reward, opponent and learner settings, and its numbers are those it would have in
a batch of its own.

One control cycle (docs/architecture.md): perception -> selection (FSA or Q-learner query, and the
opponent's FSA where the task has one) -> motor schemas, physics and task rules (the task's
`step`) -> rewards for the next cycle -> events. A world whose trial has ended (a simplified
soccer game at its tenth goal) is no longer stepped by its task, and its learners neither query
nor update.

The worlds of a cycle are *slots* (`_play_group`). Hand-coded runs carry nothing from trial to
trial, so a hand-coded batch plays several trials of every run side by side (lanes,
`trial_groups`, up to LANE_WORLDS worlds a cycle): slot l * B + w is run w's trial group[l],
with that trial's own draws, so its numbers are those it has played alone. Learning runs play
one trial after another on one slot each. Where the task's worlds restart one by one
(`Worlds.restart(b, layout, rng)`), a slot whose trial ends starts its run's next trial of the
group at once (a movement team that has crossed, a simplified game at its last goal) while the
others play on; elsewhere the group's trials end together. Records go to the sink in (trial,
run) order either way.

A task whose cycle is compiled end to end (`Task.compiled_trial`: foraging) plays each group
of trials (a learning trial, or a hand-coded group's trials side by side) in one compiled call
(`pipeline.simulate.compiled_trial`) instead of the cycle written out in `_play_group`; the
numbers are the same (tested), the interpreter's share of a cycle is gone.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from learners.qlearning import QLearners, QParams
from pipeline import tasks
from pipeline.contract import EVENT_KINDS, RunRecord, RunSpec, Scene, Sink, TrialRecord, TrialTrace
from pipeline.simulate import compiled_trial, seeding
from pipeline.simulate.row_sums import add_row_sums

_KIND = {name: i for i, name in enumerate(EVENT_KINDS)}


@dataclass(frozen=True)
class Batch:
    """Runs stepped in lockstep: same task, experiment, kind, team size, trials, and world and
    engine parameters (`batch_key`); conditions, learner parameters and the task's per-world
    parameters may differ."""

    runs: tuple[RunSpec, ...]
    study_seed: int

    def __post_init__(self) -> None:
        first = tasks.batch_key(self.runs[0])
        for run in self.runs[1:]:
            if tasks.batch_key(run) != first:
                raise ValueError(f"run {run.run_id} cannot share a batch with "
                                 f"{self.runs[0].run_id}")


@dataclass
class BatchState:
    """What a batch carries from one trial to the next (picklable).

    next_trial: the first trial not yet run; q: (B, N, S, A) Q-tables and epsilon: (B, N)
    exploration rates of learning teams (None for hand-coded teams); visits: (B, N, S) int64
    steps per state over the run's last 10 % of trials.
    """

    run_ids: tuple[str, ...]
    next_trial: int
    q: np.ndarray | None
    epsilon: np.ndarray | None
    visits: np.ndarray


LANE_WORLDS = 64
"""Worlds a hand-coded batch steps side by side: its runs' trials are independent draws, so
`run_batch` plays several trials of every run at once (lanes) until about this many worlds share
each control cycle (`pipeline bench`: 16 to 64 worlds of 8 foraging robots go from 317k to 444k
robot-steps/s; wider gains little)."""


def trial_groups(start: int, stop: int, trace: Callable[[int], bool], lanes: int,
                 queued: bool = False) -> list[list[int]]:
    """Trials [start, stop) in the groups `run_batch` plays side by side: consecutive untraced
    trials, at most `lanes` a group (queued: however many, the task's worlds restarting one by
    one take them in turn on `lanes` slots per run); a traced trial alone (its trace holds one
    world per run)."""
    groups: list[list[int]] = []
    for trial in range(start, stop):
        full = not queued and len(groups[-1]) >= lanes if groups else False
        if trace(trial) or not groups or full or trace(groups[-1][0]):
            groups.append([trial])
        else:
            groups[-1].append(trial)
    return groups


def visit_window(trials: int) -> int:
    """Trials counted in the visit profile: the last 10 %, at least one (docs/model.md section
    6)."""
    return max(1, math.ceil(0.1 * trials))


class _EventLog:
    """Collects a trial's events for the whole batch as flat arrays, then splits per world.

    parts: per `add`, its step (an int, or (K,) steps), kind code (an int, or (K,) codes) and
    (K,) world, robot and two value arrays; the columns are joined once, in `per_world`."""

    def __init__(self) -> None:
        self.parts: list[tuple[Any, Any, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self._codes: dict[tuple[str, ...], np.ndarray] = {}  # names -> their EVENT_KINDS codes

    def add(
        self, step: int | np.ndarray, kind: str | tuple[tuple[str, ...], np.ndarray],
        b: np.ndarray, n: np.ndarray, a: np.ndarray, v: np.ndarray,
    ) -> None:
        """Events at `step` (or one step per event, (K,)), of one kind (its name) or of several
        (names, (K,) each event's index into names: a task's block of events in one add)."""
        if not len(b):
            return
        if isinstance(kind, str):
            self.parts.append((step, _KIND[kind], b, n, a, v))
            return
        names, index = kind
        codes = self._codes.get(names)
        if codes is None:
            codes = self._codes[names] = np.array([_KIND[k] for k in names], dtype=np.int8)
        self.parts.append((step, codes[index], b, n, a, v))

    def per_world(self, n_worlds: int) -> list[dict[str, np.ndarray]]:
        """Each world's events in the order they were added: step (int32), robot (int16), kind
        (int8), a and b (int32), (K_w,) each."""
        if self.parts:
            steps, kinds, *columns = zip(*self.parts, strict=True)
            sizes = np.fromiter(map(len, columns[0]), np.int64, len(kinds))
            step = _per_event(steps, sizes, np.int32)
            kind = _per_event(kinds, sizes, np.int8)
            b, n, a, v = (np.concatenate(column) for column in columns)
        else:
            step, kind, b, n, a, v = (
                np.zeros(0, dt)
                for dt in (np.int32, np.int8, np.int64, np.int64, np.int64, np.int64)
            )
        # by world, each world's events in order (a stable sort has one answer: on int16 keys
        # numpy's is a radix sort, several times faster than on int64)
        keys = b.astype(np.int16) if n_worlds < 2**15 else b
        order = np.argsort(keys, kind="stable")
        bounds = np.searchsorted(b[order], np.arange(n_worlds + 1)).tolist()
        step, kind = step[order], kind[order]
        robot, first, second = (n[order].astype(np.int16), a[order].astype(np.int32),
                                v[order].astype(np.int32))
        return [{"step": step[lo:hi], "robot": robot[lo:hi], "kind": kind[lo:hi],
                 "a": first[lo:hi], "b": second[lo:hi]}
                for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]


def _per_event(values: tuple, sizes: np.ndarray, dtype: Any) -> np.ndarray:
    """One column of the log's events: each part's value (one for all its events, or (K,) one
    per event) over its sizes[k] events, in part order."""
    arrays = [k for k, v in enumerate(values) if isinstance(v, np.ndarray)]
    scalars = [-1 if isinstance(v, np.ndarray) else v for v in values] if arrays else values
    out = np.repeat(np.array(scalars, dtype), sizes)
    ends = np.cumsum(sizes)
    for k in arrays:
        out[ends[k] - sizes[k]: ends[k]] = values[k]
    return out


def _fresh_state(batch: Batch, n_states: int, n_actions: int,
                 q_ps: list[QParams]) -> BatchState:
    runs = batch.runs
    sizes = [r.team_size for r in runs]
    B, N = len(runs), max(sizes)
    q = eps = None
    if runs[0].learning:
        rngs = [seeding.run_rng(batch.study_seed, r) for r in runs]
        q = QLearners.initial_tables(rngs, sizes, n_states, n_actions,
                                     [qp.q_init for qp in q_ps])
        eps = np.repeat(np.array([qp.epsilon for qp in q_ps])[:, None], N, axis=1)
    return BatchState(
        tuple(r.run_id for r in runs), 0, q, eps, np.zeros((B, N, n_states), dtype=np.int64)
    )


def run_batch(
    batch: Batch,
    sink: Sink,
    start: int,
    stop: int,
    state: BatchState | None = None,
    trace: Callable[[int], bool] = lambda trial: False,
    compiled: bool = True,
) -> BatchState:
    """Run trials [start, stop) of every run in the batch; feed the sink; return the new state.

    sink.trial is called once per (run, trial) in run order, sink.run_end once per run when
    stop reaches the runs' trial count. compiled: the trials of a task that has a
    compiled trial (`Task.compiled_trial`) are played by it (False: by the cycle written out
    in `_play_group`, which gives the same numbers; the tests compare the two).
    """
    runs = batch.runs
    first = runs[0]
    task = tasks.get(first.task)
    world, team_module = task.sim, task.team
    splits = [tasks.split_params(r) for r in runs]
    p, _, engine_p = splits[0]
    q_ps = [q_p for _, q_p, _ in splits]
    sizes = np.array([r.team_size for r in runs], dtype=np.int64)  # (B,) each run's team
    B, N, T = len(runs), int(sizes.max()), world.max_steps(p)
    S, actions = task.learning_states, np.array(task.learning_actions)
    if not 0 <= start <= stop <= first.trials:
        raise ValueError(f"bad trial range [{start}, {stop}) for runs of {first.trials} trials")
    if state is None:
        if start != 0:
            raise ValueError("a batch resumed after trial 0 needs its state")
        state = _fresh_state(batch, S, len(actions), q_ps)
    if state.next_trial != start or state.run_ids != tuple(r.run_id for r in runs):
        raise ValueError(f"state is for trial {state.next_trial} of {state.run_ids}, not {start}")

    seed = batch.study_seed
    layouts = [
        world.make_layout(
            p,
            seeding.world_rng(seed, r.task, r.world),
            seeding.start_rng(seed, r.task, r.world, r.team_size),
            r.team_size,
        )
        for r in runs
    ]
    # Each run's own task parameters: the world reads those all runs share (`p`, batch_key);
    # teams, rewards, opponents and scenes read the run's own (the task's per_world_params).
    own_p = [task_p for task_p, _, _ in splits]
    scenes = [Scene(**world.scene(own_p[w], layout)) for w, layout in enumerate(layouts)]
    names = (world.BEHAVIOURS, world.FEATURES)
    learners = QLearners(state.q, state.epsilon, q_ps, sizes) if first.learning else None
    # each world's hand-coded team and reward (its condition) and opponent (the parameters it
    # reads): keys in batch order; the rewards' own parameters travel as per-world columns
    def values(w: int, names: tuple[str, ...]) -> tuple:
        return tuple(getattr(own_p[w], k) for k in names)

    team_key = [r.condition for r in runs]
    reward_key = list(team_key)
    opponent_key = [values(w, task.opponent_params) for w in range(B)]

    teams = None if first.learning else {
        c: team_module.make_team(c, N, q, *names)
        for c, q in _first_params(own_p, team_key).items()}
    opponents = {g: team_module.opponent(q, N, *names)
                 for g, q in _first_params(own_p, opponent_key).items()}
    if all(o is None for o in opponents.values()):
        opponents = None
    reward_p = _reward_params(own_p, reward_key, task.reward_params)
    reward_fns = {g: team_module.REWARD_FUNCTIONS[g] for g in reward_p} \
        if first.learning else None
    window_start = first.trials - visit_window(first.trials)
    eval_start = first.trials - int(engine_p["evaluation_trials"])
    lanes = 1 if first.learning else max(1, LANE_WORLDS // B)

    context = _Context(runs, seed, world, team_module, p, N, sizes, T, S, actions, layouts, scenes,
                       learners, team_key, reward_key, opponent_key, teams, opponents,
                       reward_fns, reward_p, window_start, eval_start,
                       getattr(compiled_trial, task.compiled_trial)
                       if compiled and task.compiled_trial is not None else None)
    queued = task.restarts  # a world can start its next trial alone
    for group in trial_groups(start, stop, trace, lanes, queued=queued):
        _play_group(context, group, lanes, trace(group[0]), state, sink)

    if stop == first.trials:
        policy = learners.greedy_policy() if learners is not None else None
        for w, run in enumerate(runs):
            n = run.team_size
            sink.run_end(
                RunRecord(
                    run,
                    final_policy=policy[w, :n].copy() if policy is not None else None,
                    visits=state.visits[w, :n].copy(),
                    roles=None if teams is None else teams[team_key[w]].roles.copy(),
                    behaviour_names=list(team_module.LEARNING_ACTIONS if first.learning
                                         else world.BEHAVIOURS),
                    scene=scenes[w],
                )
            )
    return state


@dataclass
class _Context:
    """What `run_batch` sets up once for a batch and `_play_group` reads: the runs, the task's
    modules, the parameters all worlds share (p) and sizes (N team robots, the most of any
    run's; sizes (B,) each run's team, T cycles at most, S
    learner states, the learner actions' behaviours), each run's layout and scene, the
    learners, each world's team, reward and opponent key, the teams, opponents, rewards and
    the rewards' parameters by key, the
    first trials of the visit window and of the greedy evaluation, and the task's compiled
    trial where the batch plays it (None: the cycle of `_play_group`)."""

    runs: tuple[RunSpec, ...]
    seed: int
    world: Any
    team_module: Any
    p: Any
    N: int
    sizes: np.ndarray
    T: int
    S: int
    actions: np.ndarray
    layouts: list[Any]
    scenes: list[Scene]
    learners: QLearners | None
    team_key: list[Any]
    reward_key: list[Any]
    opponent_key: list[Any]
    teams: dict[Any, Any] | None
    opponents: dict[Any, Any] | None
    reward_fns: dict[Any, Callable] | None
    reward_p: dict[Any, Any]
    window_start: int
    eval_start: int
    compiled_trial: Callable[..., tuple] | None


def _play_group(ctx: _Context, group: list[int], lanes: int, traced: bool, state: BatchState,
                sink: Sink) -> None:
    """Play the trials of `group` of every run (`trial_groups`) on `lanes` slots per run, feed
    their records to the sink in (trial, run) order and advance `state`."""
    runs, seed, world, team_module, p = ctx.runs, ctx.seed, ctx.world, ctx.team_module, ctx.p
    B, N, T, S, actions = len(runs), ctx.N, ctx.T, ctx.S, ctx.actions
    sizes = ctx.sizes
    layouts, scenes, learners = ctx.layouts, ctx.scenes, ctx.learners
    teams, opponents = ctx.teams, ctx.opponents
    team_of = [None if teams is None else teams[c] for c in ctx.team_key]
    reward_fns, reward_p = ctx.reward_fns, ctx.reward_p
    window_start, eval_start = ctx.window_start, ctx.eval_start
    # Slots: slot l * B + w plays run w's trials, first group[l], then (a task whose worlds
    # restart one by one) the run's next trial not yet started, as soon as its own ends.
    L = min(lanes, len(group))
    BL = L * B
    by_team, by_reward, by_opponent = (_Groups(keys * L) for keys in (
        ctx.team_key, ctx.reward_key, ctx.opponent_key))
    run_of = np.tile(np.arange(B), L)  # (BL,) each slot's run
    waiting = [list(group[L:]) for _ in range(B)]  # per run: trials not yet started
    played_trials: list[tuple[int, int]] = []  # (trial, run) of each record, by record id
    record_of = np.zeros(BL, dtype=np.int64)  # each slot's current record id
    finished: dict[int, dict[str, Any]] = {}  # record id -> what its TrialRecord needs
    streams = [seeding.trial_rngs(seed, r, trial, 2) for trial in group[:L] for r in runs]
    worlds = world.Worlds(p, layouts * L, [s[0] for s in streams],
                          **_world_options(team_module, p, N, team_of * L))
    R = worlds.n_robots
    log = _EventLog()
    rec = _Trace(T, worlds) if traced else None
    states = np.full((T, BL, N), -1, dtype=np.int64)  # -1: not played (uncounted)
    played = np.zeros(BL, dtype=np.int64)  # each slot's cycles in its current trial
    idle = np.zeros(BL, dtype=bool)  # slots whose runs have no trial left in this group
    reward = np.zeros((BL, N))
    reward_sum = np.zeros(BL)
    found = np.empty((4, BL * N), dtype=np.int64)  # a cycle's switches (`_switches`)
    slots = np.arange(BL)
    for k in slots:
        record_of[k] = len(played_trials)
        played_trials.append((group[k // B], int(run_of[k])))
    robots = np.tile(sizes, L)  # (BL,) each slot's team
    if learners is not None:  # one slot per run (L = 1): its trials one after another
        learners.learning[:] = group[0] < eval_start
        draws = [_explore_draws(s[1], T, n, N, len(actions)) for s, n in zip(streams, robots,
                                                                          strict=True)]
        u, a = (np.stack(d, axis=1) for d in zip(*draws, strict=True))
        learners.begin_trial(u, a)
        behaviour = np.full((B, N), -1, dtype=np.int64)
    else:
        behaviour = by_team.initial(teams, N)
    rivals = by_opponent.initial(opponents, R - N) if opponents is not None \
        else np.zeros((BL, 0), np.int64)

    def finish(ks: np.ndarray) -> None:
        """Slots ks end their trials: learners' last update, visits, the record's numbers;
        then each starts its run's next waiting trial, or idles."""
        if learners is not None:
            changes = learners.end_trial(reward, ks)
            if changes is not None:  # at each world's last step
                log.add(played[changes.b] - 1, "policy_change", record_of[changes.b],
                        changes.n, changes.state, changes.action)
        performance = worlds.performance()
        task_metrics = worlds.trial_metrics()
        robot_metrics = worlds.robot_metrics()
        for k in ks:
            trial, w = played_trials[record_of[k]]
            n = int(robots[k])
            if trial >= window_start:  # the visit window
                seen = states[: played[k], k, :n]
                flat = (np.arange(n) * S + seen)[seen >= 0]
                state.visits[w, :n] += np.bincount(flat, minlength=n * S).reshape(n, S)
            changes_total = int(learners.changes[k].sum()) if learners is not None else 0
            finished[int(record_of[k])] = {
                "slot": int(k), "performance": float(performance[k]),
                "metrics": {
                    "policy_changes": float(changes_total),
                    "policy_changes_mean": float(changes_total) / n,
                    "steps": float(played[k]),
                    **task_metrics[k],
                    "reward_mean": float(reward_sum[k]) / (int(played[k]) * n),
                },
                "robot_metrics": {key: np.asarray(v).tolist()
                                  for key, v in robot_metrics[k].items()},
                "steps": int(played[k]),
            }
            if waiting[run_of[k]]:
                begin(int(k), waiting[run_of[k]].pop(0))
            else:
                idle[k] = True

    def begin(k: int, trial: int) -> None:
        """Slot k starts trial `trial` of its run, with that trial's own draws."""
        nonlocal aligned
        aligned = False
        w = int(run_of[k])
        record_of[k] = len(played_trials)
        played_trials.append((trial, w))
        world_rng, learner_rng = seeding.trial_rngs(seed, runs[w], trial, 2)
        worlds.restart(k, layouts[w], world_rng)
        if learners is not None:
            learners.learning[k] = trial < eval_start
            u, a = _explore_draws(learner_rng, T, int(robots[k]), N, len(actions))
            learners.begin_trial(u[:, None], a[:, None], np.array([k]))
            behaviour[k] = -1
        else:
            behaviour[k] = teams[ctx.team_key[w]].initial(1)[0]
        if opponents is not None:
            rivals[k] = opponents[ctx.opponent_key[w]].initial(1)[0]
        states[:, k] = -1
        played[k] = 0
        reward[k] = 0.0
        reward_sum[k] = 0.0

    cycles = T * len(group)  # the group's cycles at most (its first trials' steps)
    if ctx.compiled_trial is not None and opponents is None and not any(waiting):
        # the task plays the group's trials in one compiled call, cycle for cycle as below
        # (its worlds play every cycle to the trials' end, side by side)
        log.add(*ctx.compiled_trial(
            worlds, states, behaviour, robots, rec, learners=learners, actions=actions,
            reward_names=ctx.reward_key, reward=reward, reward_sum=reward_sum,
            teams=None if teams is None else [teams[key] for key in ctx.team_key * L]))
        played[:] = T
        finish(slots)
        cycles = 0
    cap_at = T  # the group's cycle at which the next running slot reaches T cycles
    aligned = True  # every slot at the group's cycle t, record id = slot (none has restarted)
    done = worlds.done
    refresh = True  # the slots playing may have changed since `active` was taken
    for t in range(cycles):  # t: cycles of the group (its first trials' steps)
        if refresh:  # (a task whose worlds never end early: only at the trials' ends)
            active = ~(done | idle)
            count = np.count_nonzero(active)
            if count == 0:
                break
            playing = None if count == BL else active  # None: no mask to apply this step
            refresh = False
        # each slot's cycle in its trial: t for all while no slot has restarted (aligned)
        step = t if aligned else played.copy()
        observed = worlds.observe()
        s = team_module.learning_state(observed[:, :N])
        if aligned:
            states[t] = _held(playing, s, -1)
        else:
            live = slots if playing is None else slots[playing]
            states[step[live], live] = s[live]
        if learners is not None:
            chosen, changes = learners.act(step, s, reward, playing)
            if changes is not None:
                if aligned:
                    log.add(t, "policy_change", changes.b, changes.n, changes.state,
                            changes.action)
                else:
                    log.add(step[changes.b], "policy_change", record_of[changes.b], changes.n,
                            changes.state, changes.action)
            new = _held(playing, actions[chosen], behaviour)
        else:
            new = _held(playing, by_team.act(teams, behaviour, observed[:, :N]), behaviour)
        if aligned:
            if t > 0:
                k = _switches(new, behaviour, found)
                if k:  # a copy of the k found: `found` is written again next cycle
                    log.add(t, "switch", *found[:, :k].copy())
        else:
            bi, ni = np.nonzero((new != behaviour) & (step > 0)[:, None])
            log.add(step[bi], "switch", record_of[bi], ni, behaviour[bi, ni], new[bi, ni])
        behaviour = new.copy()
        commands = behaviour
        if opponents is not None:
            rivals = _held(playing, by_opponent.act(opponents, rivals, observed[:, N:]), rivals)
            commands = np.concatenate((behaviour, rivals), axis=1)
        ev = worlds.step(commands)
        for kind, bi, ni, ai, vi in worlds.step_events(ev):
            if aligned:
                log.add(t, kind, bi, ni, ai, vi)
            else:
                log.add(step[bi], kind, record_of[bi], ni, ai, vi)
        if reward_fns is not None:
            reward = _held(playing, by_reward.reward(reward_fns, ev, N, reward_p), reward)
            add_row_sums(reward, robots, active, reward_sum)
        if rec is not None:
            rec.record(t, worlds, commands, observed, reward)
        played += active
        done = worlds.done
        if t + 1 >= cap_at or done.any():
            refresh = True
            ended = active & (done | (played == T))
            if ended.any():
                finish(np.flatnonzero(ended))
                done = worlds.done  # restarted slots play on
            running = ~(done | idle)
            if running.any():
                cap_at = t + 1 + T - int(played[running].max())
    events = log.per_world(len(played_trials))
    for rid in sorted(finished, key=lambda r: played_trials[r]):  # (trial, run) order
        trial, w = played_trials[rid]
        done = finished[rid]
        sink.trial(
            TrialRecord(
                runs[w],
                trial,
                done["performance"],
                done["metrics"],
                events[rid],
                rec.trace(done["slot"], p.dt, worlds, scenes[w], world.BEHAVIOURS,
                          done["steps"], R - N + int(robots[done["slot"]]))
                if rec is not None else None,
                done["robot_metrics"],
            )
        )
    state.next_trial = group[-1] + 1
    if learners is not None:
        state.q, state.epsilon = learners.q, learners.epsilon


class _Groups:
    """The worlds of a batch by group (their hand-coded team, reward or opponent key), in batch
    order."""

    def __init__(self, groups: list[Any]) -> None:
        self.names = list(dict.fromkeys(groups))
        self.index = {g: _rows_of([k for k, h in enumerate(groups) if h == g])
                      for g in self.names}  # (K,) each, or a slice where consecutive
        self.sizes = {g: groups.count(g) for g in self.names}
        self.B = len(groups)

    def initial(self, teams: dict[Any, Any], N: int) -> np.ndarray:
        """Starting behaviours (B, N), each world's from its group's team."""
        return self._rows(lambda g, idx: teams[g].initial(self.sizes[g]), N)

    def act(self, teams: dict[Any, Any], behaviour: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Next behaviours (B, N) from behaviours and perceptual states (B, N), each world's
        from its group's team (a team acts on each world's rows alone)."""
        return self._rows(lambda g, idx: teams[g].act(behaviour[idx], state[idx]), state.shape[1],
                          whole=lambda g: teams[g].act(behaviour, state))

    def reward(self, fns: dict[Any, Callable], ev: Any, N: int,
               params: dict[Any, Any]) -> np.ndarray:
        """Rewards (B, N), each world's from its group's reward function and parameters (which
        reads the whole batch's events; each group's own rows are kept)."""
        return self._rows(lambda g, idx: fns[g](ev, N, params[g])[idx], N,
                          whole=lambda g: fns[g](ev, N, params[g]))

    def _rows(self, part: Callable[[Any, np.ndarray], np.ndarray], N: int,
              whole: Callable[[Any], np.ndarray] | None = None) -> np.ndarray:
        """(B, N) rows, each group's from part(group, worlds) (K, N); with one group,
        whole(group) (or part) as it is."""
        if len(self.names) == 1:
            g = self.names[0]
            return whole(g) if whole is not None else part(g, self.index[g])
        out = None
        for g, idx in self.index.items():
            rows = part(g, idx)
            if out is None:
                out = np.empty((self.B, N), dtype=rows.dtype)  # every row is some group's
            out[idx] = rows
        return out


def _rows_of(worlds: list[int]) -> np.ndarray | slice:
    """Rows `worlds` (ascending) as an index: a slice where they are consecutive (as a batch's
    worlds of one condition are: indexing by it copies nothing), else a (K,) int array."""
    if worlds == list(range(worlds[0], worlds[-1] + 1)):
        return slice(worlds[0], worlds[-1] + 1)
    return np.array(worlds, dtype=np.int64)


def _reward_params(own_p: list[Any], keys: list[Any], names: tuple[str, ...]) -> dict[Any, Any]:
    """Each reward group's parameters (keys: each world's group): its first world's, except
    that a reward parameter (`names`, the task's reward_params) the batch's worlds do not all
    share is a (B, 1) column of each world's own value (row = run: learning runs play one slot
    each), so that one reward call serves every world of the group, each with its own value
    (soccer's gamma sweep: one R_touch a cycle for its ten gammas, not ten)."""
    columns = {}
    for name in names:
        values = [getattr(q, name) for q in own_p]
        if any(v != values[0] for v in values[1:]):
            columns[name] = np.array(values)[:, None]
    return {g: dataclasses.replace(q, **columns) if columns else q
            for g, q in _first_params(own_p, keys).items()}


def _first_params(own_p: list[Any], keys: list[Any]) -> dict[Any, Any]:
    """Each group's (keys: each world's group, in batch order) task parameters: its first
    world's."""
    return {g: own_p[keys.index(g)] for g in dict.fromkeys(keys)}


def _world_options(team_module: Any, p: Any, N: int, teams: list[Any]) -> dict[str, Any]:
    """The task's world options (`world_options`) for each world's team; an option that differs
    between worlds is passed stacked, one row per world ((B, ...) arrays)."""
    per_world = [team_module.world_options(p, N, t) for t in teams]
    merged = {}
    for key, first in per_world[0].items():
        values = [o[key] for o in per_world]
        same = all(np.array_equal(v, first) for v in values[1:])
        merged[key] = first if same else np.stack([np.asarray(v) for v in values])
    return merged


@njit(cache=True)
def _switches(new: np.ndarray, old: np.ndarray, found: np.ndarray) -> int:
    """The robots whose behaviour changed, old (B, N) -> new (B, N), in row-major order: their
    world, robot, old and new behaviour into the columns of found (4, >= B * N); returns how
    many (one compiled pass instead of a comparison, a test, nonzero and two gathers)."""
    k = 0
    for b in range(new.shape[0]):
        for n in range(new.shape[1]):
            if new[b, n] != old[b, n]:
                found[0, k] = b
                found[1, k] = n
                found[2, k] = old[b, n]
                found[3, k] = new[b, n]
                k += 1
    return k


def _explore_draws(rng: np.random.Generator, T: int, n: int, N: int,
                   actions: int) -> tuple[np.ndarray, np.ndarray]:
    """A trial's exploration draws for a team of n learners, from the trial's learner stream:
    (T, N) uniforms and (T, N) random actions, columns past n zero (no learner there)."""
    u, a = np.zeros((T, N)), np.zeros((T, N), dtype=np.int64)
    u[:, :n] = rng.random((T, n))
    a[:, :n] = rng.integers(0, actions, (T, n))
    return u, a


def _held(playing: np.ndarray | None, new: np.ndarray, old: np.ndarray | int) -> np.ndarray:
    """(B, N) `new` in the worlds still playing (`playing`: (B,) bool, None for all), `old`
    where the world's trial has ended."""
    return new if playing is None else np.where(playing[:, None], new, old)


class _Trace:
    """Per-step buffers of a traced trial for the whole batch: what the worlds record of a step
    (`trace_raw`, (T, B, ...) each, as the task keeps it: decoded only for the world traced, at
    its end), and every robot's behaviour, perceptual state and reward (T, B, R) (both teams
    where the task has an opponent)."""

    def __init__(self, T: int, worlds: Any) -> None:
        self.raw = [np.zeros((T, *a.shape), dtype=a.dtype) for a in worlds.trace_raw()]
        B, R = len(worlds.done), worlds.n_robots
        self.behaviour = np.zeros((T, B, R), dtype=np.int16)
        self.state = np.zeros((T, B, R), dtype=np.int16)
        self.reward = np.zeros((T, B, R))

    def record(self, t: int, worlds: Any, behaviour: np.ndarray, state: np.ndarray,
               reward: np.ndarray) -> None:
        """Step t: the worlds' `trace_raw`, behaviours (B, R), perceptual states (B, R) and the
        team's rewards (B, N; the opponent's robots get 0)."""
        for buffer, now in zip(self.raw, worlds.trace_raw(), strict=True):
            buffer[t] = now
        self.behaviour[t] = behaviour
        self.state[t] = state
        self.reward[t, :, : reward.shape[1]] = reward

    def trace(self, w: int, dt: float, worlds: Any, scene: Scene,
              behaviour_names: tuple[str, ...], steps: int, robots: int) -> TrialTrace:
        """World w's first `steps` steps (the steps its trial lasted) of its first `robots`
        robots (its own, where worlds of several team sizes share the batch). The decoded
        columns are the task's new arrays (copied again only where they hold more robots)."""
        columns = worlds.trace_decode(tuple(buffer[:steps, w] for buffer in self.raw))
        target, turret = columns["robot_target"], columns.get("robot_turret")
        return TrialTrace(
            dt,
            np.ascontiguousarray(columns["robot_xy"][:, :robots]),
            np.ascontiguousarray(columns["robot_heading"][:, :robots]),
            self.behaviour[:steps, w, :robots].copy(),
            self.state[:steps, w, :robots].copy(),
            self.reward[:steps, w, :robots].copy(),
            columns["object_xy"],
            columns["object_active"],
            worlds.object_kinds()[w].copy(),
            scene,
            behaviour_names,
            np.ascontiguousarray(target[:, :robots]) if target is not None else None,
            np.ascontiguousarray(turret[:, :robots]) if turret is not None else None,
        )
