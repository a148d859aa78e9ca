"""`pipeline status`: what a study folder holds, what is left, the time left, and what is damaged.

Time left: the estimate the running driver shows (`pipeline.study.estimate`), from the plan's
cost model and the measured seconds the segment records hold, on the last start's workers.

Reads manifest.json and the checkpoint records (docs/architecture.md, "Store") and checks every
recorded file's presence and size, or with `verify` its sha256 too (`pipeline.store.integrity`);
takes no lock, so it can watch a running driver (whose files in the making are then not strays).
"""

from __future__ import annotations

from typing import Any

from pipeline.store import integrity
from pipeline.store.folder import Store
from pipeline.study import estimate


def format_duration(seconds: float | None) -> str:
    """`1h 02m`, `4m 05s`, `12s`, or `?` when unknown."""
    if seconds is None:
        return "?"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}h {s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m {s % 60:02d}s"
    return f"{s}s"


def report(store: Store, verify: bool = False) -> dict[str, Any]:
    """Progress and health of the study in `store`, per experiment and overall, as plain data."""
    manifest = store.read_manifest()
    plan = manifest["plan"]
    running = store.locked_by_other()
    found = integrity.inspect(store, integrity.planned_batches(store), hashes=verify,
                              strays=not running)
    experiments: dict[str, dict[str, Any]] = {}
    seconds = 0.0
    left_segments: dict[str, list[int]] = {}
    measured: dict[str, dict[int, float]] = {}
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
        health = found.segments[b["id"]]
        trials = [(stop - start) * len(b["worlds"]) for start, stop in b["segments"]]
        done = [h.done for h in health]
        e["batches"] += 1
        e["batches_done"] += all(done)
        e["trials"] += sum(trials)
        e["trials_done"] += sum(t for t, d in zip(trials, done, strict=True) if d)
        seconds += sum(h.record.get("seconds", 0.0) for h in health if h.done and h.record)
        left_segments[b["id"]] = [k for k, d in enumerate(done) if not d]
        measured[b["id"]] = estimate.record_seconds(health)
    workers = manifest["starts"][-1]["workers"]
    left, each = estimate.from_plan(plan["batches"], left_segments, measured,
                                    workers).seconds_left()
    for e in experiments.values():
        e["reduced"] = store.is_reduced(f"experiment-{e['name']}")
        e["time_left_s"] = round(each.get(e["name"], 0.0), 1)
    complete = store.is_reduced("study") and found.clean
    if running:
        state = "running"
    elif not found.clean:
        state = "damaged"
    else:
        state = "complete" if complete else "stopped"
    return {
        "study": manifest["study"],
        "folder": str(store.root),
        "state": state,
        "trials": sum(e["trials"] for e in experiments.values()),
        "trials_done": sum(e["trials_done"] for e in experiments.values()),
        "compute_seconds": round(seconds, 3),
        "workers": workers,
        "time_left_s": round(left, 1),
        "experiments": list(experiments.values()),
        "integrity": found.to_json(),
        "repair": integrity.repair_command(store) if not found.clean else None,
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
    width = max([16, *(len(e["name"]) for e in r["experiments"])])
    for e in r["experiments"]:
        tag = "reduced" if e["reduced"] else (
            f"{e['batches_done']}/{e['batches']} batches done, about "
            f"{format_duration(e['time_left_s'])} left")
        done = f"trials {e['trials_done']:,}/{e['trials']:,}"
        lines.append(f"  {e['name']:<{width}} {e['task']:<10} {done}  {tag}")
    check = r["integrity"]
    how = ("sizes and sha256" if check["verified_hashes"]
           else "presence and sizes; --verify adds sha256")
    findings = check["damaged"] + check["stray"]
    if not findings:
        lines.append(f"  files: {check['files_checked']:,} recorded, all intact ({how})")
        return "\n".join(lines)
    lines.append(f"  DAMAGED: {len(check['damaged'])} damaged and {len(check['stray'])} stray "
                 f"file(s) ({how}):")
    lines += [f"    {f['path']}: {f['problem']} ({f['owner']})"
              for f in findings[: integrity.LISTED]]
    if len(findings) > integrity.LISTED:
        lines.append(f"    ... and {len(findings) - integrity.LISTED} more (--json lists all)")
    lines.append(f"  Fix: {r['repair']}   (rebuilds them with the same bits)")
    return "\n".join(lines)
