//! `swarm launch --hosts H --trace FILE` over three network-namespace hosts, two of them with
//! their clock made to read off (`SWARM_TEST_CLOCK_SKEW_US`, inherited by the agents they
//! start: +2.5 s and -1.75 s): the launch prints each host's estimated clock offset and records
//! it in summary.json within rtt/2 of the true skew, fetches every host's agent logs and trace
//! events to out/hosts/<name>, and the merged trace holds the events of every agent on every
//! host (tracks named with their host and process id) on one timeline on which causality holds
//! after the correction: the launch's round starts before any agent's command of that round,
//! a pair agent's exchange ends before the launch's round does, and across hosts each agent's
//! exchange starts before its partner's ends (the partner waits for its message); every bound
//! allows the offsets' uncertainty (rtt/2 per host). The same trace without the correction
//! breaks them (so the check can fail). The launch's live viewer (`--view=FILE.rrd`) records the
//! run, and `swarm view --save` reads its folder afterwards. Real processes in real namespaces; skipped outside root
//! unless CI=true.

use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;
use std::time::Duration;
use swarm_e2e::netlab::Lab;
use swarm_e2e::swarm_host::{SwarmHost, launch_on, write_hosts_file};
use swarm_e2e::{Scenario, bin, run, summary, trace_events, write_file};

/// A hang detector, not a speed assertion.
const LIMIT: Duration = Duration::from_secs(240);

const CREDENTIAL: &str = "swarm:right-password\n";

/// The clock skew of hosts h0, h1, h2, microseconds.
const SKEW_US: [f64; 3] = [0.0, 2_500_000.0, -1_750_000.0];

/// A closed span: start and end on the merged timeline, microseconds.
#[derive(Debug, Clone, Copy)]
struct Span {
    start: f64,
    end: f64,
}

/// `(name, pid, tid, round) -> span` of the complete events.
fn spans(events: &[Value]) -> HashMap<(String, u64, u64, u64), Span> {
    let mut out = HashMap::new();
    for e in events.iter().filter(|e| e["ph"] == "X") {
        let (Some(ts), Some(dur), Some(round)) = (
            e["ts"].as_f64(),
            e["dur"].as_f64(),
            e["args"]["round"].as_u64(),
        ) else {
            continue;
        };
        let key = (
            e["name"].as_str().unwrap_or("").to_owned(),
            e["pid"].as_u64().unwrap_or(0),
            e["tid"].as_u64().unwrap_or(0),
            round,
        );
        out.insert(
            key,
            Span {
                start: ts,
                end: ts + dur,
            },
        );
    }
    out
}

/// The causality constraints of the module documentation on `spans`, each host's events shifted
/// by `shift[h]` more; `owner[a]` is agent `a`'s host, `slack[h]` its offset's uncertainty.
/// Returns (constraints checked, those violated, crossing-host gossip pairs checked).
fn check(
    spans: &HashMap<(String, u64, u64, u64), Span>,
    rounds: u64,
    owner: &[usize],
    slack: &[f64],
    shift: &[f64],
) -> (usize, Vec<String>, usize) {
    let agent = |name: &str, a: usize, r: u64| {
        spans
            .get(&(name.to_owned(), 2 + owner[a] as u64, a as u64 + 1, r))
            .map(|s| Span {
                start: s.start + shift[owner[a]],
                end: s.end + shift[owner[a]],
            })
    };
    let (mut checked, mut violated, mut crossing) = (0, Vec::new(), 0);
    for r in 1..=rounds {
        let Some(round) = spans.get(&("round".to_owned(), 1, 0, r)) else {
            continue;
        };
        let mut pair = Vec::new();
        for a in 0..owner.len() {
            let s = slack[owner[a]];
            if let Some(c) = agent("command", a, r) {
                checked += 1;
                if c.start + s < round.start {
                    violated.push(format!(
                        "round {r}: agent {a}'s command starts {:.0} µs before the launch's round",
                        round.start - c.start
                    ));
                }
            }
            if let Some(x) = agent("exchange", a, r) {
                pair.push((a, x));
                checked += 1;
                if x.end - s > round.end {
                    violated.push(format!(
                        "round {r}: agent {a}'s exchange ends {:.0} µs after the launch's round",
                        x.end - round.end
                    ));
                }
            }
        }
        if let [(a, xa), (b, xb)] = pair[..]
            && owner[a] != owner[b]
        {
            crossing += 1;
            let s = slack[owner[a]] + slack[owner[b]];
            for (p, xp, q, xq) in [(a, xa, b, xb), (b, xb, a, xa)] {
                checked += 1;
                if xp.start > xq.end + s {
                    violated.push(format!(
                        "round {r}: agent {p} (host h{}) starts its exchange {:.0} µs after agent {q} (host h{}) got its message",
                        owner[p],
                        xp.start - xq.end,
                        owner[q]
                    ));
                }
            }
        }
    }
    (checked, violated, crossing)
}

#[test]
fn three_hosts_with_skewed_clocks_give_one_causal_timeline_with_every_agent() {
    let Some(hosts) = Lab::or_skip("multi_host_trace", 3) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    let followers = 5;
    let scenario = Scenario::line("multi-host-trace", 21, followers)
        .perception("model = \"exact\"")
        .max_rounds(40);
    let scenario = write_file(&dir, "scenario.toml", &scenario.toml());
    let mut served: Vec<SwarmHost> = (0..3)
        .map(|h| {
            SwarmHost::builder(&hosts, h, &creds)
                .limit(LIMIT)
                .clock_skew_us(SKEW_US[h])
                .start()
        })
        .collect();
    let file = write_hosts_file(&hosts, &dir, 3, "right-password");
    let out = dir.join("traced");
    let trace_path = out.join("trace.json");
    let (file_arg, trace_arg) = (file.display().to_string(), trace_path.display().to_string());
    // The live viewer of the launch, recording to a file.
    let live = dir.join("live.rrd");
    let view_arg = format!("--view={}", live.display());
    let mut launch = launch_on(
        &hosts,
        0,
        &scenario,
        &out,
        &["--hosts", &file_arg, "--trace", &trace_arg, &view_arg],
    );
    let exit = launch.wait(LIMIT);
    let s = summary(&out);
    assert!(
        s["rounds"].as_u64().unwrap_or(0) > 0,
        "{s:#}\nstderr: {}",
        exit.stderr
    );
    let hosts_part = s["hosts"].as_array().expect("summary names the hosts");
    assert_eq!(hosts_part.len(), 3, "{s:#}");
    let (owner, slack, offsets) = offsets(hosts_part, &exit.stdout, followers);
    assert_fetched(&out, &owner, &s);
    let events = trace_events(&trace_path);
    assert_tracks(&events, &s, &owner);
    assert_causal(&events, &s, &owner, &slack, &offsets);

    for (h, child) in served.iter_mut().enumerate() {
        child.wait_line("run ", LIMIT);
        let ended = child.wait_line("run ", LIMIT);
        assert!(ended.contains("stopped by the launch"), "host {h}: {ended}");
    }

    assert!(
        std::fs::metadata(&live).is_ok_and(|m| m.len() > 0),
        "--view={} recorded nothing; launch stderr: {}",
        live.display(),
        exit.stderr
    );
    assert_view_reads(&dir, &out);
}

/// The offsets: printed at launch, in summary.json, within rtt/2 of the true skew. Returns each
/// agent's host, each host's slack (rtt/2 + 1 µs) and its offset.
fn offsets(
    hosts_part: &[Value],
    stdout: &[String],
    followers: usize,
) -> (Vec<usize>, Vec<f64>, Vec<f64>) {
    let mut owner = vec![usize::MAX; followers + 1];
    let mut slack = Vec::new();
    let mut offsets = Vec::new();
    for (h, part) in hosts_part.iter().enumerate() {
        assert_eq!(part["name"], format!("h{h}"), "{part}");
        assert_eq!(part["ended"], "stopped", "{part}");
        let offset = part["offset_us"].as_f64().expect("offset_us");
        let rtt = part["rtt_us"].as_f64().expect("rtt_us");
        assert!(rtt >= 0.0, "{part}");
        assert!(
            (offset - SKEW_US[h]).abs() <= rtt / 2.0 + 1.0,
            "host h{h}: offset {offset} µs is farther than rtt/2 = {} µs from its skew {} µs",
            rtt / 2.0,
            SKEW_US[h]
        );
        let printed = stdout
            .iter()
            .find(|l| l.starts_with(&format!("host h{h}: clock offset ")))
            .unwrap_or_else(|| panic!("no offset line for h{h} in {stdout:?}"));
        assert!(
            printed.contains(&format!("{:+.3} ms", offset / 1000.0)),
            "{printed} vs {offset}"
        );
        for a in part["agents"].as_array().expect("agents") {
            owner[a.as_u64().expect("id") as usize] = h;
        }
        slack.push(rtt / 2.0 + 1.0);
        offsets.push(offset);
    }
    assert!(owner.iter().all(|&o| o < 3), "{owner:?}");
    (owner, slack, offsets)
}

/// Every host's agent logs and trace events were fetched.
fn assert_fetched(out: &Path, owner: &[usize], s: &Value) {
    for (a, &h) in owner.iter().enumerate() {
        let host_dir = out.join("hosts").join(format!("h{h}"));
        for f in [
            format!("logs/agent-{a}.log"),
            format!("trace/agent-{a}.json"),
        ] {
            assert!(
                host_dir.join(&f).is_file(),
                "{} missing; summary: {s:#}",
                host_dir.join(&f).display()
            );
        }
    }
}

/// One timeline with every agent of every host, tracks named with the remote pids.
fn assert_tracks(events: &[Value], s: &Value, owner: &[usize]) {
    let pids: HashMap<u64, u64> = s["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .map(|a| {
            (
                a["agent"].as_u64().expect("id"),
                a["pid"].as_u64().expect("pid"),
            )
        })
        .collect();
    for (a, &h) in owner.iter().enumerate() {
        let (pid, tid) = (2 + h as u64, a as u64 + 1);
        let name = events
            .iter()
            .find(|e| e["name"] == "thread_name" && e["pid"] == pid && e["tid"] == tid)
            .and_then(|e| e["args"]["name"].as_str())
            .unwrap_or_else(|| panic!("no track name for agent {a} on h{h}"));
        assert!(
            name.contains(&format!("agent {a}"))
                && name.contains(&format!("pid {}", pids[&(a as u64)])),
            "{name}"
        );
        assert!(
            events
                .iter()
                .any(|e| e["ph"] == "X" && e["pid"] == pid && e["tid"] == tid),
            "no event of agent {a} (host h{h})"
        );
    }
    for h in 0..3u64 {
        let process = events
            .iter()
            .find(|e| e["name"] == "process_name" && e["pid"] == 2 + h)
            .and_then(|e| e["args"]["name"].as_str())
            .unwrap_or_else(|| panic!("host h{h} has no process name"));
        assert!(
            process.contains(&format!("host h{h}")) && process.contains("clock offset"),
            "{process}"
        );
    }
}

/// Causality holds after the correction, and not without it.
fn assert_causal(events: &[Value], s: &Value, owner: &[usize], slack: &[f64], offsets: &[f64]) {
    let spans = spans(events);
    let rounds = s["rounds"].as_u64().expect("rounds");
    let (checked, violated, crossing) = check(&spans, rounds, owner, slack, &[0.0; 3]);
    assert!(
        checked > 2 * rounds as usize && crossing > 0,
        "{checked} constraints, {crossing} pairs across hosts"
    );
    assert!(violated.is_empty(), "{violated:#?}");
    let (_, raw, _) = check(&spans, rounds, owner, slack, offsets);
    eprintln!(
        "offsets (µs) {offsets:?}, slack rtt/2 (µs) {slack:?}; {checked} constraints hold ({crossing} pairs across hosts); uncorrected, {} break",
        raw.len()
    );
    assert!(
        !raw.is_empty(),
        "without the correction the skewed hosts should break causality"
    );
}

/// `swarm view` reads the run folder of a launch over hosts like any other (headless: an
/// .rrd recording of every round).
fn assert_view_reads(dir: &Path, out: &Path) {
    let rrd = dir.join("view.rrd");
    let view = run(
        &bin("swarm"),
        &[
            "view",
            out.to_str().expect("utf-8"),
            "--save",
            rrd.to_str().expect("utf-8"),
        ],
        LIMIT,
    );
    assert!(view.status.success(), "swarm view: {}", view.stderr);
    assert!(
        std::fs::metadata(&rrd).is_ok_and(|m| m.len() > 0),
        "{}",
        view.stderr
    );
}
