"""The compiled foraging learning trial (`pipeline.simulate.compiled_trial`) gives every number
the engine's cycle written out in Python gives: records, events (order and dtypes), traces,
Q-tables, exploration rates and visit profiles, across segments, evaluation trials, mixed team
sizes, every reward and the learner variants."""

from __future__ import annotations

import numpy as np
import pytest
from test_engine import Collect, same

from pipeline import tasks
from pipeline.contract import RunSpec
from pipeline.simulate.engine import Batch, run_batch


def _specs(variants: list[dict], sizes=(2, 5, 8), trials=4, steps=250,
           common: dict | None = None) -> tuple[RunSpec, ...]:
    out = []
    for k, (reward, size) in enumerate((r, s) for r in ("local", "global", "shaped")
                                       for s in sizes):
        params = {"trial_steps": steps, **variants[k % len(variants)], **(common or {})}
        out.append(RunSpec("foraging", "test", reward, True, size, k, trials,
                           tuple(sorted(params.items()))))
    return tuple(out)


def _play(specs, compiled: bool, traced=(1,), cuts=(2, 4)):
    sink, state, start = Collect(), None, 0
    for stop in cuts:
        state = run_batch(Batch(specs, 5), sink, start, stop, state,
                          trace=lambda t: t in traced, compiled=compiled)
        start = stop
    return sink, state


def _same_everything(a, b) -> None:
    (sink_a, state_a), (sink_b, state_b) = a, b
    same(sink_a, sink_b)
    for x, y in zip(sink_a.trials, sink_b.trials, strict=True):
        for key in x.events:
            assert x.events[key].dtype == y.events[key].dtype
        assert (x.trace is None) == (y.trace is None)
        if x.trace is not None:
            for field in ("robot_xy", "robot_heading", "behaviour", "state", "reward",
                          "object_xy", "object_active", "object_kind"):
                assert np.array_equal(getattr(x.trace, field), getattr(y.trace, field)), field
    for field in ("q", "epsilon", "visits"):
        assert np.array_equal(getattr(state_a, field), getattr(state_b, field)), field
    for x, y in zip(sink_a.runs, sink_b.runs, strict=True):
        assert x.roles is None and y.roles is None or np.array_equal(x.roles, y.roles)


@pytest.mark.parametrize("variants, common", [
    ([{}], None),
    ([{"query": "step"}, {"terminal": "bootstrap"}, {"query_reward": "accumulated"},
      {"epsilon_decay_per": "trial"}, {"q_init": "zero"}], {"evaluation_trials": 1}),
])
def test_compiled_trial_gives_the_python_cycles_numbers(variants, common) -> None:
    specs = _specs(variants, common=common)
    compiled = _play(specs, True)
    _same_everything(compiled, _play(specs, False))
    sink = compiled[0]
    # the trials did forage and learn: deliveries, pickups, switches and policy changes
    assert sum(r.metrics["deliveries"] for r in sink.trials) > 0
    kinds = {int(k) for r in sink.trials for k in r.events["kind"]}
    assert len(kinds) >= 4


def test_compiled_hand_coded_trials_give_the_python_cycles_numbers() -> None:
    """Hand-coded teams: several trials of every run side by side (the engine's lanes), a
    traced trial alone, each world's team table."""
    specs = tuple(RunSpec("foraging", "test", team, False, 4, w, 5, (("trial_steps", 250),))
                  for team in ("homogeneous", "territorial", "colour") for w in (0, 1))
    compiled = _play(specs, True, traced=(2,), cuts=(3, 5))
    _same_everything(compiled, _play(specs, False, traced=(2,), cuts=(3, 5)))
    assert sum(r.metrics["deliveries"] for r in compiled[0].trials) > 0
    assert sum(r.trace is not None for r in compiled[0].trials) == len(specs)


def test_the_registry_gives_foraging_a_compiled_trial() -> None:
    from pipeline.simulate import compiled_trial

    assert callable(getattr(compiled_trial, tasks.get("foraging").compiled_trial))
    assert tasks.get("soccer").compiled_trial is None
    assert tasks.get("movement").compiled_trial is None


def test_the_compiled_trial_records_the_fine_steps() -> None:
    """The worlds a compiled trial stepped finely, cycle by cycle (what `pipeline bench`
    replays): the same masks the Python cycle's `stepped_finely` gives."""
    from sim.tasks import foraging

    seen = {}
    original = foraging.ForagingWorlds.__init__

    def keep(self, *args, **kwargs):
        original(self, *args, **kwargs)
        seen.setdefault("worlds", []).append(self)

    specs = _specs([{}], sizes=(8,), trials=1, steps=600)
    masks = []
    step = foraging.ForagingWorlds.step

    def record(self, behaviour):
        out = step(self, behaviour)
        masks.append(self.stepped_finely.copy())
        return out

    try:
        foraging.ForagingWorlds.__init__ = keep
        run_batch(Batch(specs, 5), Collect(), 0, 1)
        foraging.ForagingWorlds.step = record
        run_batch(Batch(specs, 5), Collect(), 0, 1, compiled=False)
    finally:
        foraging.ForagingWorlds.__init__ = original
        foraging.ForagingWorlds.step = step
    history = seen["worlds"][0].fine_history
    assert np.array_equal(history, np.array(masks))
    assert 0 < history.mean() < 1
