"""Compare two runs of benchmarks/agreement.toml (before and after a change that alters
rounding): every row's mean, the difference and the combined 95 % half-width
sqrt(ci_a^2 + ci_b^2). Usage: python benchmarks/compare_agreement.py OLD_FOLDER NEW_FOLDER"""

import sys
from pathlib import Path

import pyarrow.parquet as pq

TABLES = {  # table: (key columns, value column, its CI column)
    "performance": (("task", "experiment", "condition", "team_size", "window"), "mean", "ci95"),
    "movement": (("experiment", "condition", "team_size", "window"), "team_time_s",
                 "team_time_ci95"),
    "soccer": (("experiment", "condition", "window"), "performance", "performance_ci95"),
}


def main(old: str, new: str) -> int:
    rows = agree = 0
    for table, (keys, value, ci) in TABLES.items():
        if not all(Path(f"{folder}/tables/{table}.parquet").exists() for folder in (old, new)):
            continue  # a study without this task
        a = {tuple(r[k] for k in keys): r for r in pq.read_table(
            f"{old}/tables/{table}.parquet").to_pylist()}
        b = {tuple(r[k] for k in keys): r for r in pq.read_table(
            f"{new}/tables/{table}.parquet").to_pylist()}
        for key in sorted(a, key=str):
            if key not in b:
                continue
            x, y = a[key], b[key]
            diff = y[value] - x[value]
            half = (x[ci] ** 2 + y[ci] ** 2) ** 0.5
            ok = abs(diff) <= half
            rows += 1
            agree += ok
            print(f"{table:12s} {' '.join(str(k) for k in key):55s} {x[value]:10.2f} "
                  f"{y[value]:10.2f} {diff:+9.2f} +-{half:7.2f} {'agree' if ok else 'DIFFER'}")
    print(f"{agree}/{rows} rows agree within the combined 95 % half-width")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
