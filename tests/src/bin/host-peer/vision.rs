//! `host-peer vision-bytes`: the bytes between hosts per round of a `vision` run, feature
//! packets (keypoints and descriptors) against the raw frames they replace. Starts `swarm host`
//! on three network-namespace hosts and launches the same `vision` scenario `--runs` times
//! (seeds `S`, `S+1`, ...), each a real run: rendered frames, OpenCV, the launch relaying every
//! message between hosts. The figures come from the launch's bridge byte counters
//! (`summary.json`, `bridges`): the payload bytes of the `a2a/features/...` relays (feature
//! packets) and of the `a2a/gossip/...` relays. The baseline is what the same run's frames
//! crossing hosts would have cost as raw frames: the number of frames that crossed (counted
//! from the run's rounds and its hosts' agents) × the frame's bytes. Prints a Markdown table
//! of medians over the runs.

use std::time::Duration;

use serde_json::Value;
use swarm_e2e::netlab::Lab;
use swarm_e2e::swarm_host::{SwarmHost, launch_on, write_hosts_file};
use swarm_e2e::{Scenario, rounds, summary, write_file};

use broker_free_ipc::peer::{Args, BoxError};

const LIMIT: Duration = Duration::from_secs(600);
const HOSTS: usize = 3;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// What one run moved between hosts.
struct Moved {
    rounds: u64,
    crossed_frames: u64,
    feature_bytes: u64,
    feature_messages: u64,
    gossip_bytes: u64,
}

fn topic_sum(bridges: &[Value], prefix: &str, field: &str) -> u64 {
    bridges
        .iter()
        .filter(|b| b["topic"].as_str().is_some_and(|t| t.starts_with(prefix)))
        .filter_map(|b| b[field].as_u64())
        .sum()
}

fn one_run(hosts: &Lab, file: &str, seed: u64, args: &Args) -> Result<Moved, BoxError> {
    let followers: usize = args.get("followers", Some(5))?;
    let max_rounds: u64 = args.get("rounds", Some(20))?;
    let dir = hosts.path().join(format!("seed-{seed}"));
    std::fs::create_dir_all(&dir)?;
    let text = Scenario::line("vision-bytes", seed, followers)
        .perception("model = \"vision\"")
        .environment("neighborhood")
        .max_rounds(max_rounds)
        .round_timeout_ms(30_000)
        .toml();
    let scenario = write_file(&dir, "scenario.toml", &text);
    let out = dir.join("out");
    let mut launch = launch_on(hosts, 0, &scenario, &out, &["--hosts", file]);
    let exit = launch.wait(LIMIT);
    let s = summary(&out);
    let bridges = s["bridges"]
        .as_array()
        .ok_or_else(|| format!("seed {seed}: summary.json has no bridges: {}", exit.stderr))?;
    // Which host each agent ran on.
    let mut owner = vec![usize::MAX; followers + 1];
    for (h, part) in s["hosts"].as_array().into_iter().flatten().enumerate() {
        for a in part["agents"].as_array().into_iter().flatten() {
            if let Some(o) = a.as_u64().and_then(|a| owner.get_mut(a as usize)) {
                *o = h;
            }
        }
    }
    let lines = rounds(&out);
    // Pair (lo, hi): agent lo-1's frame goes to lo, lo's to hi.
    let crossed_frames = lines
        .iter()
        .filter_map(|r| {
            let p = r["pair"].as_array()?;
            Some((p.first()?.as_u64()? as usize, p.get(1)?.as_u64()? as usize))
        })
        .map(|(lo, hi)| {
            let a = u64::from(lo >= 1 && owner.get(lo - 1) != owner.get(lo));
            let b = u64::from(owner.get(lo) != owner.get(hi));
            a + b
        })
        .sum();
    Ok(Moved {
        rounds: lines.len() as u64,
        crossed_frames,
        feature_bytes: topic_sum(bridges, "a2a/features/", "bytes"),
        feature_messages: topic_sum(bridges, "a2a/features/", "messages"),
        gossip_bytes: topic_sum(bridges, "a2a/gossip/", "bytes"),
    })
}

/// Runs the benchmark and prints the table.
pub(crate) fn run(args: &Args) -> Result<(), BoxError> {
    let runs: u64 = args.get("runs", Some(3))?;
    let seed: u64 = args.get("seed", Some(31))?;
    let frame_bytes: u64 = 640 * 480 * 3;
    let hosts = Lab::new(HOSTS).map_err(|e| format!("cannot make {HOSTS} hosts: {e}"))?;
    let creds = write_file(hosts.path(), "credentials", "swarm:bench-password\n");
    let mut served: Vec<SwarmHost> = (0..HOSTS)
        .map(|h| SwarmHost::builder(&hosts, h, &creds).limit(LIMIT).start())
        .collect();
    let file = write_hosts_file(&hosts, hosts.path(), HOSTS, "bench-password");
    let file = file.display().to_string();
    let mut per_round_features = Vec::new();
    let mut per_round_raw = Vec::new();
    let mut per_round_gossip = Vec::new();
    let mut per_frame = Vec::new();
    let mut ratio = Vec::new();
    for r in 0..runs {
        let m = one_run(&hosts, &file, seed + r, args)?;
        if m.rounds == 0 || m.crossed_frames == 0 || m.feature_bytes == 0 {
            return Err(format!(
                "seed {}: {} rounds, {} frames across hosts, {} feature bytes: nothing to measure",
                seed + r,
                m.rounds,
                m.crossed_frames,
                m.feature_bytes
            )
            .into());
        }
        let rounds = m.rounds as f64;
        let raw = (m.crossed_frames * frame_bytes) as f64;
        eprintln!(
            "seed {}: {} rounds, {} frames across hosts, {} feature messages, {} feature bytes, {} gossip bytes",
            seed + r,
            m.rounds,
            m.crossed_frames,
            m.feature_messages,
            m.feature_bytes,
            m.gossip_bytes
        );
        per_round_features.push(m.feature_bytes as f64 / rounds);
        per_round_raw.push(raw / rounds);
        per_round_gossip.push(m.gossip_bytes as f64 / rounds);
        per_frame.push(m.feature_bytes as f64 / m.crossed_frames as f64);
        ratio.push(m.feature_bytes as f64 / raw);
    }
    for s in &mut served {
        s.stop(Duration::from_secs(20));
    }
    let (f, raw, g) = (
        median(per_round_features),
        median(per_round_raw),
        median(per_round_gossip),
    );
    println!(
        "Bytes between hosts per round, `vision` perception, 3 hosts (median of {runs} runs; payload bytes counted by the launch's bridges)\n"
    );
    println!("| what crosses hosts | bytes per round | bytes per frame across | vs raw frames |");
    println!("|---|---:|---:|---:|");
    println!(
        "| raw frames (640×480 RGB, {frame_bytes} B each; baseline) | {raw:.0} | {frame_bytes} | 1.000 |"
    );
    println!(
        "| feature packets (ORB keypoints + descriptors, 8 KiB chunks) | {f:.0} | {:.0} | {:.3} |",
        median(per_frame),
        median(ratio)
    );
    println!(
        "| gossip (cells), for scale | {g:.0} | – | {:.5} |",
        g / raw
    );
    Ok(())
}
