//! End-to-end tests of the Rerun viewer side: `swarm replay` and `swarm view` on real launched
//! swarms (real `swarm` and `agent` processes), with the recordings read back by `swarm replay
//! --inspect` (Rerun's own decoder). No viewer binary is needed: the recordings are `.rrd`
//! files. Each test has its own temp dir and run id, and a watchdog.
//!
//! The overhead benchmark is `tests/benches/viewer.rs` (`cargo bench -p swarm-e2e --bench
//! viewer`).

use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use swarm_e2e::{Scenario, bin, unique_run_id, write_file};

const WATCHDOG: Duration = Duration::from_secs(240);

/// A line of `followers` followers inside the guarantees, `exact` perception.
fn scenario(dir: &Path, followers: usize) -> std::path::PathBuf {
    let text = Scenario::line("viewer-e2e", 5, followers)
        .initial("kind = \"random\"\nradial_spread = 3\nangular_spread = 3")
        .perception("model = \"exact\"")
        .max_rounds(100_000)
        .toml();
    write_file(dir, "scenario.toml", &text)
}

/// Two followers with `vision` perception (rendered frames, the OpenCV pipeline), recording
/// the active pair's frames every `every` rounds.
fn vision_scenario(dir: &Path, every: u64) -> std::path::PathBuf {
    let text = Scenario::line("viewer-vision", 11, 2)
        .perception("model = \"vision\"")
        .environment("neighborhood")
        .max_rounds(1000)
        .round_timeout_ms(20_000)
        .extra(&format!("frames_every = {every}"))
        .toml();
    write_file(dir, "vision.toml", &text)
}

fn spawn(args: &[&str]) -> Child {
    Command::new(bin("swarm"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start swarm")
}

/// Waits for `child` under the watchdog (a hang detector, not a speed assertion), reading its
/// output as it comes (a full pipe would block it).
fn wait(mut child: Child, what: &str) -> Output {
    use std::io::Read;
    let drain = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut buf);
            }
            buf
        })
    };
    let out = drain(
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let err = drain(
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let deadline = Instant::now() + WATCHDOG;
    let status = loop {
        if let Some(st) = child.try_wait().expect("try_wait") {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            let stderr = err.join().unwrap_or_default();
            panic!(
                "watchdog: {what} still running after {WATCHDOG:?}; stderr:\n{}",
                String::from_utf8_lossy(&stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Output {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
    }
}

fn swarm(args: &[&str]) -> Output {
    wait(spawn(args), &format!("swarm {args:?}"))
}

fn ok(out: &Output, what: &str) -> String {
    assert!(
        out.status.success(),
        "{what} failed with {}:\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn launch_args<'a>(
    scenario: &'a str,
    out: &'a str,
    run_id: &'a str,
    rounds: &'a str,
) -> Vec<&'a str> {
    vec![
        "launch", scenario, "--out", out, "--run-id", run_id, "--rounds", rounds, "--quiet",
    ]
}

fn inspect(rrd: &Path) -> Value {
    let out = swarm(&["replay", "--inspect", rrd.to_str().expect("utf-8")]);
    serde_json::from_str(&ok(&out, "swarm replay --inspect")).expect("inspect prints JSON")
}

fn set(v: &Value) -> BTreeSet<i64> {
    v.as_array()
        .expect("a list")
        .iter()
        .map(|x| x.as_i64().expect("an integer"))
        .collect()
}

/// Sends a signal with kill(1) (this test package has no signal library).
fn signal(sig: &str, pid: u32) {
    let st = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .expect("kill(1)");
    assert!(st.success(), "kill {sig} {pid} failed");
}

fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .map(|t| t.lines().count())
        .unwrap_or(0)
}

/// Checks a recording of a run of `followers` followers and `rounds` rounds: every entity of
/// the world view, the series and the log, and exactly the time steps `0..=rounds`.
fn assert_full_recording(rec: &Value, run_id: &str, followers: usize, rounds: i64) {
    let steps: BTreeSet<i64> = (0..=rounds).collect();
    assert_eq!(
        set(&rec["rounds"]),
        steps,
        "one time step per round, plus round 0"
    );
    let recs: Vec<&str> = rec["recordings"]
        .as_array()
        .expect("recordings")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert_eq!(recs, vec![run_id], "the recording id is the run id");
    assert!(
        rec["blueprint_messages"].as_u64().expect("count") > 0,
        "the recording carries its blueprint"
    );
    let e = &rec["entities"];
    // Drawn at every step, including the initial state.
    for name in [
        "world/agents",
        "world/trails",
        "distance/d_min",
        "contract/violations_total",
    ] {
        assert_eq!(set(&e[name]["rounds"]), steps, "{name} at every step");
    }
    let agents = &e["world/agents"];
    assert_eq!(agents["rows"], rounds + 1, "one row of agents per step");
    let comps: BTreeSet<&str> = agents["components"]
        .as_array()
        .expect("components")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for c in ["Points2D:positions", "Points2D:labels", "Points2D:colors"] {
        assert!(comps.contains(c), "world/agents has {c}: {comps:?}");
    }
    // Drawn at every round (not at the initial state).
    let ran: BTreeSet<i64> = (1..=rounds).collect();
    for name in [
        "world/pair",
        "world/moves",
        "world/lattice",
        "world/lattice/cell",
        "distance/min_any",
        "distance/min_consecutive",
        "sim/dt_s",
        "time/round_ms",
    ] {
        assert_eq!(set(&e[name]["rounds"]), ran, "{name} at every round");
    }
    for i in 1..=followers {
        for c in ["radial", "angular"] {
            let name = format!("z/{c}/{i}");
            assert_eq!(set(&e[&name]["rounds"]), ran, "{name} at every round");
        }
    }
    for name in ["world/targets", "world/lattice/rings", "world/lattice/rays"] {
        assert!(
            e[name]["static_rows"].as_u64().expect("rows") > 0,
            "{name} static"
        );
    }
    assert!(e["run"]["static_rows"].as_u64().expect("rows") > 0);
    // The log has at least the start and the end of the run.
    assert!(e["events"]["rows"].as_u64().expect("rows") >= 2);
}

#[test]
fn a_short_run_replayed_to_rrd_holds_every_entity_at_one_step_per_round() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sc = scenario(tmp.path(), 3);
    let run_dir = tmp.path().join("run");
    let run_id = unique_run_id("vw");
    let (sc_s, out_s) = (
        sc.to_str().expect("utf-8"),
        run_dir.to_str().expect("utf-8"),
    );
    ok(
        &swarm(&launch_args(sc_s, out_s, &run_id, "25")),
        "swarm launch",
    );
    let rrd = tmp.path().join("replay.rrd");
    let replay = ok(
        &swarm(&["replay", out_s, "--save", rrd.to_str().expect("utf-8")]),
        "swarm replay",
    );
    assert!(replay.contains("25 rounds"), "{replay}");
    assert_full_recording(&inspect(&rrd), &run_id, 3, 25);
}

#[test]
fn a_viewer_attached_in_the_middle_of_a_run_gets_the_state_so_far_and_the_rest() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sc = scenario(tmp.path(), 3);
    let run_dir = tmp.path().join("run");
    let run_id = unique_run_id("vm");
    let (sc_s, out_s) = (
        sc.to_str().expect("utf-8"),
        run_dir.to_str().expect("utf-8"),
    );
    let total = 3000;
    let launch = spawn(&launch_args(sc_s, out_s, &run_id, &total.to_string()));
    // Attach once some rounds are recorded.
    let jsonl = run_dir.join("rounds.jsonl");
    let deadline = Instant::now() + WATCHDOG;
    while lines(&jsonl) < 20 {
        assert!(Instant::now() < deadline, "the run never got to round 20");
        std::thread::sleep(Duration::from_millis(5));
    }
    let rrd = tmp.path().join("mid.rrd");
    let view = spawn(&["view", out_s, "--save", rrd.to_str().expect("utf-8")]);
    let launched = wait(launch, "swarm launch");
    ok(&launched, "swarm launch");
    let viewed = ok(&wait(view, "swarm view"), "swarm view");
    // The view says where it attached: after round 20, before the end, while running.
    let at: i64 = viewed
        .lines()
        .find_map(|l| l.strip_prefix(&format!("attached to run {run_id} at round ")))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no attach line in:\n{viewed}"));
    assert!(
        (20..total).contains(&at),
        "attached at round {at}, expected mid-run: {viewed}"
    );
    assert!(viewed.contains("still going"), "{viewed}");
    assert!(viewed.contains("run finished: rounds-done"), "{viewed}");
    assert_full_recording(&inspect(&rrd), &run_id, 3, total);
}

#[test]
fn a_viewer_started_before_the_launch_waits_for_the_run_and_records_it_under_its_id() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sc = scenario(tmp.path(), 3);
    let run_dir = tmp.path().join("run");
    std::fs::create_dir(&run_dir).expect("empty run folder");
    let run_id = unique_run_id("vb");
    let (sc_s, out_s) = (
        sc.to_str().expect("utf-8"),
        run_dir.to_str().expect("utf-8"),
    );
    let rrd = tmp.path().join("before.rrd");
    // The folder has no header yet: the viewer must wait for it, not open a recording named
    // after the folder with a layout that knows nothing of the run.
    let view = spawn(&["view", out_s, "--save", rrd.to_str().expect("utf-8")]);
    std::thread::sleep(Duration::from_millis(300));
    let launch = spawn(&launch_args(sc_s, out_s, &run_id, "25"));
    ok(&wait(launch, "swarm launch"), "swarm launch");
    let viewed = ok(&wait(view, "swarm view"), "swarm view");
    assert!(viewed.contains("run finished: rounds-done"), "{viewed}");
    assert_full_recording(&inspect(&rrd), &run_id, 3, 25);
}

#[test]
fn a_stalled_then_killed_viewer_neither_slows_nor_stops_the_swarm() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sc = scenario(tmp.path(), 3);
    let run_dir = tmp.path().join("run");
    let run_id = unique_run_id("vk");
    let (sc_s, out_s) = (
        sc.to_str().expect("utf-8"),
        run_dir.to_str().expect("utf-8"),
    );
    let total: usize = 400;
    let rrd = tmp.path().join("stalled.rrd");
    let view_arg = format!("--view={}", rrd.display());
    let mut args = launch_args(sc_s, out_s, &run_id, "400");
    args.push(&view_arg);
    let launch = spawn(&args);
    let jsonl = run_dir.join("rounds.jsonl");
    let deadline = Instant::now() + WATCHDOG;
    while lines(&jsonl) < 5 {
        assert!(Instant::now() < deadline, "the run never got to round 5");
        std::thread::sleep(Duration::from_millis(2));
    }
    // The `swarm view` child of the launch: stall it (SIGSTOP) for the rest of the run.
    let launch_pid = launch.id();
    let view_pid = std::fs::read_dir("/proc")
        .expect("/proc")
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .find(|pid| {
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let ppid = stat
                .rsplit_once(')')
                .and_then(|(_, r)| r.split_whitespace().nth(1))
                .and_then(|p| p.parse::<u32>().ok());
            ppid == Some(launch_pid) && cmd.split(|b| *b == 0).any(|a| a == b"view")
        })
        .expect("the launch's swarm view process");
    signal("-STOP", view_pid);
    // The swarm runs to its end while the viewer is stalled...
    while lines(&run_dir.join("rounds.jsonl")) < total || !run_dir.join("summary.json").exists() {
        assert!(
            Instant::now() < deadline,
            "the swarm stalled with its viewer"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // ...then the viewer is killed; the launch still ends well.
    signal("-KILL", view_pid);
    let out = ok(&wait(launch, "swarm launch"), "swarm launch");
    assert!(out.contains("rounds-done"), "{out}");
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("summary.json")).expect("summary"),
    )
    .expect("json");
    assert_eq!(summary["rounds"], total as u64);
    assert_eq!(summary["outcome"], "rounds-done");
}

#[test]
fn launch_with_view_records_the_run_from_its_start() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sc = scenario(tmp.path(), 4);
    let run_dir = tmp.path().join("run");
    let run_id = unique_run_id("vl");
    let (sc_s, out_s) = (
        sc.to_str().expect("utf-8"),
        run_dir.to_str().expect("utf-8"),
    );
    let rrd = tmp.path().join("launch.rrd");
    let view_arg = format!("--view={}", rrd.display());
    let mut args = launch_args(sc_s, out_s, &run_id, "30");
    args.push(&view_arg);
    ok(&swarm(&args), "swarm launch --view");
    assert_full_recording(&inspect(&rrd), &run_id, 4, 30);
}

#[test]
fn view_without_a_running_swarm_says_so_and_replay_of_a_non_run_names_the_folder() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let runs = tmp.path().to_str().expect("utf-8");
    let out = swarm(&["view", "--runs-dir", runs, "--save", "/dev/null"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no running swarm under"), "{err}");
    let out = swarm(&["replay", runs, "--save", "/dev/null"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not a run folder"), "{err}");
}

/// Width and height from a PNG's IHDR chunk (after checking the signature).
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        b.len() > 24 && b[..8] == *b"\x89PNG\r\n\x1a\n" && &b[12..16] == b"IHDR",
        "{} is not a PNG",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

#[test]
fn a_vision_run_records_the_pairs_frames_every_k_rounds_and_both_views_show_them() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sc = vision_scenario(tmp.path(), 4);
    let run_dir = tmp.path().join("run");
    let run_id = unique_run_id("vv");
    let (sc_s, out_s) = (
        sc.to_str().expect("utf-8"),
        run_dir.to_str().expect("utf-8"),
    );
    // Followed live from the start by `swarm view` (the launch's `--view`)...
    let live = tmp.path().join("live.rrd");
    let view_arg = format!("--view={}", live.display());
    let mut args = launch_args(sc_s, out_s, &run_id, "12");
    args.push(&view_arg);
    let launched = ok(&swarm(&args), "swarm launch --view");
    assert!(
        launched.contains("camera frames:        3 pairs"),
        "{launched}"
    );
    // ...what the run folder holds: one record per 4th round, written by the pair's follower.
    let rounds: Vec<Value> = std::fs::read_to_string(run_dir.join("rounds.jsonl"))
        .expect("rounds.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    assert_eq!(rounds.len(), 12);
    let frames: Vec<Value> = std::fs::read_to_string(run_dir.join("frames.jsonl"))
        .expect("frames.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    let recorded: Vec<u64> = frames
        .iter()
        .map(|f| f["round"].as_u64().expect("round"))
        .collect();
    assert_eq!(recorded, vec![4, 8, 12]);
    let mut estimated = 0;
    for f in &frames {
        let round = f["round"].as_u64().expect("round") as usize;
        let r = &rounds[round - 1];
        assert_eq!(f["pair"], r["pair"], "round {round}: the active pair");
        let hi = r["pair"][1].as_u64().expect("hi");
        assert_eq!(f["agent"], hi, "written by the pair's follower");
        let (w, h) = (
            f["width"].as_u64().expect("width") as u32,
            f["height"].as_u64().expect("height") as u32,
        );
        for key in ["pred", "cur"] {
            let file = run_dir.join(f[key].as_str().expect("a path"));
            assert_eq!(png_size(&file), (w, h), "{}", file.display());
        }
        // The truth recorded with the frames is the monitor's true relative position.
        let mover = r["movers"]
            .as_array()
            .expect("movers")
            .iter()
            .find(|m| m["agent"] == hi)
            .expect("the follower's mover record");
        for c in 0..2 {
            let (a, b) = (
                f["truth"][c].as_f64().expect("truth"),
                mover["true_before"][c].as_f64().expect("true_before"),
            );
            assert!((a - b).abs() < 1e-6, "round {round}: truth {a} vs {b}");
        }
        let matches = f["matches"].as_array().expect("matches");
        for m in matches {
            let m: Vec<f64> = m
                .as_array()
                .expect("a match")
                .iter()
                .map(|x| x.as_f64().expect("px"))
                .collect();
            assert!(
                m[0] >= 0.0 && m[0] <= f64::from(w) && m[1] >= 0.0 && m[1] <= f64::from(h),
                "{m:?}"
            );
            assert!(
                m[2] >= 0.0 && m[2] <= f64::from(w) && m[3] >= 0.0 && m[3] <= f64::from(h),
                "{m:?}"
            );
        }
        if let Some(e) = f["estimate"].as_array() {
            estimated += 1;
            assert!(
                matches.len() >= 8,
                "an estimate from {} inliers",
                matches.len()
            );
            let err = (e[0].as_f64().expect("x") - f["truth"][0].as_f64().expect("x"))
                .hypot(e[1].as_f64().expect("y") - f["truth"][1].as_f64().expect("y"));
            assert!(
                err < 1.0,
                "round {round}: estimate {e:?} vs truth {}",
                f["truth"]
            );
            // The same estimate as the round's report (which went through polar form).
            for c in 0..2 {
                let (a, b) = (
                    e[c].as_f64().expect("estimate"),
                    mover["perceived"][c].as_f64().expect("perceived"),
                );
                assert!((a - b).abs() < 1e-6, "round {round}: estimate {a} vs {b}");
            }
        } else {
            assert!(f["miss"].is_string(), "{f}");
        }
        assert!(f["copy_ms"].as_f64().expect("copy_ms") > 0.0); // 0 = never measured
        assert!(f["write_ms"].as_f64().expect("write_ms") > 0.0);
    }
    assert!(
        estimated > 0,
        "no recorded round had an estimate: {frames:?}"
    );
    // Replayed after the fact: the same camera entities at the same rounds.
    let replayed = tmp.path().join("replay.rrd");
    ok(
        &swarm(&["replay", out_s, "--save", replayed.to_str().expect("utf-8")]),
        "swarm replay",
    );
    for rrd in [&live, &replayed] {
        let rec = inspect(rrd);
        let e = &rec["entities"];
        let at: BTreeSet<i64> = [4, 8, 12].into();
        for name in [
            "camera/pred",
            "camera/cur",
            "camera/pred/matches",
            "camera/cur/matches",
            "camera/matches",
            "camera/frames",
        ] {
            assert_eq!(set(&e[name]["rounds"]), at, "{}: {name}", rrd.display());
        }
        let comps: BTreeSet<&str> = e["camera/pred"]["components"]
            .as_array()
            .expect("components")
            .iter()
            .filter_map(Value::as_str)
            .collect();
        assert!(
            comps.iter().any(|c| c.starts_with("EncodedImage:")),
            "camera/pred is an image: {comps:?}"
        );
        assert_eq!(
            set(&e["time/round_ms"]["rounds"]),
            (1..=12).collect(),
            "time per round at every round"
        );
    }
}
