//! The `async` schedule over network-namespace hosts (`swarm host` on each, `swarm launch
//! --hosts`): 16 followers over 3 hosts converge inside the guarantees, no agent is ever in two
//! gossips at once, the sequence numbers are complete and the pairs that straddle two hosts
//! gossip too (their lock protocol is relayed through the launch). And the limits of a launch
//! over hosts (agents per host, followers in all) are refused with errors that say which and
//! where, before anything is started. Real processes in real namespaces (tests/src/netlab, tests/src/swarm_host.rs);
//! the namespace tests are skipped outside root unless CI=true.

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;
use swarm_e2e::netlab::Lab;
use swarm_e2e::swarm_host::{SwarmHost, launch_on, write_hosts_file, write_hosts_toml};
use swarm_e2e::{Scenario, bin, rounds, run, summary, write_file};

/// A hang detector, not a speed assertion.
const LIMIT: Duration = Duration::from_secs(400);

const CREDENTIAL: &str = "swarm:right-password\n";

/// 16 followers in a line inside the guarantees (`contract` perception, 5 ms capture delay),
/// `async` at 8 ticks/s. The 16-follower run raises the speed to 40 m/s (inside the guarantees
/// with the skew, as `swarm check` confirms there), so it takes seconds of flight: at the
/// default 5 m/s it needed 1,600-5,300 updates and 40-120 s.
fn scenario(followers: usize) -> Scenario {
    Scenario::line("multi-host-async", 31, followers)
        .perception("model = \"contract\"\ndelay_ms = 5.0")
        .extra("schedule = \"async\"\ntick_hz = 8.0")
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {v}"))
}

/// Every update sharing an agent with another has a `[first capture, motion end]` interval
/// apart from it; returns how many such pairs were compared.
fn assert_no_agent_in_two_gossips(lines: &[Value]) -> usize {
    let mut by_agent: BTreeMap<u64, Vec<(f64, f64, u64)>> = BTreeMap::new();
    for l in lines {
        let (a, b) = (f(l, "first_capture_s"), f(l, "end_s"));
        assert!(
            a <= f(l, "start_s") && f(l, "start_s") <= b,
            "interval of {l}"
        );
        for m in l["pair"].as_array().expect("pair") {
            by_agent
                .entry(m.as_u64().expect("agent"))
                .or_default()
                .push((a, b, l["seq"].as_u64().expect("seq")));
        }
    }
    let mut compared = 0;
    for (agent, mut iv) in by_agent {
        iv.sort_by(|x, y| x.0.total_cmp(&y.0));
        for w in iv.windows(2) {
            compared += 1;
            assert!(
                w[0].1 <= w[1].0,
                "agent {agent} took part in updates {} [{}, {}] and {} [{}, {}] at once",
                w[0].2,
                w[0].0,
                w[0].1,
                w[1].2,
                w[1].0,
                w[1].1
            );
        }
    }
    compared
}

fn assert_no_run_files(shm: &Path, h: usize) {
    let left: Vec<_> = std::fs::read_dir(shm)
        .expect("shm")
        .flatten()
        .map(|e| e.file_name())
        .filter(|n| n.to_string_lossy().contains("-h"))
        .collect();
    assert!(left.is_empty(), "host {h} left {left:?}");
}

#[test]
fn sixteen_async_followers_over_three_hosts_converge_with_every_update_valid() {
    let Some(hosts) = Lab::or_skip("multi_host_async", 3) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    let scenario = write_file(&dir, "scenario.toml", &scenario(16).speed_mps(40.0).toml());
    let check = run(
        &bin("swarm"),
        &["check", scenario.to_str().expect("utf-8"), "--json"],
        LIMIT,
    );
    let verdict: Value = serde_json::from_str(&check.stdout).expect("check --json");
    // Other pairs can move a predecessor while a gossip captures, and nothing bounds the
    // capture skew of this scenario (no run.max_skew_ms): not guaranteed, and it says why.
    assert_eq!(verdict["verdict"], "not-guaranteed", "{verdict:#}");
    assert!(
        verdict["reasons"].to_string().contains("run.max_skew_ms"),
        "{verdict:#}"
    );
    let mut served: Vec<SwarmHost> = (0..3)
        .map(|h| SwarmHost::builder(&hosts, h, &creds).limit(LIMIT).start())
        .collect();
    let file = write_hosts_file(&hosts, &dir, 3, "right-password");
    let out = dir.join("three-hosts");
    let file_arg = file.display().to_string();
    let mut launch = launch_on(&hosts, 0, &scenario, &out, &["--hosts", &file_arg]);
    let exit = launch.wait(LIMIT);
    assert!(
        exit.status.success(),
        "exit {:?}\nstderr:\n{}",
        exit.status,
        exit.stderr
    );
    let s = summary(&out);
    assert_eq!(s["outcome"], "converged", "{s:#}");
    assert_eq!(s["monitors"]["safety_violations"], 0, "{s:#}");
    let z = s["final_z"].as_array().expect("z");
    assert!(z.iter().all(|v| v[0] == 0 && v[1] == 0), "final z {z:?}");
    // The hosts ran 17 agents in contiguous blocks 0..=5, 6..=11, 12..=16.
    let blocks: Vec<Vec<u64>> = s["hosts"]
        .as_array()
        .expect("summary names the hosts")
        .iter()
        .map(|h| {
            assert_eq!(h["ended"], "stopped", "{h}");
            h["agents"]
                .as_array()
                .expect("agents")
                .iter()
                .map(|a| a.as_u64().expect("id"))
                .collect()
        })
        .collect();
    assert_eq!(
        blocks,
        vec![
            (0..=5).collect::<Vec<_>>(),
            (6..=11).collect(),
            (12..=16).collect()
        ]
    );
    let lines = rounds(&out);
    assert!(!lines.is_empty());
    // Diagnostics for a slow run: the updates, the run's flight time and its longest pause.
    let mut starts: Vec<f64> = lines.iter().map(|l| f(l, "start_s")).collect();
    starts.sort_by(f64::total_cmp);
    let pause = starts
        .windows(2)
        .map(|w| (w[1] - w[0], w[0]))
        .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a });
    eprintln!(
        "three hosts: {} updates over {:.1} s; longest pause {:.2} s after {:.2} s; wall {} s",
        lines.len(),
        starts.last().copied().unwrap_or(0.0),
        pause.0,
        pause.1,
        s["wall_seconds"]
    );
    // Sequence numbers: each once, and complete (a converged run has no motion in flight).
    let mut seqs: Vec<u64> = lines
        .iter()
        .map(|l| l["seq"].as_u64().expect("seq"))
        .collect();
    seqs.sort_unstable();
    assert_eq!(seqs, (1..=lines.len() as u64).collect::<Vec<_>>());
    let a = &s["asynchronous"];
    assert_eq!(a["updates"].as_u64(), Some(lines.len() as u64), "{a:#}");
    assert_eq!(a["exclusion_checked"].as_u64(), Some(lines.len() as u64));
    assert!(lines.iter().all(|l| l["safe"] == true));
    assert_eq!(lines.iter().filter(|l| l["converged"] == true).count(), 1);
    let compared = assert_no_agent_in_two_gossips(&lines);
    assert!(compared > lines.len(), "{compared} comparisons");
    // The pairs that straddle two hosts gossiped: their lock requests, grants, captures and
    // exchanges went through the launch's relay.
    for pair in [[5u64, 6], [11, 12]] {
        let across = lines
            .iter()
            .filter(|l| l["pair"] == serde_json::json!(pair))
            .count();
        assert!(across > 0, "no update of the boundary pair {pair:?}");
    }
    // Every host ended the run, stopped its agents and left no file of it.
    for (h, child) in served.iter_mut().enumerate() {
        child.wait_line("run ", LIMIT);
        let ended = child.wait_line("run ", LIMIT);
        assert!(ended.contains("stopped by the launch"), "host {h}: {ended}");
        assert_no_run_files(&hosts.host(h).shm, h);
    }
}

/// `swarm launch` of `followers` followers, with a hosts file naming `hosts` hosts (none
/// running: every limit is checked before any host is asked), or on one host.
fn launch_error(tag: &str, followers: usize, hosts: Option<usize>) -> String {
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = write_file(dir.path(), "scenario.toml", &scenario(followers).toml());
    let out = dir.path().join("out");
    let mut args = vec![
        "launch".to_owned(),
        scenario.display().to_string(),
        "--out".to_owned(),
        out.display().to_string(),
        "--run-id".to_owned(),
        swarm_e2e::unique_run_id(tag),
        "--quiet".to_owned(),
    ];
    if let Some(k) = hosts {
        // Port 9 on loopback: nothing listens; the launch must not get that far.
        let endpoints: Vec<String> = (0..k).map(|_| "tcp/127.0.0.1:9".to_owned()).collect();
        let file = write_hosts_toml(dir.path(), &endpoints, Some("x"));
        // Distinct names are given by write_hosts_toml (h0, h1, ...).
        args.push("--hosts".to_owned());
        args.push(file.display().to_string());
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let r = run(&bin("swarm"), &args, LIMIT);
    assert!(!r.status.success(), "{tag}: the launch was not refused");
    assert!(!r.stderr.contains("panicked"), "{tag}: {}", r.stderr);
    assert!(
        !out.join("rounds.jsonl").exists(),
        "{tag}: a refused launch recorded rounds"
    );
    r.stderr
}

#[test]
fn the_limits_of_a_launch_over_hosts_are_refused_naming_the_limit_and_where() {
    // More than 256 followers on one host: the error names the key, the limit and --hosts.
    let e = launch_error("lim1", 300, None);
    assert!(
        e.contains("swarm.followers = 300") && e.contains("2..=256") && e.contains("--hosts"),
        "{e}"
    );
    // 300 followers (301 agents) on one host of a hosts file: more than 257 on hosts[0].
    let e = launch_error("lim2", 300, Some(1));
    assert!(
        e.contains("hosts.toml")
            && e.contains("301 agents on hosts[0] (h0)")
            && e.contains("at most 257 agents on each host")
            && e.contains("at least 2 hosts"),
        "{e}"
    );
    // 1,025 followers over 5 hosts: each host is within its limit, the total is not.
    let e = launch_error("lim3", 1025, Some(5));
    assert!(
        e.contains("swarm.followers = 1025") && e.contains("2..=1024") && e.contains("hosts"),
        "{e}"
    );
}
