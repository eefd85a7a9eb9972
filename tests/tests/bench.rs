//! End-to-end tests of `swarm bench`: the real binary on small swarms, its CSV, JSON and plot.

use std::collections::HashMap;
use std::path::Path;
use std::time::Duration;
use swarm_e2e::{Finished, bin, json_file, run};

/// The rows of a CSV file written by `swarm bench`.
fn read_csv(path: &Path) -> Vec<HashMap<String, String>> {
    swarm_e2e::read_csv(path).1
}

fn num(row: &HashMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|e| panic!("column {key} = {:?}: {e}", row[key]))
}

/// Theorem 3 for the embedded default scenario (a = 1.25, M = 16, d_min = 2, d_max = 20),
/// computed here independently: Δ = max(I(20) - I(2), M - 1).
fn theorem3(n: f64) -> f64 {
    let index = |r: f64| (r.ln() / 1.25f64.ln()).round();
    let delta = (index(20.0) - index(2.0)).max(15.0);
    delta * delta / 8.0 * n * (n * n - 1.0) * (n - 1.0) / 4.0
}

/// The bound proven for the swarm on the same scenario: `B(Δ_r) + B(Δ_θ)`, Δ_r = I(20) - I(2)
/// = 10, Δ_θ = M - 1 = 15.
fn theorem3_proven(n: f64) -> f64 {
    let index = |r: f64| (r.ln() / 1.25f64.ln()).round();
    let dr = index(20.0) - index(2.0);
    (dr * dr + 15.0 * 15.0) / 8.0 * n * (n * n - 1.0) * (n - 1.0) / 4.0
}

fn bench(out: &Path, extra: &[&str]) -> Finished {
    let out_s = out.display().to_string();
    let mut args = vec!["bench", "--out", &out_s, "--quiet"];
    args.extend_from_slice(extra);
    run(&bin("swarm"), &args, Duration::from_secs(600))
}

/// Runs `swarm bench` into `out`, which must succeed, and returns its output and the rows of
/// its `bench.csv`.
fn bench_rows(out: &Path, extra: &[&str]) -> (Finished, Vec<HashMap<String, String>>) {
    let f = bench(out, extra);
    assert!(f.status.success(), "stderr:\n{}", f.stderr);
    let rows = read_csv(&out.join("bench.csv"));
    (f, rows)
}

/// Small swarms inside the guarantees, seed 11.
const SMALL_INSIDE: [&str; 8] = [
    "--n",
    "2,3,4",
    "--trials",
    "4000",
    "--seed",
    "11",
    "--variant",
    "inside",
];

#[test]
fn small_swarms_agree_with_the_verifier_and_the_bound_column_is_theorem_3() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("b");
    let (f, rows) = bench_rows(&out, &SMALL_INSIDE);
    assert_eq!(rows.len(), 3, "{rows:?}");
    for (row, n) in rows.iter().zip([2.0, 3.0, 4.0]) {
        assert_eq!(row["mode"], "simulate");
        assert_eq!(row["variant"], "inside");
        assert_eq!(num(row, "n"), n);
        assert_eq!(num(row, "trials"), 4000.0);
        assert_eq!(num(row, "seed"), 11.0);
        // The bound column is Theorem 3's formula, and applies (every draw is guaranteed);
        // for N = 2 it is the exact worst case of the deterministic one-pair chain (the
        // transcribed formula gives less than the 1 step z = (1, -1) takes).
        let bound = num(row, "bound_theorem3");
        let proven = num(row, "bound_proven");
        if n == 2.0 {
            assert_eq!(bound, proven, "N 2");
            assert!((1.0..=4.0).contains(&bound), "N 2: {bound}");
            assert!(num(row, "mean") <= bound, "N 2: {row:?}");
        } else {
            assert!(
                (bound - theorem3(n)).abs() <= 1e-9 * bound,
                "N {n}: {bound}"
            );
            assert!(
                (proven - theorem3_proven(n)).abs() <= 1e-9 * proven,
                "N {n}: {proven}"
            );
        }
        assert_eq!(row["bound_applies"], "true");
        assert_eq!(num(row, "frac_guaranteed"), 1.0);
        assert_eq!(num(row, "frac_target"), 1.0);
        // The simulated mean agrees with the exact expectation within 4 standard errors.
        let (mean, se, exact) = (num(row, "mean"), num(row, "se"), num(row, "exact"));
        assert!(se > 0.0);
        assert!(
            (mean - exact).abs() <= 4.0 * se,
            "N {n}: mean {mean} ± {se}, exact {exact}"
        );
        assert!((num(row, "exact_z") - (mean - exact) / se).abs() < 1e-6);
        assert!(mean < bound);
        assert!(num(row, "median") <= num(row, "p95"));
        assert!(num(row, "p95") <= num(row, "max"));
    }
    // N = 2 by hand: E[T] = 72/49 (see bench::exact's unit test).
    assert!((num(&rows[0], "exact") - 72.0 / 49.0).abs() < 1e-9);

    let json = json_file(&out.join("bench.json"));
    assert_eq!(json["seed"], 11);
    assert_eq!(json["rows"].as_array().map(Vec::len), Some(3));
    assert_eq!(
        json["rows"][2]["trials"].as_array().map(Vec::len),
        Some(4000)
    );
    assert!(
        json["fits"][0]["mean"]["slope"]
            .as_f64()
            .is_some_and(|s| s > 0.0)
    );
    let png = std::fs::read(out.join("bench.png")).expect("bench.png");
    assert!(png.starts_with(b"\x89PNG"), "not a PNG");
    let svg = std::fs::read_to_string(out.join("bench.svg")).expect("bench.svg");
    assert!(svg.contains("<svg") && svg.contains("Theorem 3"));
    assert!(
        svg.contains("proven for the swarm"),
        "the plot draws the proven bound"
    );
    assert!(f.stdout.contains("fitted exponent"), "{}", f.stdout);

    // The same seed reproduces every trial.
    let again = dir.path().join("again");
    let (_, rows2) = bench_rows(&again, &SMALL_INSIDE);
    for (a, b) in rows.iter().zip(&rows2) {
        for key in ["mean", "median", "p95", "max", "exact"] {
            assert_eq!(a[key], b[key], "{key}");
        }
    }
}

#[test]
fn the_outside_variant_reports_trials_that_never_converge() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("b");
    let (_, rows) = bench_rows(
        &out,
        &[
            "--n",
            "4,8",
            "--trials",
            "300",
            "--seed",
            "5",
            "--variant",
            "outside",
        ],
    );
    assert_eq!(rows.len(), 2);
    for row in &rows {
        assert_eq!(row["variant"], "outside");
        assert_eq!(row["bound_applies"], "false");
        assert!(num(row, "frac_guaranteed") < 0.5);
        // Most wide, non-zero-sum initial states end in an equilibrium, not the target.
        assert!(num(row, "frac_equilibrium") > 0.5, "{row:?}");
        let total = num(row, "frac_target")
            + num(row, "frac_equilibrium")
            + num(row, "frac_not_converged_budget");
        assert!((total - 1.0).abs() < 1e-9);
        assert!(row["exact"].is_empty());
    }
}

#[test]
fn launched_swarms_converge_at_the_round_the_z_system_predicts() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("b");
    let (_, rows) = bench_rows(
        &out,
        &[
            "--mode",
            "both",
            "--n",
            "2,3",
            "--trials",
            "200",
            "--launch-trials",
            "2",
            "--perception",
            "exact",
            "--variant",
            "inside",
            "--seed",
            "3",
            "--agent-bin",
            &bin("agent").display().to_string(),
        ],
    );
    let launched: Vec<_> = rows.iter().filter(|r| r["mode"] == "launch").collect();
    assert_eq!(launched.len(), 2, "{rows:?}");
    for row in launched {
        assert_eq!(num(row, "trials"), 2.0);
        assert_eq!(row["perception"], "exact");
        assert_eq!(num(row, "frac_target"), 1.0);
        assert_eq!(num(row, "replay_agree"), 1.0, "{row:?}");
        // Same seeds as the simulate row: the same initial states and pairs, the same steps.
        assert_eq!(num(row, "simulate_agree"), 1.0, "{row:?}");
        assert_eq!(num(row, "contract_violations"), 0.0);
        assert_eq!(num(row, "safety_violations"), 0.0);
        assert!(num(row, "wall_per_round_ms") > 0.0);
        // Beside the simulate row of the same N, same bound and exact value.
        let sim = rows
            .iter()
            .find(|r| r["mode"] == "simulate" && r["n"] == row["n"])
            .expect("a simulate row of the same N");
        assert_eq!(sim["bound_theorem3"], row["bound_theorem3"]);
        assert_eq!(sim["exact"], row["exact"]);
    }
    // Each launched trial left its recording.
    let runs = std::fs::read_dir(out.join("launch"))
        .expect("launch folder")
        .count();
    assert_eq!(runs, 4);
}

#[test]
fn a_bad_size_is_an_error_naming_the_argument() {
    let dir = tempfile::tempdir().expect("temp dir");
    let f = bench(&dir.path().join("b"), &["--n", "1,4"]);
    assert_eq!(f.status.code(), Some(2));
    assert!(f.stderr.contains("--n 1"), "{}", f.stderr);
}

#[test]
fn the_schedule_study_writes_flight_time_and_steps_per_schedule_with_the_factor() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("flight");
    let f = bench(
        &out,
        &[
            "--schedule",
            "sequential,parallel",
            "--n",
            "4,24",
            "--trials",
            "6",
            "--seed",
            "5",
        ],
    );
    assert!(f.status.success(), "stderr:\n{}", f.stderr);
    let rows = read_csv(&out.join("flight.csv"));
    let get = |n: &str, s: &str| {
        rows.iter()
            .find(|r| r["n"] == n && r["schedule"] == s)
            .unwrap_or_else(|| panic!("no row N = {n} {s}: {rows:?}"))
    };
    for n in ["4", "24"] {
        for s in ["sequential", "parallel"] {
            assert_eq!(get(n, s)["converged"], "6", "N = {n} {s}");
        }
    }
    // Four followers: three pairs, never two 3 apart, and the parallel sampler's single pick is
    // the sequential draw: the same trials exactly.
    assert_eq!(
        get("4", "sequential")["mean_flight_s"],
        get("4", "parallel")["mean_flight_s"]
    );
    assert_eq!(get("4", "parallel")["factor"], "1.0000");
    // 24 followers: several pairs per round, fewer rounds than steps, less time in the air.
    let p = get("24", "parallel");
    assert!(num(p, "mean_rounds") * 3.0 < num(p, "mean_steps"), "{p:?}");
    assert!(num(p, "factor") > 1.5, "{p:?}");
    assert!(
        (num(p, "factor")
            - num(get("24", "sequential"), "mean_flight_s") / num(p, "mean_flight_s"))
        .abs()
            < 1e-3
    );
    let j = json_file(&out.join("flight.json"));
    assert_eq!(j["fits"].as_array().map(Vec::len), Some(2), "{j:#}");
    assert!(f.stdout.contains("fitted slope (parallel)"), "{}", f.stdout);
    for name in ["flight.png", "flight.svg"] {
        assert!(
            std::fs::metadata(out.join(name))
                .map(|m| m.len() > 1000)
                .unwrap_or(false),
            "{name}"
        );
    }
}

#[test]
fn the_schedule_study_runs_async_beside_the_others_and_every_schedule_reaches_1024() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("flight3");
    let f = bench(
        &out,
        &[
            "--schedule",
            "sequential,parallel,async",
            "--n",
            "4,24",
            "--trials",
            "6",
            "--seed",
            "5",
        ],
    );
    assert!(f.status.success(), "stderr:\n{}", f.stderr);
    let rows = read_csv(&out.join("flight.csv"));
    let get = |n: &str, s: &str| {
        rows.iter()
            .find(|r| r["n"] == n && r["schedule"] == s)
            .unwrap_or_else(|| panic!("no row N = {n} {s}: {rows:?}"))
    };
    for n in ["4", "24"] {
        let a = get(n, "async");
        assert_eq!(a["converged"], "6", "{a:?}");
        // No rounds, dropped ticks counted, factor = sequential / async flight time.
        assert_eq!(a["mean_rounds"], "", "{a:?}");
        assert!(num(a, "mean_contention") > 0.0, "{a:?}");
        let expect = num(get(n, "sequential"), "mean_flight_s") / num(a, "mean_flight_s");
        assert!((num(a, "factor") - expect).abs() < 1e-3, "{a:?}");
        assert_eq!(get(n, "sequential")["mean_contention"], "0.000");
    }
    // 24 followers: async flies less than sequential.
    assert!(num(get("24", "async"), "factor") > 1.0, "{rows:?}");
    let j = json_file(&out.join("flight.json"));
    assert_eq!(j["fits"].as_array().map(Vec::len), Some(3), "{j:#}");
    assert_eq!(
        j["factors_async"].as_array().map(Vec::len),
        Some(2),
        "{j:#}"
    );
    assert_eq!(j["tick_hz"], 2.0);
    assert!(f.stdout.contains("fitted slope (async)"), "{}", f.stdout);

    // N = 1024 with every schedule, on a budget of 5000 steps (convergence takes ~4e8).
    let big = dir.path().join("flight1024");
    let f = bench(
        &big,
        &[
            "--schedule",
            "sequential,parallel,async",
            "--n",
            "1024",
            "--trials",
            "1",
            "--max-steps",
            "5000",
        ],
    );
    assert!(f.status.success(), "stderr:\n{}", f.stderr);
    let rows = read_csv(&big.join("flight.csv"));
    assert_eq!(rows.len(), 3, "{rows:?}");
    for r in &rows {
        assert_eq!(r["n"], "1024");
        assert_eq!(r["converged"], "0", "{r:?}");
        assert!(
            num(r, "mean_steps") >= 5000.0 && num(r, "mean_flight_s") > 0.0,
            "{r:?}"
        );
    }
}

/// The horizontal black segments 14 px long in an SVG: the error bars' caps (the axes' ticks
/// are 5 px, the legend's sample is one path of six points).
fn error_bar_caps(svg: &str) -> usize {
    svg.split("<polyline")
        .skip(1)
        .filter(|p| p.contains(r##"stroke="#000000" stroke-width="1""##))
        .filter_map(|p| p.split("points=\"").nth(1)?.split('"').next())
        .filter(|pts| {
            let xy: Vec<(i64, i64)> = pts
                .split_whitespace()
                .filter_map(|q| {
                    let (x, y) = q.split_once(',')?;
                    Some((x.parse().ok()?, y.parse().ok()?))
                })
                .collect();
            xy.len() == 2 && xy[0].1 == xy[1].1 && (xy[1].0 - xy[0].0).abs() == 14
        })
        .count()
}

#[test]
fn the_bench_plot_draws_a_standard_error_bar_on_every_measured_mean() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("b");
    let args = [
        "--n",
        "2,3,4,8",
        "--trials",
        "64",
        "--seed",
        "11",
        "--variant",
        "inside",
    ];
    let (_, rows) = bench_rows(&out, &args);
    let with_se = rows.iter().filter(|r| num(r, "se") > 0.0).count();
    assert_eq!(with_se, 4, "{rows:?}");
    let svg = std::fs::read_to_string(out.join("bench.svg")).expect("bench.svg");
    assert!(
        svg.contains("error bars: mean ± 1 standard error (std / √trials)"),
        "the legend does not say what the error bars are"
    );
    // Two caps per bar, one bar per row with a standard error.
    assert_eq!(error_bar_caps(&svg), 2 * with_se);
}

#[test]
fn the_wind_study_writes_its_table_rows_and_plot_and_calibrates_a_margin() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("wind");
    let f = bench(
        &out,
        &[
            "--wind",
            "0,6",
            "--gains",
            "3",
            "--trials",
            "2",
            "--seed",
            "1",
            "--wind-max-rounds",
            "200",
            "--set",
            "swarm.followers=4",
            "--set",
            "perception.use_attitude=true",
        ],
    );
    assert!(f.status.success(), "stderr:\n{}", f.stderr);
    let rows = read_csv(&out.join("wind.csv"));
    assert_eq!(rows.len(), 4, "2 winds x 1 gain x 2 trials");
    for r in &rows {
        assert_eq!(r["guaranteed"], "true", "{r:?}");
        assert_eq!(r["contract_violations"], "0", "de-rotated estimates: {r:?}");
        assert!(
            num(r, "max_path_error_m") > 0.0 && num(r, "max_tilt_deg") > 0.0,
            "{r:?}"
        );
    }
    let calm: f64 = rows
        .iter()
        .filter(|r| r["wind_mps"] == "0")
        .map(|r| num(r, "max_path_error_m"))
        .fold(0.0, f64::max);
    let windy: f64 = rows
        .iter()
        .filter(|r| r["wind_mps"] == "6")
        .map(|r| num(r, "max_path_error_m"))
        .fold(0.0, f64::max);
    assert!(
        windy > calm,
        "gusts move the drones off their paths: {windy} vs {calm}"
    );
    let doc = json_file(&out.join("wind.json"));
    let m = &doc["margins"][0];
    assert_eq!(m["wind_mps"], 6.0);
    let even = rows
        .iter()
        .filter(|r| r["wind_mps"] == "6" && r["trial"] == "0")
        .map(|r| num(r, "max_path_error_m"))
        .fold(0.0, f64::max);
    let e = m["tracking_error_m"].as_f64().expect("margin");
    assert!((e - 1.25 * even).abs() < 1e-5, "{e} vs 1.25 x {even}");
    assert!(f.stdout.contains("| 6 | 3 | 2/2 |"), "{}", f.stdout);
    let png = std::fs::metadata(out.join("wind.png")).expect("wind.png");
    assert!(png.len() > 10_000);
    // A wind out of range is refused by name.
    let bad = bench(&out, &["--wind", "70"]);
    assert_eq!(bad.status.code(), Some(2), "{}", bad.stderr);
    assert!(
        bad.stderr
            .contains("--wind 70: expected wind speeds in [0, 60] m/s"),
        "{}",
        bad.stderr
    );
}
