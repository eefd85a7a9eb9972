#!/usr/bin/env python3
"""Plain Python reference of the z-system simulator (paper eq. 5, both coordinates).

The same algorithm as `controller::simulate`: per step a uniformly random adjacent pair
(i, i+1) is drawn; radial errors move by round(w * (z_j - z_i)) (round half away from zero);
angular residues move by round(w * normalize(z_j - z_i)) mod M, normalised to [0, M) for
`paper` or to [-M/2, M/2) for `shortest-arc`; a trial ends when every error is zero (target),
when the state is in a closed set that cannot reach the target (equilibrium; only checked after
steps that change the multiset of errors), or when the step budget runs out.

Input: the JSON printed by `swarm check --json SCENARIO` (z_radial, z_angular, sectors, omega,
angle_update), so both implementations run the very same initial state.
Output: one JSON object with total_steps, elapsed_s, steps_per_second, mean_steps, outcomes.

    swarm check --json benchmarks/chain-32.toml > /tmp/c.json
    python3 benchmarks/zsystem_reference.py /tmp/c.json --trials 3 --seed 1
"""

import argparse
import json
import math
import random
import sys
import time


def round_half_away(x):
    return math.floor(x + 0.5) if x >= 0 else -math.floor(-x + 0.5)


def normalize(d, m, update):
    r = d % m
    if update == "paper":
        return r
    return r - m if 2 * r >= m else r


def radial_in_xi(z):
    return max(z) - min(z) <= 1


def angular_trapped(a, m, update):
    if update == "paper":
        return all(v == a[0] for v in a)
    distinct = sorted(set(a))
    if len(distinct) <= 1:
        return True
    if len(distinct) == 2:
        x, y = distinct
        return (x + 1) % m == y or (y + 1) % m == x
    return False


def lift_exists(a, m):
    """A lift into a window narrower than M/2 with sum exactly 0 (docs/model.md section 2)."""
    n = len(a)
    best = None
    for c in a:
        lifts = [c + (v - c) % m for v in a]
        width = max(lifts) - c
        if best is None or width < best[0]:
            best = (width, lifts)
    width, lifts = best
    return 2 * width < m and sum(lifts) % (n * m) == 0


def run_trial(radial0, angular0, m, w, update, max_steps, rng):
    r = list(radial0)
    a = list(angular0)
    n = len(r)
    nonzero = sum(1 for v in r if v != 0) + sum(1 for v in a if v != 0)
    check_eq = not (sum(r) == 0 and (all(v == 0 for v in a) or (update == "shortest-arc" and lift_exists(a, m))))
    if nonzero == 0:
        return "target", 0
    if check_eq and radial_in_xi(r) and angular_trapped(a, m, update):
        return "equilibrium", 0
    steps = 0
    while steps < max_steps:
        i = rng.randrange(n - 1)
        j = i + 1
        steps += 1
        x, y = r[i], r[j]
        nx = x + round_half_away(w * (y - x))
        ny = y + round_half_away(w * (x - y))
        changed = nx != y or ny != x
        nonzero += (nx != 0) + (ny != 0) - (x != 0) - (y != 0)
        r[i], r[j] = nx, ny
        x, y = a[i], a[j]
        nx = (x + round_half_away(w * normalize(y - x, m, update))) % m
        ny = (y + round_half_away(w * normalize(x - y, m, update))) % m
        changed = changed or nx != y or ny != x
        nonzero += (nx != 0) + (ny != 0) - (x != 0) - (y != 0)
        a[i], a[j] = nx, ny
        if nonzero == 0:
            return "target", steps
        if check_eq and changed and radial_in_xi(r) and angular_trapped(a, m, update):
            return "equilibrium", steps
    return "budget", steps


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("check_json", help="output of `swarm check --json SCENARIO` ('-' for stdin)")
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-steps", type=int, default=10**9)
    args = ap.parse_args()
    src = sys.stdin if args.check_json == "-" else open(args.check_json)
    c = json.load(src)
    q = c["scenario"]["quantizer"]
    m, w, update = q["sectors"], q["omega"], q["angle_update"]
    outcomes = {"target": 0, "equilibrium": 0, "budget": 0}
    steps_all = []
    start = time.perf_counter()
    cpu_start = time.process_time()
    for t in range(args.trials):
        rng = random.Random(args.seed * 1_000_003 + t)
        outcome, steps = run_trial(c["z_radial"], c["z_angular"], m, w, update, args.max_steps, rng)
        outcomes[outcome] += 1
        steps_all.append(steps)
    elapsed = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    total = sum(steps_all)
    print(json.dumps({
        "implementation": "python-reference",
        "trials": args.trials,
        "seed": args.seed,
        "outcomes": outcomes,
        "steps": steps_all,
        "mean_steps": total / len(steps_all),
        "total_steps": total,
        "elapsed_s": elapsed,
        "steps_per_second": total / elapsed if elapsed > 0 else 0.0,
        "cpu_s": cpu,
        "steps_per_cpu_second": total / cpu if cpu > 0 else None,
    }))


if __name__ == "__main__":
    main()
