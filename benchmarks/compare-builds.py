#!/usr/bin/env python3
"""Two builds of the project, side by side in one run: is the newer one slower?

For each of `--runs` repetitions, alternating between the builds (A first, then B, then B, then
A, ... so that neither always runs on a warmer or quieter machine), it measures

- `swarm simulate --threads 1` on the 32-follower chain (`benchmarks/chain-32.toml`): gossip
  steps per CPU-second of the process;
- `swarm launch` of `examples/line.toml` with 16 followers (`contract` perception) for `--rounds`
  rounds (real agent processes over shared memory): rounds per wall-clock second from
  `summary.json`;

and prints the medians, the ratio B/A of the medians and the size of each build's `swarm` and
`agent` binaries. A build is a folder holding `swarm` and `agent` (e.g. `target/release`).

    python3 benchmarks/compare-builds.py --a /tmp/base-release --b target/release
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def line_16():
    """`examples/line.toml` with 16 followers (perception `contract` is the scenario default)."""
    with open(os.path.join(HERE, "..", "examples", "line.toml")) as f:
        text = f.read()
    if "followers = 8" not in text:
        sys.exit("examples/line.toml no longer has `followers = 8`; update compare-builds.py")
    return text.replace("followers = 8", "followers = 16")


def simulate(build, seed, trials):
    out = subprocess.run(
        [os.path.join(build, "swarm"), "simulate", "--json", "--threads", "1", "--trials", str(trials),
         "--seed", str(seed), os.path.join(HERE, "chain-32.toml")],
        capture_output=True, text=True, check=False)
    if out.returncode not in (0, 1):
        sys.exit(f"{build}/swarm simulate failed ({out.returncode}): {out.stderr.strip()}")
    r = json.loads(out.stdout)
    return r["steps_per_cpu_second"] or r["steps_per_second"]


def launch(build, rounds, tag):
    with tempfile.TemporaryDirectory() as d:
        scenario = os.path.join(d, "line-16.toml")
        with open(scenario, "w") as f:
            f.write(line_16())
        out_dir = os.path.join(d, "out")
        run_id = f"cmp-{tag}-{os.getpid()}"
        p = subprocess.run(
            [os.path.join(build, "swarm"), "launch", scenario, "--out", out_dir, "--run-id", run_id,
             "--quiet", "--rounds", str(rounds), "--agent-bin", os.path.join(build, "agent")],
            capture_output=True, text=True, check=False)
        summary_path = os.path.join(out_dir, "summary.json")
        if not os.path.exists(summary_path):
            sys.exit(f"{build}/swarm launch wrote no summary ({p.returncode}): {p.stderr.strip()}")
        with open(summary_path) as f:
            s = json.load(f)
        if s["outcome"] != "rounds-done":
            sys.exit(f"{build}/swarm launch ended as {s['outcome']}: {s['message']}")
        return s["rounds_per_second"]


def mb(path):
    return os.path.getsize(path) / 1e6


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--a", required=True, help="folder of the baseline build (swarm, agent)")
    ap.add_argument("--b", required=True, help="folder of the build under test (swarm, agent)")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--trials", type=int, default=4000, help="simulate trials per run")
    ap.add_argument("--rounds", type=int, default=3000, help="launch rounds per run")
    args = ap.parse_args()
    for b in (args.a, args.b):
        for exe in ("swarm", "agent"):
            if not os.path.exists(os.path.join(b, exe)):
                sys.exit(f"{b}/{exe}: no such binary")
    res = {args.a: {"sim": [], "launch": []}, args.b: {"sim": [], "launch": []}}
    for run in range(args.runs):
        order = (args.a, args.b) if run % 2 == 0 else (args.b, args.a)
        for build in order:
            res[build]["sim"].append(simulate(build, 2026 + run, args.trials))
            res[build]["launch"].append(launch(build, args.rounds, "a" if build == args.a else "b"))
        print(f"run {run + 1}/{args.runs}: " + ", ".join(
            f"{'A' if b == args.a else 'B'} sim {res[b]['sim'][-1]:.3e} steps/CPU-s, launch {res[b]['launch'][-1]:.0f} rounds/s"
            for b in (args.a, args.b)), file=sys.stderr)
    load = os.getloadavg()[0]
    med = {b: {k: statistics.median(v) for k, v in res[b].items()} for b in res}
    print(f"\n{args.runs} alternating runs each; 1-minute load average at the end {load:.2f}\n")
    print("| measure | A (baseline) | B | B / A |")
    print("|---|---:|---:|---:|")
    print(f"| `swarm simulate`, chain-32, steps per CPU-second (median) | {med[args.a]['sim']:.3e} | {med[args.b]['sim']:.3e} | {med[args.b]['sim'] / med[args.a]['sim']:.3f} |")
    print(f"| `swarm launch`, 16 followers, contract, rounds per second (median) | {med[args.a]['launch']:.0f} | {med[args.b]['launch']:.0f} | {med[args.b]['launch'] / med[args.a]['launch']:.3f} |")
    for exe in ("swarm", "agent"):
        pa, pb = mb(os.path.join(args.a, exe)), mb(os.path.join(args.b, exe))
        print(f"| `{exe}` binary size, MB | {pa:.1f} | {pb:.1f} | {pb / pa:.3f} |")


if __name__ == "__main__":
    main()
