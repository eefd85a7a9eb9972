//! End-to-end tests of `swarm export` and `swarm launch --export`: a short seeded launch in its
//! own temp dir and run id exports a rosbag2 file, a Parquet and a CSV table, which readers
//! nobody here wrote check against the run's `rounds.jsonl` (`tests/python/`: rosbags and
//! mcap-ros2-support read every pose as the true position, pyarrow and pandas read the
//! documented columns and types); bad run folders are errors naming the file and the line.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use swarm_e2e::{Finished, Launched, Scenario, bin, record_skip, run};

const WATCHDOG: Duration = Duration::from_secs(240);

/// The Python modules the checks import (installed by `scripts/install-deps.sh`).
const MODULES: &str = "rosbags, mcap_ros2, pyarrow, pandas";

/// Whether the readers are there; without them the test fails under `CI=true` and records a
/// skip otherwise.
fn readers_present(test: &str) -> bool {
    let ok = Command::new("python3")
        .args(["-c", &format!("import {MODULES}")])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        let why = format!(
            "python3 cannot import {MODULES}: `bash scripts/install-deps.sh` installs them"
        );
        assert!(std::env::var("CI").as_deref() != Ok("true"), "{why}");
        record_skip(test, &why);
    }
    ok
}

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("python")
        .join(name)
}

/// Runs `tests/python/<name>` with `args`: its exit status, its JSON report and its stderr.
fn python(name: &str, args: &[&Path]) -> (bool, Value, String) {
    let out = Command::new("python3")
        .arg(script(name))
        .args(args)
        .output()
        .expect("start python3");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let report = serde_json::from_str(stdout.trim()).unwrap_or(Value::Null);
    (out.status.success(), report, stderr)
}

/// A seeded run of 4 followers whose perception drops a quarter of the estimates (so the
/// tables have nulls and the bag misses estimates), exported with `--export`.
fn launched(tag: &str) -> Launched {
    let text = Scenario::line("export", 21, 4)
        .perception("model = \"contract\"\ndropout = 0.25")
        .max_rounds(400)
        .toml();
    let l = Launched::run(
        tag,
        Some(&text),
        &["--export", "mcap,parquet,csv"],
        WATCHDOG,
    );
    assert!(l.out.status.success(), "{}\n{}", l.out.stdout, l.out.stderr);
    l
}

fn export(args: &[&str]) -> Finished {
    let mut all = vec!["export"];
    all.extend_from_slice(args);
    run(&bin("swarm"), &all, Duration::from_secs(120))
}

#[test]
fn a_launch_exports_a_bag_whose_poses_two_independent_readers_read_as_the_true_positions() {
    if !readers_present("export") {
        return;
    }
    let l = launched("exbag");
    let dir = l.out_dir();
    let rounds = l.rounds().len();
    let bag = dir.join("run.mcap");
    assert!(
        l.out
            .stdout
            .contains(&format!("exported {rounds} rounds (")),
        "{}",
        l.out.stdout
    );
    let (ok, report, stderr) = python("check_bag.py", &[&dir, &bag]);
    assert!(ok, "{stderr}");
    assert_eq!(report["rounds"].as_u64(), Some(rounds as u64));
    assert_eq!(report["agents"], 5);
    assert_eq!(report["poses"].as_u64(), Some(5 * (rounds as u64 + 1)));
    let estimates = l
        .rounds()
        .iter()
        .flat_map(|r| r["movers"].as_array().cloned().unwrap_or_default())
        .filter(|m| !m["perceived"].is_null())
        .count();
    assert_eq!(report["estimates"].as_u64(), Some(estimates as u64));
    assert!(
        estimates < 2 * rounds,
        "dropout 0.25 left every estimate in"
    );
    // `swarm export` writes the same bag again (times are the run's simulated times, not the
    // clock's): as large, and as true.
    let again = l.sandbox.path().join("again.mcap");
    let f = export(&[
        dir.to_str().expect("utf-8"),
        "--format",
        "mcap",
        "-o",
        again.to_str().expect("utf-8"),
    ]);
    assert!(f.status.success(), "{}", f.stderr);
    let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).expect("size");
    assert_eq!(size(&again), size(&bag));
    let (ok, second, stderr) = python("check_bag.py", &[&dir, &again]);
    assert!(ok, "{stderr}");
    assert_eq!(second, report);
}

#[test]
fn the_bag_check_fails_when_the_truth_differs_from_a_pose() {
    if !readers_present("export") {
        return;
    }
    let l = launched("extamper");
    let dir = l.out_dir();
    // The same run with one mover's recorded true position moved by a millimetre.
    let copy = l.sandbox.path().join("tampered");
    std::fs::create_dir_all(&copy).expect("mkdir");
    for f in ["view-header.json", "summary.json"] {
        std::fs::copy(dir.join(f), copy.join(f)).expect("copy");
    }
    let text = std::fs::read_to_string(dir.join("rounds.jsonl")).expect("rounds");
    let mut lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    let last = lines.last_mut().expect("a round");
    let x = last["movers"][0]["true_after"][0].as_f64().expect("x");
    last["movers"][0]["true_after"][0] = Value::from(x + 1e-3);
    let out: Vec<String> = lines.iter().map(Value::to_string).collect();
    std::fs::write(copy.join("rounds.jsonl"), out.join("\n") + "\n").expect("write");
    let (ok, _, stderr) = python("check_bag.py", &[&copy, &dir.join("run.mcap")]);
    assert!(!ok, "the check passed a bag against a different truth");
    assert!(stderr.contains("pose"), "{stderr}");
    let (ok, _, stderr) = python(
        "check_table.py",
        &[&copy, &dir.join("rounds.parquet"), &dir.join("rounds.csv")],
    );
    assert!(!ok, "the check passed a table against a different truth");
    assert!(stderr.contains("true_after_x"), "{stderr}");
}

#[test]
fn pyarrow_and_pandas_read_the_documented_columns_one_row_per_round_per_mover() {
    if !readers_present("export") {
        return;
    }
    let l = launched("extable");
    let dir = l.out_dir();
    let (ok, report, stderr) = python(
        "check_table.py",
        &[&dir, &dir.join("rounds.parquet"), &dir.join("rounds.csv")],
    );
    assert!(ok, "{stderr}");
    let rounds = l.rounds();
    let movers: usize = rounds
        .iter()
        .map(|r| r["movers"].as_array().map_or(0, Vec::len))
        .sum();
    assert_eq!(report["rows"].as_u64(), Some(movers as u64));
    assert_eq!(report["rounds"].as_u64(), Some(rounds.len() as u64));
    assert_eq!(report["columns"], 32);
    assert_eq!(report["dtypes"]["round"], "uint64");
    assert_eq!(report["dtypes"]["position_x"], "float64");
}

#[test]
fn bad_run_folders_and_formats_are_errors_naming_what_is_wrong() {
    let sandbox = swarm_e2e::Sandbox::new("exbad");
    let missing = sandbox.path().join("nowhere");
    let f = export(&[missing.to_str().expect("utf-8"), "--format", "csv"]);
    assert_eq!(f.status.code(), Some(2), "{}", f.stderr);
    assert!(
        f.stderr.contains("nowhere") && f.stderr.contains("does not exist"),
        "{}",
        f.stderr
    );
    let f = export(&[sandbox.path().to_str().expect("utf-8"), "--format", "hdf5"]);
    assert_eq!(f.status.code(), Some(2), "{}", f.stderr);
    assert!(
        f.stderr.contains("mcap") && f.stderr.contains("parquet"),
        "{}",
        f.stderr
    );
    // A run folder whose second line is not a round: the file and the line are named.
    let text = Scenario::line("export", 21, 2).max_rounds(50).toml();
    let l = Launched::run("exbadline", Some(&text), &["--rounds", "5"], WATCHDOG);
    let dir = l.out_dir();
    let rounds = std::fs::read_to_string(dir.join("rounds.jsonl")).expect("rounds");
    let mut lines: Vec<&str> = rounds.lines().collect();
    assert!(lines.len() >= 2, "{}", l.out.stderr);
    lines[1] = "{\"round\": 2, \"pair\": \"garbled\"}";
    std::fs::write(dir.join("rounds.jsonl"), lines.join("\n") + "\n").expect("write");
    for format in ["mcap", "parquet", "csv"] {
        let f = export(&[dir.to_str().expect("utf-8"), "--format", format]);
        assert_eq!(f.status.code(), Some(2), "{}", f.stderr);
        assert!(f.stderr.contains("rounds.jsonl:2"), "{}", f.stderr);
        assert!(!f.stderr.contains("panicked"), "{}", f.stderr);
    }
}

#[test]
fn a_vision_run_s_kept_frames_are_images_on_each_camera_s_topic() {
    if !readers_present("export") {
        return;
    }
    let text = Scenario::line("export-vision", 11, 2)
        .perception("model = \"vision\"")
        .environment("neighborhood")
        .max_rounds(1000)
        .round_timeout_ms(20_000)
        .extra("frames_every = 2")
        .toml();
    let l = Launched::run(
        "exvision",
        Some(&text),
        &["--rounds", "4", "--export", "mcap"],
        WATCHDOG,
    );
    assert!(l.out.status.success(), "{}", l.out.stderr);
    let dir = l.out_dir();
    let frames = std::fs::read_to_string(dir.join("frames.jsonl")).expect("frames.jsonl");
    assert_eq!(frames.lines().count(), 2, "frames at rounds 2 and 4");
    let (ok, report, stderr) = python("check_bag.py", &[&dir, &dir.join("run.mcap")]);
    assert!(ok, "{stderr}");
    // Two frames per kept pair: the predecessor's and the follower's own.
    assert_eq!(report["images"], 4);
}

#[test]
fn an_async_run_exports_one_row_and_one_pose_per_update() {
    if !readers_present("export") {
        return;
    }
    let text = Scenario::line("export-async", 23, 4)
        .max_rounds(400)
        .extra("schedule = \"async\"")
        .toml();
    let l = Launched::run(
        "exasync",
        Some(&text),
        &["--export", "mcap,parquet,csv"],
        WATCHDOG,
    );
    assert!(l.out.status.success(), "{}", l.out.stderr);
    let dir = l.out_dir();
    let updates = l.rounds().len() as u64;
    assert!(l.rounds()[0]["seq"].is_u64(), "not an async run");
    let (ok, report, stderr) = python("check_bag.py", &[&dir, &dir.join("run.mcap")]);
    assert!(ok, "{stderr}");
    assert_eq!(report["poses"].as_u64(), Some(5 * (updates + 1)));
    let (ok, report, stderr) = python(
        "check_table.py",
        &[&dir, &dir.join("rounds.parquet"), &dir.join("rounds.csv")],
    );
    assert!(ok, "{stderr}");
    assert_eq!(report["rounds"].as_u64(), Some(updates));
}

#[test]
fn a_parallel_run_s_rows_name_each_mover_s_own_pair() {
    if !readers_present("export") {
        return;
    }
    let text = Scenario::line("export-parallel", 25, 12)
        .max_rounds(400)
        .extra("schedule = \"parallel\"")
        .toml();
    let l = Launched::run("expar", Some(&text), &["--export", "parquet,csv"], WATCHDOG);
    assert!(l.out.status.success(), "{}", l.out.stderr);
    let dir = l.out_dir();
    let (ok, report, stderr) = python(
        "check_table.py",
        &[&dir, &dir.join("rounds.parquet"), &dir.join("rounds.csv")],
    );
    assert!(ok, "{stderr}");
    // Some round moved two pairs or more (four movers), each row with its own pair.
    assert!(
        report["max_movers_per_round"].as_u64() >= Some(4),
        "{report}"
    );
}
