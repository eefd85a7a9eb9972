//! End-to-end tests of how a launch starts and ends outside the rounds: an agent that exits
//! before its hello, an agent that never says hello (the start-up timeout), an agent binary
//! that does not exist, SIGTERM to the orchestrator, and a run id launched again after every
//! process of its first launch was killed with SIGKILL. Real `swarm` and `agent` processes (the
//! failing agents are the real agent with an injected `--fault`; a file that is not executable
//! stands for a wrong `--agent-bin`), each test in its own temp dir with its own run id. Every wait is a handshake (a round recorded, a process gone) under a watchdog.

use serde_json::Value;
use std::time::{Duration, Instant};
use swarm_e2e::{
    Sandbox, Scenario, agent_pids, alive, children, finish, rounds, run_launch, run_resources,
    start_launch, summary, wait_for_rounds,
};

const WATCHDOG: Duration = Duration::from_secs(240);

/// The angular counterexample: it never converges, so a run goes on until it is stopped.
fn endless() -> String {
    Scenario::angular_counterexample("paper", 100_000_000).toml()
}

/// Every agent of the summary is gone and the run left nothing in shared memory.
fn assert_nothing_left(sb: &Sandbox, s: &Value) {
    for pid in agent_pids(s) {
        assert!(!alive(pid), "agent process {pid} survived: {s:#}");
    }
    assert_eq!(run_resources(sb.run_id()), Vec::<String>::new());
    assert_eq!(s["leftover_resources"].as_array().map(Vec::len), Some(0));
}

/// Waits until none of `pids` is alive (a hang detector, not a speed assertion).
fn wait_gone(pids: &[u32]) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while pids.iter().any(|p| alive(*p)) {
        assert!(Instant::now() < deadline, "processes {pids:?} still alive");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn an_agent_that_exits_before_its_hello_fails_the_start_naming_the_agent_and_its_status() {
    let sb = Sandbox::new("lc-exit");
    let sc = sb.write("s.toml", &Scenario::line("e2e", 11, 2).toml());
    // The real agent 1 joins the run (its node and ports exist) and exits 3 before its hello.
    let f = run_launch(
        Some(&sc),
        &sb.out_dir(),
        sb.run_id(),
        &["--fault", "1:exit-before-hello"],
        WATCHDOG,
    );
    assert_eq!(f.status.code(), Some(3), "{}", f.stderr);
    let s = summary(&sb.out_dir());
    assert_eq!(s["outcome"], "startup-failed", "{s:#}");
    let failed = s["failed_agent"].as_u64().expect("failed agent");
    assert_eq!(failed, 1, "{s:#}");
    assert_eq!(s["failed_status"], "exit status 3");
    let msg = s["message"].as_str().expect("message");
    let want = format!("agent {failed} exited during start-up with exit status 3");
    assert!(msg.contains(&want), "{msg}");
    assert!(f.stderr.contains(&want), "stderr: {}", f.stderr);
    assert_eq!(s["rounds"], 0);
    assert!(rounds(&sb.out_dir()).is_empty());
    // Every agent (leader and two followers) was started and waited for.
    let agents = s["agents"].as_array().expect("agents");
    assert_eq!(agents.len(), 3, "{s:#}");
    assert_nothing_left(&sb, &s);
}

#[test]
fn agents_that_never_say_hello_fail_the_start_after_the_startup_timeout() {
    let sb = Sandbox::new("lc-mute");
    let sc = sb.write("s.toml", &Scenario::line("e2e", 11, 2).toml());
    // Every real agent joins the run and waits, silent: none says hello.
    let f = run_launch(
        Some(&sc),
        &sb.out_dir(),
        sb.run_id(),
        &[
            "--fault",
            "0:no-hello",
            "--fault",
            "1:no-hello",
            "--fault",
            "2:no-hello",
            "--startup-timeout-ms",
            "1500",
            "--stop-grace-ms",
            "300",
        ],
        WATCHDOG,
    );
    assert_eq!(f.status.code(), Some(3), "{}", f.stderr);
    let s = summary(&sb.out_dir());
    assert_eq!(s["outcome"], "startup-failed", "{s:#}");
    let msg = s["message"].as_str().expect("message");
    assert!(
        msg.contains("agents [0, 1, 2] did not start within 1.5s"),
        "{msg}"
    );
    assert!(
        f.stderr.contains("did not start within 1.5s"),
        "{}",
        f.stderr
    );
    assert_eq!(s["rounds"], 0);
    // The silent agents do not read the stop request: the staged stop ended them.
    let agents = s["agents"].as_array().expect("agents");
    assert_eq!(agents.len(), 3);
    assert!(
        agents
            .iter()
            .all(|a| a["stage"] == "terminated" || a["stage"] == "killed"),
        "{s:#}"
    );
    assert_nothing_left(&sb, &s);
}

#[test]
fn a_missing_agent_binary_is_an_error_naming_its_path_and_nothing_is_started() {
    let sb = Sandbox::new("lc-nobin");
    let missing = sb.path().join("no-such-dir").join("agent");
    let arg = missing.display().to_string();
    let f = run_launch(
        None,
        &sb.out_dir(),
        sb.run_id(),
        &["--agent-bin", &arg],
        WATCHDOG,
    );
    assert_eq!(f.status.code(), Some(2), "{}", f.stderr);
    assert!(
        f.stderr
            .contains(&format!("the agent binary {arg} does not exist")),
        "{}",
        f.stderr
    );
    assert!(!f.stderr.contains("panicked"), "{}", f.stderr);
    assert!(!sb.out_dir().join("summary.json").exists());
    assert_eq!(run_resources(sb.run_id()), Vec::<String>::new());
}

#[test]
fn an_agent_binary_that_is_not_executable_is_an_error_naming_the_agent_and_path() {
    let sb = Sandbox::new("lc-noexec");
    let p = sb.write("agent-text", "not a program\n");
    let arg = p.display().to_string();
    let f = run_launch(
        None,
        &sb.out_dir(),
        sb.run_id(),
        &["--agent-bin", &arg],
        WATCHDOG,
    );
    assert_ne!(f.status.code(), Some(0), "{}", f.stderr);
    assert!(
        f.stderr.contains(&format!("cannot start agent 0 ({arg})")),
        "{}",
        f.stderr
    );
    assert!(f.stderr.contains("ermission denied"), "{}", f.stderr);
    assert!(!f.stderr.contains("panicked"), "{}", f.stderr);
    assert_eq!(run_resources(sb.run_id()), Vec::<String>::new());
}

#[test]
fn sigterm_to_the_orchestrator_stops_the_agents_and_writes_an_interrupted_summary() {
    let sb = Sandbox::new("lc-term");
    let out = sb.out_dir();
    let sc = sb.write("s.toml", &endless());
    let child = start_launch(Some(&sc), &out, sb.run_id(), &[]);
    let pid = child.id();
    wait_for_rounds(&out, 15, WATCHDOG);
    let agents = children(pid);
    assert_eq!(agents.len(), 3, "{agents:?}");
    let status = std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    let f = finish(child, WATCHDOG);
    assert_eq!(f.status.code(), Some(130), "stderr: {}", f.stderr);
    let s = summary(&out);
    assert_eq!(s["outcome"], "interrupted", "{s:#}");
    // Said as an interruption at a round, whether the loop saw the signal first or the signal
    // cut a wait short (not as the wait's error).
    let message = s["message"].as_str().expect("message");
    assert!(
        ["interrupted before round ", "interrupted during round "]
            .iter()
            .any(|p| message.starts_with(p))
            && !message.contains("receiving failed"),
        "{message}"
    );
    // rounds.jsonl is whole: every line parses (`rounds` fails the test otherwise), the
    // rounds run 1, 2, ... without a gap, and the summary counts them all.
    let lines = rounds(&out);
    assert!(lines.len() >= 15);
    for (k, r) in lines.iter().enumerate() {
        assert_eq!(r["round"].as_u64(), Some(k as u64 + 1));
    }
    assert_eq!(s["rounds"].as_u64(), Some(lines.len() as u64));
    let text = std::fs::read_to_string(out.join("rounds.jsonl")).expect("rounds.jsonl");
    assert!(text.ends_with('\n'), "a torn last line");
    // The agents the test saw running are the summary's, and they ended cleanly.
    let mut listed = agent_pids(&s);
    listed.sort_unstable();
    let mut seen = agents.clone();
    seen.sort_unstable();
    assert_eq!(listed, seen);
    assert!(
        s["agents"]
            .as_array()
            .expect("agents")
            .iter()
            .all(|a| a["stage"] == "exited"),
        "{s:#}"
    );
    assert_nothing_left(&sb, &s);
}

#[test]
fn a_run_id_launched_again_after_every_process_was_killed_starts_and_cleans_up() {
    let sb = Sandbox::new("lc-again");
    let first = sb.path().join("first");
    let sc = sb.write("s.toml", &endless());
    let mut child = start_launch(Some(&sc), &first, sb.run_id(), &[]);
    wait_for_rounds(&first, 5, WATCHDOG);
    let mut pids = children(child.id());
    assert_eq!(pids.len(), 3, "{pids:?}");
    pids.push(child.id());
    // SIGKILL every process of the run at once: nobody can clean up.
    let mut kill = std::process::Command::new("kill");
    kill.arg("-KILL");
    for p in &pids {
        kill.arg(p.to_string());
    }
    assert!(kill.status().expect("kill").success());
    let _ = child.wait();
    wait_gone(&pids);
    let stale = run_resources(sb.run_id());
    assert!(
        !stale.is_empty(),
        "the killed run left no resource to clean up"
    );
    // The same run id again: it starts, runs, and leaves nothing, the stale files included.
    let again = sb.path().join("again");
    let f = run_launch(Some(&sc), &again, sb.run_id(), &["--rounds", "5"], WATCHDOG);
    let s = summary(&again);
    assert_eq!(s["outcome"], "rounds-done", "{s:#}");
    assert_eq!(
        f.status.code(),
        Some(swarm_e2e::exit_code_for(&s, 0)),
        "stdout: {}\nstderr: {}",
        f.stdout,
        f.stderr
    );
    assert_eq!(rounds(&again).len(), 5);
    assert_nothing_left(&sb, &s);
}
