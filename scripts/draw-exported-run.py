#!/usr/bin/env python3
"""Draws an exported run with tools other than ours: the rosbag2 file read by rosbags, the
Parquet table by pandas, the figure by matplotlib (the guide's docs/images/export-matplotlib.png).

    swarm launch examples/circle.toml --out runs/circle --export mcap,parquet
    python3 scripts/draw-exported-run.py runs/circle/run.mcap runs/circle/rounds.parquet --d-min 2.5 -o export.png

Left: every drone's true path (`/swarm/agent_K/pose`) and the target formation
(`/swarm/targets`, drawn at the leader). Right: the smallest distance between any two drones over
each round's motion (`min_any_m`) and the estimates that broke the perception contract.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd
from rosbags.highlevel import AnyReader


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", type=Path)
    ap.add_argument("parquet", type=Path)
    ap.add_argument("-o", "--out", type=Path, default=Path("export.png"))
    ap.add_argument("--d-min", type=float, default=None, help="draw d_min (metres) on the right")
    args = ap.parse_args()

    paths, targets = {}, []
    with AnyReader([args.bag]) as r:
        for conn, _, raw in r.messages():
            if conn.topic.endswith("/pose"):
                m = r.deserialize(raw, conn.msgtype)
                k = int(conn.topic.split("/")[2].removeprefix("agent_"))
                paths.setdefault(k, []).append((m.pose.position.x, m.pose.position.y))
            elif conn.topic == "/swarm/targets":
                m = r.deserialize(raw, conn.msgtype)
                targets = [(p.position.x, p.position.y) for p in m.poses]
    df = pd.read_parquet(args.parquet)

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1.1, 1]})
    cmap = plt.get_cmap("viridis", max(len(paths), 2))
    for k in sorted(paths):
        xs, ys = zip(*paths[k])
        a.plot(xs, ys, "-", color=cmap(k), lw=1.2, alpha=0.8)
        a.plot(xs[0], ys[0], "o", color=cmap(k), mfc="white", ms=6)
        a.plot(xs[-1], ys[-1], "o", color=cmap(k), ms=7, label=f"agent {k}")
    if targets:
        tx, ty = zip(*targets)
        a.plot(tx, ty, "x", color="crimson", ms=9, mew=2, label="targets")
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("x (m), world frame")
    a.set_ylabel("y (m)")
    a.set_title(f"true paths from {args.bag.name} (rosbags), open: start, filled: end")
    a.legend(fontsize=7, ncol=2, loc="best")
    a.grid(alpha=0.3)

    per_round = df.groupby("round").agg(min_any_m=("min_any_m", "first"),
                                        broken=("contract_ok", lambda s: int((s == False).sum())))  # noqa: E712
    b.plot(per_round.index, per_round["min_any_m"], "-", color="tab:blue", label="min distance, any two drones")
    if args.d_min is not None:
        b.axhline(args.d_min, color="crimson", ls="--", label=f"d_min = {args.d_min} m")
    b.set_xlabel("round")
    b.set_ylabel("metres")
    b2 = b.twinx()
    b2.bar(per_round.index, per_round["broken"], color="tab:orange", alpha=0.5, label="contract violations")
    b2.set_ylabel("estimates with Q(ŷ) ≠ Q(y)")
    b2.set_ylim(0, max(2, per_round["broken"].max() + 1))
    b.set_title(f"{args.parquet.name} (pandas): {len(df)} rows, {df['round'].nunique()} rounds")
    h1, l1 = b.get_legend_handles_labels()
    h2, l2 = b2.get_legend_handles_labels()
    b.legend(h1 + h2, l1 + l2, fontsize=8, loc="center right")
    b.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
