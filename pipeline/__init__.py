"""The batch pipeline: a study file in, simulated trials fanned out over Ray, tables out.

Stages, in the order data flows through them (docs/architecture.md, "Layout" and "The pipeline"):

    study/     study file (TOML) -> validated `Study` -> `Plan` of batches of `RunSpec`s
    simulate/  a batch of `RunSpec`s -> `RunRecord`s / `TrialRecord`s handed to a sink
    store/     records -> Parquet shards, MCAP replays and sealed checkpoints in the study folder
    results/   the study folder -> final tables, DuckDB queries, status
    run/       drives the stages: the Ray executor, resume and repair, progress

At the top: `cli.py` (the `pipeline` command), `bench.py` (`pipeline bench`), and two modules
every stage shares: `tasks.py` (the task registry) and `contract.py` (the records one stage hands
the next). Imports run one way: a stage imports only the shared modules and the stages listed
above it (`run` imports everything, `study` only the shared modules); `pipeline` imports
`analysis`, `learners` and `sim`, never the reverse (`tests/test_layout.py` checks both).
"""
