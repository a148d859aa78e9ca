"""The engine: runs a batch of runs of one task and team in lockstep and feeds a sink.

Wires a task (`sim.tasks`), a team or reward (`learners`) and a sink (`pipeline.records.Sink`)
together (ARCHITECTURE.md, "The simulation core"). Contract used by the executor:

    batch = Batch(runs=(RunSpec, ...), study_seed=...)   # same task/condition/size/trials/params
    state = run_batch(batch, sink, start=0, stop=K, state=None, trace=lambda trial: bool)
    state = run_batch(batch, sink, start=K, stop=2K, state=state, trace=...)

`state` is a picklable `BatchState` (learner Q-tables, exploration rates, visit counters): the
only thing carried between trials, so a batch committed at a segment boundary resumes with the
same bits. Every random draw comes from `numpy.random.SeedSequence` keyed by the study seed,
the run key and the trial index, so results do not depend on which batch a run is in.
"""
