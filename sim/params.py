"""Checks shared by the tasks' parameter validation (`<task>.parameter_problems`): each returns
(name, what is wrong, the fix) triples, the form study validation reports with the key path."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

Problem = tuple[str, str, str]


def bound_problems(values: dict[str, Any], positive: Iterable[str] = (),
                   non_negative: Iterable[str] = (), at_least_one: Iterable[str] = ()
                   ) -> list[Problem]:
    """Values that must be > 0, >= 0 or >= 1 (NaN fails every test)."""
    out = []
    for name in positive:
        if not values[name] > 0:
            out.append((name, f"must be positive, got {values[name]!r}", "use a value above 0"))
    for name in non_negative:
        if not values[name] >= 0:
            out.append((name, f"must not be negative, got {values[name]!r}", "use 0 or more"))
    for name in at_least_one:
        if not values[name] >= 1:
            out.append((name, f"must be at least 1, got {values[name]!r}", "use 1 or more"))
    return out


def choice_problems(values: dict[str, Any], choices: dict[str, Iterable[str]]) -> list[Problem]:
    """Values that must be one of a few names."""
    out = []
    for name, allowed in choices.items():
        allowed = tuple(allowed)
        if values[name] not in allowed:
            listed = ", ".join(allowed)
            out.append((name, f"must be one of {listed}, got {values[name]!r}",
                        f"use one of {listed}"))
    return out
