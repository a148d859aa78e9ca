"""Results: what a study folder says.

In: a study folder's committed shards. Out: the final tables (`reduce`: the thesis's tables and
figures' data, docs/model.md sections 6-8), answers to SQL (`query`, DuckDB views) and where a study
stands (`status`). Reads only what the store's records vouch for. docs/architecture.md,
"The pipeline" (Reductions).
"""
