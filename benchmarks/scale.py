#!/usr/bin/env python3
"""Start-up time, memory per agent process and rounds/s of real `swarm launch` runs against N.

Usage: python3 benchmarks/scale.py [--bin DIR] [--n 16,64,128,256] [--rounds R] [--out DIR]

For each N: a line of N followers, 5 m apart, `exact` perception, seed 5, run for exactly R
rounds (`--rounds`). While the rounds run (once `rounds.jsonl` has a line, so every agent has
said hello), every agent process's RSS and PSS are read from /proc/PID/smaps_rollup. PSS
divides the shared pages (the binary, the shared libraries, iceoryx2's shared memory) among the
processes that map them, so the sum of PSS is what the swarm costs the machine. Start-up time
(first spawn to last hello) and rounds/s come from the run's `summary.json`. Prints a Markdown
table; each run uses its own run id and folder, and the script checks that /dev/shm holds
nothing of the run afterwards.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from line_scenario import line_scenario


def scenario(n):
    return line_scenario(f"scale-{n}", 5, n, 5.0, 'model = "exact"\n',
                         "max_rounds = 100000000\nround_timeout_ms = 20000\n")


def children(pid):
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as f:
                out += [int(p) for p in f.read().split()]
    except OSError:
        pass
    return out


def rollup(pid):
    """(RSS, PSS) of a process in kB, from /proc/PID/smaps_rollup."""
    fields = {}
    with open(f"/proc/{pid}/smaps_rollup") as f:
        for line in f:
            parts = line.split()
            if len(parts) >= 2 and parts[0] in ("Rss:", "Pss:"):
                fields[parts[0][:-1]] = int(parts[1])
    return fields["Rss"], fields["Pss"]


def one(bin_dir, n, rounds, out_root):
    d = os.path.join(out_root, f"n{n}")
    os.makedirs(d, exist_ok=True)
    sc = os.path.join(d, "scenario.toml")
    with open(sc, "w") as f:
        f.write(scenario(n))
    run_id = f"scale{n}p{os.getpid()}"
    out = os.path.join(d, "run")
    proc = subprocess.Popen(
        [os.path.join(bin_dir, "swarm"), "launch", sc, "--out", out, "--run-id", run_id,
         "--quiet", "--rounds", str(rounds)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    rounds_file = os.path.join(out, "rounds.jsonl")
    deadline = time.monotonic() + 900  # a hang detector, not a speed assertion
    while not (os.path.exists(rounds_file) and os.path.getsize(rounds_file) > 0):
        if proc.poll() is not None or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    samples = []
    for pid in children(proc.pid):
        try:
            samples.append(rollup(pid))
        except (OSError, KeyError):
            pass
    _, err = proc.communicate(timeout=1800)
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    left = [e for e in os.listdir("/dev/shm") if f"sw_{run_id}_" in e]
    if s["rounds"] != rounds or left:
        sys.exit(f"N = {n}: {s['outcome']} after {s['rounds']} rounds, left {left}: {err}")
    stages = {a["stage"] for a in s["agents"]}
    return {
        "n": n,
        "agents": n + 1,
        "sampled": len(samples),
        "startup_s": s["startup_seconds"],
        "rss_kb": sum(r for r, _ in samples) / max(1, len(samples)),
        "pss_kb": sum(p for _, p in samples) / max(1, len(samples)),
        "pss_total_mb": sum(p for _, p in samples) / 1024,
        "rounds_per_s": s["rounds_per_second"],
        "stages": ",".join(sorted(stages)),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release")
    ap.add_argument("--n", default="16,64,128,256")
    ap.add_argument("--rounds", type=int, default=2000)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    out_root = a.out or tempfile.mkdtemp(prefix="swarm-scale-")
    rows = [one(a.bin, int(n), a.rounds, out_root) for n in a.n.split(",")]
    print(f"binaries: {os.path.abspath(a.bin)}; {a.rounds} rounds per run; exact perception")
    print("| N | agent processes | start-up (s) | RSS per agent (MB) | PSS per agent (MB) "
          "| PSS of all agents (MB) | rounds/s | stop |")
    print("|---:|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(f"| {r['n']} | {r['agents']} ({r['sampled']} sampled) | {r['startup_s']:.2f} "
              f"| {r['rss_kb'] / 1024:.1f} | {r['pss_kb'] / 1024:.2f} | {r['pss_total_mb']:.0f} "
              f"| {r['rounds_per_s']:.0f} | {r['stages']} |")
    with open(os.path.join(out_root, "scale.json"), "w") as f:
        json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
