#!/usr/bin/env python3
"""Speed benchmark: `swarm simulate` (Rust, one thread) against the plain Python reference
(`zsystem_reference.py`) on the same scenario and the same initial state, in the same run.

Each implementation runs `--runs` times, alternating; the table shows the median gossip steps
per CPU-second (CPU time of the process, so a busy machine does not distort the per-core rate)
and per wall-clock second, and the ratios. Targets (issue #2, section 4): Rust >= 1e8 steps/s per core, and >= 100x the
Python reference. Exit code 0 when both hold, 1 otherwise.

    cargo build --release -p orchestrator
    python3 benchmarks/speed.py --swarm target/release/swarm
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def run_json(cmd):
    out = subprocess.run(cmd, check=False, capture_output=True, text=True)
    if out.returncode not in (0, 1):
        sys.exit(f"{' '.join(cmd)} failed with {out.returncode}: {out.stderr.strip()}")
    return json.loads(out.stdout)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--swarm", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "release", "swarm"),
                    help="path of a release build of the swarm binary")
    ap.add_argument("--scenario", default=os.path.join(HERE, "chain-32.toml"))
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--rust-trials", type=int, default=8000)
    ap.add_argument("--python-trials", type=int, default=4)
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    if not os.path.exists(args.swarm):
        sys.exit(f"{args.swarm}: no such binary; run `cargo build --release -p orchestrator` or pass --swarm")

    check = run_json([args.swarm, "check", "--json", args.scenario])
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(check, f)
        check_path = f.name

    rust, py, rust_wall, py_wall = [], [], [], []
    rust_means, py_means = [], []
    for run in range(args.runs):
        r = run_json([args.swarm, "simulate", "--json", "--threads", "1", "--trials", str(args.rust_trials),
                      "--seed", str(args.seed + run), args.scenario])
        rust.append(r["steps_per_cpu_second"] or r["steps_per_second"])
        rust_wall.append(r["steps_per_second"])
        rust_means.append(r["mean_steps"])
        p = run_json([sys.executable, os.path.join(HERE, "zsystem_reference.py"), check_path,
                      "--trials", str(args.python_trials), "--seed", str(args.seed + run)])
        py.append(p["steps_per_cpu_second"] or p["steps_per_second"])
        py_wall.append(p["steps_per_second"])
        py_means.append(p["mean_steps"])
        print(f"run {run + 1}/{args.runs}: rust {rust[-1]:.3e}, python {py[-1]:.3e} steps per CPU-second", file=sys.stderr)
    os.unlink(check_path)

    rm, pm = statistics.median(rust), statistics.median(py)
    rw, pw = statistics.median(rust_wall), statistics.median(py_wall)
    ratio = rm / pm if pm > 0 else float("inf")
    ratio_wall = rw / pw if pw > 0 else float("inf")
    sc = check["scenario"]
    q = sc["quantizer"]
    print(f"scenario {sc['name']}: {sc['swarm']['followers']} followers, M = {q['sectors']}, omega = {q['omega']}, "
          f"{q['angle_update']}; {args.runs} runs each, medians")
    print()
    print("| implementation | trials per run | mean steps per trial | steps per CPU-second | ratio | steps per wall-second | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    print(f"| Rust `swarm simulate --threads 1` | {args.rust_trials} | {statistics.mean(rust_means):.0f} | {rm:.3e} | {ratio:.0f}x | {rw:.3e} | {ratio_wall:.0f}x |")
    print(f"| Python reference (`zsystem_reference.py`) | {args.python_trials} | {statistics.mean(py_means):.0f} | {pm:.3e} | 1x | {pw:.3e} | 1x |")
    print()
    ok_abs = rm >= 1e8
    ok_ratio = ratio >= 100
    print(f">= 1e8 steps per CPU-second (per core): {'PASS' if ok_abs else 'FAIL'} ({rm:.3e})")
    print(f">= 100x the Python reference: {'PASS' if ok_ratio else 'FAIL'} ({ratio:.0f}x)")
    sys.exit(0 if ok_abs and ok_ratio else 1)


if __name__ == "__main__":
    main()
