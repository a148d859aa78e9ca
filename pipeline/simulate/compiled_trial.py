"""Foraging trials in one compiled call, learning and hand-coded (issue 12, item 2: a control
cycle in a handful of whole-batch operations; here a whole trial is one).

Every step of a foraging cycle is a compiled kernel: perception
(`sim.tasks.foraging.observe_kernel`), the Q-learners' queries and updates
(`learners.qlearning.act_kernel`) or the hand-coded teams' tables (`learners.fsa`), schemas,
physics (Chipmunk called from compiled code) and the task's rules
(`sim.tasks.foraging.step_kernel`), and the rewards (`learners.foraging.reward_kernel`).
Driven from Python, a cycle also paid the interpreter between them: a few dozen numpy calls
and the kernels' argument unboxing (about 60 us of a 140 us cycle of 16 worlds of 8 learning
robots, against 50 us of physics). `foraging_trial` runs the engine's cycle
(`pipeline.simulate.engine._play_group`, docs/architecture.md's perception -> selection ->
schemas, physics and rules -> rewards -> events) for all T cycles of a trial inside one
kernel, calling the same kernels in the same order, so every number is the one the Python
loop gives (tests/test_compiled_trial.py: records, events, traces, Q-tables, visits).

It serves the groups the engine hands it: worlds that play every cycle to the trials' end (a
foraging trial never ends early), learning runs one slot each, hand-coded runs several trials
side by side, with or without a trace. The learners' state is the perceptual state itself
(`learners.foraging.learning_state`). Events are written as the engine's log takes them, per
cycle: policy changes (the query's updates), behaviour switches (from the second cycle), then
the task's pickups, drops and deliveries.

Imports run `pipeline -> learners, sim` (docs/architecture.md): this module, not the task's or the
learners', joins their kernels. Numba caches each kernel beside its own source and checks only
that file's time stamp: after editing a kernel these call (in sim/ or learners/), delete this
module's cached `*.nbi`/`*.nbc` files (a fresh install has none).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

import learners.foraging as foraging_teams
import sim.tasks.foraging as foraging
from learners.qlearning import act_kernel
from pipeline.contract import EVENT_KINDS
from pipeline.simulate.row_sums import add_row_sums

EVENT_COLUMNS = 6
"""Rows of the event buffer: step, kind (its EVENT_KINDS code), world, robot, a, b."""
_FIRST_CAPACITY = 1 << 14
"""Events the buffer holds before it first grows (it doubles as needed)."""


def foraging_trial(worlds: foraging.ForagingWorlds, states: np.ndarray, behaviour: np.ndarray,
                   robots: np.ndarray, trace: Any = None, learners: Any = None,
                   actions: np.ndarray | None = None, reward_names: list[str] | None = None,
                   reward: np.ndarray | None = None, reward_sum: np.ndarray | None = None,
                   teams: list[Any] | None = None) -> tuple:
    """Play one whole trial of every world of `worlds`, in place: with learners, or with each
    world's hand-coded team.

    states (T, B, N) int64 written with each cycle's states; behaviour (B, N) each robot's
    behaviour before the first cycle (-1 for learners; the team's initial behaviours), left at
    the last cycle's; robots (B,) each world's team; trace: the engine's `_Trace` buffers,
    filled cycle by cycle, or None.
    Learning: learners, the batch's `learners.qlearning.QLearners` (its trial begun); actions
    (A,) the behaviour of each learner action; reward_names (B,) each world's reward
    (REWARD_KINDS); reward (B, N) the previous cycle's rewards on entry (zeros at a trial's
    start), the last cycle's on return; reward_sum (B,) adds each world's rewards over its own
    robots. Hand-coded: teams (B,) each world's `learners.foraging.HandCodedTeam`.
    The worlds' `fine_history` (T, B) records the worlds each cycle stepped finely (bench).
    Returns the trial's events as the engine's log takes them: (step, (EVENT_KINDS, kind
    codes), world, robot, a, b), (K,) arrays each.
    """
    T = states.shape[0]
    B, N = worlds.B, worlds.N
    codes = np.array([EVENT_KINDS.index(name) for name in
                      ("policy_change", "switch", *foraging.EVENTS)], dtype=np.int64)
    if trace is not None:
        records = (*trace.raw, trace.behaviour, trace.state, trace.reward)
    else:
        records = (*(np.zeros((0, B, N), np.complex128) for _ in range(3)),
                   np.zeros((0, B, worlds.M), np.complex128), np.zeros((0, B, worlds.M), np.int8),
                   *(np.zeros((0, B, N), np.int16) for _ in range(2)), np.zeros((0, B, N)))
    given = worlds.kernel_inputs()
    ev = given.events
    shared = (T, given.noise_period, given.noise, given.first_step, given.observe_args,
              given.to_red, given.to_blue, given.step_args, given.found, given.fine,
              given.fine_history, codes, states, behaviour, trace is not None,
              worlds.trace_raw(), records)
    if learners is not None:
        kinds = np.array([foraging_teams.REWARD_KINDS.index(name) for name in reward_names],
                         dtype=np.int64)
        events, count = _learning_kernel(
            *shared, learners.action, learners.changed, learners.act_args, ev.delivered,
            ev.picked, ev.dropped, ev.progress, np.ascontiguousarray(actions, dtype=np.int64),
            kinds, reward, reward_sum, robots)
    else:
        tables = np.stack([team.table for team in teams])  # (B, A, S, N)
        events, count = _hand_coded_kernel(*shared, tables)
    worlds.advance(T)
    step, kind, b, n, a, v = events[:, :count]
    return step, (EVENT_KINDS, kind), b, n, a, v


@njit(cache=True)
def _room(events, count, more):
    """`events` (EVENT_COLUMNS, capacity) with room for `more` after its first `count`: itself,
    or a copy twice as long (or as long as needed)."""
    if count + more <= events.shape[1]:
        return events
    grown = np.empty((EVENT_COLUMNS, max(2 * events.shape[1], count + more)), np.int64)
    for row in range(EVENT_COLUMNS):
        for k in range(count):
            grown[row, k] = events[row, k]
    return grown


@njit(cache=True)
def _log(events, count, t, code, b, n, a, v) -> int:
    """One event at column `count` of `events` (room made first); returns the new count."""
    events[0, count] = t
    events[1, count] = code
    events[2, count] = b
    events[3, count] = n
    events[4, count] = a
    events[5, count] = v
    return count + 1


@njit(cache=True)
def _observe(t, observe_args, to_red, to_blue, state, states):
    """Cycle t's perception (`sim.tasks.foraging.observe_kernel`) into state (B, N) and
    states[t]."""
    foraging.observe_kernel(*observe_args, state, to_red, to_blue)
    B, N = state.shape
    for b in range(B):
        for n in range(N):
            states[t, b, n] = state[b, n]


@njit(cache=True)
def _switch_and_step(t, new, behaviour, period, noise, first_step, step_args, found, fine,
                     fine_history, codes, events, count):
    """Cycle t from the new behaviours (B, N) on: switches logged (from t = 1), behaviour set,
    the task's step (`sim.tasks.foraging.step_kernel`, noise draw (first_step + t) // period)
    and its events logged, the fine steps recorded. Returns (events, count)."""
    B, N = new.shape
    events = _room(events, count, B * N)
    for b in range(B):
        for n in range(N):
            if t > 0 and new[b, n] != behaviour[b, n]:
                count = _log(events, count, t, codes[1], b, n, behaviour[b, n], new[b, n])
            behaviour[b, n] = new[b, n]
    found_now = foraging.step_kernel(behaviour, noise[(first_step + t) // period], *step_args)
    events = _room(events, count, found_now)
    for k in range(found_now):
        count = _log(events, count, t, codes[2 + found[4, k]], found[0, k], found[1, k],
                     found[2, k], found[3, k])
    for b in range(B):
        fine_history[t, b] = fine[b]
    return events, count


@njit(cache=True)
def _record(t, now, behaviour, state, reward, records):
    """A traced cycle t: the worlds' `trace_raw` arrays as they are now (positions, headings,
    turrets, attractors and their status, updated in place by the kernels), behaviours, states
    and (learning) rewards."""
    pos, heading, turret, attractors, status = now
    (rec_pos, rec_heading, rec_turret, rec_attractors, rec_status, rec_behaviour, rec_state,
     rec_reward) = records
    B, N = behaviour.shape
    for b in range(B):
        for n in range(N):
            rec_pos[t, b, n] = pos[b, n]
            rec_heading[t, b, n] = heading[b, n]
            rec_turret[t, b, n] = turret[b, n]
            rec_behaviour[t, b, n] = behaviour[b, n]
            rec_state[t, b, n] = state[b, n]
            if reward.shape[0] > 0:
                rec_reward[t, b, n] = reward[b, n]
        for m in range(attractors.shape[1]):
            rec_attractors[t, b, m] = attractors[b, m]
            rec_status[t, b, m] = status[b, m]


@njit(cache=True)
def _learning_kernel(T, period, noise, first_step, observe_args, to_red, to_blue, step_args,
                     found, fine, fine_history, codes, states, behaviour, traced, now,
                     records, chosen, changed, act_args, delivered, picked, dropped, progress,
                     actions, kinds, reward, reward_sum, robots):
    """`foraging_trial`'s T cycles with learners. Per cycle t: observe (states[t]), the
    learners' query at step t with the previous rewards (`learners.qlearning.act_kernel`,
    policy changes logged), the chosen actions' behaviours, switches, the step and its events
    (`_switch_and_step`), the rewards of each world's kind (kinds (B,), REWARD_KINDS) and their
    row sums; traced: the cycle's record (now: the worlds' `trace_raw`). codes: the
    EVENT_KINDS codes of policy_change, switch and the task's EVENTS. Returns the event buffer
    (EVENT_COLUMNS, capacity) and its count. observe_args, act_args, step_args: the kernels'
    own arguments as the worlds and learners keep them (`ForagingWorlds.kernel_inputs`,
    `QLearners.act_args`)."""
    B, N = states.shape[1], states.shape[2]
    state = np.empty((B, N), np.int64)
    new = np.empty((B, N), np.int64)
    playing = np.ones(B, np.bool_)
    steps = np.zeros(B, np.int64)
    events = np.empty((EVENT_COLUMNS, _FIRST_CAPACITY), np.int64)
    count = np.int64(0)  # typed, not the literal 0: one compile of the helpers, not two
    for t in range(T):
        _observe(t, observe_args, to_red, to_blue, state, states)
        steps[:] = t
        changes = act_kernel(steps, state, reward, playing, *act_args)
        if changes > 0:
            events = _room(events, count, changes)
            for k in range(changes):
                count = _log(events, count, t, codes[0], changed[0, k], changed[1, k],
                             changed[2, k], changed[3, k])
        for b in range(B):
            for n in range(N):
                new[b, n] = actions[chosen[b, n]]
        events, count = _switch_and_step(t, new, behaviour, period, noise, first_step,
                                         step_args, found, fine, fine_history, codes, events,
                                         count)
        foraging_teams.reward_kernel(kinds, delivered, picked, dropped, progress, reward)
        add_row_sums(reward, robots, playing, reward_sum)
        if traced:
            _record(t, now, behaviour, state, reward, records)
    return events, count


@njit(cache=True)
def _hand_coded_kernel(T, period, noise, first_step, observe_args, to_red, to_blue, step_args,
                       found, fine, fine_history, codes, states, behaviour, traced, now,
                       records, tables):
    """`foraging_trial`'s T cycles with hand-coded teams: per cycle t, observe (states[t]),
    each world's team table (tables (B, A, S, N), `learners.fsa`) from the current behaviour
    and state, switches, the step and its events (`_switch_and_step`); traced: the cycle's
    record (rewards stay 0). Returns the event buffer and its count."""
    B, N = states.shape[1], states.shape[2]
    state = np.empty((B, N), np.int64)
    new = np.empty((B, N), np.int64)
    no_reward = np.zeros((0, N))
    events = np.empty((EVENT_COLUMNS, _FIRST_CAPACITY), np.int64)
    count = np.int64(0)  # typed, not the literal 0: one compile of the helpers, not two
    for t in range(T):
        _observe(t, observe_args, to_red, to_blue, state, states)
        for b in range(B):
            for n in range(N):
                new[b, n] = tables[b, behaviour[b, n], state[b, n], n]
        events, count = _switch_and_step(t, new, behaviour, period, noise, first_step,
                                         step_args, found, fine, fine_history, codes, events,
                                         count)
        if traced:
            _record(t, now, behaviour, state, no_reward, records)
    return events, count
