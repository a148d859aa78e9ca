"""The findings table: the verdict rules, and each family of claims judged on hand-made result
tables whose numbers make the thesis's claims hold, fail, or stay undecided; sweeps; the table
written by the reductions."""

from __future__ import annotations

import json
import math

import pyarrow as pa
import pyarrow.parquet as pq
import record_factory as f

import analysis.movement
import analysis.soccer
from pipeline.results import findings, query, reduce
from pipeline.results.verdicts import (
    NOT_REPRODUCED,
    REPRODUCED,
    UNDETERMINED,
    VERDICTS,
    Estimate,
    Scale,
    combine,
    correlation,
    exceeds,
    monotone,
    order,
    same,
)
from pipeline.store import arrow_schemas
from pipeline.store.sinks import ShardSink


def _table(schema: pa.Schema, rows: list[dict]) -> pa.Table:
    return pa.Table.from_pylist([{name: row.get(name) for name in schema.names} for row in rows],
                                schema=schema)


def _perf(condition, n, mean, half, trials, *, task="foraging", experiment=None,
          learning=False, runs=5, sweep="{}", window=None):
    experiment = experiment or ("learning" if learning else "hand-coded")
    return {"task": task, "experiment": experiment, "condition": condition, "sweep": sweep,
            "learning": learning, "team_size": n, "runs": runs, "trials": trials,
            "window": window or f"all {trials // runs} trials", "mean": mean, "ci95": half,
            "low": None if half is None else mean - half,
            "high": None if half is None else mean + half}


def _diversity(condition, n, entropies, *, simple=None, task="foraging", experiment=None,
               learning=False, sweep="{}"):
    experiment = experiment or ("learning" if learning else "hand-coded")
    return [{"run_id": f"{task}.{experiment}.{condition}.{sweep}.n{n}.w{w}", "task": task,
             "experiment": experiment, "condition": condition, "sweep": sweep,
             "learning": learning, "team_size": n, "world": w,
             "simple_entropy": e if simple is None else simple, "hierarchic_entropy": e,
             "snd": 0.0, "meyer_index": 0.0, "castes": 1, "castes_json": "[]",
             "difference_json": "[]"} for w, e in enumerate(entropies)]


def _converge(condition, n, values, trials, *, task="foraging", experiment="learning",
              sweep="{}"):
    return [{"run_id": f"{task}.{experiment}.{condition}.n{n}.w{w}", "task": task,
             "experiment": experiment, "condition": condition, "sweep": sweep, "learning": True,
             "team_size": n, "world": w, "trials": trials, "trials_to_convergence": v,
             "policy_changes_total": 1} for w, v in enumerate(values)]


def _tables(performance=(), diversity=(), convergence=(), soccer=(), movement=()):
    out = {"performance": _table(arrow_schemas.PERFORMANCE, list(performance)),
           "diversity": _table(arrow_schemas.DIVERSITY, list(diversity)),
           "convergence": _table(arrow_schemas.CONVERGENCE, list(convergence))}
    if soccer:
        out["soccer"] = _table(reduce.task_schema(analysis.soccer), list(soccer))
    if movement:
        out["movement"] = _table(reduce.task_schema(analysis.movement), list(movement))
    return out


def _verdicts(tables) -> dict[str, dict]:
    return {row["id"]: row for row in findings.evaluate(tables).to_pylist()}


HAND_MEANS = {"homogeneous": 30.0, "territorial": 20.0, "colour": 10.0}


def _hand_coded(half=1.0, trials=500, sweep="{}", swap_at=None):
    """Hand-coded foraging, 2..8 robots: homogeneous > territorial > colour, each rising with
    team size; `swap_at`: the size where territorial and colour trade places."""
    perf, div = [], []
    for n in range(2, 9):
        for condition, base in HAND_MEANS.items():
            if n == swap_at and condition != "homogeneous":
                base = 30.0 - base
            perf.append(_perf(condition, n, base + n, half, trials, sweep=sweep))
            h = findings._thesis_hand_coded_entropy(condition, n)
            div += _diversity(condition, n, [h] * 5, sweep=sweep)
    return perf, div


# --- the verdict rules --------------------------------------------------------------------------

SCALE = Scale(10, 100)


def _e(label, mean, half, n=10, run_trials=100):
    return Estimate(label, mean, half, n, run_trials)


def test_ordering_sameness_and_sign():
    assert order(_e("a", 5, 1), _e("b", 2, 1), SCALE).verdict == REPRODUCED
    assert order(_e("a", 2, 1), _e("b", 5, 1), SCALE).verdict == NOT_REPRODUCED
    overlap_few = order(_e("a", 3, 1, n=4), _e("b", 2.5, 1, n=4), SCALE)
    assert overlap_few.verdict == UNDETERMINED and "n 4, the thesis on n 10" in overlap_few.reason
    assert order(_e("a", 3, 1), _e("b", 2.5, 1), SCALE).verdict == NOT_REPRODUCED
    assert order(_e("a", 5, None), _e("b", 2, 1), SCALE).verdict == UNDETERMINED
    short = order(_e("a", 50, 1, run_trials=8), _e("b", 2, 1), SCALE)
    assert short.verdict == UNDETERMINED and "runs of 8 trials" in short.reason
    assert same(_e("a", 3, 1), _e("b", 2.5, 1), SCALE).verdict == REPRODUCED
    assert same(_e("a", 3, 1, n=3), _e("b", 2.5, 1), SCALE).verdict == UNDETERMINED
    assert same(_e("a", 5, 1), _e("b", 2, 1), SCALE).verdict == NOT_REPRODUCED
    assert exceeds(_e("a", 0.5, 0.4), 0.0, SCALE).verdict == REPRODUCED
    assert exceeds(_e("a", 0.5, 0.6), 0.0, SCALE).verdict == NOT_REPRODUCED
    assert exceeds(_e("a", -0.5, 0.4), 0.0, SCALE).measured == "a -0.5 ± 0.4 (n 10)"


def test_trends_correlations_and_combining():
    rising = [(n, _e(str(n), 10.0 * n, 1)) for n in (1, 2, 4)]
    assert monotone(rising, True, SCALE).verdict == REPRODUCED
    assert monotone(rising, False, SCALE).verdict == NOT_REPRODUCED
    dip = [(1, _e("1", 10, 3, n=4)), (2, _e("2", 9, 3, n=4)), (3, _e("3", 30, 3, n=4))]
    assert monotone(dip, True, SCALE).verdict == UNDETERMINED
    ranks = [1.0, 2.0, 3.0, 4.0, 5.0]
    assert correlation(ranks, ranks[::-1], False, 5).verdict == REPRODUCED
    assert correlation(ranks, ranks, False, 5).verdict == NOT_REPRODUCED
    three = correlation([1.0, 2.0, 3.0], [3.0, 2.0, 1.0], False, 3)
    assert three.verdict == UNDETERMINED and "fewer than 4" in three.reason
    assert correlation([1.0, 1.0, 1.0, 1.0], ranks[:4], False, 4).verdict == UNDETERMINED
    good = order(_e("a", 5, 1), _e("b", 2, 1), SCALE)
    bad = order(_e("a", 2, 1), _e("b", 5, 1), SCALE)
    assert combine([("x", good), ("y", good)]).verdict == REPRODUCED
    assert combine([("x", good), ("y", bad)]).reason.startswith("y: ")
    assert combine([]).verdict == UNDETERMINED


# --- the claims ---------------------------------------------------------------------------------

def test_every_claim_has_a_row_and_nothing_means_undetermined():
    empty = findings.evaluate({})
    ids = empty["id"].to_pylist()
    assert ids[:6] == ["F1", "F2", "F3", "F4", "F5", "F6"]
    assert len(ids) == len(set(ids)) >= 15
    assert {i[0] for i in ids} == {"F", "L", "S", "M", "T"}
    assert set(empty["verdict"].to_pylist()) == {UNDETERMINED}
    assert empty.schema == arrow_schemas.FINDINGS
    assert set(findings.evaluate(_tables()).to_pylist()[0]) == set(arrow_schemas.FINDINGS.names)


def test_hand_coded_foraging_claims():
    perf, div = _hand_coded()
    got = _verdicts(_tables(perf, div))
    assert got["F1"]["verdict"] == REPRODUCED
    assert got["F2"]["verdict"] == REPRODUCED
    assert got["F3"]["verdict"] == REPRODUCED
    # 2 robots: territorial and colour tie in diversity (both 1.0); every other size orders
    # diversity exactly against performance
    assert got["F3"]["measured"].startswith("r = -0.96") and "N = 21" in got["F3"]["measured"]
    assert got["F4"]["verdict"] == UNDETERMINED and got["F4"]["measured"] == "no rows"

    swapped = _verdicts(_tables(*_hand_coded(swap_at=5)))
    assert swapped["F1"]["verdict"] == NOT_REPRODUCED
    assert swapped["F1"]["reason"].startswith("5 robots: colour above territorial")

    perf, div = _hand_coded(half=15.0, trials=20)
    wide = _verdicts(_tables(perf, div))
    assert wide["F1"]["verdict"] == UNDETERMINED
    assert "the thesis on n 500" in wide["F1"]["reason"]

    perf, div = _hand_coded()
    div = [dict(r, simple_entropy=0.6) if (r["condition"], r["team_size"]) == ("territorial", 8)
           else r for r in div]
    wrong = _verdicts(_tables(perf, div))["F2"]
    assert wrong["verdict"] == NOT_REPRODUCED
    assert "territorial 8 robots: H 0.6 (band 0.534 to 0.554)" in wrong["measured"]


def test_f3_is_the_reductions_correlation():
    """On equal-sized groups F3's r is the `correlation` table's (thesis 6.3.3)."""
    perf, div = _hand_coded(half=1.5)
    perf = [dict(r, mean=r["mean"] + (12 if r["team_size"] % 2 and r["condition"] == "colour"
                                       else 0)) for r in perf]
    tables = _tables(perf, div)
    ranking = reduce.ranking_table(tables["performance"], tables["diversity"])
    (row,) = reduce.correlation_table(ranking).to_pylist()
    measured = _verdicts(tables)["F3"]["measured"]
    assert measured.startswith(f"r = {row['r']:.2f}, p = {row['p']:.2g}, N = {row['pairs']}")


LEARN_MEANS = {"local": 30.0, "shaped": 30.5, "global": 15.0}


def _learning(trials=300, runs=5):
    perf = [_perf("homogeneous", n, 30.0 + n, 1.0, 500) for n in range(1, 9)]
    div, conv = [], []
    for n in range(1, 9):
        for condition, base in LEARN_MEANS.items():
            perf.append(_perf(condition, n, base + n, 1.0, trials * runs, learning=True,
                              runs=runs))
            entropy = {"global": 1.5, "local": 0.8, "shaped": 0.2}[condition]
            div += _diversity(condition, n, [entropy + 0.01 * w for w in range(runs)],
                              learning=True)
            conv += _converge(condition, n, {"shaped": [220] * 4 + [225],
                                             "global": [290] * 4 + [295],
                                             "local": [None] * runs}[condition], trials)
    return perf, div, conv


def test_learning_foraging_claims():
    perf, div, conv = _learning()
    got = _verdicts(_tables(perf, div, conv))
    for claim in ("F4", "F5", "F6"):
        assert got[claim]["verdict"] == REPRODUCED, got[claim]
    assert "8 robots, trials to convergence" in got["F5"]["measured"]
    assert got["F7"]["verdict"] == REPRODUCED  # higher entropy, lower performance

    perf, div, conv = _learning(trials=8)
    short = _verdicts(_tables(perf, div, conv))
    for claim in ("F4", "F5", "F6", "F7"):
        assert short[claim]["verdict"] == UNDETERMINED
        assert "learning runs of 8 trials" in short[claim]["reason"]


def _lab(mean_hand, mean_learn):
    rows = []
    for n, robots in ((1, 0.0), (2, 5.0)):
        rows.append(_perf("homogeneous", n, mean_hand + robots, 1.5, 25, experiment="lab"))
        rows.append(_perf("local", n, mean_learn + robots, 1.5, 25, experiment="lab",
                          learning=True, window="evaluation: last 5 trials"))
    conv = [r for n in (1, 2) for r in _converge("local", n, [0] * 5, 305, experiment="lab")]
    return rows, conv


def test_lab_claims_against_tables_6_3_and_6_4():
    perf, conv = _lab(10.0, 8.5)
    got = _verdicts(_tables(perf, convergence=conv))
    for claim in ("L1", "L2", "L3", "L4"):
        assert got[claim]["verdict"] == REPRODUCED, got[claim]
    assert "robots 9.8 ± 2.2 (n 5)" in got["L1"]["measured"]
    perf, conv = _lab(20.0, 2.0)
    got = _verdicts(_tables(perf, convergence=conv))
    assert got["L1"]["verdict"] == got["L2"]["verdict"] == NOT_REPRODUCED
    assert got["L4"]["verdict"] == NOT_REPRODUCED


def _soccer_row(condition, opponent, domain, gamma, perf, half, entropy, ent_half, *,
                experiment, learning=True, runs=10):
    return {"experiment": experiment, "condition": condition,
            "sweep": json.dumps({"touch_gamma": gamma}) if "gamma" in experiment else "{}",
            "learning": learning, "opponent": opponent, "domain": domain, "touch_gamma": gamma,
            "runs": runs, "window": "", "performance": perf, "performance_ci95": half,
            "entropy": entropy, "entropy_ci95": ent_half}


def _soccer(trials=100, gammas=(0.1, 0.4, 0.7, 1.0)):
    rows, perf, conv = [], [], []

    def add(row, run_trials):
        rows.append(row)
        perf.append(_perf(row["condition"], 4, row["performance"], row["performance_ci95"],
                          run_trials * row["runs"], task="soccer", experiment=row["experiment"],
                          learning=row["learning"], runs=row["runs"], sweep=row["sweep"]))

    add(_soccer_row("global", "control", "simplified", 1.0, 2.0, 0.5, 1.5, 0.2,
                    experiment="simplified"), trials)
    add(_soccer_row("local", "control", "simplified", 1.0, -2.0, 0.5, 0.0, 0.1,
                    experiment="simplified"), trials)
    conv += _converge("local", 4, [30] * 10, trials, task="soccer", experiment="simplified")
    conv += _converge("global", 4, [None] * 10, trials, task="soccer", experiment="simplified")
    for gamma in gammas:
        add(_soccer_row("touch", "control", "robocup", gamma, gamma, 0.05, 1.5, 0.2,
                        experiment="robocup-gamma"), trials)
    for opponent in findings.HUMAN_TEAMS:
        row = _soccer_row("touch", opponent, "robocup", 1.0, 0.5, 0.2, 1.7, 0.3,
                          experiment="robocup-human")
        add(dict(row, sweep=json.dumps({"opponent": opponent})), 2 * trials)
    return rows, perf, conv


def test_soccer_claims():
    rows, perf, conv = _soccer()
    got = _verdicts(_tables(perf, convergence=conv, soccer=rows))
    for claim in ("S1", "S2", "S3", "S4", "S5", "S6", "S7"):
        assert got[claim]["verdict"] == REPRODUCED, got[claim]
    assert "r = 1.00" in got["S4"]["measured"]
    assert got["T2"]["verdict"] == UNDETERMINED and "fewer than 4" in got["T2"]["reason"]

    rows, perf, conv = _soccer()
    rows = [dict(r, performance=-0.5) if r["opponent"] == "kechze" else r for r in rows]
    lost = _verdicts(_tables(perf, convergence=conv, soccer=rows))["S7"]
    assert lost["verdict"] == NOT_REPRODUCED and lost["reason"].startswith("kechze")

    rows, perf, conv = _soccer(gammas=(0.1, 1.0))
    two = _verdicts(_tables(perf, convergence=conv, soccer=rows))["S4"]
    assert two["verdict"] == REPRODUCED and "trend" not in two["measured"]


def _movement_rows(times: dict[str, float], entropy: dict[str, float], sizes=(1, 2, 4, 8)):
    rows, perf, div, conv = [], [], [], []
    for n in sizes:
        for condition, seconds in times.items():
            learning = condition in ("local", "global")
            experiment = "movement-learning" if learning else "movement-fixed"
            t = seconds - (n if condition == "no_formation" else 0)
            rows.append({"experiment": experiment, "condition": condition, "sweep": "{}",
                         "learning": learning, "team_size": n, "runs": 5, "window": "",
                         "team_time_s": t, "team_time_ci95": 1.0})
            perf.append(_perf(condition, n, -1000 * t, 1000.0, 250, task="movement",
                              experiment=experiment, learning=learning))
            e = entropy.get(condition, 0.0) if n > 1 else 0.0
            div += _diversity(condition, n, [e + 0.01 * w for w in range(5)], task="movement",
                              experiment=experiment, learning=learning)
            if learning:
                conv += _converge(condition, n, [None] * 5 if n == 1 else [40] * 5, 300,
                                  task="movement", experiment=experiment)
    return rows, perf, div, conv


def test_movement_claims():
    times = {"column": 80.0, "diamond": 90.0, "line": 100.0, "no_formation": 95.0,
             "local": 70.0, "global": 70.5}
    rows, perf, div, conv = _movement_rows(times, {"local": 1.0, "global": 1.02})
    got = _verdicts(_tables(perf, div, conv, movement=rows))
    for claim in ("M1", "M2", "M3", "M4", "M5", "M6", "M7", "T4"):
        assert got[claim]["verdict"] == REPRODUCED, got[claim]

    slow = dict(times, local=85.0)
    rows, perf, div, conv = _movement_rows(slow, {"local": 1.0, "global": 1.02})
    got = _verdicts(_tables(perf, div, conv, movement=rows))
    assert got["M2"]["verdict"] == got["M3"]["verdict"] == NOT_REPRODUCED


def test_sweep_variants_are_judged_apart():
    good_perf, good_div = _hand_coded(sweep='{"speed": 0.1}')
    bad_perf, bad_div = _hand_coded(sweep='{"speed": 0.2}', swap_at=3)
    tables = _tables(good_perf + bad_perf, good_div + bad_div)
    assert findings.sweep_values(tables, "foraging") == ['{"speed": 0.1}', '{"speed": 0.2}']
    per = findings.evaluate_per_sweep(tables, "foraging").to_pylist()
    f1 = {r["sweep"]: r["verdict"] for r in per if r["id"] == "F1"}
    assert f1 == {'{"speed": 0.1}': REPRODUCED, '{"speed": 0.2}': NOT_REPRODUCED}
    assert findings.evaluate(findings.select_sweep(tables, {"speed": 0.2})).to_pylist()[0][
        "verdict"] == NOT_REPRODUCED
    # unfiltered, one variant is judged (most trials, then name), never a mix of both
    assert _verdicts(tables)["F1"]["verdict"] == REPRODUCED
    assert set(r["verdict"] for r in per) <= set(VERDICTS)


def test_the_reductions_write_findings_as_a_final_table(tmp_path):
    for condition in ("homogeneous", "colour"):
        runs = [f.spec(condition, False, 2, world=w, trials=2) for w in (0, 1)]
        sink = ShardSink(str(tmp_path), f"hand-{condition}", 0, "foraging")
        for k in range(2):
            for run in runs:
                sink.trial(f.trial(run, k, 10.0 + k + run.world, steps=100))
        for run in runs:
            roles = [0, 0] if condition == "homogeneous" else [0, 1]
            sink.run_end(f.run_end(run, roles=roles, states=8))
        f.commit(sink)
    reduce.reduce_study(str(tmp_path))
    written = pq.read_table(tmp_path / "tables" / "findings.parquet")
    assert written.schema == arrow_schemas.FINDINGS
    assert (tmp_path / "tables" / "findings.csv").read_text().startswith('"id","task"')
    assert (tmp_path / "tables" / "findings.md").read_text().startswith(
        f"## {reduce.TITLES['findings']}")
    by_id = {r["id"]: r for r in written.to_pylist()}
    assert by_id["F2"]["verdict"] == REPRODUCED  # homogeneous 0, colour 1.0 at 2 robots
    answer = query.run_query(str(tmp_path), "SELECT id, verdict FROM findings WHERE id = 'F2'",
                             "csv")
    assert "F2,reproduced" in answer
    assert math.isclose(len(by_id), len(findings.CLAIMS))
