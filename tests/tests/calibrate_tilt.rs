//! End-to-end test of `swarm calibrate --tilt`: the real binary renders tilted frames, runs
//! OpenCV level and de-rotated, and writes the table, the CSVs and the figure (few samples).

use std::collections::HashMap;
use std::time::Duration;
use swarm_e2e::{bin, read_csv, run};

fn num(row: &HashMap<String, String>, col: &str) -> f64 {
    row[col]
        .parse()
        .unwrap_or_else(|_| panic!("column {col} = {:?} is not a number", row[col]))
}

#[test]
fn the_tilt_study_tabulates_both_pipelines_per_tilt_and_de_rotation_wins_at_five_degrees() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("tilt");
    let out_s = out.to_str().expect("utf-8 path");
    let done = run(
        &bin("swarm"),
        &[
            "calibrate",
            "--tilt",
            "0,5",
            "--samples",
            "4",
            "--r-min",
            "3",
            "--r-max",
            "9",
            "--seed",
            "11",
            "--out",
            out_s,
        ],
        Duration::from_secs(900),
    );
    assert!(done.status.success(), "stderr:\n{}", done.stderr);
    let (header, rows) = read_csv(&out.join("tilt-table.csv"));
    assert_eq!(header[..3], ["tilt_deg", "mode", "samples"]);
    let key: Vec<(String, String)> = rows
        .iter()
        .map(|r| (r["tilt_deg"].clone(), r["mode"].clone()))
        .collect();
    let want: Vec<(String, String)> = [("0", "level"), ("0", "imu"), ("5", "level"), ("5", "imu")]
        .iter()
        .map(|(t, m)| (t.to_string(), m.to_string()))
        .collect();
    assert_eq!(key, want);
    for r in &rows {
        assert_eq!(num(r, "samples"), 4.0, "{r:?}");
    }
    // At zero tilt there is nothing to undo: both pipelines see the same level frames and
    // give the same estimates.
    assert_eq!(rows[0]["mean_error_m"], rows[1]["mean_error_m"]);
    let (level5, imu5) = (num(&rows[2], "mean_error_m"), num(&rows[3], "mean_error_m"));
    assert!(
        imu5 < level5 / 5.0,
        "5°: de-rotated {imu5} m vs level {level5} m"
    );
    assert!(num(&rows[2], "a_p") > num(&rows[3], "a_p"), "{rows:?}");
    // The samples CSVs carry the fog study's columns; the attitudes are recorded per sample.
    let (_, s) = read_csv(&out.join("tilt-samples-neighborhood-fog0-tilt5-imu.csv"));
    assert_eq!(s.len(), 4);
    let (h, a) = read_csv(&out.join("tilt-attitudes-neighborhood-fog0-tilt5.csv"));
    assert_eq!(
        h,
        [
            "index",
            "pred_roll_deg",
            "pred_pitch_deg",
            "cur_roll_deg",
            "cur_pitch_deg"
        ]
    );
    assert!(a.iter().all(|r| num(r, "cur_roll_deg") != 0.0));
    let (_, a0) = read_csv(&out.join("tilt-attitudes-neighborhood-fog0-tilt0.csv"));
    assert!(a0.iter().all(|r| num(r, "pred_pitch_deg") == 0.0));
    for f in [
        "calib-fig6-tilt.png",
        "calib-fig6-tilt.svg",
        "tilt-table.md",
        "tilt-summary.json",
    ] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{f}: {len} bytes");
    }
    assert!(
        done.stdout.contains("contract vs camera tilt"),
        "{}",
        done.stdout
    );
}

#[test]
fn a_bad_tilt_level_is_an_error_naming_the_option_and_value() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("t");
    for (arg, message) in [
        (
            "-1",
            "--tilt -1: expected a standard deviation in [0, 10] degrees",
        ),
        ("2,2", "--tilt 2 is given twice"),
        ("NaN", "--tilt NaN"),
    ] {
        let done = run(
            &bin("swarm"),
            &[
                "calibrate",
                &format!("--tilt={arg}"),
                "--out",
                out.to_str().expect("utf-8"),
            ],
            Duration::from_secs(60),
        );
        assert!(!done.status.success(), "{arg}: accepted");
        assert!(done.stderr.contains(message), "{arg}: {}", done.stderr);
    }
}
