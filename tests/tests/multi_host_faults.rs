//! Faults across hosts (`swarm launch --hosts` over network-namespace hosts): a host's link
//! cut mid-run, `swarm host` killed mid-run, a host unreachable at launch, the launch killed
//! mid-run, and a remote agent killed mid-run. For each: the run ends, `summary.json` names the
//! host, its agents and the reason, `rounds.jsonl` is intact up to the last round, and no
//! process or shared-memory file of the run is left on any host. Real processes in real
//! namespaces (tests/src/netlab, tests/src/swarm_host.rs); skipped outside root unless CI=true. Each test has its own
//! hosts and run ids, so they can run in parallel.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use swarm_e2e::netlab::{HostChild, Lab};
use swarm_e2e::swarm_host::{SwarmHost, launch_on, write_hosts_file};
use swarm_e2e::{Scenario, alive, children, rounds, summary, wait_for_rounds, write_file};

/// A hang detector, not a speed assertion.
const LIMIT: Duration = Duration::from_secs(240);

const CREDENTIAL: &str = "swarm:right-password\n";

/// The round timeout and stop grace of these runs: a fault must end the run within their sum
/// (the deadline).
const ROUND_TIMEOUT: Duration = Duration::from_millis(3000);
const STOP_GRACE: Duration = Duration::from_millis(1000);

/// The Zenoh link lease of the launch and of every host: a cut link is noticed within it, so
/// shorter than the round timeout (Zenoh's default, 10 s, ended a cut run ~10.5 s after the cut).
const LEASE_MS: &str = "2000";

/// Slack over the deadline for a loaded machine (the runs of a test suite share two cores); a
/// run that waited out Zenoh's default lease would still exceed it.
const SLACK: Duration = Duration::from_millis(3000);

/// `k` namespace hosts, each serving `swarm host` (those in `serve`), a scenario that runs
/// until stopped (`--rounds` far beyond the test) and the hosts file.
struct Setup {
    hosts: Lab,
    served: Vec<Option<SwarmHost>>,
    scenario: PathBuf,
    file: PathBuf,
    out: PathBuf,
}

fn setup(test: &str, tag: &str, k: usize, serve: &[usize]) -> Option<Setup> {
    let hosts = Lab::or_skip(test, k)?;
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    let scenario = Scenario::line(tag, 21, 4)
        .perception("model = \"exact\"")
        .max_rounds(1_000_000)
        .round_timeout_ms(ROUND_TIMEOUT.as_millis() as u64);
    let scenario = write_file(&dir, "scenario.toml", &scenario.toml());
    let served = (0..k)
        .map(|h| {
            serve.contains(&h).then(|| {
                SwarmHost::builder(&hosts, h, &creds)
                    .limit(LIMIT)
                    .args(&["--lease-ms", LEASE_MS])
                    .start()
            })
        })
        .collect();
    let file = write_hosts_file(&hosts, &dir, k, "right-password");
    // The launch's session announces the same short lease (`[zenoh]` may follow `[[hosts]]`).
    let mut text = std::fs::read_to_string(&file).expect("hosts file");
    text.push_str(&format!("\n[zenoh]\nlease_ms = {LEASE_MS}\n"));
    std::fs::write(&file, text).expect("hosts file");
    let out = dir.join("run");
    Some(Setup {
        hosts,
        served,
        scenario,
        file,
        out,
    })
}

impl Setup {
    /// Starts the launch on host 0 with `extra` arguments.
    fn launch(&self, out: &Path, extra: &[&str]) -> HostChild {
        let file = self.file.display().to_string();
        let grace = STOP_GRACE.as_millis().to_string();
        let mut args = vec!["--hosts", &file, "--stop-grace-ms", &grace];
        args.extend_from_slice(extra);
        launch_on(&self.hosts, 0, &self.scenario, out, &args)
    }

    /// Starts an endless run and returns once it recorded some rounds.
    fn launch_running(&self) -> HostChild {
        let launch = self.launch(&self.out, &["--rounds", "100000000"]);
        wait_for_rounds(&self.out, 10, LIMIT);
        launch
    }

    fn host(&mut self, h: usize) -> &mut SwarmHost {
        self.served[h].as_mut().expect("a served host")
    }

    /// The agent processes `swarm host` on host `h` runs now.
    fn agents_of(&self, h: usize) -> Vec<u32> {
        let pid = self.served[h].as_ref().expect("a served host").pid();
        let agents = children(pid);
        assert!(!agents.is_empty(), "host {h} runs no agent");
        agents
    }

    /// Host `h`'s private shared-memory files of a run (its local run ids end in `-h<i>`, the
    /// launch's carry the run id given on the command line, which starts `tmh`).
    fn run_files(&self, h: usize) -> Vec<String> {
        let mut out = Vec::new();
        for dir in [&self.hosts.host(h).shm, &self.hosts.host(h).iox] {
            swarm_e2e::files_with(dir, "sw_tmh", &mut out);
        }
        out
    }

    /// Host `h` holds no file of the run (its clean-up may still be going on: waits a while).
    fn assert_clean(&self, h: usize) {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let left = self.run_files(h);
            if left.is_empty() {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "host {h} left {} files of the run, e.g. {:?}",
                left.len(),
                &left[..left.len().min(5)]
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// Waits until none of `pids` runs (a hang detector).
/// The launch ended within the round timeout plus the stop grace of the fault (and `SLACK`).
fn assert_within_deadline(took: Duration, fault: &str) {
    let deadline = ROUND_TIMEOUT + STOP_GRACE;
    assert!(
        took <= deadline + SLACK,
        "{fault}: the launch ended {took:?} after the fault, past the round timeout + stop grace \
         ({deadline:?}, + {SLACK:?} of slack)"
    );
}

fn assert_exit(pids: &[u32], what: &str) {
    let deadline = Instant::now() + LIMIT;
    while pids.iter().any(|&p| alive(p)) {
        assert!(
            Instant::now() < deadline,
            "{what}: {:?} still run",
            pids.iter().filter(|&&p| alive(p)).collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `rounds.jsonl` holds whole JSON lines numbered 1, 2, ... and as many as `summary.json` says.
fn assert_rounds_intact(out: &Path, s: &Value) {
    let text = std::fs::read_to_string(out.join("rounds.jsonl")).expect("rounds.jsonl");
    assert!(text.is_empty() || text.ends_with('\n'), "a torn last line");
    let all = rounds(out);
    assert!(!all.is_empty(), "no rounds recorded");
    for (i, r) in all.iter().enumerate() {
        assert_eq!(r["round"].as_u64(), Some(i as u64 + 1), "round {i}: {r}");
    }
    assert_eq!(s["rounds"].as_u64(), Some(all.len() as u64), "{s:#}");
}

/// The summary's entry of host `name`.
fn host_entry<'a>(s: &'a Value, name: &str) -> &'a Value {
    s["hosts"]
        .as_array()
        .expect("summary names the hosts")
        .iter()
        .find(|h| h["name"] == name)
        .unwrap_or_else(|| panic!("no host {name} in {s:#}"))
}

/// The reasons a lost host is given: its token dropped, or no answer to the stop request.
const LOST: [&str; 2] = [
    "liveliness token was dropped",
    "did not answer the stop request",
];

/// A lost host: named, with its agents, `lost` and one of `reasons`; the others stopped.
fn assert_lost(s: &Value, name: &str, reasons: &[&str]) {
    let h = host_entry(s, name);
    assert_eq!(h["ended"], "lost", "{s:#}");
    assert!(
        h["reason"]
            .as_str()
            .is_some_and(|r| reasons.iter().any(|x| r.contains(x))),
        "{s:#}"
    );
    let agents: Vec<u64> = h["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    assert!(!agents.is_empty(), "{s:#}");
    for a in &agents {
        let end = s["agents"]
            .as_array()
            .expect("agents")
            .iter()
            .find(|e| e["agent"].as_u64() == Some(*a))
            .unwrap_or_else(|| panic!("agent {a} missing in {s:#}"));
        assert_eq!(end["stage"], "lost", "{s:#}");
    }
    let message = s["message"].as_str().unwrap_or("");
    assert!(message.contains(&format!("host {name}")), "{message}");
    for other in s["hosts"].as_array().expect("hosts") {
        if other["name"] != name {
            assert_eq!(other["ended"], "stopped", "{s:#}");
        }
    }
}

#[test]
fn a_host_whose_link_goes_down_mid_run_ends_the_run_and_is_reported_lost() {
    let Some(mut t) = setup("multi_host_faults", "mhf-cut", 2, &[0, 1]) else {
        return;
    };
    let mut launch = t.launch_running();
    let agents = t.agents_of(1);
    t.hosts.cut(1);
    let fault = Instant::now();
    let exit = launch.wait(LIMIT);
    let took = fault.elapsed();
    eprintln!("link cut: the launch ended {took:?} after the cut");
    for line in exit.stderr.lines().filter(|l| l.contains("WARN")) {
        eprintln!("link cut: the launch warned: {line}");
    }
    assert_within_deadline(took, "a cut link");
    let s = summary(&t.out);
    eprintln!(
        "link cut: {} ({} s of rounds); h1: {}",
        s["message"],
        s["wall_seconds"],
        host_entry(&s, "h1")["reason"]
    );
    assert_lost(&s, "h1", &LOST);
    assert_eq!(s["outcome"], "agent-crashed", "{s:#}");
    assert!(
        s["message"]
            .as_str()
            .is_some_and(|m| m.starts_with("host h1 was lost during round")),
        "{s:#}"
    );
    assert_rounds_intact(&t.out, &s);
    assert!(exit.status.code().is_some(), "{exit:?}");
    // The cut host notices the launch is gone (its Zenoh lease runs out), stops its agents
    // and cleans up; the other stopped when asked.
    t.host(1).wait_line("run ", LIMIT);
    let ended = t.host(1).wait_line("run ", LIMIT);
    assert!(ended.contains("the launch is gone"), "{ended}");
    assert_exit(&agents, "the cut host's agents");
    t.assert_clean(1);
    t.assert_clean(0);
    t.hosts.restore(1);
}

#[test]
fn a_swarm_host_killed_mid_run_leaves_agents_that_exit_by_themselves() {
    let Some(mut t) = setup("multi_host_faults", "mhf-host", 2, &[0, 1]) else {
        return;
    };
    let mut launch = t.launch_running();
    let agents = t.agents_of(1);
    t.host(1).kill();
    let fault = Instant::now();
    // Nobody stops them: they notice their parent is gone.
    assert_exit(&agents, "the orphaned agents");
    eprintln!(
        "swarm host killed: its agents exited {:?} after",
        fault.elapsed()
    );
    let _ = launch.wait(LIMIT);
    let took = fault.elapsed();
    eprintln!("swarm host killed: the launch ended {took:?} after");
    assert_within_deadline(took, "a killed swarm host");
    let s = summary(&t.out);
    eprintln!(
        "swarm host killed: {} ({} s of rounds); h1: {}",
        s["message"],
        s["wall_seconds"],
        host_entry(&s, "h1")["reason"]
    );
    assert_lost(&s, "h1", &LOST);
    assert_rounds_intact(&t.out, &s);
    t.assert_clean(1);
    t.assert_clean(0);
}

#[test]
fn a_host_unreachable_at_launch_is_named_and_nothing_runs_on_the_others() {
    // h1 is in the hosts file but serves nothing.
    let Some(mut t) = setup("multi_host_faults", "mhf-unreach", 2, &[0]) else {
        return;
    };
    let started = Instant::now();
    let out = t.out.clone();
    let mut launch = t.launch(&out, &["--startup-timeout-ms", "3000"]);
    let exit = launch.wait(LIMIT);
    assert!(!exit.status.success(), "{exit:?}");
    assert!(
        exit.stderr.contains("h1 (tcp/") && exit.stderr.contains("did not answer"),
        "the error should name the unreachable host: {}",
        exit.stderr
    );
    assert!(
        !exit.stderr.contains("h0 ("),
        "h0 answered: {}",
        exit.stderr
    );
    assert!(!exit.stderr.contains("panicked"), "{}", exit.stderr);
    // The launch gives up when its start-up timeout (3 s) has passed, not at the watchdog:
    // bounded by that timeout plus the stop grace and the documented slack (`launch.wait`
    // kills at LIMIT, so `elapsed < LIMIT` could never fail).
    let startup = Duration::from_millis(3000);
    assert!(
        started.elapsed() <= startup + STOP_GRACE + SLACK,
        "the refused launch took {:?}, past its start-up timeout {startup:?} + stop grace {STOP_GRACE:?} + slack {SLACK:?}",
        started.elapsed()
    );
    let host = t.host(0);
    let seen = host.wait(Duration::from_millis(500));
    assert!(
        !seen.stdout.iter().any(|l| l.starts_with("run ")),
        "host 0 started a run: {:?}",
        seen.stdout
    );
    assert!(
        !t.hosts.path().join("h0-runs").exists(),
        "h0 made a run folder"
    );
    t.assert_clean(0);
}

#[test]
fn a_killed_launch_ends_every_hosts_agents_and_the_hosts_serve_the_next_launch() {
    let Some(mut t) = setup("multi_host_faults", "mhf-launch", 2, &[0, 1]) else {
        return;
    };
    let mut launch = t.launch_running();
    let agents: Vec<u32> = (0..2).flat_map(|h| t.agents_of(h)).collect();
    launch.kill();
    let fault = Instant::now();
    let _ = launch.wait(LIMIT);
    for h in 0..2 {
        t.host(h).wait_line("run ", LIMIT);
        let ended = t.host(h).wait_line("run ", LIMIT);
        assert!(ended.contains("the launch is gone"), "host {h}: {ended}");
    }
    assert_exit(&agents, "the agents of the killed launch");
    eprintln!(
        "launch killed: every agent exited {:?} after",
        fault.elapsed()
    );
    t.assert_clean(0);
    t.assert_clean(1);
    // The hosts wait again: a second launch runs to its end.
    let again = t.hosts.path().join("again");
    let mut second = t.launch(&again, &["--rounds", "30"]);
    let exit = second.wait(LIMIT);
    assert!(exit.status.success(), "{exit:?}");
    let s = summary(&again);
    assert_eq!(s["rounds"], 30, "{s:#}");
    for h in s["hosts"].as_array().expect("hosts") {
        assert_eq!(h["ended"], "stopped", "{s:#}");
    }
    t.assert_clean(0);
    t.assert_clean(1);
}

#[test]
fn a_remote_agent_killed_mid_run_ends_the_run_naming_host_and_agent() {
    let Some(mut t) = setup("multi_host_faults", "mhf-agent", 2, &[0, 1]) else {
        return;
    };
    let mut launch = t.launch_running();
    let agents = t.agents_of(1);
    let victim = agents[0];
    let status = std::process::Command::new("kill")
        .args(["-KILL", &victim.to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    let fault = Instant::now();
    let exit = launch.wait(LIMIT);
    let took = fault.elapsed();
    eprintln!("agent killed: the launch ended {took:?} after");
    assert_within_deadline(took, "a killed remote agent");
    let s = summary(&t.out);
    assert_rounds_intact(&t.out, &s);
    assert_ne!(s["outcome"], "converged", "{s:#}");
    let h1 = host_entry(&s, "h1");
    let killed = s["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .find(|a| a["pid"].as_u64() == Some(u64::from(victim)))
        .unwrap_or_else(|| panic!("pid {victim} not in {s:#}"));
    let id = killed["agent"].as_u64().expect("agent id");
    assert!(
        h1["exits"]
            .as_array()
            .expect("exits")
            .iter()
            .any(|e| e["agent"].as_u64() == Some(id)
                && e["status"].as_str().is_some_and(|x| x.contains("SIGKILL"))),
        "{s:#}"
    );
    // The driver ended the run on the host's report, naming the agent as on one host.
    assert_eq!(s["outcome"], "agent-crashed", "{s:#}");
    assert_eq!(s["failed_agent"].as_u64(), Some(id), "{s:#}");
    let message = s["message"].as_str().unwrap_or("");
    assert!(
        message.contains(&format!("host h1: agent {id}")),
        "{message}\n{}",
        exit.stderr
    );
    t.host(1).wait_line("run ", LIMIT);
    let ended = t.host(1).wait_line("run ", LIMIT);
    assert!(ended.contains("stopped by the launch"), "{ended}");
    assert_exit(&agents, "host 1's agents");
    t.assert_clean(0);
    t.assert_clean(1);
}
