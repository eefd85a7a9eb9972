//! End-to-end tests of the `async` schedule (`[run] schedule = "async"`): real `swarm` and
//! `agent` processes, each test in its own temp dir with its own run id, under a watchdog. The
//! agents gossip on their own Poisson clocks with the lock protocol between neighbours; the
//! orchestrator only answers position queries, checks and records. Every wait is a handshake
//! (the launch exits; its files are read afterwards), no assertion is on wall-clock time.

use serde_json::Value;
use std::collections::BTreeMap;
use std::time::Duration;
use swarm_e2e::{Launched, Scenario, agent_pids, alive, bin, run, run_resources};

const WATCHDOG: Duration = Duration::from_secs(400);

/// `followers` followers in a line inside the guarantees (`contract` perception), gossiping
/// under `async` at `tick_hz` with captures delayed up to `delay_ms`. The drones fly at 40 m/s
/// so that a run of 16 takes seconds of flight rather than minutes.
fn scenario(followers: usize, tick_hz: f64, delay_ms: f64) -> String {
    Scenario::line("async", 21, followers)
        .perception(&format!("model = \"contract\"\ndelay_ms = {delay_ms}"))
        .extra(&format!("schedule = \"async\"\ntick_hz = {tick_hz}"))
        .speed_mps(40.0)
        .toml()
}

fn launch(tag: &str, scenario: &str, extra: &[&str]) -> Launched {
    Launched::run(tag, Some(scenario), extra, WATCHDOG)
}

/// Every agent process is gone and the run left nothing in shared memory.
fn assert_clean(l: &Launched, s: &Value) {
    let pids = agent_pids(s);
    assert!(!pids.is_empty(), "{s:#}");
    for pid in pids {
        assert!(!alive(pid), "agent process {pid} survived the run");
    }
    assert_eq!(run_resources(l.run_id()), Vec::<String>::new());
    assert_eq!(s["leftover_resources"].as_array().map(Vec::len), Some(0));
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {v}"))
}

/// The recorded sequence numbers, sorted; each must occur once.
fn seqs(lines: &[Value]) -> Vec<u64> {
    let mut seqs: Vec<u64> = lines
        .iter()
        .map(|l| l["seq"].as_u64().expect("seq"))
        .collect();
    seqs.sort_unstable();
    let n = seqs.len();
    seqs.dedup();
    assert_eq!(seqs.len(), n, "a sequence number occurs twice");
    seqs
}

/// Checks every recorded update against every other sharing an agent: their `[first capture,
/// motion end]` intervals never overlap. Returns how many pairs of updates sharing an agent
/// were compared.
fn assert_no_agent_in_two_gossips(lines: &[Value]) -> usize {
    seqs(lines);
    let mut by_agent: BTreeMap<u64, Vec<(f64, f64, u64)>> = BTreeMap::new();
    for l in lines {
        let (a, b) = (f(l, "first_capture_s"), f(l, "end_s"));
        assert!(
            a <= f(l, "start_s") && f(l, "start_s") <= b,
            "interval of {l}"
        );
        for m in l["pair"].as_array().expect("pair") {
            let agent = m.as_u64().expect("agent");
            by_agent
                .entry(agent)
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

#[test]
fn an_async_swarm_of_16_converges_inside_the_guarantees_and_no_agent_is_in_two_gossips() {
    // Inside the guarantees also under the capture skew (docs/model.md §7): captures at most
    // 1 ms apart (run.max_skew_ms, enforced by the agents), up to 7 motions ahead at 40 m/s,
    // so an estimate is off by up to 0.28 m, which every reachable cell holds. Without the
    // bound the same swarm is not guaranteed.
    let unbounded = scenario(16, 8.0, 0.0);
    let sb = swarm_e2e::Sandbox::new("async16-check");
    let path = sb.write("unbounded.toml", &unbounded);
    let check = run(
        &bin("swarm"),
        &["check", path.to_str().expect("utf-8"), "--json"],
        WATCHDOG,
    );
    let verdict: Value = serde_json::from_str(&check.stdout).expect("check --json");
    assert_eq!(verdict["verdict"], "not-guaranteed", "{verdict:#}");
    assert!(
        verdict["reasons"]
            .as_array()
            .expect("reasons")
            .iter()
            .any(|r| r.as_str().is_some_and(|r| r.contains("run.max_skew_ms"))),
        "{verdict:#}"
    );
    let text = unbounded.replace(
        "schedule = \"async\"",
        "schedule = \"async\"\nmax_skew_ms = 1.0",
    );
    assert_ne!(text, unbounded);
    let l = launch("async16", &text, &[]);
    let path = l.sandbox.path().join("scenario.toml");
    let check = run(
        &bin("swarm"),
        &["check", path.to_str().expect("utf-8"), "--json"],
        WATCHDOG,
    );
    let verdict: Value = serde_json::from_str(&check.stdout).expect("check --json");
    assert_eq!(verdict["verdict"], "guaranteed", "{verdict:#}");
    let s = l.summary();
    let lines = l.rounds();
    let compared = assert_no_agent_in_two_gossips(&lines);
    assert!(compared > lines.len(), "{compared} comparisons");
    assert!(
        l.out.status.success(),
        "exit {:?}\nstderr:\n{}",
        l.out.status,
        l.out.stderr
    );
    assert_eq!(s["outcome"], "converged", "{s:#}");
    assert_eq!(s["monitors"]["safety_violations"], 0, "{s:#}");
    let z = s["final_z"].as_array().expect("z");
    assert!(z.iter().all(|v| v[0] == 0 && v[1] == 0), "final z {z:?}");
    let a = &s["asynchronous"];
    assert_eq!(a["updates"].as_u64(), Some(lines.len() as u64), "{a:#}");
    assert_eq!(s["rounds"].as_u64(), Some(lines.len() as u64));
    assert_eq!(a["exclusion_checked"].as_u64(), Some(lines.len() as u64));
    assert!(lines.iter().all(|l| l["safe"] == true));
    assert_eq!(lines.iter().filter(|l| l["converged"] == true).count(), 1);
    // A converged run has no motion in flight: every started update was recorded.
    assert_eq!(seqs(&lines), (1..=lines.len() as u64).collect::<Vec<_>>());
    // Every estimate has its two capture times, and its skew is what they say. `contract`
    // perception keeps the cell of what the two captures show, so an estimate can leave the
    // true cell only through the skew: while a drone it follows was in motion.
    let mut violations = 0;
    for l in &lines {
        for m in l["movers"].as_array().expect("movers") {
            let skew = (f(m, "own_capture_s") - f(m, "pred_capture_s")).abs() * 1e3;
            assert!((skew - f(m, "skew_ms")).abs() < 1e-6, "{m}");
            assert!(f(m, "own_capture_s") >= f(l, "first_capture_s"));
            assert!(
                f(m, "skew_drift_m") < 1e-9,
                "y moved during a locked gossip: {m}"
            );
            if m["contract_ok"] == false {
                violations += 1;
                assert!(
                    m["skew_in_motion"] == true && f(m, "skew_error_m") > 0.0,
                    "a contract violation without a skew in motion: {m}"
                );
            }
        }
    }
    assert_eq!(s["monitors"]["contract_violations"], violations);
    // Pairs far apart flew at once: more than one motion was in flight at some time.
    assert!(
        a["max_concurrent_motions"].as_u64().expect("concurrent") >= 2,
        "{a:#}"
    );
    let compared = assert_no_agent_in_two_gossips(&lines);
    assert!(compared > lines.len(), "{compared} comparisons");
    assert_clean(&l, &s);
}

#[test]
fn an_agent_killed_mid_run_in_async_mode_ends_the_run_cleanly_naming_it() {
    // Agent 5 takes part in gossips of (4, 5) and (5, 6); it exits at its fourth.
    let l = launch(
        "asynccrash",
        &scenario(8, 8.0, 0.0),
        // `--rounds`: the run goes on past convergence, so the crash comes whatever the draws.
        &["--fault", "5:crash-after-round=3", "--rounds", "100000"],
    );
    let s = l.summary();
    assert_eq!(s["outcome"], "agent-crashed", "{s:#}");
    assert_eq!(s["failed_agent"], 5);
    assert_eq!(s["failed_status"], "exit status 3");
    assert_eq!(l.out.status.code(), Some(3));
    assert!(
        l.out.stderr.contains("agent 5") && l.out.stderr.contains("exit status 3"),
        "stderr: {}",
        l.out.stderr
    );
    // rounds.jsonl is intact: every line parses (Launched::rounds panics otherwise), agent 5
    // took part in exactly three recorded updates, and the summary counts every line.
    let lines = l.rounds();
    assert_eq!(s["rounds"].as_u64(), Some(lines.len() as u64));
    let with_5 = lines
        .iter()
        .filter(|l| {
            l["pair"]
                .as_array()
                .expect("pair")
                .contains(&Value::from(5))
        })
        .count();
    assert_eq!(with_5, 3, "updates of agent 5");
    assert_no_agent_in_two_gossips(&lines);
    assert_clean(&l, &s);
}

#[test]
fn an_agent_that_ignores_its_lock_is_caught_by_the_online_mutual_exclusion_monitor() {
    // Agent 3 grants lock requests while its own gossip's motion is in flight, so it takes part
    // in two gossips at once; the orchestrator ends the run with an error naming it. Whether
    // agent 2 asks while that motion is in flight is up to thread timing (at 5 m/s a motion
    // lasts about a second; once the swarm has converged motions take no time and the fault
    // cannot show), so a run that converges first is run again with the next seed, up to five
    // times, each ending by itself (no `--rounds`: convergence ends it). A converged run must
    // still have recorded no overlap (the offline check below).
    let mut outcomes = Vec::new();
    for seed in 21..26 {
        let text = Scenario::line("async", seed, 6)
            .perception("model = \"contract\"\ndelay_ms = 0")
            .extra("schedule = \"async\"\ntick_hz = 16")
            .toml();
        let l = launch("asynclock", &text, &["--fault", "3:ignore-lock"]);
        let s = l.summary();
        assert_no_agent_in_two_gossips(&l.rounds());
        assert_clean(&l, &s);
        if s["outcome"] == "converged" {
            assert!(l.out.status.success(), "{s:#}");
            outcomes.push(format!("seed {seed}: converged before the fault showed"));
            continue;
        }
        assert_eq!(s["outcome"], "error", "seed {seed}: {s:#}");
        let msg = s["message"].as_str().expect("message");
        assert!(
            msg.contains("agent 3 took part in two gossips at once"),
            "{msg}"
        );
        assert_eq!(l.out.status.code(), Some(2));
        return;
    }
    panic!("the fault never showed: {outcomes:?}");
}

#[test]
fn an_async_vision_swarm_renders_at_the_queried_poses_and_its_frames_carry_the_gossip() {
    let text = Scenario::line("async-vision", 5, 3)
        .perception("model = \"vision\"")
        .environment("neighborhood")
        .round_timeout_ms(20_000)
        .extra("schedule = \"async\"\ntick_hz = 4\nframes_every = 1")
        .toml();
    let l = launch("asyncvis", &text, &[]);
    let s = l.summary();
    assert!(
        l.out.status.success(),
        "exit {:?}\nstderr:\n{}",
        l.out.status,
        l.out.stderr
    );
    assert_eq!(s["outcome"], "converged", "{s:#}");
    assert_eq!(s["monitors"]["safety_violations"], 0, "{s:#}");
    let lines = l.rounds();
    assert_no_agent_in_two_gossips(&lines);
    // Every recorded frame pair belongs to a recorded gossip: its `round` is the gossip's key
    // and its pair the gossip's pair; its truth is the skewed truth of that gossip's mover.
    let gossips: BTreeMap<u64, &Value> = lines
        .iter()
        .map(|l| {
            let g = l["gossip"].as_array().expect("gossip");
            let key = (g[0].as_u64().expect("i") << 32) | g[1].as_u64().expect("c");
            (key, l)
        })
        .collect();
    let text = std::fs::read_to_string(l.out_dir().join("frames.jsonl")).expect("frames.jsonl");
    let mut matched = 0;
    for line in text.lines() {
        let fr: Value = serde_json::from_str(line).expect("frame record");
        let key = fr["round"].as_u64().expect("round");
        if let Some(u) = gossips.get(&key) {
            matched += 1;
            assert_eq!(fr["pair"], u["pair"], "{fr}");
            let agent = fr["agent"].as_u64().expect("agent");
            assert_eq!(
                u["pair"][1].as_u64(),
                Some(agent),
                "the pair's follower records"
            );
        }
    }
    assert!(
        matched > 0,
        "no recorded frame names a recorded gossip:\n{text}"
    );
    assert_clean(&l, &s);
}

#[test]
fn the_agents_discard_every_estimate_whose_captures_are_further_apart_than_max_skew_ms() {
    // Captures delayed by up to 8 ms each, estimates allowed 2 ms of skew: about half of them
    // are discarded (the pair stays), and no estimate with a larger skew is used.
    let text = scenario(5, 8.0, 8.0).replace(
        "schedule = \"async\"",
        "schedule = \"async\"\nmax_skew_ms = 2.0",
    );
    assert!(text.contains("max_skew_ms = 2.0"));
    let l = launch("asyncskew", &text, &["--rounds", "60"]);
    let s = l.summary();
    assert_eq!(s["outcome"], "rounds-done", "{s:#}\n{}", l.out.stderr);
    let (mut discarded, mut used) = (0, 0);
    for line in &l.rounds() {
        for m in line["movers"].as_array().expect("movers") {
            let Some(skew) = m["skew_ms"].as_f64() else {
                continue;
            };
            if m["miss"] == "skew-too-large" {
                assert!(skew > 2.0, "discarded at {skew} ms: {m}");
                discarded += 1;
            } else if !m["perceived"].is_null() {
                assert!(
                    skew <= 2.0,
                    "an estimate with a skew of {skew} ms was used: {m}"
                );
                used += 1;
            }
        }
    }
    assert!(
        discarded > 0 && used > 0,
        "{discarded} discarded, {used} used"
    );
    assert_clean(&l, &s);
}
