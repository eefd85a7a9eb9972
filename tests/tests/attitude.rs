//! End-to-end: a launched `vision` run with `[swarm] attitude_sigma_deg` renders tilted frames,
//! carries each frame's attitude in its header to the successor and records both attitudes in
//! `frames.jsonl`; with `[perception] use_attitude = true` the follower de-rotates by them and
//! its estimates are far closer to the truth. Real `swarm` and `agent` processes.

use serde_json::Value;
use std::time::Duration;
use swarm_e2e::{Launched, Scenario};

const WATCHDOG: Duration = Duration::from_secs(300);

/// Launches 2 followers with `vision` perception, cameras tilted with σ = 3° and `use_attitude`,
/// recording every round's frames, for 4 rounds; returns the launch and its frame records.
fn tilted_run(tag: &str, use_attitude: bool) -> (Launched, Vec<Value>) {
    let text = Scenario::line("tilt", 11, 2)
        .perception(&format!(
            "model = \"vision\"\nuse_attitude = {use_attitude}"
        ))
        .environment("neighborhood")
        .round_timeout_ms(20_000)
        .extra("frames_every = 1")
        .toml()
        .replace(
            "speed_mps = 5.0\n",
            "speed_mps = 5.0\nattitude_sigma_deg = 3.0\n",
        );
    assert!(text.contains("attitude_sigma_deg = 3.0"), "{text}");
    let l = Launched::run(tag, Some(&text), &["--rounds", "4"], WATCHDOG);
    let s = l.summary();
    assert_eq!(s["outcome"], "rounds-done", "{s:#}\n{}", l.out.stderr);
    let frames = std::fs::read_to_string(l.out_dir().join("frames.jsonl")).expect("frames.jsonl");
    let records: Vec<Value> = frames
        .lines()
        .map(|line| serde_json::from_str(line).expect("a frame record"))
        .collect();
    (l, records)
}

fn attitude(r: &Value, key: &str) -> [f64; 2] {
    let a = r[key].as_array().unwrap_or_else(|| panic!("{key} in {r}"));
    [a[0].as_f64().expect("roll"), a[1].as_f64().expect("pitch")]
}

/// Mean distance (m) of the recorded estimates from the truth, and how many there were.
fn mean_error(records: &[Value]) -> (f64, usize) {
    let errs: Vec<f64> = records
        .iter()
        .filter(|r| r["estimate"].is_array())
        .map(|r| {
            let (e, t) = (&r["estimate"], &r["truth"]);
            (e[0].as_f64().expect("x") - t[0].as_f64().expect("x"))
                .hypot(e[1].as_f64().expect("y") - t[1].as_f64().expect("y"))
        })
        .collect();
    (
        errs.iter().sum::<f64>() / errs.len().max(1) as f64,
        errs.len(),
    )
}

#[test]
fn tilted_cameras_are_recorded_per_frame_and_imu_de_rotation_removes_their_error() {
    let (_level_run, level) = tilted_run("tilt-level", false);
    let (_imu_run, imu) = tilted_run("tilt-imu", true);
    assert_eq!(level.len(), 4, "one record per round");
    assert_eq!(imu.len(), 4, "one record per round");
    for (a, b) in level.iter().zip(&imu) {
        let (pa, ca) = (
            attitude(a, "pred_attitude_deg"),
            attitude(a, "cur_attitude_deg"),
        );
        // Seeded per frame and drone: both runs (same seed) tilt the first round's cameras
        // alike, and the tilts are real (σ = 3°: all four angles near zero is a bug).
        if a["round"] == 1 {
            assert_eq!(b["round"], 1);
            assert_eq!(pa, attitude(b, "pred_attitude_deg"));
            assert_eq!(ca, attitude(b, "cur_attitude_deg"));
        }
        assert!(
            pa.iter().chain(&ca).any(|v| v.abs() > 0.3),
            "no tilt recorded: {a}"
        );
        assert!(
            pa.iter().chain(&ca).all(|v| v.abs() <= 30.0),
            "tilt beyond the renderer's limit: {a}"
        );
        assert_ne!(
            pa, ca,
            "the predecessor's attitude is its own, not the follower's"
        );
    }
    let ((e_level, n_level), (e_imu, n_imu)) = (mean_error(&level), mean_error(&imu));
    eprintln!("σ = 3°: mean error {e_level:.3} m level ({n_level}), {e_imu:.3} m IMU ({n_imu})");
    assert!(
        n_level >= 2 && n_imu >= 2,
        "too few estimates: {n_level}, {n_imu}"
    );
    assert!(
        e_level > 0.2,
        "a 3° tilt should hurt the level pipeline: {e_level:.3} m"
    );
    assert!(
        e_imu < e_level / 5.0,
        "de-rotated {e_imu:.3} m vs level {e_level:.3} m"
    );
}

#[test]
fn quadrotor_cameras_render_from_the_vehicles_tilt_into_the_wind() {
    // A 10 m/s wind at 20 ft blowing towards +x (11.4 m/s at 12 m): every drone hovers leaning
    // into it, nose up by atan((c/m) W / g) = 13.1° (1.5 kg, 0.3 N·s/m), plus its own gusts.
    let text = Scenario::line("quad-tilt", 11, 2)
        .perception("model = \"vision\"")
        .environment("neighborhood")
        .round_timeout_ms(20_000)
        .extra("frames_every = 1\n\n[vehicle]\nmodel = \"quadrotor\"\nwind_mps = 10.0\n")
        .toml();
    let l = Launched::run("quad-tilt", Some(&text), &["--rounds", "2"], WATCHDOG);
    let s = l.summary();
    assert_eq!(s["outcome"], "rounds-done", "{s:#}\n{}", l.out.stderr);
    let frames = std::fs::read_to_string(l.out_dir().join("frames.jsonl")).expect("frames.jsonl");
    let records: Vec<Value> = frames
        .lines()
        .map(|line| serde_json::from_str(line).expect("a frame record"))
        .collect();
    assert_eq!(records.len(), 2, "one record per round");
    for r in &records {
        for key in ["pred_attitude_deg", "cur_attitude_deg"] {
            let [roll, pitch] = attitude(r, key);
            assert!((8.0..18.0).contains(&pitch), "{key} pitch {pitch}: {r}");
            assert!(roll.abs() < 5.0, "{key} roll {roll}: {r}");
        }
    }
}
