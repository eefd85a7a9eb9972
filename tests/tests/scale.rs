//! End-to-end tests of swarms beyond the old limit of 64 agents: real `swarm` and `agent`
//! processes over real shared memory, each test with its own temp dir and run id, under a
//! watchdog. The per-host limit is `swarm_protocol::topics::MAX_FOLLOWERS` = 256 followers.

use serde_json::Value;
use std::time::Duration;
use swarm_e2e::{Launched, Scenario, agent_pids, alive, run_resources};

/// Generous: 81 debug-build agents start on two busy cores in about 10 s.
const WATCHDOG: Duration = Duration::from_secs(600);

#[test]
fn eighty_followers_start_run_and_stop_cleanly_with_every_agent_past_64_taking_part() {
    let followers = 80;
    let rounds = 60;
    let sc = Scenario::line("scale80", 11, followers).perception("model = \"exact\"");
    let l = Launched::run(
        "scale80",
        Some(&sc.toml()),
        &["--rounds", &rounds.to_string()],
        WATCHDOG,
    );
    let s = l.summary();
    assert_eq!(s["outcome"], "rounds-done", "{s:#}");
    assert!(
        l.out.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        l.out.status,
        l.out.stdout,
        l.out.stderr
    );
    // Every one of the 81 agents said hello (else the start-up fails) and ran the rounds.
    assert_eq!(s["rounds"], rounds, "{s:#}");
    assert!(s["startup_seconds"].as_f64().expect("startup_seconds") > 0.0);
    assert_eq!(s["monitors"]["estimates"], 2 * rounds, "{s:#}");
    assert_eq!(s["monitors"]["contract_violations"], 0, "{s:#}");
    assert_eq!(s["monitors"]["safety_violations"], 0, "{s:#}");
    let lines = l.rounds();
    assert_eq!(lines.len() as u64, rounds);
    // Agents numbered above 64 moved: their commands, gossip and reports crossed.
    let beyond: Vec<u64> = lines
        .iter()
        .map(|r| r["pair"][1].as_u64().expect("j"))
        .filter(|&j| j > 64)
        .collect();
    assert!(
        !beyond.is_empty(),
        "no pair beyond agent 64 in {rounds} rounds"
    );
    // The stop request reached all of them: each exited on its own, none needed a signal.
    let agents = s["agents"].as_array().expect("agents");
    assert_eq!(agents.len(), followers + 1);
    let not_exited: Vec<&Value> = agents.iter().filter(|a| a["stage"] != "exited").collect();
    assert!(
        not_exited.is_empty(),
        "agents not stopped by the request: {not_exited:?}"
    );
    for pid in agent_pids(&s) {
        assert!(!alive(pid), "agent process {pid} survived the run");
    }
    assert_eq!(run_resources(l.run_id()), Vec::<String>::new());
    assert_eq!(s["leftover_resources"].as_array().map(Vec::len), Some(0));
}

#[test]
fn a_swarm_above_the_per_host_limit_is_refused_naming_the_key_value_and_limit() {
    let sc = Scenario::line("scale257", 11, 257).perception("model = \"exact\"");
    let l = Launched::run("scale257", Some(&sc.toml()), &[], WATCHDOG);
    assert!(!l.out.status.success(), "stdout:\n{}", l.out.stdout);
    let err = &l.out.stderr;
    assert!(
        err.contains("swarm.followers = 257") && err.contains("2..=256 followers on one host"),
        "stderr: {err}"
    );
    assert!(!err.contains("panicked"), "stderr: {err}");
    // Refused before anything was opened or started.
    assert!(!l.out_dir().join("logs").exists());
    assert_eq!(run_resources(l.run_id()), Vec::<String>::new());
}

#[test]
fn simulate_takes_a_swarm_of_1024_followers() {
    let sb = swarm_e2e::Sandbox::new("sim1024");
    let sc = sb.write(
        "s.toml",
        &Scenario::line("sim1024", 3, 1024)
            .perception("model = \"exact\"")
            .max_rounds(20_000)
            .toml(),
    );
    let v = swarm_e2e::simulate_json(&sc, &["--trials", "1"], WATCHDOG);
    let trial = &v["trials"][0];
    // 20,000 steps are far from convergence for N = 1024: the run ends at its step limit,
    // having taken every step.
    assert_eq!(trial["steps"], 20_000, "{v:#}");
    assert_eq!(trial["outcome"], "budget", "{v:#}");
    assert_eq!(v["scenario"]["swarm"]["followers"], 1024);
    assert_eq!(v["initial"].as_array().map(Vec::len), Some(1024));
}
