//! End-to-end tests that the runtime's monitors detect what they are there to detect: real
//! `swarm` and `agent` processes, each test with its own temp dir and run id, in scenarios
//! outside the guarantees (a coarse quantizer, `--move-from estimate`, a large `lognormal`
//! error, a target near `d_min`) and in `vision` runs inside and outside their perception
//! contract.
//!
//! Nothing here trusts a number the world computed: the safety monitor's verdicts (the per-round
//! `safe` flags, the count in `summary.json`, the worst distances and their pair) are checked
//! against distances recomputed from the scenario's initial positions and the true positions
//! before and after each move that `rounds.jsonl` records, with the scenario's `d_min` and
//! `d_max`; the contract monitor's verdicts against cells recomputed from the recorded true and
//! perceived relative positions with the scenario's quantizer (`I(r) = round(log_a r)`,
//! `I(θ) = round(θ / θ_b) mod M`).

use serde_json::Value;
use std::time::Duration;
use swarm_e2e::Launched;

const WATCHDOG: Duration = Duration::from_secs(300);
const D_MIN: f64 = 2.0;
const D_MAX: f64 = 20.0;
/// How far apart a recomputed distance and the monitor's may be (metres): the same geometry,
/// summed in another order.
const EPS: f64 = 1e-9;

type V2 = [f64; 2];

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn xy(v: &Value) -> V2 {
    [f(&v[0]), f(&v[1])]
}

fn sub(a: V2, b: V2) -> V2 {
    [a[0] - b[0], a[1] - b[1]]
}

fn add(a: V2, b: V2) -> V2 {
    [a[0] + b[0], a[1] + b[1]]
}

fn len(a: V2) -> f64 {
    a[0].hypot(a[1])
}

/// The smallest `|r0 + s v|` over `s` in `[0, 1]`: the foot of the perpendicular from the origin
/// onto the segment `r0 .. r0 + v`, or its nearer end.
fn min_over_segment(r0: V2, v: V2) -> f64 {
    let vv = v[0] * v[0] + v[1] * v[1];
    let s = if vv == 0.0 {
        0.0
    } else {
        (-(r0[0] * v[0] + r0[1] * v[1]) / vv).clamp(0.0, 1.0)
    };
    len([r0[0] + s * v[0], r0[1] + s * v[1]])
}

/// A scenario's `[initial] positions`, in polar form `(r metres, θ degrees)`.
fn positions_toml(p: &[(f64, f64)]) -> String {
    let items: Vec<String> = p
        .iter()
        .map(|(r, t)| format!("{{r = {r}, theta_deg = {t}}}"))
        .collect();
    format!("positions = [{}]", items.join(", "))
}

/// A line formation of `p.len()` followers, `spacing` metres apart, starting at the positions
/// `p`, with quantizer `a`, `m` and the `perception` lines; `on_unsafe` left at its default.
fn scenario(a: f64, m: u32, spacing: f64, p: &[(f64, f64)], perception: &str) -> String {
    format!(
        r#"name = "monitors"
seed = 3

[swarm]
followers = {n}

[quantizer]
step_radius = {a}
sectors = {m}
omega = 0.6

[safety]
d_min = {D_MIN}
d_max = {D_MAX}

[formation]
shape = "line"
spacing_m = {spacing}
heading_deg = 180.0

[initial]
{positions}

[perception]
{perception}

[run]
max_rounds = 200
round_timeout_ms = 20000
"#,
        n = p.len(),
        positions = positions_toml(p),
    )
}

/// What the test computes for one round from the true positions.
#[derive(Debug, Clone, Copy)]
struct Round {
    min_consecutive: f64,
    max_consecutive: f64,
    min_any: f64,
    /// The closest two agents (`a < b`) over the motion.
    pair: (usize, usize),
    /// Outside the safe set: a consecutive distance at or below `d_min` or at or above `d_max`,
    /// or any two agents at or below `d_min`.
    unsafe_: bool,
}

/// The distances of every round of a run, recomputed from the initial relative positions `y0`
/// (polar, degrees) and the true relative positions `rounds.jsonl` records for the movers
/// (`true_before`, `true_after`). Agents move on straight lines at a common normalised time
/// `s`: agent `k` is displaced by `s` times the sum of the movers' own displacements up to `k`
/// (mover `i` by `Δy_i`, mover `i+1` by `Δy_i + Δy_{i+1}`, and every agent behind by the same).
/// Also returns the distances of every pair at the start, per pair, for the worst totals.
fn recompute(y0: &[(f64, f64)], rounds: &[Value]) -> (Vec<(usize, usize, f64)>, Vec<Round>) {
    let mut q: Vec<V2> = vec![[0.0, 0.0]];
    for (r, t) in y0 {
        let t = t.to_radians();
        let last = q[q.len() - 1];
        q.push(add(last, [r * t.cos(), r * t.sin()]));
    }
    let n = q.len();
    let start: Vec<(usize, usize, f64)> = (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .map(|(a, b)| (a, b, len(sub(q[b], q[a]))))
        .collect();
    let mut out = Vec::new();
    for r in rounds {
        let lo = r["pair"][0].as_u64().expect("pair") as usize;
        let movers = r["movers"].as_array().expect("movers");
        assert_eq!(movers.len(), 2, "{r}");
        let mut dy = [[0.0; 2]; 2];
        for (j, m) in movers.iter().enumerate() {
            let agent = lo + j;
            assert_eq!(m["agent"].as_u64(), Some(agent as u64), "{r}");
            // The record's truth before the move is where this test's bookkeeping has the agent.
            let mine = sub(q[agent], q[agent - 1]);
            let before = xy(&m["true_before"]);
            assert!(
                len(sub(mine, before)) < 1e-6,
                "round {}: agent {agent} recorded at {before:?}, recomputed at {mine:?}",
                r["round"]
            );
            dy[j] = sub(xy(&m["true_after"]), before);
        }
        let shift: Vec<V2> = (0..n)
            .map(|k| match k {
                k if k < lo => [0.0, 0.0],
                k if k == lo => dy[0],
                _ => add(dy[0], dy[1]),
            })
            .collect();
        let mut c = Round {
            min_consecutive: f64::INFINITY,
            max_consecutive: 0.0,
            min_any: f64::INFINITY,
            pair: (0, 0),
            unsafe_: false,
        };
        for b in 1..n {
            for a in 0..b {
                let r0 = sub(q[b], q[a]);
                let v = sub(shift[b], shift[a]);
                let d = min_over_segment(r0, v);
                if b == a + 1 {
                    c.min_consecutive = c.min_consecutive.min(d);
                    c.max_consecutive = c.max_consecutive.max(len(r0).max(len(add(r0, v))));
                }
                if d < c.min_any {
                    c.min_any = d;
                    c.pair = (a, b);
                }
            }
        }
        c.unsafe_ = c.min_consecutive <= D_MIN || c.max_consecutive >= D_MAX || c.min_any <= D_MIN;
        for (k, p) in q.iter_mut().enumerate() {
            *p = add(*p, shift[k]);
        }
        out.push(c);
    }
    (start, out)
}

/// The smallest distance between agents `a` and `b` over the motion of round `round + 1`
/// (0-based index `round`), recomputed like [`recompute`].
fn pair_distance(y0: &[(f64, f64)], rounds: &[Value], round: usize, a: usize, b: usize) -> f64 {
    let mut q: Vec<V2> = vec![[0.0, 0.0]];
    for (r, t) in y0 {
        let t = t.to_radians();
        let last = q[q.len() - 1];
        q.push(add(last, [r * t.cos(), r * t.sin()]));
    }
    let mut result = f64::NAN;
    for (k, r) in rounds.iter().enumerate().take(round + 1) {
        let lo = r["pair"][0].as_u64().expect("pair") as usize;
        let m = r["movers"].as_array().expect("movers");
        let d0 = sub(xy(&m[0]["true_after"]), xy(&m[0]["true_before"]));
        let d1 = sub(xy(&m[1]["true_after"]), xy(&m[1]["true_before"]));
        let shift = |j: usize| match j {
            j if j < lo => [0.0, 0.0],
            j if j == lo => d0,
            _ => add(d0, d1),
        };
        if k == round {
            result = min_over_segment(sub(q[b], q[a]), sub(shift(b), shift(a)));
        }
        for (j, p) in q.iter_mut().enumerate() {
            *p = add(*p, shift(j));
        }
    }
    result
}

/// The safety monitor of a finished run agrees with the test's own computation on every round
/// (its `safe` flag and distances), on the number of violating rounds, on the first one (round,
/// the closest pair, its distance) and on the worst distances of the run. Returns the violating
/// rounds (1-based) found here.
fn assert_safety_monitor_agrees(l: &Launched, y0: &[(f64, f64)]) -> Vec<u64> {
    let s = l.summary();
    let rounds = l.rounds();
    assert!(!rounds.is_empty(), "{s:#}\n{}", l.out.stderr);
    assert_eq!(s["rounds"].as_u64(), Some(rounds.len() as u64), "{s:#}");
    let (start, mine) = recompute(y0, &rounds);
    let mut violating = Vec::new();
    for (r, c) in rounds.iter().zip(&mine) {
        let k = r["round"].as_u64().expect("round");
        let got = &r["clearance"];
        for (key, want) in [
            ("min_consecutive", c.min_consecutive),
            ("max_consecutive", c.max_consecutive),
            ("min_any", c.min_any),
        ] {
            assert!(
                (f(&got[key]) - want).abs() < EPS,
                "round {k}: {key} recorded {} recomputed {want}",
                got[key]
            );
        }
        assert_eq!(
            r["safe"].as_bool(),
            Some(!c.unsafe_),
            "round {k}: the monitor's safe flag against {c:?}"
        );
        if c.unsafe_ {
            violating.push(k);
        }
    }
    assert!(
        !violating.is_empty(),
        "the scenario was meant to leave the safe set: {s:#}"
    );
    let m = &s["monitors"];
    assert_eq!(
        m["safety_violations"].as_u64(),
        Some(violating.len() as u64),
        "{m:#}"
    );
    // The first violating round: its pair (the closest two agents: the recorded pair must be at
    // the recomputed smallest distance, ties being decided by rounding), and that distance.
    let first = violating[0] as usize - 1;
    let rec = &rounds[first]["clearance"];
    let named = (
        rec["min_any_pair"][0].as_u64().expect("pair") as usize,
        rec["min_any_pair"][1].as_u64().expect("pair") as usize,
    );
    let named_d = pair_distance(y0, &rounds, first, named.0, named.1);
    assert!(
        (named_d - mine[first].min_any).abs() < EPS,
        "round {}: pair {named:?} at {named_d} m, the closest pair {:?} at {} m",
        first + 1,
        mine[first].pair,
        mine[first].min_any
    );
    // The run's worst distances (the start counts too) and the pair at the worst.
    let worst_any = start
        .iter()
        .map(|t| t.2)
        .chain(mine.iter().map(|c| c.min_any))
        .fold(f64::INFINITY, f64::min);
    let consecutive = |pick: fn(&Round) -> f64, fold: fn(f64, f64) -> f64, init: f64| {
        start
            .iter()
            .filter(|t| t.1 == t.0 + 1)
            .map(|t| t.2)
            .chain(mine.iter().map(pick))
            .fold(init, fold)
    };
    let worst_min = consecutive(|c| c.min_consecutive, f64::min, f64::INFINITY);
    let worst_max = consecutive(|c| c.max_consecutive, f64::max, 0.0);
    for (key, want) in [
        ("worst_min_any_m", worst_any),
        ("worst_min_consecutive_m", worst_min),
        ("worst_max_consecutive_m", worst_max),
    ] {
        assert!((f(&m[key]) - want).abs() < EPS, "{key}: {m:#} vs {want}");
    }
    // The final report says the same count.
    let line = format!("safety:               {} violating rounds", violating.len());
    assert!(l.out.stdout.contains(&line), "{}", l.out.stdout);
    violating
}

fn launch(tag: &str, scenario: &str, extra: &[&str]) -> Launched {
    Launched::run(tag, Some(scenario), extra, WATCHDOG)
}

#[test]
fn a_coarse_quantizer_with_exact_perception_is_caught_leaving_the_safe_set() {
    // a = 4: S_0 is empty (Remark 1); the radii of the cells are 1, 4, 16 m.
    let y0 = [(5.0, 180.0), (10.0, 170.0), (5.0, 190.0), (10.0, 185.0)];
    let l = launch(
        "m-coarse",
        &scenario(4.0, 6, 5.0, &y0, "model = \"exact\""),
        &[],
    );
    let v = assert_safety_monitor_agrees(&l, &y0);
    assert!(v.len() >= 2, "{v:?}");
}

#[test]
fn moving_from_the_raw_estimate_leaves_the_safe_set_where_moving_from_the_cell_does_not() {
    // A target near d_min (2.2 m snaps to 2.44 m), contract perception: inside every cell,
    // the estimate anywhere in the true cell.
    let y0 = [(2.6, 180.0), (3.2, 170.0), (2.6, 190.0), (3.2, 185.0)];
    let text = scenario(1.25, 16, 2.2, &y0, "model = \"contract\"");
    let cell = launch("m-cell", &text, &["--move-from", "cell"]);
    let s = cell.summary();
    assert_eq!(s["monitors"]["safety_violations"], 0, "{s:#}");
    let (_, mine) = recompute(&y0, &cell.rounds());
    assert!(mine.iter().all(|c| !c.unsafe_));
    let est = launch("m-est", &text, &["--move-from", "estimate"]);
    assert_eq!(est.summary()["scenario"]["swarm"]["followers"], 4);
    let v = assert_safety_monitor_agrees(&est, &y0);
    assert!(v[0] > 1, "the start is safe: {v:?}");
}

#[test]
fn a_large_lognormal_error_is_caught_leaving_the_safe_set_round_after_round() {
    let y0 = [(5.0, 180.0), (5.5, 170.0), (5.0, 190.0), (5.5, 185.0)];
    let text = scenario(
        1.25,
        16,
        5.0,
        &y0,
        "model = \"lognormal\"\nsigma_r0 = 0.5\nsigma_r_slope = 0.0\nsigma_theta_deg = 12.0",
    );
    let l = launch("m-logn", &text, &[]);
    let v = assert_safety_monitor_agrees(&l, &y0);
    assert!(v.len() >= 10, "{v:?}");
    // `continue` (the default) kept the run going after the first violation.
    assert!(l.rounds().len() as u64 > v[0], "{v:?}");
}

#[test]
fn a_target_near_d_min_with_a_small_lognormal_error_is_caught_leaving_the_safe_set() {
    // The target 2.5 m snaps to 2.44 m, 0.44 m from d_min = 2 m.
    let y0 = [(2.6, 180.0), (3.2, 170.0), (2.6, 190.0), (3.2, 185.0)];
    let text = scenario(
        1.25,
        16,
        2.5,
        &y0,
        "model = \"lognormal\"\nsigma_r0 = 0.1\nsigma_r_slope = 0.0\nsigma_theta_deg = 3.0",
    );
    let l = launch("m-near", &text, &[]);
    let v = assert_safety_monitor_agrees(&l, &y0);
    assert!(v[0] > 1 && v.len() >= 2, "{v:?}");
    // Every violation here is a distance at or below d_min, none at d_max.
    let (_, mine) = recompute(&y0, &l.rounds());
    assert!(mine.iter().all(|c| c.max_consecutive < D_MAX));
}

/// The cell `(k, s)` of a relative position, from the quantizer's definition.
fn cell_of(p: V2, a: f64, m: u32) -> (i64, i64) {
    let k = (len(p).ln() / a.ln()).round() as i64;
    let theta = p[1].atan2(p[0]).rem_euclid(std::f64::consts::TAU);
    let s = (theta / (std::f64::consts::TAU / f64::from(m))).round() as i64;
    (k, s.rem_euclid(i64::from(m)))
}

/// The contract monitor of a finished run agrees with the cells recomputed here from the
/// recorded true and perceived relative positions, estimate by estimate, and with its totals.
/// Returns (estimates, violations) found here.
fn assert_contract_monitor_agrees(l: &Launched, a: f64, m: u32) -> (u64, u64) {
    let s = l.summary();
    let rounds = l.rounds();
    let (mut estimates, mut violations) = (0u64, 0u64);
    for r in &rounds {
        let mut in_round = 0u64;
        for mv in r["movers"].as_array().expect("movers") {
            if mv["perceived"].is_null() {
                assert!(mv["contract_ok"].is_null(), "{mv}");
                continue;
            }
            estimates += 1;
            let truth = cell_of(xy(&mv["true_before"]), a, m);
            let seen = cell_of(xy(&mv["perceived"]), a, m);
            let cell = |c: &Value| (c["k"].as_i64().expect("k"), c["s"].as_i64().expect("s"));
            assert_eq!(cell(&mv["true_cell"]), truth, "{mv}");
            assert_eq!(cell(&mv["perceived_cell"]), seen, "{mv}");
            let ok = truth == seen;
            assert_eq!(mv["contract_ok"].as_bool(), Some(ok), "{mv}");
            in_round += u64::from(!ok);
        }
        assert_eq!(r["contract_violations"].as_u64(), Some(in_round), "{r}");
        violations += in_round;
    }
    let mon = &s["monitors"];
    assert_eq!(mon["estimates"].as_u64(), Some(estimates), "{mon:#}");
    assert_eq!(
        mon["contract_violations"].as_u64(),
        Some(violations),
        "{mon:#}"
    );
    (estimates, violations)
}

/// A `vision` run of two followers in the neighborhood environment with quantizer `a`, `m` and
/// the initial positions given as `[initial]` lines.
fn vision(a: f64, m: u32, initial: &str) -> String {
    format!(
        r#"name = "vision-contract"
seed = 11

[swarm]
followers = 2

[quantizer]
step_radius = {a}
sectors = {m}
omega = 0.6

[safety]
d_min = {D_MIN}
d_max = {D_MAX}

[formation]
shape = "line"
spacing_m = 5.0
heading_deg = 180.0

[initial]
{initial}

[perception]
model = "vision"

[environment]
kind = "neighborhood"

[run]
max_rounds = 100
round_timeout_ms = 20000
"#
    )
}

#[test]
fn a_vision_run_inside_its_contract_keeps_every_estimate_in_the_true_cell() {
    // Cells of a = 1.25, M = 16 are ±0.5 m and ±11° wide at 5 m; the drones start at cell
    // centres (and, moving from cell values, stay at them while the contract holds), where the
    // OpenCV pipeline's centimetre errors cannot leave the cell.
    let l = launch(
        "m-vis-in",
        &vision(1.25, 16, "positions = [{k = 8, s = 8}, {k = 6, s = 8}]"),
        &["--rounds", "6"],
    );
    assert_eq!(l.summary()["outcome"], "rounds-done", "{}", l.out.stderr);
    let (estimates, violations) = assert_contract_monitor_agrees(&l, 1.25, 16);
    // Every mover of every round had an estimate, and every one kept the contract.
    assert_eq!(estimates, 12);
    assert_eq!(violations, 0);
}

#[test]
fn a_vision_run_with_a_contract_tighter_than_its_errors_reports_the_violations() {
    // a = 1.001, M = 4096: cells of 5 mm and 0.09° (8 mm) at 5 m, smaller than the pipeline's
    // errors of a few millimetres from a position off the cell centre.
    let l = launch(
        "m-vis-tight",
        &vision(
            1.001,
            4096,
            "positions = [{r = 5.0, theta_deg = 180.0}, {r = 5.0, theta_deg = 180.0}]",
        ),
        &["--rounds", "6"],
    );
    assert_eq!(l.summary()["outcome"], "rounds-done", "{}", l.out.stderr);
    let (estimates, violations) = assert_contract_monitor_agrees(&l, 1.001, 4096);
    assert_eq!(estimates, 12);
    assert!(violations >= 6, "{violations} of {estimates}");
    let line = format!("perception contract:  {violations} violations in {estimates} estimates");
    assert!(l.out.stdout.contains(&line), "{}", l.out.stdout);
}
