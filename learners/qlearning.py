"""Tabular Q-learning for B worlds x N robots at once (thesis 2.3.2; Clay's Q-learner defaults).

Q(s,a) <- (1 - alpha) Q(s,a) + alpha (r + gamma max_u Q(s',u)). Greedy actions break ties to the
lowest index; with probability epsilon a random action is taken instead, epsilon starting at 0.1
and multiplied by 0.99 at every query, never reset (docs/model.md section 6). As in Clay's learning
selector, a robot's learner is queried when its perceptual state changes, with the reward of that
step. A trial ends with a terminal update Q(s,a) <- (1 - alpha) Q(s,a) + alpha r using the last
reward. Where the thesis leaves the driving of the learner open (docs/model.md section 7, "Where the
thesis is silent"), each reading is a parameter of `QParams`; the `sensitivity` study measures
what each changes.

A *policy change* is an update that changes the greedy action of the updated state.

Shapes: Q (B, N, S, A); states, actions, rewards, epsilon (B, N).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class QParams:
    """Learner parameters (thesis 2.3.2, 6.4; Clay's `i_QLearner_id` and selector nodes).

    query: when a robot's learner is queried (given the reward and state, it updates and picks
    an action); between queries the robot keeps its behaviour.
      "change" (default): when the perceptual state changes, as Clay's `i_Learner_id`.
      "step": when the state changes, the reward changes, or the robot has spent
        `query_max_steps` cycles since its last query, as Clay's `i_StepLearner_id` ("calls the
        learner each step"; the thesis: "at each step the learning module is provided the
        current reward and perceptual state", 7.3, and "feedback at each movement step", 6.4).
      "every": at every control cycle.
    "change" stays the default: it is the selector of the foraging code the thesis's Q-learner
    comes from (Clay's `i_Learner_id`), and no variant reproduces the thesis better (the
    `sensitivity` study; README "Modelling choices").
    query_reward: the reward a query sees: "step" (that cycle's, as both Clay nodes do) or
      "accumulated" (the sum since the robot's last query; docs/model.md section 7 names it as a
      reading).
    terminal: the update at the end of a trial, Clay's `endTrial(Vn, r)`: "zero" (default,
      Vn = 0: target r, as the code this follows does), "bootstrap" (Vn = max_u Q(s_T, u) of the
      robot's current state: a trial ends on a clock, not in a goal state, so its end is not
      terminal) or "none" (no update at the end of a trial).
    epsilon_decay_per: "query" (default, Clay's x 0.99 per query) or "trial" (x epsilon_decay
      once at the end of each learning trial).
    q_init: "uniform" (uniform in [-1, 1)) or "zero". Uniform is the default because the thesis
      starts its foraging learners "with random Q-tables, thus random, poorly performing
      policies" so that "the teams are initially maximally diverse" (6.4), and its RoboCup and
      movement learners uniform in [-1, 1) (7.4, 8.4); simplified soccer starts at zero
      (docs/model.md section 4).
    """

    alpha: float = 0.2
    gamma: float = 0.8
    epsilon: float = 0.1
    epsilon_decay: float = 0.99
    epsilon_decay_per: str = "query"
    query: str = "change"
    query_max_steps: int = 50
    """"step" selector only: the most control cycles between two queries (Clay's
    `max_in_one_state`, whose value the thesis does not give; 50 cycles are 10 s at 200 ms)."""
    query_reward: str = "step"
    terminal: str = "zero"
    q_init: str = "uniform"


_CHOICES = {
    "query": ("change", "step", "every"),
    "query_reward": ("step", "accumulated"),
    "terminal": ("zero", "bootstrap", "none"),
    "epsilon_decay_per": ("query", "trial"),
    "q_init": ("uniform", "zero"),
}


def parameter_problems(values: dict) -> list[tuple[str, str, str]]:
    """(name, what is wrong, the fix) for each impossible learner parameter value."""
    out = []
    for name, choices in _CHOICES.items():
        if values[name] not in choices:
            out.append(
                (
                    name,
                    f"must be one of {', '.join(choices)}, got {values[name]!r}",
                    f"use {' or '.join(repr(c) for c in choices)}",
                )
            )
    for name, low_open in (
        ("alpha", True),
        ("gamma", False),
        ("epsilon", False),
        ("epsilon_decay", True),
    ):
        v = values[name]
        if not ((0 < v) if low_open else (0 <= v)) or v > 1:
            interval = "(0, 1]" if low_open else "[0, 1]"
            out.append((name, f"must lie in {interval}, got {v!r}", f"use a value in {interval}"))
    if not isinstance(values["query_max_steps"], int) or values["query_max_steps"] < 1:
        out.append(("query_max_steps", f"must be a whole number >= 1, got "
                    f"{values['query_max_steps']!r}", "use 1 or more control cycles"))
    return out


@dataclass
class PolicyChanges:
    """Greedy-action changes of one update round: robot coordinates and what changed.

    b, n: indices of the (world, robot) whose greedy action changed; state: the updated state;
    action: its new greedy action. All (K,) int arrays.
    """

    b: np.ndarray
    n: np.ndarray
    state: np.ndarray
    action: np.ndarray


class QLearners:
    """Independent Q-learners, one per robot per world.

    q: (B, N, S, A) float64 tables, carried across the trials of a run (thesis 6.4).
    epsilon: (B, N) current exploration rates.
    params: one QParams for every world, or one per world (B,): the worlds of a batch may run
    different learner variants side by side (the `sensitivity` study); each world's numbers are
    those it would have alone.
    robots: (B,) each world's robots, for worlds of different team sizes in one batch: world b's
    learners are its first robots[b] (N is the largest team); the others are never queried nor
    updated. None: N in every world.
    """

    def __init__(self, q: np.ndarray, epsilon: np.ndarray,
                 params: QParams | Sequence[QParams], robots: np.ndarray | None = None) -> None:
        self.q = np.ascontiguousarray(q, dtype=np.float64)  # updated in place by the kernels
        self.epsilon = np.ascontiguousarray(epsilon, dtype=np.float64)
        B, N = epsilon.shape
        self.robots = np.full(B, N, np.int64) if robots is None else np.asarray(robots, np.int64)
        per_world = [params] * B if isinstance(params, QParams) else list(params)
        if len(per_world) != B:
            raise ValueError(f"{len(per_world)} QParams for {B} worlds")
        self.params = per_world

        def column(values: list) -> np.ndarray:
            return np.array(values)[:, None]  # (B, 1)

        self._alpha = np.array([p.alpha for p in per_world])  # (B,)
        self._gamma = np.array([p.gamma for p in per_world])  # (B,)
        self._decay = column([p.epsilon_decay for p in per_world])
        self._max_steps = column([p.query_max_steps for p in per_world])
        mode = {name: column([getattr(p, name) for p in per_world])
                for name in ("query", "query_reward", "terminal", "epsilon_decay_per")}
        self._every = mode["query"] == "every"  # (B, 1) bool, and so on
        self._step = mode["query"] == "step"
        self._accumulate = mode["query_reward"] == "accumulated"
        self._decay_per_query = mode["epsilon_decay_per"] == "query"
        self._decay_per_trial = ~self._decay_per_query
        self._terminal = mode["terminal"]
        self._any = {name: bool(flags.any()) for name, flags in (
            ("accumulate", self._accumulate), ("decay_per_trial", self._decay_per_trial))}
        # the act kernel's per-world settings, (B,) each
        self._settings = tuple(np.ascontiguousarray(x[:, 0]) for x in (
            self._decay, self._max_steps, self._every, self._step, self._accumulate,
            self._decay_per_query))
        self._everyone = np.ones(B, dtype=bool)  # every world playing
        self._steps = np.zeros(B, dtype=np.int64)  # act's steps when one step for all
        self.learning = np.ones(B, dtype=bool)  # (B,) False: acting greedily, not updating
        self.begin_trial(np.zeros((1, B, N)), np.zeros((1, B, N), dtype=np.int64))

    @staticmethod
    def initial_tables(
        rngs: list[np.random.Generator], n: int | Sequence[int], s: int, a: int,
        q_init: str | Sequence[str]
    ) -> np.ndarray:
        """Fresh Q-tables for B runs: (B, N, S, A), one Generator per run for uniform init;
        n robots in every run or one count per run (N the largest; a run's tables past its own
        robots are zero); q_init for every run or one per run."""
        inits = [q_init] * len(rngs) if isinstance(q_init, str) else list(q_init)
        counts = [n] * len(rngs) if isinstance(n, int | np.integer) else [int(k) for k in n]
        tables = np.zeros((len(rngs), max(counts), s, a))
        for b, (rng, init, k) in enumerate(zip(rngs, inits, counts, strict=True)):
            if init == "uniform":
                tables[b, :k] = rng.uniform(-1.0, 1.0, size=(k, s, a))
            elif init != "zero":
                raise ValueError(f"q_init must be 'zero' or 'uniform', not {init!r}")
        return tables

    def begin_trial(self, explore_u: np.ndarray, explore_a: np.ndarray,
                    worlds: np.ndarray | None = None) -> None:
        """Start a trial in every world, or in the worlds (K,) given (each world may be at its
        own trial and step). explore_u (T, K, N) uniform [0, 1) draws for the epsilon test and
        explore_a (T, K, N) random actions, one per step (drawn per world from its trial seed)."""
        B, N = self.epsilon.shape
        if worlds is None:
            self._u = np.ascontiguousarray(explore_u, dtype=np.float64)
            self._a = np.ascontiguousarray(explore_a, dtype=np.int64)
            self.prev_state = np.full((B, N), -1, dtype=np.int64)
            self.action = np.zeros((B, N), dtype=np.int64)
            self.changes = np.zeros((B, N), dtype=np.int64)
            self.last_reward = np.full((B, N), np.nan)  # "step": the previous cycle's reward
            self.last_query = np.zeros((B, N), dtype=np.int64)  # "step": last query's cycle
            self.reward_since = np.zeros((B, N))  # "accumulated": rewards since the last query
            # the policy changes a kernel wrote: world, robot, state, new greedy action
            self.changed = np.zeros((4, B * N), dtype=np.int64)
            self.act_args = (  # `act_kernel`'s arguments after the step's own
                self.robots, self.learning, self.q, self.epsilon, self.prev_state, self.action,
                self.last_reward, self.last_query, self.reward_since, self._u, self._a,
                self._alpha, self._gamma, *self._settings, self.changes, self.changed)
            return
        self._u[:, worlds] = explore_u
        self._a[:, worlds] = explore_a
        self.prev_state[worlds] = -1
        self.action[worlds] = 0
        self.changes[worlds] = 0
        self.last_reward[worlds] = np.nan
        self.last_query[worlds] = 0
        self.reward_since[worlds] = 0.0

    def _update(
        self, mask: np.ndarray, reward: np.ndarray, next_state: np.ndarray | None
    ) -> PolicyChanges:
        """Q update of (prev_state, action) for robots in mask (B, N) towards reward (B, N) plus
        gamma max Q(next_state) (B, N); towards the reward alone if next_state is None."""
        bootstrap = next_state is not None
        count = _update_kernel(self.q, mask, self.prev_state, self.action, reward,
                               next_state if bootstrap else self.prev_state, bootstrap,
                               self._alpha, self._gamma, self.changes, self.changed)
        return self._policy_changes(count)

    def _policy_changes(self, count: int) -> PolicyChanges:
        """The first `count` greedy-action changes a kernel wrote, as (K,) arrays."""
        b, n, s, a = self.changed[:, :count].copy()
        return PolicyChanges(b, n, s, a)

    def act(
        self, step: int | np.ndarray, state: np.ndarray, reward: np.ndarray,
        active: np.ndarray | None = None,
    ) -> tuple[np.ndarray, PolicyChanges | None]:
        """Query the learners that `QParams.query` says to query at this step.

        step: the cycle of the trial, one for all worlds or (B,) each world's own; state: (B, N)
        perceptual states; reward: (B, N) reward of this step; active: (B,) bool, the worlds
        still playing (the learners of a world whose trial has ended are not queried; default:
        all). Returns the active actions (B, N) and the policy changes of this step's updates
        (None if no greedy action changed).
        """
        playing = self._everyone if active is None else np.asarray(active, dtype=bool)
        if isinstance(step, np.ndarray):
            steps = step
        else:
            steps = self._steps
            steps[:] = step
        count = act_kernel(steps, np.asarray(state, dtype=np.int64),
                           np.asarray(reward, dtype=np.float64), playing, *self.act_args)
        return self.action, (self._policy_changes(count) if count > 0 else None)

    def end_trial(self, reward: np.ndarray,
                  worlds: np.ndarray | None = None) -> PolicyChanges | None:
        """The end-of-trial update (`QParams.terminal`) with the last reward (B, N) (or, with
        "accumulated", the rewards since each robot's last query) for every robot that acted this
        trial, in every world or in the worlds (K,) given whose trials end now; with
        epsilon_decay_per = "trial", epsilon decays once here. Worlds not learning (greedy
        evaluation trials) are left alone."""
        ending = self.learning.copy()
        if worlds is not None:
            ending[np.setdiff1d(np.arange(len(ending)), worlds)] = False
        if not ending.any():
            return None
        if self._any["decay_per_trial"]:
            self.epsilon[...] = np.where(self._decay_per_trial & ending[:, None],
                                         self.epsilon * self._decay, self.epsilon)
        if self._any["accumulate"]:
            reward = np.where(self._accumulate, self.reward_since, reward)
        acted = (self.prev_state >= 0) & ending[:, None]
        out = []
        # bootstrap: s_T is the robot's current state, the state its last query saw (a robot is
        # queried whenever its state changes, so no later state goes unseen)
        for terminal, next_state in (("zero", None), ("bootstrap", self.prev_state)):
            mask = acted & (self._terminal == terminal)
            if mask.any():
                out.append(self._update(mask, reward, next_state))
        if not out:
            return None
        if len(out) == 1:
            return out[0]
        return PolicyChanges(*(np.concatenate([getattr(c, f) for c in out])
                               for f in ("b", "n", "state", "action")))

    def greedy_policy(self) -> np.ndarray:
        """Greedy action per state, ties to the lowest index: (B, N, S)."""
        return self.q.argmax(-1)


# --- kernels (numba, compiled once and cached on disk) --------------------------------------
# One robot's learner at a time: every robot has its own table, so robot by robot in (world,
# robot) order gives exactly the whole-batch numpy updates (the same IEEE operations in the same
# order), and policy changes come out in that order.


@njit(cache=True)
def _argmax(row: np.ndarray) -> int:
    """Index of the largest value, ties to the lowest index (as numpy's argmax)."""
    best = 0
    for j in range(1, row.shape[0]):
        if row[j] > row[best]:
            best = j
    return best


@njit(cache=True)
def _update_one(q, b, n, s, a, target, alpha, changes, changed, count) -> int:
    """Q(s, a) <- (1 - alpha) Q(s, a) + alpha target for robot (b, n); a change of its greedy
    action is counted in changes (B, N) and written to changed[:, count]. Returns the count."""
    row = q[b, n, s]
    before = _argmax(row)
    row[a] = (1.0 - alpha) * row[a] + alpha * target
    after = _argmax(row)
    if after != before:
        changes[b, n] += 1
        changed[0, count] = b
        changed[1, count] = n
        changed[2, count] = s
        changed[3, count] = after
        count += 1
    return count


@njit(cache=True)
def _update_kernel(q, mask, prev_state, action, reward, next_state, bootstrap, alpha, gamma,
                   changes, changed) -> int:
    """`QLearners._update` for the robots in mask (B, N); returns the number of changes."""
    count = np.int64(0)  # typed, not the literal 0: `_update_one` compiles once
    B, N = mask.shape
    for b in range(B):
        for n in range(N):
            if mask[b, n]:
                target = reward[b, n]
                if bootstrap:
                    target = target + gamma[b] * q[b, n, next_state[b, n]].max()
                count = _update_one(q, b, n, prev_state[b, n], action[b, n], target, alpha[b],
                                    changes, changed, count)
    return count


@njit(cache=True)
def act_kernel(steps, state, reward, playing, robots, learning, q, epsilon, prev_state, action,
               last_reward, last_query, reward_since, u, a_random, alpha, gamma, decay,
               max_steps, every, by_step, accumulate, decay_per_query, changes,
               changed) -> int:
    """`QLearners.act` for the whole batch, in place (also called, with `QLearners.act_args`,
    inside foraging's compiled trials: `pipeline.simulate.compiled_trial`). steps, playing,
    learning: (B,) each world's cycle, whether it plays and whether it learns; state, reward:
    (B, N); u, a_random: (T, B, N) the trial's exploration draws; per-world settings (B,).
    Returns the number of policy changes, or -1 when no update ran. robots (B,): each world's
    learners (its first)."""
    count = np.int64(0)  # typed, not the literal 0: `_update_one` compiles once
    updated = False
    B = state.shape[0]
    for b in range(B):
        step = steps[b]
        for n in range(robots[b]):
            s = state[b, n]
            query = s != prev_state[b, n]
            if by_step[b]:  # Clay's i_StepLearner_id
                query |= (reward[b, n] != last_reward[b, n]) or (
                    step > last_query[b, n] + max_steps[b])
            if every[b]:
                query = True
            query &= playing[b]
            r = reward[b, n]
            if playing[b]:
                last_reward[b, n] = r
                reward_since[b, n] += r
            if accumulate[b]:
                r = reward_since[b, n]
            if not query:
                continue
            if learning[b] and prev_state[b, n] >= 0:
                updated = True
                target = r + gamma[b] * q[b, n, s].max()
                count = _update_one(q, b, n, prev_state[b, n], action[b, n], target, alpha[b],
                                    changes, changed, count)
            chosen = _argmax(q[b, n, s])
            if learning[b]:
                if u[step, b, n] < epsilon[b, n]:
                    chosen = a_random[step, b, n]
                if decay_per_query[b]:
                    epsilon[b, n] = epsilon[b, n] * decay[b]
            action[b, n] = chosen
            prev_state[b, n] = s
            last_query[b, n] = step
            reward_since[b, n] = 0.0
    return count if updated else -1
