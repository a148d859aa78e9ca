"""The findings table: the verdict rules, and each family of claims judged on hand-made result
tables whose numbers make the thesis's claims hold, fail, or stay undecided; sweeps; the table
written by the reductions."""

from __future__ import annotations

import math

import pyarrow.parquet as pq
import record_factory as f
import result_tables as rt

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


def _verdicts(tables) -> dict[str, dict]:
    return {row["id"]: row for row in findings.evaluate(tables).to_pylist()}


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
    assert set(findings.evaluate(rt.bundle()).to_pylist()[0]) == set(arrow_schemas.FINDINGS.names)


def test_hand_coded_foraging_claims():
    perf, div = rt.hand_coded()
    got = _verdicts(rt.bundle(perf, div))
    assert got["F1"]["verdict"] == REPRODUCED
    assert got["F2"]["verdict"] == REPRODUCED
    assert got["F3"]["verdict"] == REPRODUCED
    # 2 robots: territorial and colour tie in diversity (both 1.0); every other size orders
    # diversity exactly against performance
    assert got["F3"]["measured"].startswith("r = -0.96") and "N = 21" in got["F3"]["measured"]
    assert got["F4"]["verdict"] == UNDETERMINED and got["F4"]["measured"] == "no rows"

    swapped = _verdicts(rt.bundle(*rt.hand_coded(swap_at=5)))
    assert swapped["F1"]["verdict"] == NOT_REPRODUCED
    assert swapped["F1"]["reason"].startswith("5 robots: colour above territorial")

    perf, div = rt.hand_coded(half=15.0, trials=20, runs=2)
    wide = _verdicts(rt.bundle(perf, div))
    assert wide["F1"]["verdict"] == UNDETERMINED
    assert "the thesis on n 5" in wide["F1"]["reason"]

    perf, div = rt.hand_coded()
    div = [dict(r, simple_entropy=0.6) if (r["condition"], r["team_size"]) == ("territorial", 8)
           else r for r in div]
    wrong = _verdicts(rt.bundle(perf, div))["F2"]
    assert wrong["verdict"] == NOT_REPRODUCED
    assert "territorial 8 robots: H 0.6 (band 0.534 to 0.554)" in wrong["measured"]


def test_f3_is_the_reductions_correlation():
    """On equal-sized groups F3's r is the `correlation` table's (thesis 6.3.3)."""
    perf, div = rt.hand_coded(half=1.5)
    perf = [dict(r, mean=r["mean"] + (12 if r["team_size"] % 2 and r["condition"] == "colour"
                                       else 0)) for r in perf]
    tables = rt.bundle(perf, div)
    ranking = reduce.ranking_table(tables["performance"], tables["diversity"])
    (row,) = reduce.correlation_table(ranking).to_pylist()
    measured = _verdicts(tables)["F3"]["measured"]
    assert measured.startswith(f"r = {row['r']:.2f}, p = {row['p']:.2g}, N = {row['pairs']}")


def test_learning_foraging_claims():
    perf, div, conv = rt.learning()
    got = _verdicts(rt.bundle(perf, div, conv))
    for claim in ("F4", "F5", "F6"):
        assert got[claim]["verdict"] == REPRODUCED, got[claim]
    assert "8 robots, trials to convergence" in got["F5"]["measured"]
    assert got["F7"]["verdict"] == REPRODUCED  # higher entropy, lower performance

    perf, div, conv = rt.learning(trials=8)
    short = _verdicts(rt.bundle(perf, div, conv))
    for claim in ("F4", "F5", "F6", "F7"):
        assert short[claim]["verdict"] == UNDETERMINED
        assert "learning runs of 8 trials" in short[claim]["reason"]


def test_lab_claims_against_tables_6_3_and_6_4():
    perf, conv = rt.lab(10.0, 8.5)
    got = _verdicts(rt.bundle(perf, convergence=conv))
    for claim in ("L1", "L2", "L3", "L4"):
        assert got[claim]["verdict"] == REPRODUCED, got[claim]
    assert "robots 9.8 ± 2.2 (n 5)" in got["L1"]["measured"]
    perf, conv = rt.lab(20.0, 2.0)
    got = _verdicts(rt.bundle(perf, convergence=conv))
    assert got["L1"]["verdict"] == got["L2"]["verdict"] == NOT_REPRODUCED
    assert got["L4"]["verdict"] == NOT_REPRODUCED


def test_soccer_claims():
    rows, perf, conv, div = rt.soccer()
    got = _verdicts(rt.bundle(perf, div, conv, soccer=rows))
    for claim in ("S1", "S2", "S3", "S4", "S5", "S6", "S7"):
        assert got[claim]["verdict"] == REPRODUCED, got[claim]
    assert "r = 1.00" in got["S4"]["measured"]
    assert got["T2"]["verdict"] == UNDETERMINED and "fewer than 4" in got["T2"]["reason"]

    rows, perf, conv, div = rt.soccer()
    rows = [dict(r, performance=-0.5) if r["opponent"] == "kechze" else r for r in rows]
    lost = _verdicts(rt.bundle(perf, div, conv, soccer=rows))["S7"]
    assert lost["verdict"] == NOT_REPRODUCED and lost["reason"].startswith("kechze")

    rows, perf, conv, div = rt.soccer(gammas=(0.1, 1.0))
    two = _verdicts(rt.bundle(perf, div, conv, soccer=rows))["S4"]
    assert two["verdict"] == REPRODUCED and "trend" not in two["measured"]


def test_movement_claims():
    times = {"column": 80.0, "diamond": 90.0, "line": 100.0, "no_formation": 95.0,
             "local": 70.0, "global": 70.5}
    rows, perf, div, conv, runs = rt.movement_rows(times, {"local": 1.0, "global": 1.02})
    got = _verdicts(rt.bundle(perf, div, conv, movement=rows, runs=runs))
    for claim in ("M1", "M2", "M3", "M4", "M5", "M6", "M7", "T4"):
        assert got[claim]["verdict"] == REPRODUCED, got[claim]

    slow = dict(times, local=85.0)
    rows, perf, div, conv, runs = rt.movement_rows(slow, {"local": 1.0, "global": 1.02})
    got = _verdicts(rt.bundle(perf, div, conv, movement=rows, runs=runs))
    assert got["M2"]["verdict"] == got["M3"]["verdict"] == NOT_REPRODUCED


def test_sweep_variants_are_judged_apart():
    good_perf, good_div = rt.hand_coded(sweep='{"speed": 0.1}')
    bad_perf, bad_div = rt.hand_coded(sweep='{"speed": 0.2}', swap_at=3)
    tables = rt.bundle(good_perf + bad_perf, good_div + bad_div)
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
