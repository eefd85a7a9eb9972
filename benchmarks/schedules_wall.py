#!/usr/bin/env python3
"""Wall-clock gossip rate of `swarm launch` under the `sequential`, `parallel` and `async`
schedules, with `exact` and with `vision` perception, as ratios against `sequential` in the
same run.

Usage: python3 benchmarks/schedules_wall.py [--bin DIR] [--reps 3]
           [--exact-n 16] [--exact-rounds 500] [--vision-n 8] [--vision-rounds 12]
           [--speed 5] [--tick-hz 8] [--out DIR]

Each cell launches the same swarm (a line of N followers 5 m apart, seed 7, the scenario's
random initial cells) for a fixed budget `--rounds K`: K lock-step rounds under `sequential` and
`parallel`, K gossip updates under `async` (where `--rounds` counts updates). Measured from
`summary.json` (`wall_seconds`: from the start of the first round to the end of the last) and
`rounds.jsonl` (pair updates: 1 per sequential round, `len(pairs)` per parallel round, 1 per
async line):

- pair updates per wall-clock second (the comparable figure for the three schedules),
- rounds per wall-clock second where rounds exist (`sequential`, `parallel`),
- the ratio of each to `sequential`'s, from the medians of `--reps` repetitions.

How the runtime spends the wall clock differs between the schedules, and the figures say only
that: a lock-step round (`sequential`, `parallel`) takes as long as its captures, perception,
exchange and monitors, and its motion is accounted in simulated time without waiting (the world
moves the drones at once), while under `async` the world flies in real time at
`swarm.speed_mps`: a gossip's motion takes its path length over the speed in wall-clock time
and holds its two agents until it ends. An `async` budget of K updates is taken before the
swarm converges (a converged swarm's gossips move nothing and take no time), so its rate is
that of a swarm in motion. Python 3 stdlib only.
"""

import argparse
import json
import os
import statistics
import subprocess
import tempfile

from line_scenario import line_scenario


def one(swarm, root, model, n, schedule, rounds, rep, speed, tick_hz):
    d = os.path.join(root, f"{model}-{schedule}-{rep}")
    os.makedirs(d, exist_ok=True)
    sc = os.path.join(d, "scenario.toml")
    env = '\n[environment]\nkind = "neighborhood"\n' if model == "vision" else ""
    with open(sc, "w") as f:
        f.write(line_scenario(
            "schedules-wall", 7, n, speed, f'model = "{model}"\n{env}',
            f'schedule = "{schedule}"\ntick_hz = {tick_hz}\nmax_rounds = 100000000\n'
            'round_timeout_ms = 60000\nframes_every = 0\n'))
    out = os.path.join(d, "run")
    p = subprocess.run(
        [swarm, "launch", sc, "--out", out, "--run-id", f"sw{os.getpid()}{model[0]}"
         f"{schedule[0]}{rep}", "--quiet", "--rounds", str(rounds)],
        capture_output=True, text=True, timeout=3600)
    try:
        with open(os.path.join(out, "summary.json")) as f:
            s = json.load(f)
    except (OSError, json.JSONDecodeError):
        return {"error": f"exit {p.returncode}: {p.stderr.strip()[-300:]}"}
    if s["outcome"] != "rounds-done" or s["rounds"] != rounds:
        return {"error": f"{s['outcome']} after {s['rounds']} rounds: {s['message']}"}
    updates = 0
    converged = False
    with open(os.path.join(out, "rounds.jsonl")) as f:
        for line in f:
            if line.strip():
                l = json.loads(line)
                updates += len(l["pairs"]) if l.get("pairs") else 1
                converged = converged or bool(l.get("converged"))
    w = s["wall_seconds"]
    return {"wall_s": w, "rounds": s["rounds"], "updates": updates,
            "updates_per_s": updates / w, "rounds_per_s": s["rounds"] / w,
            "sim_s": s["sim_seconds"], "converged_within": converged}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/debug")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--exact-n", type=int, default=16)
    ap.add_argument("--exact-rounds", type=int, default=500)
    ap.add_argument("--vision-n", type=int, default=8)
    ap.add_argument("--vision-rounds", type=int, default=12)
    ap.add_argument("--speed", type=float, default=5.0)
    ap.add_argument("--tick-hz", type=float, default=8.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    swarm = os.path.join(a.bin, "swarm")
    root = a.out or tempfile.mkdtemp(prefix="swarm-schedules-wall-")
    os.makedirs(root, exist_ok=True)
    schedules = ["sequential", "parallel", "async"]
    cells = [("exact", a.exact_n, a.exact_rounds), ("vision", a.vision_n, a.vision_rounds)]
    res = {}
    # Repetitions outermost, so that a change of the machine's load spreads over every cell.
    for rep in range(a.reps):
        for model, n, k in cells:
            for sch in schedules:
                res.setdefault((model, sch), []).append(
                    one(swarm, root, model, n, sch, k, rep, a.speed, a.tick_hz))
    print(f"binaries: {os.path.abspath(a.bin)}; a line of N followers 5 m apart, seed 7, "
          f"speed_mps = {a.speed:g}, async tick_hz = {a.tick_hz:g}; median of {a.reps} runs "
          f"per cell; runs in {root}")
    print()
    print("| perception | N | budget | schedule | wall s | pair updates | updates/s | vs "
          "sequential | rounds/s | vs sequential | converged within the budget |")
    print("|---|---:|---|---|---:|---:|---:|---:|---:|---:|---|")
    for model, n, k in cells:
        base = None
        for sch in schedules:
            rs = res[(model, sch)]
            ok = [r for r in rs if "error" not in r]
            errs = [r["error"] for r in rs if "error" in r]
            budget = f"{k} updates" if sch == "async" else f"{k} rounds"
            if not ok:
                print(f"| {model} | {n} | {budget} | {sch} | failed: {'; '.join(errs)} "
                      "| | | | | | |")
                continue
            ups = statistics.median(r["updates_per_s"] for r in ok)
            rps = statistics.median(r["rounds_per_s"] for r in ok)
            if sch == "sequential":
                base = (ups, rps)
            ratio_u = f"{ups / base[0]:.2f}x" if base else "—"
            rounds_col = "— (no rounds)" if sch == "async" else f"{rps:.1f}"
            ratio_r = "—" if sch == "async" or not base else f"{rps / base[1]:.2f}x"
            conv = sum(1 for r in ok if r["converged_within"])
            note = f" ({len(errs)} failed: {'; '.join(errs)})" if errs else ""
            print(f"| {model} | {n} | {budget} | {sch} "
                  f"| {statistics.median(r['wall_s'] for r in ok):.2f} "
                  f"| {statistics.median(r['updates'] for r in ok):.0f} | {ups:.1f} | {ratio_u} "
                  f"| {rounds_col} | {ratio_r} | {conv} of {len(ok)}{note} |")
    with open(os.path.join(root, "schedules_wall.json"), "w") as f:
        json.dump({f"{m}/{s}": v for (m, s), v in res.items()}, f, indent=1)


if __name__ == "__main__":
    main()
