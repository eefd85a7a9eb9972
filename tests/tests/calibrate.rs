//! End-to-end tests of `swarm calibrate`: the real binary renders, runs OpenCV and writes its
//! CSVs, `summary.json` and figures into a temp dir (small sample counts).

use std::path::Path;
use std::time::{Duration, Instant};
use swarm_e2e::{bin, finish, run, start};

const COLUMNS: [&str; 22] = [
    "index",
    "env",
    "fog",
    "seed",
    "altitude",
    "r",
    "theta",
    "x",
    "y",
    "r_hat",
    "theta_hat",
    "x_hat",
    "y_hat",
    "failure",
    "failure_detail",
    "keypoints_pred",
    "keypoints_cur",
    "matches",
    "inliers",
    "model",
    "millis",
    "fallback",
];

/// The rows of a calibration CSV as column -> value maps, after checking its header (the
/// documented columns, restated here on purpose) and that every line has every column.
fn read_csv(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let (header, rows) = swarm_e2e::read_csv(path);
    assert_eq!(header, COLUMNS, "header of {}", path.display());
    rows
}

fn num(row: &std::collections::HashMap<String, String>, col: &str) -> f64 {
    row[col]
        .parse()
        .unwrap_or_else(|_| panic!("column {col} = {:?} is not a number", row[col]))
}

fn opt(row: &std::collections::HashMap<String, String>, col: &str) -> Option<f64> {
    (!row[col].is_empty()).then(|| num(row, col))
}

/// The controller's order statistic, recomputed here: the ⌈p·n⌉-th smallest.
fn quantile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[k - 1]
}

fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

#[test]
fn calibrate_writes_a_row_per_sample_and_infers_the_contract_from_them() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("calib");
    let out_s = out.to_str().expect("utf-8 path");
    let done = run(
        &bin("swarm"),
        &[
            "calibrate",
            "--samples",
            "6",
            "--other-samples",
            "3",
            "--fog",
            "0,0.05",
            "--seed",
            "11",
            "--r-min",
            "3",
            "--r-max",
            "12",
            "--d-min",
            "2",
            "--d-max",
            "20",
            "--target",
            "5",
            "--out",
            out_s,
        ],
        Duration::from_secs(900),
    );
    assert!(done.status.success(), "stderr:\n{}", done.stderr);

    let clear = read_csv(&out.join("samples-neighborhood-fog0.csv"));
    let foggy = read_csv(&out.join("samples-neighborhood-fog0.05.csv"));
    assert_eq!((clear.len(), foggy.len()), (6, 3));
    for (rows, fog) in [(&clear, 0.0), (&foggy, 0.05)] {
        let mut idx: Vec<u64> = rows.iter().map(|r| num(r, "index") as u64).collect();
        idx.sort_unstable();
        assert_eq!(idx, (0..rows.len() as u64).collect::<Vec<_>>());
        for r in rows.iter() {
            assert_eq!(r["env"], "neighborhood");
            assert_eq!(num(r, "fog"), fog);
            assert_eq!(r["seed"], "11");
            let (d, t) = (num(r, "r"), num(r, "theta"));
            assert!((3.0..=12.0).contains(&d), "r = {d}");
            assert!((0.0..std::f64::consts::TAU).contains(&t), "theta = {t}");
            assert!((num(r, "x").hypot(num(r, "y")) - d).abs() < 1e-9);
            match opt(r, "r_hat") {
                Some(rh) => {
                    assert!(rh > 0.0 && r["failure"].is_empty(), "{r:?}");
                    assert!(opt(r, "theta_hat").is_some() && opt(r, "inliers").is_some());
                    assert!(
                        r["fallback"] == "true" || r["fallback"] == "false",
                        "an estimate says whether its model fell back: {r:?}"
                    );
                }
                None => {
                    assert!(
                        !r["failure"].is_empty() && !r["failure_detail"].is_empty(),
                        "a failed row names its reason: {r:?}"
                    );
                    assert!(r["fallback"].is_empty(), "no estimate, no fallback: {r:?}");
                }
            }
        }
    }
    // The same seed gives the same positions in every fog level.
    for r in foggy.iter() {
        let i = &r["index"];
        let c = clear.iter().find(|c| &c["index"] == i).expect("same index");
        assert_eq!(
            (num(c, "r"), num(c, "theta")),
            (num(r, "r"), num(r, "theta"))
        );
    }

    let s = summary(&out);
    let g0 = &s["groups"][0];
    let failed = clear.iter().filter(|r| r["r_hat"].is_empty()).count();
    assert_eq!(g0["samples"], 6);
    let fallbacks = clear.iter().filter(|r| r["fallback"] == "true").count();
    assert_eq!(
        g0["fallbacks"].as_u64(),
        Some(fallbacks as u64),
        "summary.json counts the CSV's fallbacks"
    );
    let estimated = clear.len() - clear.iter().filter(|r| r["r_hat"].is_empty()).count();
    let line = format!("model fallbacks: {fallbacks} of {estimated} estimates");
    assert!(
        done.stdout.contains(&line),
        "the report counts the fallbacks ({line}):\n{}",
        done.stdout
    );
    assert_eq!(g0["failed"].as_u64(), Some(failed as u64));
    assert_eq!(
        g0["unusable"]["failed_estimate"].as_u64(),
        Some(failed as u64)
    );
    let errs: Vec<f64> = clear
        .iter()
        .filter_map(|r| opt(r, "r_hat").map(|rh| (rh / num(r, "r")).ln().abs()))
        .collect();
    assert!(
        !errs.is_empty(),
        "at 3..12 m in clear weather some estimates succeed"
    );
    for (k, p) in [(0, 0.99), (1, 0.90)] {
        let c = &g0["contracts"][k];
        assert_eq!(c["p"].as_f64(), Some(p));
        let a = c["a_p"].as_f64().expect("a_p");
        let expected = (2.0 * quantile(errs.clone(), p)).exp();
        assert!(
            (a - expected).abs() < 1e-9 * expected,
            "a_{p} = {a}, recomputed {expected}"
        );
        // Remark 1 recomputed: S_0 = (I(2) - I(5), I(20) - I(5)) must hold an integer.
        let i = |d: f64| (d.ln() / a.ln()).round() as i64;
        let (lo, hi) = (i(2.0) - i(5.0), i(20.0) - i(5.0));
        assert_eq!(c["remark1"]["s0_interval"], serde_json::json!([lo, hi]));
        assert_eq!(c["remark1"]["s0_nonempty"].as_bool(), Some(hi - lo >= 2));
    }
    assert!(
        done.stdout.contains("S_0") && done.stdout.contains("a_p"),
        "the report names the contract and Remark 1:\n{}",
        done.stdout
    );
    for f in [
        "calib-fig4-neighborhood-fog0.png",
        "calib-fig4-neighborhood-fog0.svg",
        "calib-fig6-fog.png",
        "calib-fig6-fog.svg",
        "calib-fig7-a-vs-fog.png",
        "calib-fig7-a-vs-fog.svg",
        "calib-fig5-matches.png",
    ] {
        let bytes = std::fs::read(out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        if f.ends_with(".png") {
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f} is a PNG");
        } else {
            assert!(
                String::from_utf8_lossy(&bytes).contains("<svg"),
                "{f} is an SVG"
            );
        }
    }
}

#[test]
fn a_killed_calibration_leaves_a_valid_csv_of_the_rows_it_finished() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("calib");
    let out_s = out.to_str().expect("utf-8 path");
    let csv = out.join("samples-neighborhood-fog0.csv");
    let child = start(
        &bin("swarm"),
        &[
            "calibrate",
            "--samples",
            "5000",
            "--seed",
            "3",
            "--out",
            out_s,
        ],
    );
    let deadline = Instant::now() + Duration::from_secs(600);
    let rows_on_disk = || {
        std::fs::read_to_string(&csv)
            .map(|t| t.lines().count().saturating_sub(1))
            .unwrap_or(0)
    };
    while rows_on_disk() < 3 {
        assert!(
            Instant::now() < deadline,
            "no 3 rows on disk within 10 minutes"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut child = child;
    child.kill().expect("SIGKILL"); // std's kill is SIGKILL on Unix
    let done = finish(child, Duration::from_secs(30));
    assert!(!done.status.success(), "killed mid-way");

    let rows = read_csv(&csv);
    assert!(rows.len() >= 3 && rows.len() < 5000, "{} rows", rows.len());
    let text = std::fs::read_to_string(&csv).expect("csv");
    assert!(text.ends_with('\n'), "the last row is complete");
    let mut idx: Vec<u64> = rows.iter().map(|r| num(r, "index") as u64).collect();
    idx.sort_unstable();
    idx.dedup();
    assert_eq!(idx.len(), rows.len(), "no row is written twice");

    // The finished rows are a data set on their own: re-plot them.
    let replot = run(
        &bin("swarm"),
        &[
            "calibrate",
            "--replot",
            "--no-fig5",
            "--seed",
            "3",
            "--out",
            out_s,
        ],
        Duration::from_secs(120),
    );
    assert!(replot.status.success(), "stderr:\n{}", replot.stderr);
    assert_eq!(
        summary(&out)["groups"][0]["samples"].as_u64(),
        Some(rows.len() as u64)
    );
}

#[test]
fn a_fog_level_out_of_range_is_rejected_by_name() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("calib");
    let done = run(
        &bin("swarm"),
        &[
            "calibrate",
            "--fog",
            "0,2",
            "--samples",
            "1",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(done.status.code(), Some(2), "stderr:\n{}", done.stderr);
    assert!(done.stderr.contains("--fog 2"), "{}", done.stderr);
    assert!(!out.exists(), "nothing is written for bad input");
}
