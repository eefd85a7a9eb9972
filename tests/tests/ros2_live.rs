//! End-to-end tests of `swarm launch --ros2`: an independent Zenoh peer (the `eclipse-zenoh`
//! Python package, `tests/python/ros2_peer.py`) listens as a ROS 2 machine running rmw_zenoh
//! would, a seeded launch in its own temp dir and run id connects to it and publishes its
//! topics; the peer checks rmw_zenoh's key expressions and liveliness tokens, decodes every
//! payload with rosbags' CDR deserializer and every attachment with zenoh's own, and finds every
//! pose to be a true position of the run. Without anyone listening the run is unchanged.

use serde_json::Value;
use std::io::{BufRead as _, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use swarm_e2e::{Launched, Scenario, record_skip};

const WATCHDOG: Duration = Duration::from_secs(240);

/// A local TCP port nobody listens on now (the OS picks it).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn peer_present() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import zenoh, rosbags"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        let why = "python3 cannot import zenoh (eclipse-zenoh) and rosbags: `bash scripts/install-deps.sh` installs them";
        assert!(std::env::var("CI").as_deref() != Ok("true"), "{why}");
        record_skip("ros2_live", why);
    }
    ok
}

fn scenario() -> String {
    Scenario::line("ros2", 31, 4)
        .perception("model = \"contract\"\ndropout = 0.1")
        .max_rounds(400)
        .toml()
}

#[test]
fn an_independent_zenoh_peer_reads_the_live_topics_as_rmw_zenoh_writes_them() {
    if !peer_present() {
        return;
    }
    let sandbox = swarm_e2e::Sandbox::new("ros2live");
    let run = sandbox.out_dir();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut peer = Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("python/ros2_peer.py"))
        .args([&endpoint, "7", run.to_str().expect("utf-8"), "120"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start python3 ros2_peer.py");
    let mut out = BufReader::new(peer.stdout.take().expect("stdout"));
    let mut ready = String::new();
    out.read_line(&mut ready).expect("read");
    assert_eq!(ready.trim(), "ready", "the peer did not start");
    let scenario = sandbox.write("scenario.toml", &scenario());
    let launch = swarm_e2e::run_launch(
        Some(&scenario),
        &run,
        sandbox.run_id(),
        &[
            "--ros2",
            "--ros-domain",
            "7",
            "--ros2-connect",
            &endpoint,
            "--ros2-hz",
            "0",
        ],
        WATCHDOG,
    );
    assert!(launch.status.success(), "{}", launch.stderr);
    let rounds = swarm_e2e::rounds(&run).len();
    assert!(
        launch
            .stderr
            .contains(&format!("ROS 2: published {rounds} rounds")),
        "{}",
        launch.stderr
    );
    // The peer ends when the node's liveliness token is gone (the launch closed its session).
    let started = Instant::now();
    let status = loop {
        if let Some(s) = peer.try_wait().expect("wait") {
            break s;
        }
        if started.elapsed() > Duration::from_secs(120) {
            let _ = peer.kill();
            let _ = peer.wait();
            panic!("the peer did not end within 120 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut report = String::new();
    out.read_line(&mut report).expect("read");
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut peer.stderr.take().expect("stderr"), &mut stderr)
        .expect("stderr");
    assert!(status.success(), "{stderr}");
    let r: Value = serde_json::from_str(report.trim()).expect("the peer's JSON");
    assert_eq!(r["rounds"].as_u64(), Some(rounds as u64));
    assert_eq!(r["agents"], 5);
    assert_eq!(r["decoded"], r["samples"]);
    // Every pose of every agent after every round, and the initial ones, arrived.
    assert_eq!(r["poses"].as_u64(), Some(5 * (rounds as u64 + 1)));
    let topics: Vec<&str> = r["topics"]
        .as_array()
        .expect("topics")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for t in [
        "/swarm/agent_4/pose",
        "/tf",
        "/swarm/verdicts",
        "/swarm/targets",
    ] {
        assert!(topics.contains(&t), "{t} missing from {topics:?}");
    }
    let key = r["example_key"].as_str().expect("key");
    assert!(key.starts_with("7/swarm/"), "{key}");
}

#[test]
fn with_nobody_listening_the_run_is_the_same_run() {
    let text = scenario();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let with = Launched::run(
        "ros2none",
        Some(&text),
        &["--ros2", "--ros2-connect", &endpoint],
        WATCHDOG,
    );
    let without = Launched::run("ros2base", Some(&text), &[], WATCHDOG);
    assert!(with.out.status.success(), "{}", with.out.stderr);
    assert!(without.out.status.success(), "{}", without.out.stderr);
    let strip = |v: Vec<Value>| -> Vec<Value> {
        v.into_iter()
            .map(|mut l| {
                for k in swarm_e2e::WALL_CLOCK_KEYS {
                    l.as_object_mut().expect("object").remove(k);
                }
                l
            })
            .collect()
    };
    assert_eq!(strip(with.rounds()), strip(without.rounds()));
    assert!(
        with.out.stderr.contains("ROS 2: published"),
        "{}",
        with.out.stderr
    );
}
