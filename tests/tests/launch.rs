//! End-to-end tests of `swarm launch`: real `swarm` and `agent` processes over real shared
//! memory, each test with its own temp dir and run id, under a watchdog.

use serde_json::Value;
use std::time::{Duration, Instant};
use swarm_e2e::{
    Launched, Sandbox, Scenario, agent_pids, alive, children, rounds, run_resources, seeded_rounds,
    simulate_json, start_launch, summary, trace_events, wait_for_rounds,
};

const WATCHDOG: Duration = Duration::from_secs(240);

/// A line of `followers` followers, 5 m apart, inside the guarantees, with `perception` lines.
fn scenario(followers: usize, perception: &str) -> Scenario {
    Scenario::line("e2e", 11, followers).perception(perception)
}

/// The paper's angular counterexample (docs/model.md §2): M = 8, ω = 0.6, z_θ = (1, 7).
fn counterexample(update: &str, max_rounds: u64) -> Scenario {
    Scenario::angular_counterexample(update, max_rounds)
}

/// Runs `swarm launch` on `scenario` (None = embedded default) with extra arguments.
fn launch(tag: &str, scenario: Option<&Scenario>, extra: &[&str]) -> Launched {
    let text = scenario.map(Scenario::toml);
    Launched::run(tag, text.as_deref(), extra, WATCHDOG)
}

/// Every agent process is gone and the run left nothing in shared memory.
fn assert_clean(l: &Launched, s: &Value) {
    let pids = agent_pids(s);
    assert!(!pids.is_empty());
    for pid in pids {
        assert!(!alive(pid), "agent process {pid} survived the run");
    }
    assert_eq!(
        run_resources(l.run_id()),
        Vec::<String>::new(),
        "run resources left behind"
    );
    assert_eq!(s["leftover_resources"].as_array().map(Vec::len), Some(0));
}

fn assert_converged_cleanly(l: &Launched) -> Value {
    let s = l.summary();
    assert!(
        l.out.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        l.out.status,
        l.out.stdout,
        l.out.stderr
    );
    assert_eq!(s["outcome"], "converged", "{s:#}");
    assert_eq!(s["monitors"]["contract_violations"], 0);
    assert_eq!(s["monitors"]["safety_violations"], 0);
    assert!(s["monitors"]["estimates"].as_u64().expect("estimates") > 0);
    let z = s["final_z"].as_array().expect("z");
    assert!(z.iter().all(|v| v[0] == 0 && v[1] == 0), "final z {z:?}");
    let lines = l.rounds();
    assert_eq!(lines.len() as u64, s["rounds"].as_u64().expect("rounds"));
    assert_eq!(
        lines.last().map(|r| r["converged"].clone()),
        Some(Value::Bool(true))
    );
    // Lock-step rounds, each with an adjacent pair.
    for (k, r) in lines.iter().enumerate() {
        assert_eq!(r["round"], k as u64 + 1);
        let (i, j) = (
            r["pair"][0].as_u64().expect("i"),
            r["pair"][1].as_u64().expect("j"),
        );
        assert_eq!(j, i + 1);
        assert!(r["safe"].as_bool().expect("safe"));
    }
    assert_clean(l, &s);
    s
}

#[test]
fn the_default_swarm_converges_with_contract_perception_and_leaves_nothing_behind() {
    let l = launch("def", None, &[]);
    let s = assert_converged_cleanly(&l);
    assert_eq!(s["scenario"]["perception"]["model"], "contract");
    assert_eq!(s["scenario"]["swarm"]["followers"], 8);
    // One agent process per drone: the leader and 8 followers, all exited normally.
    let agents = s["agents"].as_array().expect("agents");
    assert_eq!(agents.len(), 9);
    assert!(
        agents
            .iter()
            .all(|a| a["stage"] == "exited" && a["status"] == "exit status 0")
    );
    assert!(l.out.stdout.contains("outcome:") && l.out.stdout.contains("converged"));
    assert_eq!(s["seed"], 7);
}

#[test]
fn exact_perception_converges_with_no_violations() {
    let l = launch("exact", Some(&scenario(6, "model = \"exact\"")), &[]);
    assert_converged_cleanly(&l);
}

#[test]
fn contract_perception_with_log_polar_paths_converges_with_no_violations() {
    let l = launch(
        "lp",
        Some(&scenario(5, "model = \"contract\"").extra("[motion]\npath = \"log-polar\"\n")),
        &[],
    );
    let s = assert_converged_cleanly(&l);
    assert_eq!(s["scenario"]["motion"]["path"], "log-polar");
}

#[test]
fn lognormal_perception_with_large_sigma_counts_violations_and_says_whether_it_converged() {
    let l = launch(
        "logn",
        Some(
            &scenario(
                4,
                "model = \"lognormal\"\nsigma_r0 = 0.3\nsigma_r_slope = 0.0\nsigma_theta_deg = 10.0",
            )
            .max_rounds(400),
        ),
        &[],
    );
    let s = l.summary();
    let outcome = s["outcome"].as_str().expect("outcome");
    assert!(
        outcome == "converged" || outcome == "not-converged",
        "{s:#}"
    );
    let code = l.out.status.code();
    assert_eq!(
        code,
        Some(swarm_e2e::exit_code_for(
            &s,
            if outcome == "converged" { 0 } else { 1 }
        ))
    );
    let violations = s["monitors"]["contract_violations"]
        .as_u64()
        .expect("violations");
    assert!(violations > 0, "{s:#}");
    // The per-round records add up to the total.
    let lines = l.rounds();
    let sum: u64 = lines
        .iter()
        .map(|r| r["contract_violations"].as_u64().expect("count"))
        .sum();
    assert_eq!(sum, violations);
    let flagged = lines
        .iter()
        .flat_map(|r| r["movers"].as_array().expect("movers").iter())
        .filter(|m| m["contract_ok"] == Value::Bool(false))
        .count() as u64;
    assert_eq!(flagged, violations);
    assert_clean(&l, &s);
}

#[test]
fn the_angular_counterexample_with_paper_updates_does_not_reach_the_target() {
    let l = launch("cexp", Some(&counterexample("paper", 300)), &[]);
    let s = l.summary();
    assert_eq!(s["outcome"], "not-converged", "{s:#}");
    // One of its straight moves passes through the mover's predecessor: the run broke safety.
    assert_eq!(s["safe"], false, "{s:#}");
    assert_eq!(l.out.status.code(), Some(4));
    assert_eq!(s["rounds"], 300);
    let z = s["final_z"].as_array().expect("z");
    assert!(
        z.iter().any(|v| v[1] != 0),
        "angular errors vanished: {z:?}"
    );
    assert_clean(&l, &s);
}

#[test]
fn the_angular_counterexample_converges_with_shortest_arc_updates() {
    let l = launch("cexs", Some(&counterexample("shortest-arc", 300)), &[]);
    assert_converged_cleanly(&l);
}

#[test]
fn an_agent_crashing_after_round_k_ends_the_run_naming_it_with_k_rounds_recorded() {
    // Two followers: the only pair is (1, 2), so agent 2 takes part in every round and the
    // counterexample never converges: the crash comes right after round 5.
    let l = launch(
        "crash",
        Some(&counterexample("paper", 1000)),
        &["--fault", "2:crash-after-round=5"],
    );
    let s = l.summary();
    assert_eq!(s["outcome"], "agent-crashed", "{s:#}");
    assert_eq!(s["failed_agent"], 2);
    assert_eq!(s["failed_status"], "exit status 3");
    assert_eq!(l.out.status.code(), Some(3));
    assert!(
        l.out.stderr.contains("agent 2") && l.out.stderr.contains("exit status 3"),
        "stderr: {}",
        l.out.stderr
    );
    assert_eq!(l.rounds().len(), 5);
    assert_eq!(s["rounds"], 5);
    assert_clean(&l, &s);
}

#[test]
fn an_agent_killed_by_a_signal_is_reported_with_the_signal() {
    let l = launch(
        "abort",
        Some(&counterexample("paper", 1000)),
        &["--fault", "1:abort-after-round=2"],
    );
    let s = l.summary();
    assert_eq!(s["outcome"], "agent-crashed", "{s:#}");
    assert_eq!(s["failed_agent"], 1);
    assert!(
        s["failed_status"]
            .as_str()
            .expect("status")
            .contains("SIGABRT"),
        "{s:#}"
    );
    assert_eq!(l.rounds().len(), 2);
    assert_clean(&l, &s);
}

#[test]
fn a_silent_agent_is_reported_as_hung_and_stopped() {
    // The round timeout is the margin a healthy round has on a loaded machine (a round of
    // these agents takes milliseconds; 800 ms once ran out for a healthy agent under a busy
    // test suite): the silent agent is found after waiting it out, not before.
    let timeout = Duration::from_millis(5000);
    let text = counterexample("paper", 1000).round_timeout_ms(timeout.as_millis() as u64);
    let l = launch(
        "hang",
        Some(&text),
        &[
            "--fault",
            "2:silent-after-round=3",
            "--stop-grace-ms",
            "500",
        ],
    );
    let s = l.summary();
    assert_eq!(s["outcome"], "agent-hung", "{s:#}");
    assert_eq!(s["failed_agent"], 2);
    assert!(s["message"].as_str().expect("message").contains("agent 2"));
    assert_eq!(l.rounds().len(), 3);
    assert!(
        s["wall_seconds"].as_f64().expect("wall_seconds") >= timeout.as_secs_f64(),
        "the hang was declared before the round timeout ran out: {s:#}"
    );
    assert_eq!(l.out.status.code(), Some(3));
    assert_clean(&l, &s);
}

#[test]
fn an_agent_ignoring_the_stop_request_is_killed_in_the_last_stage() {
    let l = launch(
        "ign",
        Some(&scenario(3, "model = \"exact\"")),
        &["--fault", "1:ignore-stop", "--stop-grace-ms", "1500"],
    );
    let s = l.summary();
    assert_eq!(s["outcome"], "converged", "{s:#}");
    let agents = s["agents"].as_array().expect("agents");
    let one = agents.iter().find(|a| a["agent"] == 1).expect("agent 1");
    assert_eq!(one["stage"], "killed", "{s:#}");
    assert!(
        agents
            .iter()
            .filter(|a| a["agent"] != 1)
            .all(|a| a["stage"] == "exited")
    );
    assert_clean(&l, &s);
}

#[test]
fn two_swarms_launched_at_the_same_time_finish_independently() {
    let text = scenario(5, "model = \"contract\"");
    let (a, b) = std::thread::scope(|sc| {
        let a = sc.spawn(|| launch("twa", Some(&text), &[]));
        let b = sc.spawn(|| launch("twb", Some(&text), &[]));
        (a.join().expect("a"), b.join().expect("b"))
    });
    let sa = assert_converged_cleanly(&a);
    let sb = assert_converged_cleanly(&b);
    assert_ne!(sa["run_id"], sb["run_id"]);
    // Same scenario and seed: the same rounds, although the processes ran concurrently.
    assert_eq!(sa["rounds"], sb["rounds"]);
    // (Wall-clock fields aside: they time the processes, not the swarm.)
    assert_eq!(seeded_rounds(&a.out_dir()), seeded_rounds(&b.out_dir()));
}

#[test]
fn ctrl_c_stops_the_swarm_in_stages_and_the_summary_says_interrupted() {
    let sb = Sandbox::new("int");
    let out = sb.out_dir();
    let sc = sb.write("s.toml", &counterexample("paper", 100_000_000).toml());
    let child = start_launch(Some(&sc), &out, sb.run_id(), &[]);
    let pid = child.id();
    wait_for_rounds(&out, 20, WATCHDOG);
    let status = std::process::Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    let f = swarm_e2e::finish(child, WATCHDOG);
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
    let lines = rounds(&out);
    assert!(lines.len() as u64 >= 20);
    assert_eq!(lines.len() as u64, s["rounds"].as_u64().expect("rounds"));
    for pid in agent_pids(&s) {
        assert!(!alive(pid), "agent {pid} survived");
    }
    assert_eq!(run_resources(sb.run_id()), Vec::<String>::new());
}

#[test]
fn agents_exit_on_their_own_when_the_orchestrator_is_killed() {
    let sb = Sandbox::new("orph");
    let out = sb.out_dir();
    let sc = sb.write("s.toml", &counterexample("paper", 100_000_000).toml());
    let mut child = start_launch(Some(&sc), &out, sb.run_id(), &[]);
    wait_for_rounds(&out, 10, WATCHDOG);
    let agents = children(child.id());
    assert_eq!(
        agents.len(),
        3,
        "expected 3 agent processes, found {agents:?}"
    );
    child.kill().expect("SIGKILL the orchestrator");
    let _ = child.wait();
    // Watchdog, not a speed assertion: they notice within a poll period (250 ms).
    let deadline = Instant::now() + Duration::from_secs(30);
    while agents.iter().any(|p| alive(*p)) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    let survivors: Vec<u32> = agents.iter().copied().filter(|p| alive(*p)).collect();
    assert!(
        survivors.is_empty(),
        "agents {survivors:?} outlived their orchestrator"
    );
    // The recording of the rounds before the kill is readable.
    assert!(
        rounds(&out)
            .iter()
            .zip(1u64..)
            .all(|(r, k)| r["round"] == k)
            && rounds(&out).len() >= 10
    );
    // The last agent out removed the dead orchestrator's resources and the run's leftovers.
    let deadline = Instant::now() + Duration::from_secs(10);
    while !run_resources(sb.run_id()).is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(run_resources(sb.run_id()), Vec::<String>::new());
}

#[test]
fn the_trace_has_one_track_per_agent_with_the_round_phases() {
    let dir = tempfile::tempdir().expect("tempdir");
    let trace = dir.path().join("trace.json");
    let l = launch(
        "trace",
        Some(&scenario(3, "model = \"exact\"")),
        &["--trace", &trace.display().to_string()],
    );
    assert_converged_cleanly(&l);
    let events = trace_events(&trace);
    let spans: Vec<&Value> = events.iter().filter(|e| e["ph"] == "X").collect();
    for phase in ["command", "perceive", "exchange", "update", "move", "round"] {
        assert!(spans.iter().any(|e| e["name"] == phase), "no {phase} span");
    }
    // A truth-plus-error model perceives the truth its command carries: no frame is captured.
    for phase in ["capture", "render", "publish"] {
        assert!(
            !spans.iter().any(|e| e["name"] == phase),
            "a {phase} span with exact perception"
        );
    }
    // Agent spans carry the agent id and the round, on the agent's own track.
    for e in spans.iter().filter(|e| e["name"] == "perceive") {
        let agent = e["args"]["agent"].as_u64().expect("agent");
        assert_eq!(e["tid"].as_u64(), Some(agent + 1));
        assert!(e["args"]["round"].as_u64().expect("round") >= 1);
    }
    let tracks: std::collections::BTreeSet<u64> =
        spans.iter().filter_map(|e| e["tid"].as_u64()).collect();
    // Orchestrator (0) and the four agents (1..=4).
    assert_eq!(tracks, (0..=4).collect());
    let names = events.iter().filter(|e| e["name"] == "thread_name").count();
    assert_eq!(names, 5);
}

#[test]
fn a_bad_scenario_is_an_error_naming_the_key() {
    let l = launch("bad", Some(&scenario(3, "model = \"telepathy\"")), &[]);
    assert_eq!(l.out.status.code(), Some(2));
    assert!(
        l.out.stderr.contains("perception.model"),
        "{}",
        l.out.stderr
    );
}

/// An independent replica of the controller simulator's generator (Xoshiro256++ seeded through
/// SplitMix64 with `trial_seed(seed, 0)`, Lemire's bounded draw) and of eq. 5 on index errors,
/// written from their definitions, to check the launched swarm against.
mod replica {
    fn splitmix(x: &mut u64) -> u64 {
        *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *x;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// `trial_seed(seed, 0)`: SplitMix64's output for `seed + golden-gamma`.
    pub(crate) fn trial0(seed: u64) -> u64 {
        let mut x = seed;
        splitmix(&mut x)
    }

    pub(crate) struct Xoshiro([u64; 4]);

    impl Xoshiro {
        pub(crate) fn seed(seed: u64) -> Self {
            let mut x = seed;
            Self([
                splitmix(&mut x),
                splitmix(&mut x),
                splitmix(&mut x),
                splitmix(&mut x),
            ])
        }
        fn next(&mut self) -> u64 {
            let s = &mut self.0;
            let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
            let t = s[1] << 17;
            s[2] ^= s[0];
            s[3] ^= s[1];
            s[1] ^= s[2];
            s[0] ^= s[3];
            s[2] ^= t;
            s[3] = s[3].rotate_left(45);
            result
        }
        /// Lemire's unbiased draw in `0..n`.
        pub(crate) fn below(&mut self, n: u64) -> u64 {
            loop {
                let m = u128::from(self.next()) * u128::from(n);
                let low = m as u64;
                if low >= n.wrapping_neg() % n {
                    return (m >> 64) as u64;
                }
            }
        }
    }

    fn round_half_away(x: f64) -> i64 {
        x.round() as i64
    }

    /// One step of eq. 5 for a pair (radial, and shortest-arc angular modulo `m`).
    pub(crate) fn step(omega: f64, m: i64, zi: [i64; 2], zj: [i64; 2]) -> ([i64; 2], [i64; 2]) {
        let r = |a: i64, b: i64| a + round_half_away(omega * (b - a) as f64);
        let arc = |d: i64| {
            let d = d.rem_euclid(m);
            if 2 * d >= m { d - m } else { d }
        };
        let wrap = |v: i64| arc(v);
        let ai = wrap(zi[1] + round_half_away(omega * arc(zj[1] - zi[1]) as f64));
        let aj = wrap(zj[1] + round_half_away(omega * arc(zi[1] - zj[1]) as f64));
        ([r(zi[0], zj[0]), ai], [r(zj[0], zi[0]), aj])
    }
}

#[test]
fn with_exact_perception_the_launched_swarm_goes_through_the_simulators_pairs_and_cells() {
    let text = scenario(6, "model = \"exact\"");
    let l = launch("agree", Some(&text), &[]);
    let s = assert_converged_cleanly(&l);
    let lines = l.rounds();
    // The simulator's trial 0 with the same seed reaches the target in the same number of steps.
    let sc = l.sandbox.path().join("scenario.toml");
    let v = simulate_json(&sc, &["--trials", "1"], WATCHDOG);
    assert_eq!(v["trials"][0]["outcome"], "target", "{v:#}");
    assert_eq!(
        v["trials"][0]["steps"], s["rounds"],
        "simulate: {v:#}\nlaunch: {s:#}"
    );
    // Round by round: the same pair from the same generator, the same z-vector by eq. 5.
    let seed = s["seed"].as_u64().expect("seed");
    let mut rng = replica::Xoshiro::seed(replica::trial0(seed));
    let first: Vec<[i64; 2]> = serde_json::from_value(lines[0]["z"].clone()).expect("z");
    let n = first.len() as u64;
    let mut z: Option<Vec<[i64; 2]>> = None;
    for r in &lines {
        let i = rng.below(n - 1) as usize + 1;
        assert_eq!(r["pair"][0], i as u64, "round {}", r["round"]);
        let got: Vec<[i64; 2]> = serde_json::from_value(r["z"].clone()).expect("z");
        if let Some(prev) = &z {
            let mut want = prev.clone();
            let (a, b) = replica::step(0.6, 16, prev[i - 1], prev[i]);
            want[i - 1] = a;
            want[i] = b;
            assert_eq!(got, want, "round {}", r["round"]);
        }
        z = Some(got);
    }
}

#[test]
fn vision_perception_estimates_from_rendered_frames_and_counts_failures_as_skips() {
    let l = launch(
        "vis",
        // A generous round timeout (the frame wait is half of it): on a loaded machine a debug
        // build's vision round must not miss its frame for want of time.
        Some(
            &scenario(2, "model = \"vision\"")
                .environment("neighborhood")
                .round_timeout_ms(20_000),
        ),
        &["--rounds", "6"],
    );
    let s = l.summary();
    assert_eq!(s["outcome"], "rounds-done", "{s:#}\n{}", l.out.stderr);
    assert_eq!(s["rounds"], 6);
    let lines = l.rounds();
    assert_eq!(lines.len(), 6);
    let movers: Vec<&Value> = lines
        .iter()
        .flat_map(|r| r["movers"].as_array().expect("movers").iter())
        .collect();
    let estimated: Vec<&&Value> = movers
        .iter()
        .filter(|m| !m["perceived"].is_null())
        .collect();
    // Each mover either has an estimate or says why not; a miss makes its round a skip.
    for m in &movers {
        if m["perceived"].is_null() {
            assert!(m["miss"].is_string(), "{m:#}");
        }
    }
    for r in &lines {
        let missed = r["movers"]
            .as_array()
            .expect("movers")
            .iter()
            .any(|m| m["perceived"].is_null());
        if missed {
            assert_eq!(r["skipped"], true, "{r:#}");
        }
    }
    // The OpenCV pipeline on real rendered pixels finds the predecessor in every frame of
    // this clear scene: its estimates land within a metre of the truth (the spacing is 5 m),
    // and the contract verdict of each is the one recomputed here from the recorded true and
    // perceived positions with the scenario's quantizer (a = 1.25, M = 16).
    let misses: Vec<&Value> = movers
        .iter()
        .map(|m| &m["miss"])
        .filter(|m| !m.is_null())
        .collect();
    assert_eq!(
        estimated.len(),
        movers.len(),
        "estimates missing: {misses:?}\n{s:#}"
    );
    let cell = |p: &Value| {
        let (x, y) = (p[0].as_f64().expect("x"), p[1].as_f64().expect("y"));
        let k = (x.hypot(y).ln() / 1.25f64.ln()).round() as i64;
        let th = y.atan2(x).rem_euclid(std::f64::consts::TAU);
        let s = (th / (std::f64::consts::TAU / 16.0)).round() as i64;
        (k, s.rem_euclid(16))
    };
    let mut kept = 0;
    for m in &estimated {
        let (p, t) = (&m["perceived"], &m["true_before"]);
        let err = (p[0].as_f64().expect("x") - t[0].as_f64().expect("x"))
            .hypot(p[1].as_f64().expect("y") - t[1].as_f64().expect("y"));
        assert!(err < 1.0, "estimate {p} vs truth {t}");
        let ok = cell(p) == cell(t);
        assert_eq!(m["contract_ok"].as_bool(), Some(ok), "{m:#}");
        kept += usize::from(ok);
    }
    // Centimetre errors in cells half a metre wide: at most one estimate (of a truth that
    // happens to lie near a cell edge) may leave its cell.
    assert!(
        kept + 1 >= estimated.len(),
        "{kept} of {} kept",
        estimated.len()
    );
    assert_eq!(
        s["monitors"]["contract_violations"].as_u64(),
        Some((estimated.len() - kept) as u64)
    );
    assert_eq!(
        s["monitors"]["estimates"].as_u64(),
        Some(estimated.len() as u64)
    );
    assert_clean(&l, &s);
}

/// The lower agents of one `parallel` round's pairs, drawn as `controller::schedule` defines it
/// (written here from that definition): pick uniformly among the pairs still available, then
/// remove the pairs `p-2 ..= p+2` in ascending order, each swapped with the last available one,
/// until none is left; sorted, as agents `1..N`.
fn replica_parallel_set(rng: &mut replica::Xoshiro, pairs: usize) -> Vec<usize> {
    let mut avail: Vec<usize> = (0..pairs).collect();
    let mut set = Vec::new();
    while !avail.is_empty() {
        let p = avail[rng.below(avail.len() as u64) as usize];
        set.push(p);
        for q in p.saturating_sub(2)..=(p + 2).min(pairs - 1) {
            if let Some(i) = avail.iter().position(|&a| a == q) {
                avail.swap_remove(i);
            }
        }
    }
    set.sort_unstable();
    set.into_iter().map(|p| p + 1).collect()
}

/// The lower agents of a recorded round's pairs: `pairs` when the round had several, else
/// `pair`.
fn recorded_set(r: &Value) -> Vec<usize> {
    match r.get("pairs").and_then(Value::as_array) {
        Some(ps) => ps
            .iter()
            .map(|p| p[0].as_u64().expect("lo") as usize)
            .collect(),
        None => vec![r["pair"][0].as_u64().expect("lo") as usize],
    }
}

#[test]
fn with_exact_perception_a_parallel_launch_goes_through_the_parallel_simulators_sets_and_cells() {
    let text = scenario(9, "model = \"exact\"").extra("schedule = \"parallel\"\n");
    let l = launch("agree-par", Some(&text), &[]);
    let s = assert_converged_cleanly(&l);
    let lines = l.rounds();
    let sets: Vec<Vec<usize>> = lines.iter().map(recorded_set).collect();
    let steps: usize = sets.iter().map(Vec::len).sum();
    assert!(
        sets.iter().any(|s| s.len() >= 2),
        "nine followers: some round has two pairs or more: {sets:?}"
    );
    // The simulator's parallel trial 0 with the same seed: the same rounds and steps.
    let sc = l.sandbox.path().join("scenario.toml");
    let v = simulate_json(&sc, &["--trials", "1"], WATCHDOG);
    assert_eq!(v["schedule"], "parallel", "{v:#}");
    assert_eq!(v["trials"][0]["outcome"], "target", "{v:#}");
    assert_eq!(v["trials"][0]["rounds"], s["rounds"], "simulate: {v:#}");
    assert_eq!(v["trials"][0]["steps"], steps as u64, "simulate: {v:#}");
    // Round by round: the same set from the same generator, the same z-vector by eq. 5 applied
    // to every pair of the set from the previous round's z.
    let seed = s["seed"].as_u64().expect("seed");
    let mut rng = replica::Xoshiro::seed(replica::trial0(seed));
    let first: Vec<[i64; 2]> = serde_json::from_value(lines[0]["z"].clone()).expect("z");
    let n = first.len();
    let mut z: Option<Vec<[i64; 2]>> = None;
    for (r, set) in lines.iter().zip(&sets) {
        let want_set = replica_parallel_set(&mut rng, n - 1);
        assert_eq!(set, &want_set, "round {}", r["round"]);
        assert_eq!(
            r["movers"].as_array().map(Vec::len),
            Some(2 * set.len()),
            "round {}: two movers per pair",
            r["round"]
        );
        let got: Vec<[i64; 2]> = serde_json::from_value(r["z"].clone()).expect("z");
        if let Some(prev) = &z {
            let mut want = prev.clone();
            for &i in set {
                let (a, b) = replica::step(0.6, 16, prev[i - 1], prev[i]);
                want[i - 1] = a;
                want[i] = b;
            }
            assert_eq!(got, want, "round {}", r["round"]);
        }
        z = Some(got);
    }
}

#[test]
fn a_parallel_swarm_of_16_converges_inside_the_guarantees_with_no_safety_violation() {
    let text = scenario(16, "model = \"contract\"").extra("schedule = \"parallel\"\n");
    // Inside the guarantees: swarm check calls this scenario guaranteed.
    let sb = Sandbox::new("par16-check");
    let sc = sb.write("scenario.toml", &text.toml());
    let check = swarm_e2e::run(
        &swarm_e2e::bin("swarm"),
        &["check", &sc.display().to_string(), "--json"],
        WATCHDOG,
    );
    let c: Value = serde_json::from_str(&check.stdout).expect("check --json");
    assert_eq!(c["verdict"], "guaranteed", "{c:#}");
    let l = launch("par16", Some(&text), &[]);
    let s = assert_converged_cleanly(&l);
    assert_eq!(s["scenario"]["swarm"]["followers"], 16);
    assert_eq!(s["scenario"]["run"]["schedule"], "parallel");
    let lines = l.rounds();
    let mut multi = 0;
    for r in &lines {
        let set = recorded_set(r);
        // No agent in two pairs' rounds: the triples (i-1, i, i+1) are disjoint.
        assert!(
            set.windows(2).all(|w| w[1] >= w[0] + 3),
            "round {}: pairs {set:?} closer than 3",
            r["round"]
        );
        multi += usize::from(set.len() > 1);
        assert_eq!(r["safe"], true);
    }
    // Sixteen followers, 15 pairs: a pair blocks at most 5 (itself and 2 either side), so every
    // maximal set has at least three.
    assert_eq!(
        multi,
        lines.len(),
        "every round gossips in several pairs at once"
    );
    let steps: usize = lines.iter().map(|r| recorded_set(r).len()).sum();
    assert!(
        steps >= 3 * lines.len(),
        "{steps} steps in {} rounds",
        lines.len()
    );
}

#[test]
fn a_run_that_breaks_safety_says_so_first_and_exits_4_though_it_converged() {
    // The chord of issue 24: with seed 1 a straight chord passes 1.906 m from the predecessor
    // (d_min = 2 m), and the run converges.
    let text = "name = \"chord\"\nseed = 1\n[swarm]\nfollowers = 3\nspeed_mps = 5.0\n[quantizer]\nstep_radius = 1.25\nsectors = 16\nomega = 0.6\n[safety]\nd_min = 2.0\nd_max = 20.0\n[formation]\nshape = \"explicit\"\ntargets = [{ k = 7, s = 0 }, { k = 7, s = 0 }, { k = 7, s = 0 }]\n[initial]\nkind = \"explicit\"\nz_radial = [-3, -2, 5]\nz_angular = [13, 3, 0]\n[perception]\nmodel = \"exact\"\n[motion]\npath = \"straight\"\n";
    let l = Launched::run("unsafe4", Some(text), &[], WATCHDOG);
    let s = l.summary();
    assert_eq!(s["outcome"], "converged", "{s:#}");
    assert_eq!(s["safe"], false, "{s:#}");
    assert!(
        s["safety_violations"].as_u64().is_some_and(|v| v >= 1),
        "{s:#}"
    );
    assert_eq!(s["exit_code"], 4);
    assert_eq!(l.out.status.code(), Some(4), "{}", l.out.stderr);
    let first = l.out.stdout.lines().next().unwrap_or_default();
    assert!(
        first.starts_with("SAFETY VIOLATED:") && first.contains("1.906"),
        "first line: {first}"
    );
    assert!(
        l.out.stderr.contains("the run broke safety"),
        "{}",
        l.out.stderr
    );
    // The same scenario on log-polar paths stays safe and exits 0.
    let l = Launched::run(
        "safe0",
        Some(&text.replace("\"straight\"", "\"log-polar\"")),
        &[],
        WATCHDOG,
    );
    let s = l.summary();
    assert_eq!(
        (s["outcome"].as_str(), s["safe"].as_bool()),
        (Some("converged"), Some(true)),
        "{s:#}"
    );
    assert_eq!(l.out.status.code(), Some(0));
}
