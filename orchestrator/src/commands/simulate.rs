//! `swarm simulate [SCENARIO.toml] [--trials K] [--seed S] [--max-steps B] [--threads T]
//! [--json]`: many seeded trials of the quantized formation (the z-system) in-process.
//!
//! Exit code 0 after a run (whatever the outcomes), 2 on bad input.

use super::CommandResult;
use super::check::{check_scenario_json, load, merge, scenario_text};
use anyhow::Context;
use controller::simulate::{SimulationReport, Simulator};
use controller::zsystem::{ZState, ZSystem};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `swarm simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Scenario file (TOML); the embedded default scenario when omitted.
    pub scenario: Option<PathBuf>,
    /// Number of independent trials.
    #[arg(long, default_value_t = 1000)]
    pub trials: usize,
    /// The seed every trial derives from (default: the scenario's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Step budget per trial (default: the scenario's `run.max_rounds`).
    #[arg(long)]
    pub max_steps: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON object (stable field names, see the README) instead of the report.
    #[arg(long)]
    pub json: bool,
    /// Which pairs gossip in one round: `sequential` (one pair) or `parallel` (a seeded random
    /// set of pairs three or more apart) [default: the scenario's `run.schedule`].
    #[arg(long, value_name = "SCHEDULE")]
    pub schedule: Option<controller::Schedule>,
}

/// Runs `swarm simulate`.
pub fn run(args: &SimulateArgs) -> CommandResult {
    let s = load(args.scenario.as_deref())?;
    if args.trials == 0 {
        anyhow::bail!("--trials 0: expected at least one trial");
    }
    if args.max_steps == Some(0) {
        anyhow::bail!("--max-steps 0: expected a budget of at least one step");
    }
    let seed = args.seed.unwrap_or(s.seed);
    let max_steps = args.max_steps.unwrap_or(s.run.max_rounds);
    let targets = s.target_cells();
    let initial = ZState::from_cells(&s.quantizer, &s.initial.cells, &targets);
    let sim = Simulator::new(
        ZSystem::new(s.omega, s.angle_update, s.quantizer.sectors()),
        &initial,
        max_steps,
    )
    .with_context(|| format!("{}: preparing the simulation", s.origin))?
    .with_schedule(args.schedule.unwrap_or(s.run.schedule));
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = args.threads {
        if t == 0 {
            anyhow::bail!("--threads 0: expected at least one thread");
        }
        builder = builder.num_threads(t);
    }
    let pool = builder.build().context("starting the worker threads")?;
    let threads = pool.current_num_threads();
    let started = std::time::Instant::now();
    let cpu_before = process_cpu_seconds();
    let report = pool.install(|| sim.simulate(args.trials, seed));
    let elapsed = started.elapsed().as_secs_f64();
    // CPU time of every thread of the process (the pool is still alive): speed per core that
    // does not depend on how busy the machine is.
    let cpu = match (cpu_before, process_cpu_seconds()) {
        (Some(a), Some(b)) if b > a => Some(b - a),
        _ => None,
    };
    let sps = if elapsed > 0.0 {
        report.total_steps as f64 / elapsed
    } else {
        0.0
    };
    tracing::info!(
        trials = args.trials,
        seed,
        threads,
        elapsed_s = elapsed,
        steps_per_second = sps,
        "simulation done"
    );
    if args.json {
        let mut v = check_scenario_json(&s);
        merge(&mut v, report_json(&report, elapsed, sps, threads));
        merge(
            &mut v,
            json!({
                "cpu_s": cpu,
                "steps_per_cpu_second": cpu.map(|c| report.total_steps as f64 / c),
            }),
        );
        println!(
            "{}",
            serde_json::to_string(&v).context("encoding the report as JSON")?
        );
    } else {
        print!("{}", scenario_text(&s));
        print!("{}", report_text(&report, elapsed, sps, threads));
        if let Some(c) = cpu {
            println!(
                "cpu        {c:.3} s of CPU time: {:.3e} steps per CPU-second (per core)",
                report.total_steps as f64 / c
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Total CPU time of all threads of this process, seconds, from `/proc/self/task/*/schedstat`
/// (Linux; `None` elsewhere).
fn process_cpu_seconds() -> Option<f64> {
    let mut total_ns: u64 = 0;
    for entry in std::fs::read_dir("/proc/self/task").ok()? {
        let path = entry.ok()?.path().join("schedstat");
        let text = std::fs::read_to_string(path).ok()?;
        total_ns += text.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total_ns as f64 * 1e-9)
}

fn report_json(r: &SimulationReport, elapsed: f64, sps: f64, threads: usize) -> serde_json::Value {
    json!({
        "seed": r.seed,
        "max_steps": r.max_steps,
        "trials": r.trials.iter().map(|t| json!({
            "trial": t.trial,
            "seed": t.seed,
            "outcome": t.outcome.name(),
            "steps": t.steps,
            "rounds": t.rounds,
        })).collect::<Vec<_>>(),
        "schedule": r.schedule.name(),
        "mean_rounds": r.mean_rounds,
        "outcomes": { "target": r.target, "equilibrium": r.equilibrium, "budget": r.budget },
        "mean_steps": r.mean_steps,
        "mean_steps_to_target": r.mean_steps_to_target,
        "std_steps": r.std_steps,
        "total_steps": r.total_steps,
        "elapsed_s": elapsed,
        "threads": threads,
        "steps_per_second": sps,
        "steps_per_second_per_thread": sps / threads as f64,
    })
}

fn report_text(r: &SimulationReport, elapsed: f64, sps: f64, threads: usize) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let k = r.trials.len();
    let _ = writeln!(
        o,
        "simulated  {k} trials, seed {}, budget {} steps per trial, {} schedule",
        r.seed,
        r.max_steps,
        r.schedule.name()
    );
    let _ = writeln!(
        o,
        "outcomes   target {}  equilibrium {}  budget {}",
        r.target, r.equilibrium, r.budget
    );
    let _ = writeln!(
        o,
        "steps      mean {:.2} ± {:.2} (standard error), std {:.2}, to target {}",
        r.mean_steps,
        r.std_steps / (k as f64).sqrt(),
        r.std_steps,
        r.mean_steps_to_target
            .map(|m| format!("{m:.2}"))
            .unwrap_or_else(|| "-".into())
    );
    if let Some(mr) = r.mean_rounds {
        let _ = writeln!(
            o,
            "rounds     mean {mr:.2} under the parallel schedule ({:.2} pairs per round)",
            r.mean_steps / mr.max(f64::MIN_POSITIVE)
        );
    }
    let _ = writeln!(
        o,
        "speed      {} steps in {:.3} s on {threads} threads: {:.3e} steps/s ({:.3e} per thread)",
        r.total_steps,
        elapsed,
        sps,
        sps / threads as f64
    );
    let show = k.min(10);
    let _ = writeln!(o, "first {show} trials (trial: outcome steps):");
    for t in r.trials.iter().take(show) {
        let _ = writeln!(o, "  {:>5}: {:<11} {}", t.trial, t.outcome.name(), t.steps);
    }
    if r.budget > 0 {
        let _ = writeln!(
            o,
            "note       {} trials hit the step budget; raise --max-steps to see where they end",
            r.budget
        );
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_scenario_converges_to_the_target_in_every_trial() -> anyhow::Result<()> {
        let s = crate::scenario::Scenario::default_embedded()?;
        let targets = s.target_cells();
        let initial = ZState::from_cells(&s.quantizer, &s.initial.cells, &targets);
        let sim = Simulator::new(
            ZSystem::new(s.omega, s.angle_update, s.quantizer.sectors()),
            &initial,
            10_000_000,
        )?;
        let r = sim.simulate(200, s.seed);
        assert_eq!(r.target, 200);
        Ok(())
    }
}
