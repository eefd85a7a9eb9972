//! End-to-end tests of `swarm perceive` on real photographs (the Oxford graffiti wall of the
//! Debian package `opencv-doc`: a planar scene with strong perspective, the second photo turned
//! about 20°): the automatic model choice falls back to the homography when the essential matrix
//! it chose first is rejected, and the JSON says which model was used and why the first failed.
//! The estimate itself is checked against the data set's ground-truth homography in
//! `vision/tests/real_photo.rs`.

use std::time::Duration;
use swarm_e2e::{bin, run};

const GRAF1: &str = "/usr/share/doc/opencv-doc/examples/data/graf1.png";
const GRAF3: &str = "/usr/share/doc/opencv-doc/examples/data/graf3.png";
const LIMIT: Duration = Duration::from_secs(120);

/// `swarm perceive graf1 graf3 --altitude 10 extra...`: (exit success, stdout, stderr).
fn perceive(extra: &[&str]) -> (bool, String, String) {
    let mut args = vec!["perceive", GRAF1, GRAF3, "--altitude", "10"];
    args.extend_from_slice(extra);
    let out = run(&bin("swarm"), &args, LIMIT);
    (out.status.success(), out.stdout, out.stderr)
}

fn json(extra: &[&str]) -> serde_json::Value {
    let mut args = extra.to_vec();
    args.push("--json");
    let (ok, stdout, stderr) = perceive(&args);
    assert!(ok, "swarm perceive {args:?} failed: {stderr}");
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("not JSON ({e}): {stdout}"))
}

#[test]
fn auto_reports_the_fallback_from_the_rejected_essential_matrix_to_the_homography() {
    let rotation = ["--cur-heading", "20", "--free-rotation"];
    // The essential matrix alone is rejected: what `--model auto` used to report.
    let (ok, _, stderr) = perceive(&[&rotation[..], &["--model", "essential"]].concat());
    assert!(!ok, "the essential matrix alone fails on the wall");
    assert!(
        stderr.contains(
            "degenerate essential geometry: the triangulated points give no ground depth"
        ),
        "{stderr}"
    );

    let homography = json(&[&rotation[..], &["--model", "homography"]].concat());
    assert_eq!(homography["diagnostics"]["model"], "homography");
    assert_eq!(homography["diagnostics"]["fallback"], false);
    assert!(
        homography["diagnostics"]["rejected"].is_null(),
        "{homography}"
    );

    let auto = json(&rotation);
    let d = &auto["diagnostics"];
    assert!(
        d["homography_score_ratio"].as_f64().expect("R_H") <= 0.45,
        "the score ratio chose the essential matrix first: {d}"
    );
    assert_eq!(d["model"], "homography", "{d}");
    assert_eq!(d["fallback"], true, "{d}");
    assert_eq!(
        d["rejected"],
        serde_json::json!({"model": "essential", "check": "degenerate", "reason": "no_ground_depth"})
    );
    // The fallback gives the homography's own estimate.
    for key in ["dx", "dy", "r", "theta"] {
        assert_eq!(auto[key], homography[key], "{key}");
    }
}

#[test]
fn with_level_rotation_the_default_path_falls_back_too_and_says_so_in_text() {
    // The runtime's options (rotation fixed to the headings'), SIFT, 22° given.
    let (ok, stdout, stderr) = perceive(&["--cur-heading", "22", "--detector", "sift"]);
    assert!(ok, "auto falls back to the homography: {stderr}");
    assert!(stdout.contains("model homography"), "{stdout}");
    assert!(
        stdout.contains("fallback: essential rejected (degenerate geometry: the triangulated points give no ground depth), so the homography was used"),
        "{stdout}"
    );
}

#[test]
fn when_both_models_are_rejected_the_error_names_both_reasons() {
    // -20° given while the wall turned +20°: the homography's yaw contradicts the headings.
    let (ok, stdout, stderr) = perceive(&["--cur-heading", "-20"]);
    assert!(!ok, "no model fits -20°: {stdout}");
    assert!(
        stderr.contains("no model gave an estimate: essential rejected (degenerate geometry: the triangulated points give no ground depth), then homography rejected (degenerate geometry: estimated relative yaw 20.7° contradicts the headings' -20.0°)"),
        "{stderr}"
    );
}
