//! Speed of launched swarms, as ratios measured in one run, printed as a table.
//!
//! `cargo build --release --bins && cargo bench -p swarm-e2e --bench launch`
//!
//! 1. Rounds per second of `swarm launch --rounds R` with `exact` perception for N = 4, 16, 64
//!    followers (median of several runs), against the steps per second of `swarm simulate` of the
//!    same scenario in the same run (one thread): the cost of real processes and IPC.
//! 2. With `vision` perception: the share of a round spent rendering, matching and in IPC and
//!    the protocol, from the merged Chrome trace of every process.
//!
//! Environment: `LAUNCH_BENCH_REPEATS` (default 3), `LAUNCH_BENCH_ROUNDS` (default 20000),
//! `LAUNCH_BENCH_VISION_ROUNDS` (default 40; 0 skips the vision table).

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;
use swarm_e2e::{
    Scenario, env_u64, median, run_launch, simulate_json, summary, trace_events, unique_run_id,
};

const WATCHDOG: Duration = Duration::from_secs(1800);

fn scenario(followers: usize, model: &str) -> String {
    Scenario::endless(&format!("bench-{followers}"), followers, model).toml()
}

fn launch(dir: &Path, scenario: &Path, rounds: u64, extra: &[&str]) -> Value {
    let out = dir.join(unique_run_id("o"));
    let rounds = rounds.to_string();
    let mut args = vec!["--rounds", rounds.as_str()];
    args.extend_from_slice(extra);
    let f = run_launch(
        Some(scenario),
        &out,
        &unique_run_id("bench"),
        &args,
        WATCHDOG,
    );
    assert!(
        f.status.success(),
        "swarm launch failed:\n{}\n{}",
        f.stdout,
        f.stderr
    );
    let s = summary(&out);
    assert_eq!(s["outcome"], "rounds-done", "{s:#}");
    s
}

fn simulate(scenario: &Path) -> f64 {
    let v = simulate_json(scenario, &["--trials", "20000", "--threads", "1"], WATCHDOG);
    v["steps_per_second"].as_f64().expect("steps_per_second")
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` runs it with no such flag: skip then.
    if !std::env::args().any(|a| a == "--bench") {
        println!("launch bench: run with `cargo bench -p swarm-e2e --bench launch`");
        return;
    }
    let repeats = env_u64("LAUNCH_BENCH_REPEATS", 3).max(1);
    let rounds = env_u64("LAUNCH_BENCH_ROUNDS", 20_000).max(1);
    let vision_rounds = env_u64("LAUNCH_BENCH_VISION_ROUNDS", 40);
    let dir = tempfile::tempdir().expect("tempdir");
    println!("swarm launch (exact perception) vs swarm simulate, {repeats} runs each, medians\n");
    println!(
        "| followers N | launch rounds/s | simulate steps/s | simulate / launch | wall s per launch run |"
    );
    println!("|---:|---:|---:|---:|---:|");
    for n in [4usize, 16, 64] {
        let path = dir.path().join(format!("bench-{n}.toml"));
        std::fs::write(&path, scenario(n, "exact")).expect("scenario");
        let r = if n >= 64 { rounds / 2 } else { rounds };
        let mut launch_rps = Vec::new();
        let mut walls = Vec::new();
        let mut sim_sps = Vec::new();
        // Interleaved, so load changes hit both alike.
        for _ in 0..repeats {
            let s = launch(dir.path(), &path, r, &[]);
            launch_rps.push(s["rounds_per_second"].as_f64().expect("rps"));
            walls.push(s["wall_seconds"].as_f64().expect("wall"));
            sim_sps.push(simulate(&path));
        }
        let (l, sim) = (median(launch_rps), median(sim_sps));
        println!(
            "| {n} | {l:.0} | {sim:.0} | {:.0}x | {:.2} |",
            sim / l,
            median(walls)
        );
    }
    if vision_rounds > 0 {
        vision_shares(dir.path(), vision_rounds);
    }
}

/// Runs a vision swarm with `--trace` and splits its rounds into rendering, matching, and the
/// rest (IPC, protocol, bookkeeping), along the critical path of each round.
fn vision_shares(dir: &Path, rounds: u64) {
    let path = dir.join("bench-vision.toml");
    std::fs::write(&path, scenario(4, "vision")).expect("scenario");
    let trace = dir.join("vision-trace.json");
    let s = launch(
        dir,
        &path,
        rounds,
        &["--trace", &trace.display().to_string()],
    );
    let events = trace_events(&trace);
    // Per round: the orchestrator's round span, and per agent the time spent rendering and
    // matching inside that round's interval. The round's critical path goes through the
    // slowest agent of each phase (the agents render and match in parallel).
    let mut rounds_by_id: BTreeMap<u64, (f64, f64)> = BTreeMap::new();
    for e in events
        .iter()
        .filter(|e| e["ph"] == "X" && e["name"] == "round")
    {
        let (ts, dur) = (
            e["ts"].as_f64().expect("ts"),
            e["dur"].as_f64().expect("dur"),
        );
        rounds_by_id.insert(e["args"]["round"].as_u64().expect("round"), (ts, dur));
    }
    let (mut total, mut render, mut matching) = (0.0, 0.0, 0.0);
    for (ts, dur) in rounds_by_id.values() {
        let within = |name: &str| -> f64 {
            let mut per_agent: BTreeMap<u64, f64> = BTreeMap::new();
            for e in events
                .iter()
                .filter(|e| e["ph"] == "X" && e["name"] == name)
            {
                let t = e["ts"].as_f64().expect("ts");
                if t >= *ts && t <= ts + dur {
                    *per_agent
                        .entry(e["tid"].as_u64().expect("tid"))
                        .or_default() += e["dur"].as_f64().expect("dur");
                }
            }
            per_agent.values().copied().fold(0.0, f64::max)
        };
        total += dur;
        render += within("render").max(within("render_own"));
        matching += within("match");
    }
    let k = rounds_by_id.len().max(1) as f64;
    let rest = (total - render - matching).max(0.0);
    println!(
        "\nvision perception, N = 4, {} rounds (rounds/s {:.1}, skipped {}):\n",
        rounds_by_id.len(),
        s["rounds_per_second"].as_f64().unwrap_or(0.0),
        s["monitors"]["skipped_rounds"]
    );
    println!("| part of a round | mean ms | share |");
    println!("|---|---:|---:|");
    for (name, v) in [
        ("rendering (slowest agent)", render),
        ("matching + pose (slowest agent)", matching),
        ("IPC, protocol, monitors (rest)", rest),
    ] {
        println!(
            "| {name} | {:.2} | {:.0} % |",
            v / k / 1000.0,
            100.0 * v / total.max(1e-9)
        );
    }
    println!("| whole round | {:.2} | 100 % |", total / k / 1000.0);
}
