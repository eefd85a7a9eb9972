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
use std::time::{Duration, Instant};
use swarm_e2e::watchdog::{
    UNENDING, WATCHDOG, Watched, interrupt_launch, launch_args, lines, ok, signal, spawn, swarm,
    view_child, wait, wait_rounds,
};
use swarm_e2e::{Scenario, bin, unique_run_id, write_file};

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

/// `swarm replay --inspect` with the numbers of the agents' positions and of `z`.
fn inspect_values(rrd: &Path) -> Value {
    let out = swarm(&[
        "replay",
        "--inspect",
        rrd.to_str().expect("utf-8"),
        "--values",
        "world/agents",
        "--values",
        "z",
    ]);
    serde_json::from_str(&ok(&out, "swarm replay --inspect --values")).expect("inspect prints JSON")
}

fn xy(v: &Value) -> [f64; 2] {
    [v[0].as_f64().expect("x"), v[1].as_f64().expect("y")]
}

/// The rows of `entity`'s `component` in an inspection with values, by round.
fn logged(
    rec: &Value,
    entity: &str,
    component: &str,
) -> std::collections::BTreeMap<i64, Vec<[f64; 2]>> {
    rec["values"][entity][component]
        .as_array()
        .unwrap_or_else(|| panic!("no values of {entity} {component}"))
        .iter()
        .map(|row| {
            let points = row["values"]
                .as_array()
                .expect("values")
                .iter()
                .map(|p| [p[0].as_f64().expect("v"), p[1].as_f64().unwrap_or(f64::NAN)])
                .collect();
            (row["round"].as_i64().expect("round"), points)
        })
        .collect()
}

/// Checks the numbers of a recording against the run folder it shows: at every round the
/// agents are drawn at their true positions (rebuilt from `view-header.json`'s initial relative
/// positions and the movers' `true_after` in `rounds.jsonl`, the leader at the origin, y
/// flipped), and `z/radial/i`, `z/angular/i` are round's `z` of follower `i`.
fn assert_values_match_the_run(rec: &Value, run_dir: &Path, followers: usize) {
    let header: Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("view-header.json")).expect("header"),
    )
    .expect("json");
    let mut y: Vec<[f64; 2]> = header["initial_relative"]
        .as_array()
        .expect("initial_relative")
        .iter()
        .map(xy)
        .collect();
    assert_eq!(y.len(), followers);
    let rounds: Vec<Value> = std::fs::read_to_string(run_dir.join("rounds.jsonl"))
        .expect("rounds.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    let agents = logged(rec, "world/agents", "Points2D:positions");
    assert_eq!(
        agents.keys().copied().collect::<Vec<_>>(),
        (0..=rounds.len() as i64).collect::<Vec<_>>(),
        "positions at every step"
    );
    // f32 in the recording: equal to the metre up to f32 rounding.
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 + 2.5e-7 * b.abs();
    let check = |round: i64, y: &[[f64; 2]]| {
        let drawn = &agents[&round];
        assert_eq!(drawn.len(), followers + 1, "round {round}: agents drawn");
        let mut q = [0.0, 0.0];
        for (i, d) in drawn.iter().enumerate() {
            if i > 0 {
                q = [q[0] + y[i - 1][0], q[1] + y[i - 1][1]];
            }
            assert!(
                close(d[0], q[0]) && close(d[1], -q[1]),
                "round {round}: agent {i} drawn at {d:?}, true position {q:?} (y flipped)"
            );
        }
    };
    check(0, &y);
    let radial: Vec<_> = (1..=followers)
        .map(|i| logged(rec, &format!("z/radial/{i}"), "Scalars:scalars"))
        .collect();
    let angular: Vec<_> = (1..=followers)
        .map(|i| logged(rec, &format!("z/angular/{i}"), "Scalars:scalars"))
        .collect();
    let mut moved = 0;
    for r in &rounds {
        let round = r["round"].as_i64().expect("round");
        for m in r["movers"].as_array().expect("movers") {
            let i = m["agent"].as_u64().expect("agent") as usize;
            let before = xy(&m["true_before"]);
            assert!(
                close(before[0], y[i - 1][0]) && close(before[1], y[i - 1][1]),
                "round {round}: agent {i} was at {before:?}, the rebuilt {:?}",
                y[i - 1]
            );
            y[i - 1] = xy(&m["true_after"]);
            moved += 1;
        }
        check(round, &y);
        for i in 1..=followers {
            let z = &r["z"][i - 1];
            for (series, c) in [(&radial, 0), (&angular, 1)] {
                let v = series[i - 1]
                    .get(&round)
                    .unwrap_or_else(|| panic!("round {round}: no z of follower {i}"));
                assert_eq!(
                    v[0][0],
                    z[c].as_f64().expect("z"),
                    "round {round}: z[{c}] of follower {i}"
                );
            }
        }
    }
    assert!(moved > 0, "no agent moved: nothing was checked");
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
    let rec = inspect_values(&rrd);
    assert_full_recording(&rec, &run_id, 3, 25);
    assert_values_match_the_run(&rec, &run_dir, 3);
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
    // The run goes on until this test stops it, so the viewer attaches mid-run however slow
    // its start is.
    let launch = Watched::start(&launch_args(sc_s, out_s, &run_id, UNENDING));
    // Attach once some rounds are recorded.
    wait_rounds(&run_dir, 20, "before the viewer");
    let rrd = tmp.path().join("mid.rrd");
    let mut view = Watched::start(&["view", out_s, "--save", rrd.to_str().expect("utf-8")]);
    // The view says where it attached: after round 20, while running.
    let prefix = format!("attached to run {run_id} at round ");
    let at: u64 = view.wait_line(|l| {
        let rest = l.strip_prefix(&prefix)?;
        assert!(rest.contains("still going"), "{l}");
        rest.split_whitespace().next()?.parse().ok()
    });
    assert!(
        at >= 20,
        "attached at round {at}, after round 20 was recorded"
    );
    // The rest: rounds the run records after the viewer attached.
    wait_rounds(&run_dir, at as usize + 50, "after the viewer attached");
    let total = interrupt_launch(launch, &run_dir);
    assert!(total >= at + 50, "{total} rounds in all, attached at {at}");
    let (status, viewed, err) = view.finish();
    assert!(
        status.success(),
        "swarm view failed: {status}\n{viewed}\n{err}"
    );
    assert!(viewed.contains("run finished: interrupted"), "{viewed}");
    assert!(
        viewed.contains(&format!("shown: {total} rounds of run {run_id}")),
        "{viewed}"
    );
    let rec = inspect_values(&rrd);
    assert_full_recording(&rec, &run_id, 3, total as i64);
    assert_values_match_the_run(&rec, &run_dir, 3);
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
    let mut view = Watched::start(&["view", out_s, "--save", rrd.to_str().expect("utf-8")]);
    // The launch starts once the viewer says it waits for it.
    let header = run_dir.join("view-header.json");
    view.wait_line(|l| {
        (l == format!(
            "swarm view: waiting for a launch to write {}",
            header.display()
        ))
        .then_some(())
    });
    let launch = spawn(&launch_args(sc_s, out_s, &run_id, "25"));
    ok(&wait(launch, "swarm launch"), "swarm launch");
    let (status, viewed, err) = view.finish();
    assert!(
        status.success(),
        "swarm view failed: {status}\n{viewed}\n{err}"
    );
    assert!(viewed.contains("run finished: rounds-done"), "{viewed}");
    assert_full_recording(&inspect(&rrd), &run_id, 3, 25);
}

/// The state letter of process `pid` (`R`, `S`, `T` stopped, `Z` zombie), `None` once gone.
fn proc_state(pid: u32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    stat.rsplit_once(')')?
        .1
        .split_whitespace()
        .next()?
        .chars()
        .next()
}

/// Polls until process `pid` is in one of the states `want` (or gone, if `None` is in it).
fn wait_state(pid: u32, want: &[Option<char>], what: &str) {
    let deadline = Instant::now() + WATCHDOG;
    while !want.contains(&proc_state(pid)) {
        assert!(
            Instant::now() < deadline,
            "{what}: process {pid} is {:?}, not {want:?}",
            proc_state(pid)
        );
        std::thread::sleep(Duration::from_millis(5));
    }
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
    let rrd = tmp.path().join("stalled.rrd");
    let view_arg = format!("--view={}", rrd.display());
    // The run goes on until this test stops it: it cannot end before the viewer is stalled.
    let mut args = launch_args(sc_s, out_s, &run_id, UNENDING);
    args.push(&view_arg);
    let launch = Watched::start(&args);
    wait_rounds(&run_dir, 5, "before stalling the viewer");
    // The `swarm view` child of the launch: stall it (SIGSTOP)...
    let view_pid = view_child(launch.pid());
    signal("-STOP", view_pid);
    wait_state(view_pid, &[Some('T')], "the stalled viewer");
    // ...and the swarm runs 400 more rounds while it is stalled...
    let stalled_at = lines(&run_dir.join("rounds.jsonl"));
    wait_rounds(&run_dir, stalled_at + 400, "with the viewer stalled");
    assert_eq!(proc_state(view_pid), Some('T'), "the viewer stayed stalled");
    // ...then the viewer is killed; the swarm goes on, and stops well when asked.
    signal("-KILL", view_pid);
    wait_state(view_pid, &[Some('Z'), None], "the killed viewer");
    let killed_at = lines(&run_dir.join("rounds.jsonl"));
    wait_rounds(&run_dir, killed_at + 100, "after the viewer was killed");
    let total = interrupt_launch(launch, &run_dir);
    assert!(total as usize >= killed_at + 100, "{total} rounds");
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
    let rec = inspect_values(&rrd);
    assert_full_recording(&rec, &run_id, 4, 30);
    assert_values_match_the_run(&rec, &run_dir, 4);
}

/// A local TCP port nobody listens on now (the OS picks it).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

#[test]
fn launch_with_view_on_a_port_serves_the_whole_run_to_a_viewer_that_connects() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sc = scenario(tmp.path(), 3);
    let run_dir = tmp.path().join("run");
    let run_id = unique_run_id("vp");
    let (sc_s, out_s) = (
        sc.to_str().expect("utf-8"),
        run_dir.to_str().expect("utf-8"),
    );
    let port = free_port();
    let view_arg = format!("--view={port}");
    // The run goes on until this test stops it: the viewer connects while it is served.
    let mut args = launch_args(sc_s, out_s, &run_id, UNENDING);
    args.push(&view_arg);
    let mut launch = Watched::start(&args);
    // The launch's `swarm view` says where it serves (its stderr is the launch's).
    let url = launch.wait_line(|l| {
        let rest = l.strip_prefix(&format!(
            "swarm view: serving run {run_id} on 127.0.0.1:{port}"
        ))?;
        Some(rest.rsplit_once("rerun --connect ")?.1.to_owned())
    });
    assert_eq!(url, format!("rerun+http://127.0.0.1:{port}/proxy"));
    wait_rounds(&run_dir, 20, "before the viewer connects");
    // A real gRPC client of the server (Rerun's own, as a viewer connects): rounds so far...
    let mut client = Watched::start(&[
        "replay",
        "--inspect",
        &url,
        "--values",
        "world/agents",
        "--values",
        "z",
    ]);
    client.wait_line(|l| (l == format!("swarm replay: receiving from {url}")).then_some(()));
    // ...and those the run records while it is connected.
    let connected_at = lines(&run_dir.join("rounds.jsonl"));
    wait_rounds(&run_dir, connected_at + 50, "with the viewer connected");
    let total = interrupt_launch(launch, &run_dir);
    // The server closes when the launch's `swarm view` ends with the run; so does the client.
    let (status, json, err) = client.finish();
    assert!(status.success(), "the client failed: {status}\n{err}");
    let rec: Value = serde_json::from_str(&json).expect("inspect prints JSON");
    assert_full_recording(&rec, &run_id, 3, total as i64);
    assert_values_match_the_run(&rec, &run_dir, 3);
}

#[test]
fn launch_with_view_spawn_starts_the_given_viewer_and_streams_the_whole_run_to_it() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sc = scenario(tmp.path(), 3);
    let run_dir = tmp.path().join("run");
    let run_id = unique_run_id("vs");
    let (sc_s, out_s) = (
        sc.to_str().expect("utf-8"),
        run_dir.to_str().expect("utf-8"),
    );
    // The viewer: a headless one, `swarm replay --receive` on the port Rerun tells it, started
    // by a script the way Rerun starts `rerun` (it answers `--version` with nothing, so no
    // version check applies). It writes what it received once the run's end event came.
    let t = tmp.path().display();
    let script = write_file(
        tmp.path(),
        "viewer.sh",
        &format!(
            "#!/bin/sh\nport=\nfor a in \"$@\"; do case \"$a\" in --version) exit 0;; --port=*) port=\"${{a#--port=}}\";; esac; done\n\
             echo \"$@\" > '{t}/viewer-args'\n\
             '{swarm}' replay --receive \"$port\" --values world/agents --values z > '{t}/received.tmp' 2> '{t}/receiver.err' && mv '{t}/received.tmp' '{t}/received.json'\n",
            swarm = bin("swarm").display()
        ),
    );
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    }
    let port = free_port();
    let view_arg = format!("--view=spawn:{port}");
    let mut args = launch_args(sc_s, out_s, &run_id, "30");
    args.extend([
        view_arg.as_str(),
        "--viewer-bin",
        script.to_str().expect("utf-8"),
    ]);
    ok(&swarm(&args), "swarm launch --view=spawn");
    // The viewer was started on the port asked for...
    let viewer_args = std::fs::read_to_string(tmp.path().join("viewer-args")).expect("viewer args");
    assert!(
        viewer_args
            .split_whitespace()
            .any(|a| a == format!("--port={port}")),
        "{viewer_args}"
    );
    // ...and received the whole run (the handshake: the file it writes at the end).
    let received = tmp.path().join("received.json");
    let deadline = Instant::now() + WATCHDOG;
    while !received.exists() {
        assert!(
            Instant::now() < deadline,
            "the viewer never got the end of the run; its stderr:\n{}",
            std::fs::read_to_string(tmp.path().join("receiver.err")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let rec: Value =
        serde_json::from_str(&std::fs::read_to_string(&received).expect("read")).expect("json");
    assert_full_recording(&rec, &run_id, 3, 30);
    assert_values_match_the_run(&rec, &run_dir, 3);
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

/// One record of `frames.jsonl` against the round it was written in (`rounds`: `rounds.jsonl`):
/// the active pair, written by its follower, both PNGs of the recorded size, the true relative
/// position, matches inside the images, and an estimate (returns `true`) near the truth and
/// equal to the round's report, or the reason it missed.
fn assert_frame_record(f: &Value, rounds: &[Value], run_dir: &Path) -> bool {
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
    let estimated = if let Some(e) = f["estimate"].as_array() {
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
        true
    } else {
        assert!(f["miss"].is_string(), "{f}");
        false
    };
    assert!(f["copy_ms"].as_f64().expect("copy_ms") > 0.0); // 0 = never measured
    assert!(f["write_ms"].as_f64().expect("write_ms") > 0.0);
    estimated
}

/// A recording of the vision run: the camera entities at the recorded rounds (4, 8, 12), the
/// previous frame an image, the time per round at every round.
fn assert_camera_entities(rrd: &Path) {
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
        if assert_frame_record(f, &rounds, &run_dir) {
            estimated += 1;
        }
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
        assert_camera_entities(rrd);
    }
}
