"""The study folder: what a run writes and how it is checked.

In: the records of `pipeline.contract`. Out: Parquet shards (`arrow_schemas` names their
columns), MCAP replays (`mcap_writer`), sealed checkpoint records (`folder.Store`) and the checks
that find damage (`integrity`). Only the driver writes here. docs/architecture.md, "The pipeline"
(Store, Per-step streams).
"""
