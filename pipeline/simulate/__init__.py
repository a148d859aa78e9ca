"""The batched simulation: one batch of runs stepped together.

In: a batch of `pipeline.contract.RunSpec`s, the trials to run and a sink. Out: the
`TrialRecord`s, `RunRecord`s and traces of `pipeline.contract`, handed to the sink; every draw is
keyed by run and trial (`seeding`), so results do not depend on how runs are batched.
docs/architecture.md, "The simulation core" and "Randomness and
determinism".
"""
