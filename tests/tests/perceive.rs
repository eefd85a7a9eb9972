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

/// `swarm perceive`'s estimate `(dx, dy)` in metres from its JSON.
fn dxdy(v: &serde_json::Value) -> (f64, f64) {
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    (f("dx"), f("dy"))
}

/// Two frames rendered by `swarm render` with tilted cameras (the predecessor at the origin
/// pitched 5° nose up, the current drone at (6, 2) m rolled −4° and pitched 2°): without the
/// attitudes `perceive` is off by about `altitude · tan(tilt)`; given the IMU's attitudes it
/// de-rotates the matched points and recovers the true offset. An attitude beyond ±30° is an
/// error naming its option.
#[test]
fn perceive_with_the_cameras_attitudes_undoes_the_tilt_of_rendered_frames() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (pred, cur) = (tmp.path().join("pred.png"), tmp.path().join("cur.png"));
    let (pred_s, cur_s) = (pred.to_str().expect("utf-8"), cur.to_str().expect("utf-8"));
    for (x, y, roll, pitch, out) in [("0", "0", "0", "5", pred_s), ("6", "2", "-4", "2", cur_s)] {
        let args = [
            "render",
            "--x",
            x,
            "--y",
            y,
            "--roll-deg",
            roll,
            "--pitch-deg",
            pitch,
            "--output",
            out,
        ];
        let o = run(&bin("swarm"), &args, LIMIT);
        assert!(o.status.success(), "swarm {args:?}: {}", o.stderr);
    }
    let estimate = |extra: &[&str]| {
        let mut args = vec!["perceive", pred_s, cur_s, "--altitude", "12", "--json"];
        args.extend_from_slice(extra);
        let o = run(&bin("swarm"), &args, LIMIT);
        assert!(o.status.success(), "swarm {args:?}: {}", o.stderr);
        let v: serde_json::Value = serde_json::from_str(&o.stdout).expect("JSON");
        v
    };
    let error = |v: &serde_json::Value| {
        let (dx, dy) = dxdy(v);
        (dx - 6.0).hypot(dy - 2.0)
    };
    let level = estimate(&[]);
    assert!(level["attitudes_deg"].is_null(), "{level}");
    let imu = [
        "--pred-pitch-deg",
        "5",
        "--cur-roll-deg",
        "-4",
        "--cur-pitch-deg",
        "2",
    ];
    let tilted = estimate(&imu);
    assert_eq!(tilted["attitudes_deg"]["cur"]["roll"], -4.0, "{tilted}");
    // Measured: 1.18 m level, 0.004 m de-rotated.
    assert!(
        error(&level) > 0.6,
        "level cameras assumed: {}",
        error(&level)
    );
    assert!(error(&tilted) < 0.05, "de-rotated: {}", error(&tilted));

    let o = run(
        &bin("swarm"),
        &[
            "perceive",
            pred_s,
            cur_s,
            "--altitude",
            "12",
            "--cur-roll-deg",
            "31",
        ],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(2), "{}", o.stderr);
    assert!(
        o.stderr
            .contains("--cur-roll-deg 31: expected a finite angle within ±30 degrees"),
        "{}",
        o.stderr
    );
}

/// `--wire-bytes`: what a round between two hosts would send instead of the predecessor's
/// frame. On rendered frames the packet is `28 + 40·n` bytes for ORB's `n` keypoints (the
/// layout of `vision::pipeline::wire`), a small part of the 921,600-byte frame, and the estimate
/// from the decoded packet is the frames' own, bit for bit.
#[test]
fn wire_bytes_reports_the_feature_packet_against_the_frame_and_the_same_estimate() {
    let tmp = tempfile::tempdir().expect("tempdir");
    for (env, detector, per_keypoint) in [
        ("neighborhood", "orb", 40),
        ("karst", "orb", 40),
        ("mountains", "akaze", 69),
    ] {
        let (pred, cur) = (
            tmp.path().join(format!("{env}-pred.png")),
            tmp.path().join(format!("{env}-cur.png")),
        );
        let (pred_s, cur_s) = (pred.to_str().expect("utf-8"), cur.to_str().expect("utf-8"));
        for (x, y, out) in [("0", "0", pred_s), ("4", "3", cur_s)] {
            let args = ["render", "--env", env, "--x", x, "--y", y, "--output", out];
            let o = run(&bin("swarm"), &args, LIMIT);
            assert!(o.status.success(), "swarm {args:?}: {}", o.stderr);
        }
        let args = [
            "perceive",
            pred_s,
            cur_s,
            "--altitude",
            "12",
            "--detector",
            detector,
            "--wire-bytes",
            "--json",
        ];
        let o = run(&bin("swarm"), &args, LIMIT);
        assert!(o.status.success(), "swarm {args:?}: {}", o.stderr);
        let v: serde_json::Value = serde_json::from_str(&o.stdout).expect("JSON");
        let w = &v["wire"];
        let n = w["keypoints"].as_u64().expect("keypoints");
        assert_eq!(n, v["diagnostics"]["keypoints_pred"].as_u64().expect("kp"));
        assert_eq!(
            w["packet_bytes"].as_u64(),
            Some(28 + per_keypoint * n),
            "{env}: {w}"
        );
        assert_eq!(w["frame_bytes"].as_u64(), Some(640 * 480 * 3), "{env}: {w}");
        assert!(
            w["packet_bytes"].as_u64().expect("bytes") * 5 < 640 * 480 * 3,
            "{env}: {w}"
        );
        assert_eq!(w["same_estimate"], true, "{env} {detector}: {w}");

        let text = run(&bin("swarm"), &args[..args.len() - 1], LIMIT);
        assert!(text.status.success(), "{}", text.stderr);
        assert!(
            text.stdout.contains(&format!(
                "wire: the predecessor's {n} features are {} bytes against its 921600-byte frame",
                w["packet_bytes"]
            )) && text
                .stdout
                .contains("estimate from the decoded packet identical"),
            "{}",
            text.stdout
        );
    }
}
