"""`pipeline status`: what a study folder holds, what is left, and the time left.

Reads only manifest.json and the checkpoint summaries (ARCHITECTURE.md, "Store"); takes no lock,
so it can watch a running driver.
"""

from __future__ import annotations

from typing import Any

from pipeline.progress import format_duration
from pipeline.store import Store


def report(store: Store) -> dict[str, Any]:
    """Progress of the study in `store`, per experiment and overall, as plain data."""
    manifest = store.read_manifest()
    plan = manifest["plan"]
    experiments: dict[str, dict[str, Any]] = {}
    seconds = cost_done = cost_left = 0.0
    for b in plan["batches"]:
        e = experiments.setdefault(
            b["experiment"],
            {
                "name": b["experiment"],
                "task": b["task"],
                "batches": 0,
                "batches_done": 0,
                "trials": 0,
                "trials_done": 0,
            },
        )
        summaries = store.summaries(b["id"])
        trials = [(stop - start) * len(b["worlds"]) for start, stop in b["segments"]]
        costs, done = b["segment_costs"], len(summaries)
        e["batches"] += 1
        e["batches_done"] += done == len(trials)
        e["trials"] += sum(trials)
        e["trials_done"] += sum(trials[:done])
        seconds += sum(s["seconds"] for s in summaries)
        cost_done += sum(costs[:done])
        cost_left += sum(costs[done:])
    for e in experiments.values():
        e["reduced"] = store.is_reduced(f"experiment-{e['name']}")
    workers = manifest["starts"][-1]["workers"]
    complete = store.is_reduced("study")
    left = None if not cost_done else cost_left * seconds / cost_done / max(workers, 1)
    return {
        "study": manifest["study"],
        "folder": str(store.root),
        "state": "running" if store.locked_by_other() else ("complete" if complete else "stopped"),
        "trials": sum(e["trials"] for e in experiments.values()),
        "trials_done": sum(e["trials_done"] for e in experiments.values()),
        "compute_seconds": round(seconds, 3),
        "workers": workers,
        "time_left_s": None if left is None else round(left, 1),
        "experiments": list(experiments.values()),
    }


def render(r: dict[str, Any]) -> str:
    """The report as a few lines of text."""
    pct = 100 * r["trials_done"] / max(r["trials"], 1)
    lines = [
        f"{r['study']} ({r['folder']}): {r['state']}",
        f"  trials {r['trials_done']:,}/{r['trials']:,} ({pct:.0f} %), "
        f"time left about {format_duration(r['time_left_s'])} on {r['workers']} CPUs"
        if r["state"] != "complete"
        else f"  trials {r['trials_done']:,}/{r['trials']:,}",
    ]
    for e in r["experiments"]:
        tag = "reduced" if e["reduced"] else f"{e['batches_done']}/{e['batches']} batches done"
        lines.append(
            f"  {e['name']:<16} {e['task']:<10} trials {e['trials_done']:,}/{e['trials']:,}  {tag}"
        )
    return "\n".join(lines)
