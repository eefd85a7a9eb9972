//! `vision` perception over three network-namespace hosts: a gossip pair whose agents are on
//! different hosts gets the predecessor's keypoints and descriptors (feature packets relayed by
//! the launch) instead of its 921,600-byte frame, and the run records the same seeded rounds
//! (pairs, cells, estimates, true positions) as the same launch on one host, where frames stay
//! zero-copy. Real processes, real shared memory, real namespaces, real OpenCV
//! (tests/src/netlab, tests/src/swarm_host.rs); skipped outside root unless CI=true.

use serde_json::Value;
use std::time::Duration;
use swarm_e2e::netlab::Lab;
use swarm_e2e::swarm_host::{SwarmHost, launch_on, launch_one_host, write_hosts_file};
use swarm_e2e::{Scenario, seeded_rounds, summary, write_file};

/// A hang detector, not a speed assertion.
const LIMIT: Duration = Duration::from_secs(300);

const CREDENTIAL: &str = "swarm:right-password\n";

/// One 640×480 RGB frame: what would cross hosts per frame without feature packets.
const RAW_FRAME: u64 = 640 * 480 * 3;

#[test]
fn three_hosts_record_the_same_rounds_as_one_host_for_vision_perception() {
    let Some(hosts) = Lab::or_skip("multi_host_vision", 3) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    // Five agents in blocks [0, 1] [2, 3] [4]: pairs (1, 2) and (3, 4) straddle hosts, pairs
    // (2, 3) and the leader's stay on one.
    let text = Scenario::line("multi-host-vision", 21, 4)
        .perception("model = \"vision\"")
        .environment("neighborhood")
        .max_rounds(16)
        .round_timeout_ms(30_000)
        .toml();
    let scenario = write_file(&dir, "scenario.toml", &text);
    let one = dir.join("one-host");
    launch_one_host(&scenario, &one, "mhv1", LIMIT);
    let mut served: Vec<SwarmHost> = (0..3)
        .map(|h| SwarmHost::builder(&hosts, h, &creds).limit(LIMIT).start())
        .collect();
    let file = write_hosts_file(&hosts, &dir, 3, "right-password");
    let three = dir.join("three-hosts");
    let file_arg = file.display().to_string();
    let mut launch = launch_on(&hosts, 0, &scenario, &three, &["--hosts", &file_arg]);
    let exit = launch.wait(LIMIT);
    let s = summary(&three);
    assert_eq!(
        s["outcome"],
        summary(&one)["outcome"],
        "{s:#}\nlaunch stderr: {}",
        exit.stderr
    );
    let parts = s["hosts"].as_array().expect("summary names the hosts");
    assert_eq!(parts.len(), 3, "{s:#}");
    assert!(parts.iter().all(|h| h["ended"] == "stopped"), "{parts:?}");
    for (h, child) in served.iter_mut().enumerate() {
        child.wait_line("run ", LIMIT);
        let ended = child.wait_line("run ", LIMIT);
        assert!(ended.contains("stopped by the launch"), "host {h}: {ended}");
    }

    let (a, b) = (seeded_rounds(&one), seeded_rounds(&three));
    assert!(!a.is_empty(), "the one-host run recorded no round");
    assert_eq!(a.len(), b.len(), "round counts differ");
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "round {} differs between one and three hosts", i + 1);
    }
    // The pairs that straddle hosts were active and estimated from what crossed, not missed.
    let straddling: Vec<&Value> = b
        .iter()
        .filter(|r| matches!(pair(r), Some([1, 2] | [3, 4])))
        .collect();
    assert!(
        !straddling.is_empty(),
        "no round activated a pair across hosts: {b:?}"
    );
    assert!(
        straddling.iter().any(|r| estimated(r)),
        "no round of a pair across hosts has a perceived estimate: {straddling:?}"
    );

    // What crossed: the launch relayed feature packets of agents 1 and 3 only, each a fraction
    // of a raw frame.
    let bridges = s["bridges"].as_array().expect("summary lists the bridges");
    let features: Vec<&Value> = bridges
        .iter()
        .filter(|f| {
            f["topic"]
                .as_str()
                .is_some_and(|t| t.starts_with("a2a/features/"))
        })
        .collect();
    let mut topics: Vec<&str> = features
        .iter()
        .filter_map(|f| f["topic"].as_str())
        .collect();
    topics.sort_unstable();
    assert_eq!(
        topics,
        vec!["a2a/features/from-1", "a2a/features/from-3"],
        "{bridges:?}"
    );
    let bytes: u64 = features.iter().filter_map(|f| f["bytes"].as_u64()).sum();
    let frames_sent = b.iter().filter(|r| crosses(r)).count() as u64;
    assert!(frames_sent > 0 && bytes > 0, "{bridges:?}");
    assert!(
        bytes < frames_sent * RAW_FRAME / 4,
        "{bytes} bytes of feature packets for {frames_sent} frames across hosts: not a fraction of {RAW_FRAME}-byte frames"
    );
    assert!(
        features
            .iter()
            .all(|f| f["refused"] == 0 && f["send_failures"] == 0),
        "{features:?}"
    );
}

/// The active pair `[i, i+1]` of a round line.
fn pair(r: &Value) -> Option<[u64; 2]> {
    let p = r["pair"].as_array()?;
    Some([p.first()?.as_u64()?, p.get(1)?.as_u64()?])
}

/// Whether a mover of the round perceived an estimate (from the frames or the packets).
fn estimated(r: &Value) -> bool {
    r["movers"]
        .as_array()
        .is_some_and(|m| m.iter().any(|m| !m["perceived"].is_null()))
}

/// Whether a frame of the round crossed hosts: agent 1's to 2 (pairs (1, 2), (2, 3)) or agent
/// 3's to 4 (pairs (3, 4), (4, 5)).
fn crosses(r: &Value) -> bool {
    matches!(pair(r), Some([lo, _]) if lo == 1 || lo == 2 || lo == 3 || lo == 4)
}
