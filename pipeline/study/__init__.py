"""Study files and planning: what to run, before anything runs.

In: a study file (TOML, or a built-in under `studies/`). Out: a validated `spec.Study` (every
experiment's parameters resolved, bad input refused with the file, field and fix) and a
`plan.Plan` of batches of `pipeline.contract.RunSpec`s with their segments. docs/architecture.md,
"The pipeline" (Study, Plan); docs/model.md section 9 (the experimental space).
"""
