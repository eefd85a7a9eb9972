#!/usr/bin/env python3
"""Capture skew inside the perception contract, measured on the `async` runtime.

Usage: python3 benchmarks/async_delay.py [--bin DIR] [--delays 0,10,50,200] [--seeds 7,8]
                                         [--followers 8] [--speed 5] [--tick-hz 8]
                                         [--model contract] [--jobs 1] [--out DIR]
                                         [--hosts-file HOSTS.toml]

For every delay d (`[perception] delay_ms`) two scenarios are launched with `swarm launch` under
`[run] schedule = "async"`, once per seed:

- "no": the scenario as is (a line of N followers 5 m apart, quantizer a = 1.25, M = 16);
- "yes": the same scenario with the quantizer cells `swarm check --json` prints for that delay
  (`delay.cells.step_radius_inflated`, `delay.cells.sectors_inflated`: the contract widened by
  the largest change of a relative position over the skew, docs/model.md §4). When `check` finds
  no bound (`delay.unbounded`: ε = 2·v·τ >= d_min) or no sector count, the row says so and
  nothing is launched. The inflated scenario is checked again with `delay_ms = 0` (its cells
  already hold the delay): its verdict is in the row.

Every estimate of every update is read from `rounds.jsonl`: its skew, whether a drone at or
ahead of the mover was in motion between the two captures (`skew_in_motion`), the error the skew
put into the truth the estimate is made from (`skew_error_m`) and whether `Q(ŷ) = Q(y)` held at
the motion's start (`contract_ok`). Prints one Markdown table; counts are summed over the seeds,
the skew median is the median over all estimates of all seeds, maxima are over all seeds.

Flight is real time in an `async` run, so a run lasts as long as its flight (tens of seconds);
`--jobs J` runs J launches at once (each its own run id and folder). `--hosts-file HOSTS.toml`
launches every run over the hosts that file names (`swarm launch --hosts`; each `swarm host`
serves one run at a time, so with `--jobs 1`): `benchmarks/async_delay_hosts.sh` makes two
network-namespace hosts, starts `swarm host` on each and runs this script on the first.
Python 3 stdlib only.
"""

import argparse
import concurrent.futures
import json
import os
import statistics
import subprocess
import tempfile

from line_scenario import line_scenario


def scenario(tag, seed, n, speed, a, m, model, delay, tick_hz):
    return line_scenario(
        f"async-delay-{tag}", seed, n, speed,
        f'model = "{model}"\ndelay_ms = {delay}\n',
        f'schedule = "async"\ntick_hz = {tick_hz}\nmax_rounds = 1000000\nround_timeout_ms = 20000\n',
        step_radius=a, sectors=m)


def write(path, **kw):
    with open(path, "w") as f:
        f.write(scenario(**kw))
    return path


def check(swarm, path):
    """`swarm check --json` of a scenario: (parsed JSON or None, error text)."""
    p = subprocess.run([swarm, "check", path, "--json"], capture_output=True, text=True)
    try:
        return json.loads(p.stdout), ""
    except json.JSONDecodeError:
        return None, (p.stderr.strip() or p.stdout.strip() or f"exit {p.returncode}")


def failed_checks(c):
    """The ids of the required checks that fail, in a verdict of `swarm check --json`."""
    ids = [t["id"] for t in c["theorems"] if t["required"] and not t["holds"]]
    d = c.get("delay")
    if d:
        ids += [t["id"] for t in d.get("theorems", []) if t["required"] and not t["holds"]]
        if d.get("unbounded"):
            ids.append("delay_unbounded")
    return ids


def verdict_text(c):
    bad = failed_checks(c)
    return c["verdict"] + (f" ({', '.join(bad)} fail)" if bad else "")


def launch(swarm, path, out, run_id, hosts_file=None):
    extra = ["--hosts", hosts_file] if hosts_file else []
    p = subprocess.run(
        [swarm, "launch", path, "--out", out, "--run-id", run_id, "--quiet"] + extra,
        capture_output=True, text=True, timeout=1800)
    try:
        with open(os.path.join(out, "summary.json")) as f:
            s = json.load(f)
    except (OSError, json.JSONDecodeError):
        return {"error": f"exit {p.returncode}: {p.stderr.strip()[-400:]}"}
    lines = []
    with open(os.path.join(out, "rounds.jsonl")) as f:
        for line in f:
            if line.strip():
                lines.append(json.loads(line))
    est = [m for l in lines for m in l["movers"] if m.get("perceived") is not None]
    skews = [m["skew_ms"] for m in est if m.get("skew_ms") is not None]
    return {
        "outcome": s["outcome"],
        "message": s["message"],
        "updates": len(lines),
        "estimates": len(est),
        "in_motion": sum(1 for m in est if m.get("skew_in_motion")),
        "skews": skews,
        "skew_error_max": max([m.get("skew_error_m") or 0.0 for m in est], default=0.0),
        "violations": sum(l["contract_violations"] for l in lines),
        "violations_summary": s["monitors"]["contract_violations"],
        "unsafe": sum(1 for l in lines if not l["safe"]),
        "unsafe_summary": s["monitors"]["safety_violations"],
        "flight_s": s["sim_seconds"],
        "wall_s": s["wall_seconds"],
        "contention": s["asynchronous"]["contention"],
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/debug")
    ap.add_argument("--delays", default="0,10,50,200")
    ap.add_argument("--seeds", default="7,8")
    ap.add_argument("--followers", type=int, default=8)
    ap.add_argument("--speed", type=float, default=5.0)
    ap.add_argument("--tick-hz", type=float, default=8.0)
    ap.add_argument("--model", default="contract")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default=None)
    ap.add_argument("--hosts-file", default=None)
    a = ap.parse_args()
    if a.hosts_file and a.jobs != 1:
        ap.error("--hosts-file: each `swarm host` serves one run at a time; use --jobs 1")
    swarm = os.path.join(a.bin, "swarm")
    root = a.out or tempfile.mkdtemp(prefix="swarm-async-delay-")
    os.makedirs(root, exist_ok=True)
    seeds = [int(s) for s in a.seeds.split(",")]
    base = dict(n=a.followers, speed=a.speed, model=a.model, tick_hz=a.tick_hz)

    rows = []  # (delay, inflated label, check text, [(seed, path)] to launch)
    for d in [float(x) for x in a.delays.split(",")]:
        dtag = f"{d:g}ms"
        probe = write(os.path.join(root, f"probe-{dtag}.toml"), tag=dtag, seed=seeds[0],
                      a=1.25, m=16, delay=d, **base)
        c, err = check(swarm, probe)
        plain = [(s, write(os.path.join(root, f"plain-{dtag}-s{s}.toml"), tag=f"{dtag}-s{s}",
                           seed=s, a=1.25, m=16, delay=d, **base)) for s in seeds]
        if c is None:
            rows.append((d, "no (a = 1.25, M = 16)", f"check failed: {err}", []))
            continue
        rows.append((d, "no (a = 1.25, M = 16)", verdict_text(c), plain))
        dl = c.get("delay")
        if not dl:  # delay 0: the inflated cells are the cells (check omits the delay block)
            rows.append((d, "yes = no (delay 0 widens nothing)", "as above", []))
            continue
        if dl.get("unbounded"):
            rows.append((d, "yes: no inflated contract", f"check: {dl['unbounded']}; not "
                         "launched", []))
            continue
        cells = dl["cells"]
        a2, m2 = cells["step_radius_inflated"], cells["sectors_inflated"]
        if m2 is None:
            rows.append((d, f"yes: a' = {a2:.4f}, no M'", "θ_b' > π: no sector count, not "
                         "launched", []))
            continue
        inflated = [(s, write(os.path.join(root, f"infl-{dtag}-s{s}.toml"),
                              tag=f"{dtag}-infl-s{s}", seed=s, a=repr(a2), m=m2, delay=d,
                              **base)) for s in seeds]
        c0 = write(os.path.join(root, f"infl-{dtag}-check.toml"), tag=f"{dtag}-infl-check",
                   seed=seeds[0], a=repr(a2), m=m2, delay=0.0, **base)
        ci, err = check(swarm, c0)
        text = f"(a', M') at delay 0: {verdict_text(ci)}" if ci else f"check failed: {err}"
        rows.append((d, f"yes (a' = {a2:.4f}, M' = {m2})", text, inflated))

    jobs = [(ri, s, p) for ri, r in enumerate(rows) for (s, p) in r[3]]
    results = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as ex:
        futs = {ex.submit(launch, swarm, p, p[:-5] + "-run",
                          f"ad{os.getpid()}r{ri}s{s}", a.hosts_file): (ri, s) for ri, s, p in jobs}
        for f in concurrent.futures.as_completed(futs):
            results[futs[f]] = f.result()

    print(f"binaries: {os.path.abspath(a.bin)}; {a.followers} followers in a line 5 m apart, "
          f"`{a.model}` perception, speed_mps = {a.speed:g}, tick_hz = {a.tick_hz:g}, "
          f"d_min = 2 m; seeds {a.seeds} (counts summed over the seeds); {a.jobs} launch(es) "
          f"at a time; runs in {root}"
          + (f"; over the hosts of {a.hosts_file}" if a.hosts_file else ""))
    print()
    print("| delay_ms | inflated | swarm check | updates | estimates | estimates with a drone in "
          "motion between the captures | skew median / max, ms | skew error max, m | contract "
          "violations | safety violations | converged | flight s (median) |")
    print("|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|")
    for ri, (d, label, text, runs) in enumerate(rows):
        if not runs:
            print(f"| {d:g} | {label} | {text} | — | — | — | — | — | — | — | not launched | — |")
            continue
        rs = [results[(ri, s)] for s, _ in runs]
        errs = [r["error"] for r in rs if "error" in r]
        ok = [r for r in rs if "error" not in r]
        if not ok:
            print(f"| {d:g} | {label} | {text} | launch failed: {'; '.join(errs)} "
                  "| | | | | | | | |")
            continue
        est = sum(r["estimates"] for r in ok)
        mot = sum(r["in_motion"] for r in ok)
        skews = [x for r in ok for x in r["skews"]]
        viol = sum(r["violations"] for r in ok)
        unsafe = sum(r["unsafe"] for r in ok)
        conv = sum(1 for r in ok if r["outcome"] == "converged")
        for r in ok:  # the record and the summary must agree
            assert r["violations"] == r["violations_summary"], r
            assert r["unsafe"] == r["unsafe_summary"], r
        conv_text = f"{conv} of {len(rs)}"
        if errs:
            conv_text += f" ({len(errs)} failed: {'; '.join(errs)})"
        others = sorted({r["outcome"] for r in ok if r["outcome"] != "converged"})
        if others:
            conv_text += f" (others: {', '.join(others)})"
        med = statistics.median(skews) if skews else 0.0
        print(f"| {d:g} | {label} | {text} | {sum(r['updates'] for r in ok)} | {est} "
              f"| {mot} ({100.0 * mot / max(1, est):.0f} %) | {med:.2f} / "
              f"{max(skews, default=0.0):.1f} | {max(r['skew_error_max'] for r in ok):.3f} "
              f"| {viol} of {est} | {unsafe} | {conv_text} "
              f"| {statistics.median(r['flight_s'] for r in ok):.1f} |")
    with open(os.path.join(root, "async_delay.json"), "w") as f:
        json.dump({f"{rows[ri][0]:g}/{rows[ri][1]}/seed{s}":
                   {k: v for k, v in r.items() if k != "skews"}
                   for (ri, s), r in results.items()}, f, indent=1)


if __name__ == "__main__":
    main()
