"""Result tables built by hand for the findings and report tests: rows in the schemas of
`pipeline.store.arrow_schemas` (and the soccer and movement tables of `analysis`), with numbers
chosen so that each thesis claim holds, fails, or cannot be decided."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import record_factory as f

import analysis.movement
import analysis.soccer
from pipeline.results import findings, reduce
from pipeline.store import arrow_schemas
from pipeline.store.folder import Store
from pipeline.store.sinks import ShardSink


def table(schema: pa.Schema, rows: list[dict]) -> pa.Table:
    return pa.Table.from_pylist([{name: row.get(name) for name in schema.names} for row in rows],
                                schema=schema)


def perf_row(condition, n, mean, half, trials, *, task="foraging", experiment=None,
          learning=False, runs=5, sweep="{}", window=None):
    experiment = experiment or ("learning" if learning else "hand-coded")
    return {"task": task, "experiment": experiment, "condition": condition, "sweep": sweep,
            "learning": learning, "team_size": n, "runs": runs, "trials": trials,
            "trial_window": window or f"all {trials // runs} trials", "mean": mean, "ci95": half,
            "low": None if half is None else mean - half,
            "high": None if half is None else mean + half}


def diversity_rows(condition, n, entropies, *, simple=None, task="foraging", experiment=None,
               learning=False, sweep="{}"):
    experiment = experiment or ("learning" if learning else "hand-coded")
    return [{"run_id": f"{task}.{experiment}.{condition}.{sweep}.n{n}.w{w}", "task": task,
             "experiment": experiment, "condition": condition, "sweep": sweep,
             "learning": learning, "team_size": n, "world": w,
             "simple_entropy": e if simple is None else simple, "hierarchic_entropy": e,
             "snd": 0.0, "meyer_index": 0.0, "castes": 1, "castes_json": "[]",
             "difference_json": json.dumps(difference(n))} for w, e in enumerate(entropies)]


def difference(n: int) -> list[list[float]]:
    """An (n, n) behavioural difference matrix: robots i and j differ by 0.15 |i - j|, at most
    1."""
    return [[min(1.0, 0.15 * abs(i - j)) for j in range(n)] for i in range(n)]


def curve_rows(condition, n, trials, *, task="foraging", experiment="learning", sweep="{}",
               changes=(10.0, 0.0), performance=(5.0, 30.0)):
    """A learning curve of `trials` trials, policy changes and performance linear from the
    first to the last value, 95 % half widths 0.5 and 1.0."""
    def at(pair, t):
        return pair[0] + (pair[1] - pair[0]) * t / max(trials - 1, 1)
    return [{"task": task, "experiment": experiment, "condition": condition, "sweep": sweep,
             "learning": True, "team_size": n, "trial": t, "runs": 5,
             "policy_changes": at(changes, t), "policy_changes_ci95": 0.5,
             "policy_changes_per_robot": at(changes, t) / n,
             "policy_changes_per_robot_ci95": 0.5, "performance": at(performance, t),
             "performance_ci95": 1.0} for t in range(trials)]


def convergence_rows(condition, n, values, trials, *, task="foraging", experiment="learning",
              sweep="{}"):
    return [{"run_id": f"{task}.{experiment}.{condition}.n{n}.w{w}", "task": task,
             "experiment": experiment, "condition": condition, "sweep": sweep, "learning": True,
             "team_size": n, "world": w, "trials": trials, "trials_to_convergence": v,
             "policy_changes_total": 1} for w, v in enumerate(values)]


def bundle(performance=(), diversity=(), convergence=(), soccer=(), movement=(), curve=(),
           runs=()):
    """Result tables by name from rows (`soccer`, `movement`, `run_summary` only when given)."""
    out = {"performance": table(arrow_schemas.PERFORMANCE, list(performance)),
           "diversity": table(arrow_schemas.DIVERSITY, list(diversity)),
           "convergence": table(arrow_schemas.CONVERGENCE, list(convergence)),
           "learning_curve": table(arrow_schemas.LEARNING_CURVE, list(curve))}
    if soccer:
        out["soccer"] = table(reduce.task_schema(analysis.soccer), list(soccer))
    if movement:
        out["movement"] = table(reduce.task_schema(analysis.movement), list(movement))
    if runs:
        out["run_summary"] = table(arrow_schemas.RUN_SUMMARY, list(runs))
    return out


HAND_MEANS = {"homogeneous": 30.0, "territorial": 20.0, "colour": 10.0}


def hand_coded(half=1.0, trials=500, sweep="{}", swap_at=None, runs=5):
    """Hand-coded foraging, 2..8 robots: homogeneous > territorial > colour, each rising with
    team size; `swap_at`: the size where territorial and colour trade places."""
    perf, div = [], []
    for n in range(2, 9):
        for condition, base in HAND_MEANS.items():
            if n == swap_at and condition != "homogeneous":
                base = 30.0 - base
            perf.append(perf_row(condition, n, base + n, half, trials, sweep=sweep, runs=runs))
            h = findings._thesis_hand_coded_entropy(condition, n)
            div += diversity_rows(condition, n, [h] * 5, sweep=sweep)
    return perf, div


LEARN_MEANS = {"local": 30.0, "shaped": 30.5, "global": 15.0}


def learning(trials=300, runs=5):
    perf = [perf_row("homogeneous", n, 30.0 + n, 1.0, 500) for n in range(1, 9)]
    div, conv = [], []
    for n in range(1, 9):
        for condition, base in LEARN_MEANS.items():
            perf.append(perf_row(condition, n, base + n, 1.0, trials * runs, learning=True,
                              runs=runs))
            entropy = {"global": 1.5, "local": 0.8, "shaped": 0.2}[condition]
            div += diversity_rows(condition, n, [entropy + 0.01 * w for w in range(runs)],
                              learning=True)
            conv += convergence_rows(condition, n, {"shaped": [220] * 4 + [225],
                                             "global": [290] * 4 + [295],
                                             "local": [None] * runs}[condition], trials)
    return perf, div, conv


def lab(mean_hand, mean_learn):
    rows = []
    for n, robots in ((1, 0.0), (2, 5.0)):
        rows.append(perf_row("homogeneous", n, mean_hand + robots, 1.5, 25, experiment="lab"))
        rows.append(perf_row("local", n, mean_learn + robots, 1.5, 25, experiment="lab",
                          learning=True, window="evaluation: last 5 trials"))
    conv = [r for n in (1, 2) for r in convergence_rows("local", n, [0] * 5, 305, experiment="lab")]
    return rows, conv


def soccer_row(condition, opponent, domain, gamma, perf, half, entropy, ent_half, *,
                experiment, learning=True, runs=10):
    return {"experiment": experiment, "condition": condition,
            "sweep": json.dumps({"touch_gamma": gamma}) if "gamma" in experiment else "{}",
            "learning": learning, "opponent": opponent, "domain": domain, "touch_gamma": gamma,
            "runs": runs, "trial_window": "", "performance": perf, "performance_ci95": half,
            "entropy": entropy, "entropy_ci95": ent_half}


def soccer(trials=100, gammas=(0.1, 0.4, 0.7, 1.0)):
    """Soccer's table, performance, convergence and diversity rows (simple entropy as the
    row's entropy, hierarchic 0.1 above it)."""
    rows, perf, conv, div = [], [], [], []

    def add(row, run_trials):
        rows.append(row)
        div.extend(diversity_rows(row["condition"], 4, [row["entropy"] + 0.1] * row["runs"],
                                  simple=row["entropy"], task="soccer",
                                  experiment=row["experiment"], learning=row["learning"],
                                  sweep=row["sweep"]))
        perf.append(perf_row(row["condition"], 4, row["performance"], row["performance_ci95"],
                          run_trials * row["runs"], task="soccer", experiment=row["experiment"],
                          learning=row["learning"], runs=row["runs"], sweep=row["sweep"]))

    add(soccer_row("global", "control", "simplified", 1.0, 2.0, 0.5, 1.5, 0.2,
                    experiment="simplified"), trials)
    add(soccer_row("local", "control", "simplified", 1.0, -2.0, 0.5, 0.0, 0.1,
                    experiment="simplified"), trials)
    conv += convergence_rows("local", 4, [30] * 10, trials, task="soccer",
                             experiment="simplified")
    conv += convergence_rows("global", 4, [None] * 10, trials, task="soccer",
                             experiment="simplified")
    for gamma in gammas:
        add(soccer_row("touch", "control", "robocup", gamma, gamma, 0.05, 1.5, 0.2,
                        experiment="robocup-gamma"), trials)
    for opponent in findings.HUMAN_TEAMS:
        row = soccer_row("touch", opponent, "robocup", 1.0, 0.5, 0.2, 1.7, 0.3,
                          experiment="robocup-human")
        add(dict(row, sweep=json.dumps({"opponent": opponent})), 2 * trials)
    return rows, perf, conv, div


def movement_rows(times: dict[str, float], entropy: dict[str, float], sizes=(1, 2, 4, 8)):
    rows, perf, div, conv, runs = [], [], [], [], []
    for n in sizes:
        for condition, seconds in times.items():
            learning = condition in ("local", "global")
            experiment = "movement-learning" if learning else "movement-fixed"
            t = seconds - (n if condition == "no_formation" else 0)
            rows.append({"experiment": experiment, "condition": condition, "sweep": "{}",
                         "learning": learning, "team_size": n, "runs": 5, "window": "",
                         "team_time_s": t, "team_time_ci95": 1.0})
            runs += [{"run_id": f"movement.{experiment}.{condition}.n{n}.w{w}",
                      "task": "movement", "experiment": experiment, "condition": condition,
                      "sweep": "{}", "learning": learning, "team_size": n, "world": w,
                      "trials": 300 if learning else 50, "trial_window": "last 50 trials",
                      "performance": -1000 * (t + 0.2 * (w - 2)),
                      "performance_last_10": -1000 * t, "team_time_s": t + 0.2 * (w - 2)}
                     for w in range(5)]
            perf.append(perf_row(condition, n, -1000 * t, 1000.0, 250, task="movement",
                              experiment=experiment, learning=learning))
            e = entropy.get(condition, 0.0) if n > 1 else 0.0
            div += diversity_rows(condition, n, [e + 0.01 * w for w in range(5)], task="movement",
                              experiment=experiment, learning=learning)
            if learning:
                conv += convergence_rows(condition, n, [None] * 5 if n == 1 else [40] * 5, 300,
                                  task="movement", experiment=experiment)
    return rows, perf, div, conv, runs


def everything() -> dict[str, pa.Table]:
    """Every task's tables at once, learning curves included: the data of every figure."""
    hand_perf, hand_div = hand_coded()
    learn_perf, learn_div, learn_conv = learning()
    lab_perf, lab_conv = lab(10.0, 8.5)
    soccer_tab, soccer_perf, soccer_conv, soccer_div = soccer()
    times = {"column": 80.0, "diamond": 90.0, "line": 100.0, "no_formation": 95.0,
             "local": 70.0, "global": 70.5}
    move_tab, move_perf, move_div, move_conv, move_runs = movement_rows(times, {"local": 1.0,
                                                                     "global": 1.02})
    curve = [r for c in findings.LEARNING_FORAGING for r in curve_rows(c, 8, 300)]
    for row in soccer_tab:
        curve += curve_rows(row["condition"], 4, 100, task="soccer",
                            experiment=row["experiment"], sweep=row["sweep"])
    for n in (1, 2, 8):
        curve += curve_rows("local", n, 300, task="movement", experiment="movement-learning",
                            changes=(1.0, 0.5 if n == 1 else 0.0))
    return bundle(hand_perf + learn_perf + lab_perf + soccer_perf + move_perf,
                  hand_div + learn_div + move_div + soccer_div, learn_conv + lab_conv
                  + soccer_conv + move_conv, soccer_tab, move_tab, curve, move_runs)


def small_study(root) -> None:
    """A hand-coded and a learning foraging experiment through the sinks, reduced, with a plan
    that also lists a soccer experiment never run."""
    batches = []
    for condition, learning, n in (("homogeneous", False, 1), ("homogeneous", False, 2),
                                   ("colour", False, 2), ("local", True, 2)):
        runs = [f.spec(condition, learning, n, world=w, trials=3) for w in (0, 1)]
        batch = f"{'learn' if learning else 'hand'}-{condition}-n{n}"
        sink = ShardSink(str(root), batch, 0, "foraging")
        for k in range(3):
            for run in runs:
                sink.trial(f.trial(run, k, 10.0 + 3 * n + k + run.world, steps=100,
                                   policy_changes=3 - k if learning else None))
        for run in runs:
            if learning:
                policy = np.zeros((n, 8), dtype=int)
                policy[1, :3] = 1
                sink.run_end(f.run_end(run, policy=policy, states=8))
            else:
                sink.run_end(f.run_end(run, roles=[0] * n if condition == "homogeneous"
                                       else [0, 1], states=8))
        f.commit(sink)
        batches.append({"id": batch, "experiment": runs[0].experiment, "worlds": [0, 1],
                        "trials": 3, "segments": [[0, 3]]})
    batches.append({"id": "soccer-x", "experiment": "soccer-x", "worlds": [0], "trials": 2,
                    "segments": [[0, 2]]})
    Store(root).write_manifest({"study": "tiny", "code_version": "test", "created": "now",
                                "plan": {"batches": batches}, "starts": []})
    store = Store(root)
    for experiment in ("hand-coded", "learning"):  # as the driver does (`executor.reduce_stage`)
        store.mark_reduced(f"experiment-{experiment}",
                           reduce.reduce_experiment(str(root), experiment))
    store.mark_reduced("study", reduce.reduce_study(str(root)))
