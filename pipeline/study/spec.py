"""Study files: load a TOML study, validate it completely, resolve and hash it.

A study lists experiments (docs/architecture.md, "The pipeline": Study; docs/model.md section 9).
It is validated in full before anything runs: every problem is collected, and each message names the
file, the key path (``experiment[2].team_sizes[0]``) and how to fix it. The *resolved* study has
every default filled in and `--scale` / `--trace` applied; its canonical TOML text is what the
store writes as ``study.toml`` and what its hash (the study's identity for resume) is taken of.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from pipeline import tasks
from pipeline.study.toml_text import dumps

DEFAULT_TRACE = "first-last"
DEFAULT_SEGMENT_TRIALS = 25
EVALUATION_PARAM = "evaluation_trials"
"""The engine's parameter that freezes learning for a run's last trials; `training_trials` sets
it, so a study may not also set it."""
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")
STUDY_KEYS = ("name", "seed", "description", "trace", "segment_trials", "replications")
REPLICA_MARK = ".rep"
"""Replication k >= 2 of experiment E runs as experiment `E.rep<k>` (a dot no user name has)."""
EXPERIMENT_KEYS = (
    "name",
    "task",
    "teams",
    "rewards",
    "team_sizes",
    "worlds",
    "trials",
    "training_trials",
    "segment_trials",
    "params",
    "sweep",
)


class StudyError(Exception):
    """A study that cannot run; `errors` holds one line per problem."""

    def __init__(self, errors: list[str]) -> None:
        super().__init__("\n".join(errors))
        self.errors = errors


@dataclass(frozen=True)
class Experiment:
    """One row of the experimental space (docs/model.md section 9).

    Hand-coded `teams` run `trials` trials per world. Learning conditions (`rewards`) run
    `trials` trials too, unless `training_trials` is set: then they first train for that many
    trials and are evaluated on `trials` more with learning frozen (the engine's
    `evaluation_trials` parameter), the lab calibration's "trained 300 trials then 5 evaluated"
    (thesis 6.4). `params` are the task's parameters, every one resolved. `sweep` maps parameter
    names to the lists of values swept (`[experiment.sweep]`): every condition runs once per
    combination of the cross product (`variants`), e.g. the gamma sweep of thesis 7.5.
    """

    name: str
    task: str
    teams: tuple[str, ...]
    rewards: tuple[str, ...]
    team_sizes: tuple[int, ...]
    worlds: int
    trials: int
    training_trials: int
    segment_trials: int
    params: tuple[tuple[str, Any], ...]
    sweep: tuple[tuple[str, tuple[Any, ...]], ...] = ()

    def variants(self) -> tuple[tuple[tuple[str, Any], ...], ...]:
        """The swept combinations, as (name, value) pairs in key order: the cross product of
        `sweep`, the first name varying slowest; one empty combination without a sweep."""
        return tuple(tuple(zip([k for k, _ in self.sweep], values, strict=True))
                     for values in itertools.product(*(v for _, v in self.sweep)))

    def conditions(self) -> tuple[tuple[str, bool], ...]:
        """(condition, learning) pairs: hand-coded teams first, then reward functions."""
        return tuple((t, False) for t in self.teams) + tuple((r, True) for r in self.rewards)

    def run_trials(self, learning: bool) -> int:
        """Trials of one run of a condition: training trials count for learning runs only."""
        return self.trials + (self.training_trials if learning else 0)

    def run_params(
        self, learning: bool, variant: tuple[tuple[str, Any], ...] = ()
    ) -> tuple[tuple[str, Any], ...]:
        """The parameters of one run of a condition and swept combination: a trained learning
        run is evaluated on its last `trials` trials."""
        params = {**dict(self.params), **dict(variant)}
        if learning and self.training_trials:
            params[EVALUATION_PARAM] = self.trials
        return tuple(sorted(params.items()))

    def total_trials(self) -> int:
        """Trials of the whole experiment (every condition, swept combination, team size and
        world)."""
        per_world = sum(self.run_trials(learning) for _, learning in self.conditions())
        return per_world * len(self.variants()) * len(self.team_sizes) * self.worlds


@dataclass(frozen=True)
class Study:
    """A resolved, valid study."""

    name: str
    seed: int
    description: str
    trace: str
    segment_trials: int
    experiments: tuple[Experiment, ...]
    replications: int = 1

    def total_trials(self) -> int:
        """Trials of the whole study, every replication."""
        return self.replications * sum(e.total_trials() for e in self.experiments)

    def replicas(self) -> tuple[tuple[Experiment, int], ...]:
        """Every experiment of every replication with the seed its runs draw from: replication
        1 is the study itself (its names, its seed); replication k >= 2 renames each experiment
        `replica_name(E, k)` and draws from `replica_seed(seed, k)`, so its worlds and learners
        are independent of every other replication's."""
        return tuple((replace(e, name=replica_name(e.name, k)), replica_seed(self.seed, k))
                     for k in range(1, self.replications + 1) for e in self.experiments)

    def to_toml(self) -> str:
        """Canonical TOML text of the resolved study; loading it gives back the same study."""
        doc: dict[str, Any] = {
            "study": {
                "name": self.name,
                "seed": self.seed,
                "description": self.description,
                "trace": self.trace,
                "segment_trials": self.segment_trials,
                **({"replications": self.replications} if self.replications > 1 else {}),
            },
            "experiment": [
                {
                    "name": e.name,
                    "task": e.task,
                    "teams": list(e.teams),
                    "rewards": list(e.rewards),
                    "team_sizes": list(e.team_sizes),
                    "worlds": e.worlds,
                    "trials": e.trials,
                    "training_trials": e.training_trials,
                    "segment_trials": e.segment_trials,
                    "params": dict(e.params),
                    **({"sweep": {k: list(v) for k, v in e.sweep}} if e.sweep else {}),
                }
                for e in self.experiments
            ],
        }
        return dumps(doc)

    def digest(self) -> str:
        """sha256 of the canonical text: the study's identity in the store."""
        return hashlib.sha256(self.to_toml().encode()).hexdigest()

    def scaled(self, factor: float) -> Study:
        """Trials and worlds times `factor`, rounded up, at least 1 (docs/architecture.md,
        `--scale`)."""

        def shrink(n: int) -> int:
            return max(1, math.ceil(n * factor)) if n > 0 else 0

        experiments = tuple(
            replace(
                e,
                worlds=shrink(e.worlds),
                trials=shrink(e.trials),
                training_trials=shrink(e.training_trials),
            )
            for e in self.experiments
        )
        return replace(self, experiments=experiments)


def replica_name(experiment: str, k: int) -> str:
    """The name experiment `experiment` runs under in replication k (itself for k = 1)."""
    return experiment if k == 1 else f"{experiment}{REPLICA_MARK}{k}"


def replica_of(experiment: str) -> tuple[str, int]:
    """(unreplicated name, replication) of an experiment name (`replica_name` undone)."""
    base, mark, k = experiment.rpartition(REPLICA_MARK)
    return (base, int(k)) if mark and k.isdigit() and int(k) >= 2 else (experiment, 1)


def replica_seed(seed: int, k: int) -> int:
    """The seed of replication k: the study's for k = 1, else a 32-bit draw of a
    SeedSequence keyed by (seed, k), the same on every machine."""
    if k == 1:
        return seed
    import numpy as np
    return int(np.random.SeedSequence(seed, spawn_key=(k,)).generate_state(1)[0])


def builtin_names() -> list[str]:
    """Names of the built-in studies shipped in `pipeline/study/studies/`."""
    folder = resources.files("pipeline.study") / "studies"
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def load(ref: str, scale: float = 1.0, trace: str | None = None,
         replications: int | None = None) -> Study:
    """Load the study `ref` (a built-in name or a path), with `--scale`, `--trace` and
    `--replications` applied.

    Raises StudyError listing every problem found.
    """
    if ref in builtin_names():
        source = f"{ref} (built-in)"
        text = (resources.files("pipeline.study") / "studies" / f"{ref}.toml").read_text()
    else:
        path = Path(ref)
        source = str(path)
        if not path.is_file():
            known = ", ".join(builtin_names())
            raise StudyError(
                [
                    f"{ref}: no such study file or built-in study. Fix: give a path to a TOML "
                    f"file or one of the built-ins ({known}); `pipeline studies` lists them."
                ]
            )
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise StudyError([f"{ref}: cannot read it ({e}). Fix: give a TOML text file."]) from e
    errors: list[str] = []
    if not math.isfinite(scale) or scale <= 0:
        errors.append(f"--scale: must be a number above 0, got {scale}. Fix: e.g. --scale 0.1.")
    if trace is not None and (problem := trace_problem(trace)):
        errors.append(f"--trace: {problem}")
    if replications is not None and replications < 1:
        errors.append(f"--replications: must be a whole number of at least 1, got "
                      f"{replications}. Fix: e.g. --replications 5.")
    try:
        study = parse(text, source, trace_override=trace)
    except StudyError as e:
        raise StudyError(e.errors + errors) from None
    if errors:
        raise StudyError(errors)
    if replications is not None:
        study = replace(study, replications=replications)
    return study.scaled(scale) if scale != 1.0 else study


def parse(text: str, source: str, trace_override: str | None = None) -> Study:
    """Parse and validate study text; `source` names it in error messages."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise StudyError([f"{source}: not valid TOML: {e}. Fix: correct the syntax there."]) from e
    return _Validator(source).study(data, trace_override)


def trace_problem(policy: str) -> str | None:
    """What is wrong with a trace policy string, or None when it is valid."""
    if policy in ("none", "first-last", "all"):
        return None
    m = re.fullmatch(r"every:(\d+)", policy)
    if m and int(m.group(1)) >= 1:
        return None
    return (
        f"unknown trace policy {policy!r}. Fix: use one of 'none', 'first-last', 'all', "
        "'every:K' (K a whole number of at least 1)."
    )


def trace_selector(policy: str, trials: int) -> Callable[[int], bool]:
    """Which trials of a run of `trials` trials are traced (docs/architecture.md, "Per-step
    streams")."""
    if policy == "none":
        return lambda trial: False
    if policy == "all":
        return lambda trial: True
    if policy == "first-last":
        return lambda trial: trial in (0, trials - 1)
    every = int(policy.split(":", 1)[1])
    return lambda trial: trial % every == 0


class _Validator:
    """Walks a parsed study document and collects every problem (never stops at the first)."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.errors: list[str] = []

    def error(self, path: str, problem: str, fix: str) -> None:
        self.errors.append(f"{self.source}: {path}: {problem}. Fix: {fix}.")

    def unknown_keys(self, table: dict[str, Any], known: tuple[str, ...], path: str) -> None:
        for key in table:
            if key not in known:
                where = f"{path}.{key}" if path else key
                self.error(where, "unknown key", f"remove it, or {_choose(key, known)}")

    def integer(
        self, table: dict[str, Any], key: str, path: str, minimum: int, default: int | None = None
    ) -> int:
        """An int at least `minimum` (bools are not ints here); `default` when the key is absent
        and a default exists."""
        where = f"{path}.{key}"
        if key not in table:
            if default is None:
                self.error(where, "missing", f"add {key} = <a whole number >= {minimum}>")
                return minimum
            return default
        value = table[key]
        if not isinstance(value, int) or isinstance(value, bool):
            self.error(
                where,
                f"must be a whole number, got {value!r}",
                f"write e.g. {key} = {max(minimum, 1)}",
            )
            return minimum
        if value < minimum:
            self.error(
                where,
                f"must be at least {minimum}, got {value}",
                f"use a value of {minimum} or more",
            )
            return minimum
        return value

    def string(self, table: dict[str, Any], key: str, path: str, default: str | None = None) -> str:
        where = f"{path}.{key}"
        if key not in table:
            if default is None:
                self.error(where, "missing", f'add {key} = "..."')
                return ""
            return default
        value = table[key]
        if not isinstance(value, str):
            self.error(where, f"must be a string, got {value!r}", f'write {key} = "..."')
            return ""
        return value

    def name(self, table: dict[str, Any], path: str) -> str:
        value = self.string(table, "name", path)
        if value and not NAME_PATTERN.match(value):
            self.error(
                f"{path}.name",
                f"{value!r} is not a usable name",
                "use letters, digits, '-' and '_' only, starting with a letter or digit",
            )
        return value

    def study(self, data: dict[str, Any], trace_override: str | None) -> Study:
        self.unknown_keys(data, ("study", "experiment"), "")
        head = data.get("study")
        if not isinstance(head, dict):
            self.error("study", "missing [study] table", 'add [study] with name = "..."')
            head = {}
        self.unknown_keys(head, STUDY_KEYS, "study")
        name = self.name(head, "study")
        seed = self.integer(head, "seed", "study", minimum=0, default=0)
        description = self.string(head, "description", "study", default="")
        trace = self.string(head, "trace", "study", default=DEFAULT_TRACE)
        if trace and (problem := trace_problem(trace)):
            self.errors.append(f"{self.source}: study.trace: {problem}")
        segment = self.integer(head, "segment_trials", "study", 1, DEFAULT_SEGMENT_TRIALS)
        replications = self.integer(head, "replications", "study", 1, 1)
        rows = data.get("experiment")
        if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
            self.error(
                "experiment",
                "no [[experiment]] tables",
                "add at least one [[experiment]] with name, task, team_sizes, worlds, "
                "trials and teams and/or rewards",
            )
            rows = []
        experiments = [
            self.experiment(row, f"experiment[{i}]", segment) for i, row in enumerate(rows)
        ]
        seen: set[str] = set()
        for i, e in enumerate(experiments):
            if e.name and e.name in seen:
                self.error(
                    f"experiment[{i}].name",
                    f"duplicate experiment name {e.name!r}",
                    "give every experiment its own name",
                )
            seen.add(e.name)
        if self.errors:
            raise StudyError(self.errors)
        return Study(name, seed, description, trace_override or trace, segment, tuple(experiments),
                     replications)

    def experiment(self, row: dict[str, Any], path: str, segment: int) -> Experiment:
        self.unknown_keys(row, EXPERIMENT_KEYS, path)
        name = self.name(row, path)
        task = self.string(row, "task", path)
        known_task = task in tasks.TASKS
        if task and not known_task:
            self.error(f"{path}.task", f"unknown task {task!r}", _choose(task, tuple(tasks.TASKS)))
        conditions = tasks.get(task).conditions() if known_task else {}
        teams = self.conditions(row, "teams", path, conditions, learning=False)
        rewards = self.conditions(row, "rewards", path, conditions, learning=True)
        if not row.get("teams") and not row.get("rewards"):
            self.error(
                path,
                "no teams and no rewards",
                'add teams = ["..."] (hand-coded) and/or rewards = ["..."] (learning)',
            )
        sizes = self.team_sizes(row, path)
        worlds = self.integer(row, "worlds", path, minimum=1)
        trials = self.integer(row, "trials", path, minimum=1)
        training = self.integer(row, "training_trials", path, minimum=0, default=0)
        if training and "rewards" not in row:
            self.error(
                f"{path}.training_trials",
                "only learning conditions train",
                "remove training_trials, or add rewards = [...]",
            )
        seg = self.integer(row, "segment_trials", path, minimum=1, default=segment)
        params = self.params(row, path, task) if known_task else ()
        sweep = self.sweep(row, path, task, dict(params)) if known_task else ()
        params = tuple((k, v) for k, v in params if k not in dict(sweep))  # the sweep sets them
        given = row.get("params")
        if training and isinstance(given, dict) and given.get(EVALUATION_PARAM, 0) != 0:
            self.error(
                f"{path}.params.{EVALUATION_PARAM}",
                "set by training_trials (learning runs are evaluated on their last `trials`)",
                f"remove {EVALUATION_PARAM}, or remove training_trials",
            )
        return Experiment(name, task, teams, rewards, sizes, worlds, trials, training, seg, params,
                          sweep)

    def conditions(
        self, row: dict[str, Any], key: str, path: str, known: dict[str, bool], learning: bool
    ) -> tuple[str, ...]:
        if key not in row:
            return ()
        where = f"{path}.{key}"
        values = row[key]
        kind = "reward" if learning else "hand-coded team"
        allowed = sorted(c for c, is_learning in known.items() if is_learning == learning)
        choices = ", ".join(allowed) if allowed else "(none for this task)"
        if not isinstance(values, list):
            self.error(
                where,
                f"must be a list of names, got {values!r}",
                f"write {key} = {json.dumps(allowed[:2])}",
            )
            return ()
        out: list[str] = []
        for i, value in enumerate(values):
            if not isinstance(value, str):
                self.error(
                    f"{where}[{i}]", f"must be a name, got {value!r}", f"use one of {choices}"
                )
            elif known and value not in allowed:
                self.error(f"{where}[{i}]", f"unknown {kind} {value!r}", _choose(value, allowed))
            elif value in out:
                self.error(f"{where}[{i}]", f"{value!r} is listed twice", "list it once")
            else:
                out.append(value)
        return tuple(out)

    def team_sizes(self, row: dict[str, Any], path: str) -> tuple[int, ...]:
        where = f"{path}.team_sizes"
        values = row.get("team_sizes")
        if not isinstance(values, list) or not values:
            self.error(where, "missing or not a non-empty list", "write e.g. team_sizes = [1, 2]")
            return ()
        out: list[int] = []
        for i, v in enumerate(values):
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                self.error(
                    f"{where}[{i}]",
                    f"a team size must be a whole number of at least 1, got {v!r}",
                    "use robot counts 1 or more",
                )
            elif v in out:
                self.error(f"{where}[{i}]", f"team size {v} is listed twice", "list it once")
            else:
                out.append(v)
        return tuple(out)

    def params(self, row: dict[str, Any], path: str, task: str) -> tuple[tuple[str, Any], ...]:
        """Every task parameter: the task's default unless the experiment overrides it with a
        value of the default's type (an int is accepted where a float is expected)."""
        defaults = tasks.task_defaults(task)
        overrides = row.get("params", {})
        where = f"{path}.params"
        if not isinstance(overrides, dict):
            self.error(
                where,
                "must be a table of parameter overrides",
                f"write [{path.split('[')[0]}.params] with name = value lines",
            )
            return ()
        resolved = dict(defaults)
        for key, value in overrides.items():
            if key not in defaults:
                self.error(
                    f"{where}.{key}",
                    f"unknown parameter of task {task!r}",
                    _choose(key, sorted(defaults)),
                )
                continue
            ok, converted = _coerce(value, defaults[key])
            if not ok:
                self.error(
                    f"{where}.{key}",
                    f"must be of type {_type_name(defaults[key])} like "
                    f"its default {defaults[key]!r}, got {value!r}",
                    f"write a {_type_name(defaults[key])}",
                )
                continue
            if any(isinstance(v, float) and not math.isfinite(v) for v in _flat(converted)):
                self.error(f"{where}.{key}", f"must be finite, got {value!r}", "write a number")
                continue
            resolved[key] = converted
        for key, problem, fix in tasks.param_problems(task, resolved):
            self.error(f"{where}.{key}", problem, fix)
        return tuple(sorted(resolved.items()))


    def sweep(self, row: dict[str, Any], path: str, task: str,
              resolved: dict[str, Any]) -> tuple[tuple[str, tuple[Any, ...]], ...]:
        """`[experiment.sweep]`: parameter name -> non-empty list of distinct values, each of the
        parameter's type and possible (checked as if it were set in `params`)."""
        given = row.get("sweep", {})
        where = f"{path}.sweep"
        if not isinstance(given, dict):
            self.error(where, "must be a table of parameter = [values]",
                       f"write [{path.split('[')[0]}.sweep] with name = [v1, v2] lines")
            return ()
        defaults = tasks.task_defaults(task)
        overridden = row.get("params", {}) if isinstance(row.get("params"), dict) else {}
        out = []
        for key, values in sorted(given.items()):
            at = f"{where}.{key}"
            if key not in defaults:
                self.error(at, f"unknown parameter of task {task!r}",
                           _choose(key, sorted(defaults)))
                continue
            if key in overridden:
                self.error(at, "also set in params", f"remove {key} from params or from sweep")
                continue
            if key == EVALUATION_PARAM:
                self.error(at, "cannot be swept", "sweep a task or learner parameter")
                continue
            if not isinstance(values, list) or not values:
                self.error(at, f"must be a non-empty list of values, got {values!r}",
                           f"write {key} = [{defaults[key]!r}, ...]")
                continue
            kept: list[Any] = []
            for i, value in enumerate(values):
                ok, converted = _coerce(value, defaults[key])
                if not ok or isinstance(converted, tuple):
                    self.error(f"{at}[{i}]", f"must be a {_type_name(defaults[key])} like its "
                               f"default {defaults[key]!r}, got {value!r}",
                               f"write a {_type_name(defaults[key])}")
                elif isinstance(converted, float) and not math.isfinite(converted):
                    self.error(f"{at}[{i}]", f"must be finite, got {value!r}", "write a number")
                elif converted in kept:
                    self.error(f"{at}[{i}]", f"{value!r} is listed twice", "list it once")
                else:
                    problems = tasks.param_problems(task, {**resolved, key: converted})
                    mine = [(p, f) for k, p, f in problems if k == key]
                    for problem, fix in mine:
                        self.error(f"{at}[{i}]", problem, fix)
                    if not mine:
                        kept.append(converted)
            out.append((key, tuple(kept)))
        return tuple(out)


def _choose(value: str, options: Sequence[str]) -> str:
    """The fix for an unknown name: the closest known one, if any, then all of them."""
    close = difflib.get_close_matches(value, options, n=1)
    listed = ", ".join(options)
    return f"did you mean {close[0]!r}? Or use one of {listed}" if close else f"use one of {listed}"


def _coerce(value: Any, default: Any) -> tuple[bool, Any]:
    """(value has the default's type, the value in that type); lists become tuples."""
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(default, bool), value
    if isinstance(default, float):
        number = isinstance(value, int | float)
        return number, float(value) if number else value
    if isinstance(default, tuple | list):
        if not isinstance(value, list) or len(value) != len(default):
            return False, value
        pairs = [_coerce(v, d) for v, d in zip(value, default, strict=True)]
        return all(ok for ok, _ in pairs), tuple(v for _, v in pairs)
    return type(value) is type(default), value


def _flat(value: Any) -> tuple[Any, ...]:
    """A parameter value's scalars (a list parameter's elements)."""
    return tuple(value) if isinstance(value, tuple) else (value,)


def _type_name(default: Any) -> str:
    if isinstance(default, tuple | list):
        return f"list of {len(default)} " + "/".join(sorted({_type_name(d) for d in default}))
    return {bool: "boolean", int: "whole number", float: "number", str: "string"}.get(
        type(default), type(default).__name__
    )
