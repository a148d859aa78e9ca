"""A foraging learning trial in one compiled call (issue 12, item 2: a control cycle in a
handful of whole-batch operations; here the whole trial is one).

Every step of a foraging learning cycle is already a compiled kernel: perception
(`sim.tasks.foraging._observe_kernel`), the Q-learners' queries and updates
(`learners.qlearning._act_kernel`), schemas, physics (Chipmunk called from compiled code) and the
task's rules (`sim.tasks.foraging._step_kernel`), and the rewards
(`learners.foraging.reward_kernel`). Driven from Python, a cycle also paid the interpreter
between them: a few dozen numpy calls and the kernels' argument unboxing (about 60 us of a
140 us cycle of 16 worlds of 8 robots, against 50 us of physics). `foraging_trial` runs the
engine's cycle (`pipeline.simulate.engine._play_group`, ARCHITECTURE.md's perception ->
selection -> schemas, physics and rules -> rewards -> events) for all T cycles of a trial
inside one kernel, calling the same kernels in the same order, so every number is the one the
Python loop gives (tested against it, trace and events included).

It serves the case the engine hands it: learning runs (one slot per run, every world playing
every cycle: a foraging trial never ends early), with or without a trace. Events are written as
the engine's log takes them, per cycle: policy changes (the query's updates), behaviour
switches (from the second cycle), then the task's pickups, drops and deliveries.

Imports run `pipeline -> learners, sim` (ARCHITECTURE.md): this module, not the task's or the
learners', joins their kernels.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

import learners.foraging as foraging_teams
import sim.tasks.foraging as foraging
from learners.qlearning import _act_kernel
from pipeline.contract import EVENT_KINDS
from pipeline.simulate.row_sums import add_row_sums

EVENT_COLUMNS = 6
"""Rows of the event buffer: step, kind (its EVENT_KINDS code), world, robot, a, b."""
_FIRST_CAPACITY = 1 << 14
"""Events the buffer holds before it first grows (it doubles as needed)."""


def foraging_trial(worlds: foraging.ForagingWorlds, learners: Any, actions: np.ndarray,
                   reward_names: list[str], states: np.ndarray, reward: np.ndarray,
                   reward_sum: np.ndarray, robots: np.ndarray, trace: Any = None) -> tuple:
    """Play one whole trial of every world of `worlds` with its learners, in place.

    learners: the batch's `learners.qlearning.QLearners` (its trial begun); actions (A,) the
    behaviour of each learner action; reward_names (B,) each world's reward (REWARD_KINDS);
    states (T, B, N) int64 written with each cycle's learner states; reward (B, N) the previous
    cycle's rewards on entry (zeros at a trial's start), the last cycle's on return; reward_sum
    (B,) adds each world's rewards over its own robots (robots (B,)); trace: the engine's
    `_Trace` buffers, filled cycle by cycle, or None. The worlds' `fine_history` (T, B) records
    the worlds each cycle stepped finely (bench). Returns the trial's events as the engine's log
    takes them: (step, (EVENT_KINDS, kind codes), world, robot, a, b), (K,) arrays each.
    """
    T = states.shape[0]
    B, N = worlds.B, worlds.N
    kinds = np.array([foraging_teams.REWARD_KINDS.index(name) for name in reward_names],
                     dtype=np.int64)
    codes = np.array([EVENT_KINDS.index(name) for name in
                      ("policy_change", "switch", *foraging.EVENTS)], dtype=np.int64)
    traced = trace is not None
    if traced:
        pos, heading, attractors, status = trace.raw
        records = (pos, heading, attractors, status, trace.behaviour, trace.state, trace.reward)
    else:
        records = (np.zeros((0, B, N), np.complex128), np.zeros((0, B, N), np.complex128),
                   np.zeros((0, B, worlds.M), np.complex128), np.zeros((0, B, worlds.M), np.int8),
                   *(np.zeros((0, B, N), np.int16) for _ in range(2)), np.zeros((0, B, N)))
    ev = worlds._events
    events, count = _trial_kernel(
        T, worlds._noise_period, worlds._noise, worlds.step_index, worlds._observe_args,
        worlds._to_red, worlds._to_blue, learners.action, learners._changed, learners._act_args,
        worlds._step_args, ev.delivered, ev.picked, ev.dropped, ev.progress, worlds._found,
        worlds._fine, worlds.fine_history, np.ascontiguousarray(actions, dtype=np.int64), kinds,
        codes, states, reward, reward_sum, robots, traced, *records)
    worlds.step_index += T
    ev.count = -1  # the events of the last cycle are in the returned log, not to be read again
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
def _trial_kernel(T, period, noise, first_step, observe_args, to_red, to_blue, chosen, changed,
                  act_args, step_args, delivered, picked, dropped, progress, found, fine,
                  fine_history, actions, kinds, codes, states, reward, reward_sum, robots, traced,
                  rec_pos, rec_heading, rec_attractors, rec_status, rec_behaviour, rec_state,
                  rec_reward):
    """`foraging_trial`'s T cycles. Per cycle t: observe (states[t]), the learners' query at
    step t with the previous rewards (policy changes logged), the chosen actions' behaviours
    (switches logged from t = 1), the task's step with noise draw (first_step + t) // period
    (its events logged), the rewards of each world's kind (kinds (B,), REWARD_KINDS) and their
    row sums; traced: the step's record. codes: the EVENT_KINDS codes of policy_change, switch
    and the task's EVENTS. Returns the event buffer (EVENT_COLUMNS, capacity) and its count.
    observe_args, act_args, step_args: the kernels' own arguments as the worlds and learners
    keep them (`ForagingWorlds._observe_args`, `_step_args`, `QLearners._act_args`)."""
    B, N = states.shape[1], states.shape[2]
    state = np.empty((B, N), np.int64)
    behaviour = np.full((B, N), -1, np.int64)
    playing = np.ones(B, np.bool_)
    steps = np.zeros(B, np.int64)
    events = np.empty((EVENT_COLUMNS, _FIRST_CAPACITY), np.int64)
    count = 0
    for t in range(T):
        foraging._observe_kernel(*observe_args, state, to_red, to_blue)
        for b in range(B):
            for n in range(N):
                states[t, b, n] = state[b, n]
            steps[b] = t
        changes = _act_kernel(steps, state, reward, playing, *act_args)
        if changes > 0:
            events = _room(events, count, changes)
            for k in range(changes):
                events[0, count] = t
                events[1, count] = codes[0]
                for row in range(4):
                    events[2 + row, count] = changed[row, k]
                count += 1
        events = _room(events, count, B * N)
        for b in range(B):
            for n in range(N):
                new = actions[chosen[b, n]]
                if t > 0 and new != behaviour[b, n]:
                    events[0, count] = t
                    events[1, count] = codes[1]
                    events[2, count] = b
                    events[3, count] = n
                    events[4, count] = behaviour[b, n]
                    events[5, count] = new
                    count += 1
                behaviour[b, n] = new
        found_now = foraging._step_kernel(behaviour, noise[(first_step + t) // period],
                                          *step_args)
        events = _room(events, count, found_now)
        for k in range(found_now):
            events[0, count] = t
            events[1, count] = codes[2 + found[4, k]]
            for row in range(4):
                events[2 + row, count] = found[row, k]
            count += 1
        for b in range(B):
            fine_history[t, b] = fine[b]
        foraging_teams.reward_kernel(kinds, delivered, picked, dropped, progress, reward)
        add_row_sums(reward, robots, playing, reward_sum)
        if traced:
            pos, heading, attractors, status = observe_args[1], observe_args[2], \
                observe_args[3], observe_args[4]
            for b in range(B):
                for n in range(N):
                    rec_pos[t, b, n] = pos[b, n]
                    rec_heading[t, b, n] = heading[b, n]
                    rec_behaviour[t, b, n] = behaviour[b, n]
                    rec_state[t, b, n] = state[b, n]
                    rec_reward[t, b, n] = reward[b, n]
                for m in range(attractors.shape[1]):
                    rec_attractors[t, b, m] = attractors[b, m]
                    rec_status[t, b, m] = status[b, m]
    return events, count

