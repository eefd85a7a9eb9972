#!/usr/bin/env python3
"""What `--ros2` costs a launch, and what an export costs per 10,000 rounds.

1. `--ros2`: the same seeded launch (`--rounds N`, the embedded default scenario: 8 followers,
   `contract` perception) without `--ros2`, with it (50 rounds/s at most, the default) and with
   `--ros2-hz 0` (every round), alternating, `--runs` times each, in the
   same run of this script. With `--ros2` the launch connects to a Zenoh peer started here
   (eclipse-zenoh, subscribed to every topic of the domain and counting what it gets, at nice
   19: it stands for another machine), so every message is really sent. The table gives the median rounds per second of the swarm
   (`summary.json`'s `rounds_per_second`: the rounds only) and of the whole launch (process
   wall time, including the publishing thread's catching up after the last round), and their
   ratios with/without.
2. Export: one launch of `--export-rounds` rounds, then `swarm export` to each format
   `--runs` times: median seconds and the file's size, both scaled to 10,000 rounds.

    cargo build --workspace --bins
    python3 benchmarks/ros2_export.py [--swarm target/debug/swarm] [--runs 5]

Needs the Python packages of scripts/install-deps.sh (eclipse-zenoh). Prints a Markdown table.
"""

import argparse
import datetime
import json
import os
import platform
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

PEER = r"""
import sys, time, zenoh, json
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
conf.insert_json5("scouting/multicast/enabled", "false")
s = zenoh.open(conf)
n = [0]
def on(sample): n[0] += 1
sub = s.declare_subscriber(sys.argv[2] + "/**", on)
print("ready", flush=True)
while sys.stdin.readline():
    print(n[0], flush=True)
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def launch(swarm, out, rounds, extra):
    t = time.perf_counter()
    p = subprocess.run([swarm, "launch", "-q", "--out", out, "--rounds", str(rounds), *extra],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t
    if p.returncode != 0:
        sys.exit(f"swarm launch {' '.join(extra)} failed ({p.returncode}): {p.stderr.strip()}")
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    return s["rounds_per_second"], s["rounds"] / wall, s["rounds"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--swarm", default=os.path.join(ROOT, "target", "debug", "swarm"))
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=2000)
    ap.add_argument("--export-rounds", type=int, default=10000)
    args = ap.parse_args()
    if not os.path.exists(args.swarm):
        sys.exit(f"{args.swarm}: no such binary; run `cargo build --workspace --bins` or pass --swarm")
    profile = "release" if os.sep + "release" + os.sep in args.swarm else "debug"
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short=12", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    tmp = tempfile.mkdtemp(prefix="ros2bench")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    # The peer stands for another machine: at the lowest priority, it takes CPU from the swarm
    # only when the swarm leaves some.
    peer = subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", PEER, endpoint, "0"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    if peer.stdout.readline().strip() != "ready":
        sys.exit("the Zenoh peer did not start (is eclipse-zenoh installed? bash scripts/install-deps.sh)")

    modes = {
        "without --ros2": [],
        "--ros2 (default --ros2-hz 50)": ["--ros2", "--ros2-connect", endpoint],
        "--ros2 --ros2-hz 0 (every round)": ["--ros2", "--ros2-connect", endpoint, "--ros2-hz", "0"],
    }
    swarm_rps = {m: [] for m in modes}
    whole_rps = {m: [] for m in modes}
    for i in range(args.runs):
        for j, (mode, extra) in enumerate(modes.items()):
            rps, whole, _ = launch(args.swarm, os.path.join(tmp, f"m{j}r{i}"), args.rounds, extra)
            swarm_rps[mode].append(rps)
            whole_rps[mode].append(whole)
    peer.stdin.write("count\n")
    peer.stdin.flush()
    received = int(peer.stdout.readline())
    peer.terminate()
    peer.wait()

    run = os.path.join(tmp, "export")
    _, _, rounds = launch(args.swarm, run, args.export_rounds, [])
    exports = []
    for fmt in ("mcap", "parquet", "csv"):
        times, size = [], 0
        for i in range(args.runs):
            out = os.path.join(tmp, f"out{i}.{fmt}")
            t = time.perf_counter()
            p = subprocess.run([args.swarm, "export", run, "--format", fmt, "-o", out], capture_output=True, text=True)
            times.append(time.perf_counter() - t)
            if p.returncode != 0:
                sys.exit(f"swarm export --format {fmt} failed: {p.stderr.strip()}")
            size = os.path.getsize(out)
        exports.append((fmt, statistics.median(times) * 1e4 / rounds, size * 1e4 / rounds))
    jsonl = os.path.getsize(os.path.join(run, "rounds.jsonl")) * 1e4 / rounds
    shutil.rmtree(tmp)

    print(f"date {datetime.date.today()}, commit {commit}, {profile} build, {platform.machine()} "
          f"with {os.cpu_count()} cores (shared), load {os.getloadavg()[0]:.2f}; {args.runs} runs each, "
          f"{args.rounds} rounds, default scenario (8 followers, contract); the Zenoh peer received {received} messages")
    print()
    print("| launch | rounds/s of the swarm (median) | ratio | rounds/s of the whole launch (median) | ratio |")
    print("|---|---:|---:|---:|---:|")
    mb = statistics.median(swarm_rps["without --ros2"])
    wb = statistics.median(whole_rps["without --ros2"])
    for mode in modes:
        m, w = statistics.median(swarm_rps[mode]), statistics.median(whole_rps[mode])
        print(f"| {mode} | {m:.0f} | {m / mb:.2f} | {w:.0f} | {w / wb:.2f} |")
    print()
    print(f"| export of {rounds} rounds | seconds per 10,000 rounds (median) | MB per 10,000 rounds |")
    print("|---|---:|---:|")
    for fmt, t, s in exports:
        print(f"| {fmt} | {t:.2f} | {s / 1e6:.2f} |")
    print(f"| (rounds.jsonl itself) | | {jsonl / 1e6:.2f} |")


if __name__ == "__main__":
    main()
