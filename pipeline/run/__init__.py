"""Running a study: the stages driven together.

In: a `Study` and a study folder. Out: a finished (or resumable) folder. `runner` plans, repairs
and resumes; `executor` fans batches out as Ray tasks, commits what they return and reduces as
experiments finish; `progress` shows it. docs/architecture.md, "The pipeline" (Executor).
"""
