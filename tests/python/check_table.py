"""Reads the flat tables written by `swarm export --format parquet|csv` with pyarrow and pandas
and checks them against the run's rounds.jsonl: the documented columns with their types, one
row per round per mover, the values of the record and the absolute true positions.

    python3 check_table.py RUN_DIR ROUNDS.parquet ROUNDS.csv

Prints one JSON object and exits 0, or names the first mismatch on stderr and exits 1.
"""

import json
import math
import sys
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from swarm_truth import positions, rounds

# The columns the guide documents (docs/guide/src/export.md), with their Arrow types.
U64, U32, I32, F64, B, S = pa.uint64(), pa.uint32(), pa.int32(), pa.float64(), pa.bool_(), pa.string()
COLUMNS = [
    ("round", U64, False), ("sim_time_s", F64, False), ("start_s", F64, False),
    ("wall_time_s", F64, True), ("pair_i", U32, False), ("pair_j", U32, False),
    ("agent", U32, False), ("skipped", B, False), ("perceived_x", F64, True),
    ("perceived_y", F64, True), ("perceived_k", I32, True), ("perceived_s", I32, True),
    ("true_x", F64, False), ("true_y", F64, False), ("true_k", I32, True), ("true_s", I32, True),
    ("contract_ok", B, True), ("new_k", I32, False), ("new_s", I32, False),
    ("displacement_x", F64, False), ("displacement_y", F64, False),
    ("true_after_x", F64, False), ("true_after_y", F64, False),
    ("position_x", F64, False), ("position_y", F64, False), ("miss", S, True),
    ("min_consecutive_m", F64, False), ("max_consecutive_m", F64, False),
    ("min_any_m", F64, False), ("contract_violations", U32, False), ("safe", B, False),
    ("converged", B, False),
]


def fail(msg: str) -> None:
    print(f"check_table: {msg}", file=sys.stderr)
    sys.exit(1)


def same(a, b) -> bool:
    if a is None or (isinstance(a, float) and math.isnan(a)):
        return b is None or (isinstance(b, float) and math.isnan(b))
    if isinstance(a, float) or isinstance(b, float):
        return b is not None and abs(float(a) - float(b)) <= 1e-9
    return a == b


def expected_rows(run: Path) -> list[dict]:
    truth = positions(run)
    out = []
    for i, r in enumerate(rounds(run)):
        for m in r["movers"]:
            pair = next((p for p in r.get("pairs", []) if m["agent"] in p), r["pair"])
            est, pc, tc = m["perceived"], m["perceived_cell"], m["true_cell"]
            out.append({
                "round": r.get("round", i + 1), "sim_time_s": r["sim_time_s"], "pair_i": pair[0],
                "pair_j": pair[1], "agent": m["agent"], "skipped": r["skipped"],
                "perceived_x": est[0] if est else None, "perceived_y": est[1] if est else None,
                "perceived_k": pc["k"] if pc else None, "perceived_s": pc["s"] if pc else None,
                "true_x": m["true_before"][0], "true_y": m["true_before"][1],
                "true_k": tc["k"] if tc else None, "true_s": tc["s"] if tc else None,
                "contract_ok": m["contract_ok"], "new_k": m["new_cell"]["k"],
                "new_s": m["new_cell"]["s"], "true_after_x": m["true_after"][0],
                "true_after_y": m["true_after"][1], "position_x": truth[i + 1][m["agent"]][0],
                "position_y": truth[i + 1][m["agent"]][1], "miss": m["miss"],
                "min_any_m": r["clearance"]["min_any"], "safe": r["safe"],
                "converged": r["converged"], "wall_time_s": r["wall_time_s"],
            })
    return out


def main() -> None:
    run, parquet, csv = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    table = pq.read_table(parquet)
    got = [(f.name, f.type, f.nullable) for f in table.schema]
    for (name, ty, nullable), g in zip(COLUMNS, got, strict=False):
        if g[0] != name or g[1] != ty or g[2] != nullable:
            fail(f"parquet column {g}, documented ({name}, {ty}, nullable={nullable})")
    if len(got) != len(COLUMNS):
        fail(f"parquet has {len(got)} columns, {len(COLUMNS)} documented")
    want = expected_rows(run)
    rows = table.to_pylist()
    if len(rows) != len(want):
        fail(f"parquet has {len(rows)} rows, rounds.jsonl {len(want)} movers")
    for i, (row, w) in enumerate(zip(rows, want)):
        for k, v in w.items():
            if not same(v, row[k]):
                fail(f"parquet row {i} ({k}): {row[k]!r}, rounds.jsonl {v!r}")
    # pandas reads both without reshaping; the CSV holds the same values.
    df = pd.read_parquet(parquet)
    dc = pd.read_csv(csv)
    if list(df.columns) != [c[0] for c in COLUMNS] or list(dc.columns) != list(df.columns):
        fail(f"pandas columns: parquet {list(df.columns)}, csv {list(dc.columns)}")
    if len(dc) != len(df):
        fail(f"csv has {len(dc)} rows, parquet {len(df)}")
    for name, ty, _ in COLUMNS:
        a, b = df[name].tolist(), dc[name].tolist()
        if ty == F64:
            ok = all(same(x, y) for x, y in zip(a, b))
        else:
            ok = all((pd.isna(x) and pd.isna(y)) or x == y for x, y in zip(a, b))
        if not ok:
            fail(f"csv column {name} differs from parquet's")
    per_round = df.groupby("round")["agent"].count()
    print(json.dumps({"rows": len(df), "columns": len(df.columns), "rounds": int(df["round"].nunique()),
                      "max_movers_per_round": int(per_round.max()),
                      "contract_ok": int(df["contract_ok"].sum()),
                      "dtypes": {c: str(t) for c, t in df.dtypes.items()}}))


if __name__ == "__main__":
    main()
