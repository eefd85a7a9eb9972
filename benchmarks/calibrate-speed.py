#!/usr/bin/env python3
"""Speed benchmark of `swarm calibrate` (issue #6: 10,000 samples in at most 5 minutes on this
2-core machine).

Runs `swarm calibrate --samples N --no-fig5` (neighborhood, fog 0, the study's seed) `--runs`
times and prints, per run and as the median: the wall-clock time of the whole command and of
the sampling alone (the command's own "sampled in" line), the process's CPU time (user + sys,
all threads, from wait4), samples per wall-second, CPU-milliseconds per sample, the load
average before and after, and two projections for 10,000 samples:

- `wall 10k`: N scaled to 10,000 at the measured wall rate (the target, judged on this number
  when the machine was quiet: load average below the core count during the run);
- `quiet 10k`: CPU-seconds of 10,000 samples spread over the cores (`--cores`, default 2), the
  time a quiet machine would take; judged on this when the machine was busy.

With `--baseline PATH` (another build, e.g. of the previous commit) both binaries run
alternately on the same samples and the table ends with the ratios of the medians
(baseline / current: > 1 means the current build is faster). Exit code 0 when the judged
projection is at most 300 s, 1 otherwise.

    cargo build --release -p orchestrator --no-default-features
    python3 benchmarks/calibrate-speed.py --swarm $CARGO_TARGET_DIR/release/swarm --samples 2000
"""

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

TARGET_SECONDS = 300.0
TARGET_SAMPLES = 10_000


def loadavg():
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def run_once(swarm, samples, jobs, seed, out):
    cmd = [swarm, "calibrate", "--samples", str(samples), "--no-fig5", "--seed", str(seed),
           "--jobs", str(jobs), "--out", out]
    load_before = loadavg()
    start = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    stdout = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.monotonic() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} exited with {proc.returncode}:\n{stdout}")
    m = re.search(r"sampled in ([0-9.]+) s \(([0-9.]+) samples/s on (\d+) threads\)", stdout)
    if not m:
        sys.exit(f"{' '.join(cmd)}: no 'sampled in' line in its output:\n{stdout}")
    return {
        "wall": wall,
        "sampling": float(m.group(1)),
        "threads": int(m.group(3)),
        "cpu": usage.ru_utime + usage.ru_stime,
        "load_before": load_before,
        "load_after": loadavg(),
    }


def derived(r, samples, cores):
    r = dict(r)
    r["rate"] = samples / r["sampling"]
    r["cpu_ms"] = 1e3 * r["cpu"] / samples
    r["wall_10k"] = r["sampling"] * TARGET_SAMPLES / samples
    r["quiet_10k"] = r["cpu"] * TARGET_SAMPLES / samples / cores
    return r


COLS = [("wall s", "wall", "{:.1f}"), ("sampling s", "sampling", "{:.1f}"),
        ("CPU s", "cpu", "{:.1f}"), ("samples/s", "rate", "{:.1f}"),
        ("CPU ms/sample", "cpu_ms", "{:.1f}"), ("wall 10k s", "wall_10k", "{:.0f}"),
        ("quiet 10k s", "quiet_10k", "{:.0f}"), ("load before", "load_before", "{:.2f}"),
        ("load after", "load_after", "{:.2f}")]


def row(name, r):
    return "| " + " | ".join([name] + [fmt.format(r[k]) for _, k, fmt in COLS]) + " |"


def median(runs):
    return {k: statistics.median(r[k] for r in runs) for _, k, _ in COLS}


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--swarm", default=os.path.join(
        os.environ.get("CARGO_TARGET_DIR", "target"), "release", "swarm"),
        help="a release build of the swarm binary")
    ap.add_argument("--baseline", help="another swarm build to compare against, run alternately")
    ap.add_argument("--samples", type=int, default=2000, help="samples per run (10000: the target itself)")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=0, help="worker threads (0: all cores)")
    ap.add_argument("--cores", type=int, default=os.cpu_count() or 2,
                    help="cores of the quiet-machine projection")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    if args.samples < 1 or args.runs < 1:
        sys.exit("--samples and --runs must be at least 1")
    builds = [("current", args.swarm)] + ([("baseline", args.baseline)] if args.baseline else [])
    for name, path in builds:
        if not (os.path.isfile(path) and os.access(path, os.X_OK)):
            sys.exit(f"--{'swarm' if name == 'current' else 'baseline'} {path}: not an executable file")
    results = {name: [] for name, _ in builds}
    tmp = tempfile.mkdtemp(prefix="calibrate-speed-")
    try:
        for i in range(args.runs):
            for name, path in builds:
                out = os.path.join(tmp, f"{name}-{i}")
                r = derived(run_once(path, args.samples, args.jobs, args.seed, out),
                            args.samples, args.cores)
                results[name].append(r)
                print(f"run {i + 1}/{args.runs} {name}: {r['sampling']:.1f} s sampling, "
                      f"{r['cpu_ms']:.1f} CPU ms/sample, load {r['load_before']:.2f}",
                      file=sys.stderr)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    threads = results["current"][0]["threads"]
    print(f"swarm calibrate --samples {args.samples} --no-fig5 (neighborhood, fog 0, seed "
          f"{args.seed}), {threads} threads, {args.runs} runs, {os.cpu_count()} cores; "
          f"load average now {open('/proc/loadavg').read().split()[:3]}")
    print()
    print("| run | " + " | ".join(c for c, _, _ in COLS) + " |")
    print("|---" * (len(COLS) + 1) + "|")
    for name, _ in builds:
        for i, r in enumerate(results[name]):
            print(row(f"{name} {i + 1}", r))
    med = {name: median(results[name]) for name, _ in builds}
    for name, _ in builds:
        print(row(f"**{name} median**", med[name]))
    if args.baseline:
        c, b = med["current"], med["baseline"]
        print()
        print(f"baseline / current (medians): sampling wall {b['sampling'] / c['sampling']:.2f}x, "
              f"CPU per sample {b['cpu_ms'] / c['cpu_ms']:.2f}x")
    c = med["current"]
    quiet = max(c["load_before"], c["load_after"]) < args.cores
    judged, value = ("wall 10k", c["wall_10k"]) if quiet else ("quiet 10k", c["quiet_10k"])
    ok = value <= TARGET_SECONDS
    print()
    print(f"machine {'quiet' if quiet else 'busy'} (load {c['load_before']:.2f} -> "
          f"{c['load_after']:.2f} on {args.cores} cores): judged on {judged} = {value:.0f} s "
          f"for 10,000 samples: target <= {TARGET_SECONDS:.0f} s {'MET' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
