//! `swarm simulate [SCENARIO.toml] [--trials K] [--seed S] [--max-steps B] [--threads T]
//! [--json]`: many seeded trials of the quantized formation (the z-system) in-process.
//!
//! Under `--schedule async` the trials run on cells with the scenario's geometry
//! ([`swarm_studies::bench::flight::async_trial`]): every follower's seeded Poisson clock (rate
//! `run.tick_hz`) starts gossips, each holding its pair for the longest path of its two movers
//! over `swarm.speed_mps`; the report adds the dropped ticks (contention) and the flight time to
//! converge of every trial.
//!
//! Exit code 0 after a run (whatever the outcomes), 2 on bad input.

use super::CommandResult;
use super::check::{check_scenario_json, load, merge, scenario_text};
use anyhow::Context;
use controller::simulate::{SimulationReport, Simulator, Trial};
use controller::zsystem::{ZState, ZSystem};
use controller::{Outcome, Schedule, trial_seed};
use rayon::prelude::*;
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;
use swarm_scenario::Scenario;
use swarm_studies::bench::flight::{AsyncTrial, async_trial};

/// Arguments of `swarm simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Scenario file (TOML); the embedded default scenario when omitted.
    pub scenario: Option<PathBuf>,
    /// Override a scenario key before validation, e.g. `--set swarm.followers=12` or
    /// `--set run.schedule=parallel` (repeatable; recorded in the output).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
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
    /// Print one JSON object (stable field names: docs/guide/src/json-output.md) instead of the report.
    #[arg(long)]
    pub json: bool,
    /// Which pairs gossip: `sequential` (one pair per round), `parallel` (a seeded random set of
    /// pairs three or more apart per round) or `async` (per-follower Poisson clocks, timed by
    /// the scenario's geometry) [default: the scenario's `run.schedule`].
    #[arg(long, value_name = "SCHEDULE", value_parser = super::cli::schedule())]
    pub schedule: Option<controller::Schedule>,
}

/// Runs `swarm simulate`.
pub fn run(args: &SimulateArgs) -> CommandResult {
    let s = load(args.scenario.as_deref(), &args.set)?;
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
    let schedule = args.schedule.unwrap_or(s.run.schedule);
    let (report, asynchronous) = if schedule == Schedule::Async {
        let (r, a) = pool.install(|| simulate_async(&s, args.trials, seed, max_steps))?;
        (r, Some(a))
    } else {
        let bar = super::cli::progress(Some(args.trials as u64), "trials");
        let report = pool.install(|| sim.simulate_observed(args.trials, seed, &|| bar.inc(1)));
        bar.finish_and_clear();
        (report, None)
    };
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
        if let Some(a) = &asynchronous {
            merge(&mut v, async_json(a, &report));
        }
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
        if let Some(a) = &asynchronous {
            print!("{}", async_text(a));
        }
        if let Some(c) = cpu {
            println!(
                "cpu        {c:.3} s of CPU time: {:.3e} steps per CPU-second (per core)",
                report.total_steps as f64 / c
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The `async` trials' timing: per trial (index = trial) its dropped ticks and flight time.
#[derive(Debug, Clone, PartialEq)]
pub struct AsyncSummary {
    /// `run.tick_hz`.
    pub tick_hz: f64,
    /// Every trial's result.
    pub trials: Vec<AsyncTrial>,
}

impl AsyncSummary {
    /// Mean dropped ticks over all trials.
    pub fn mean_contention(&self) -> f64 {
        self.mean(|t| t.contention as f64, |_| true).unwrap_or(0.0)
    }

    /// Mean flight time over the trials that reached the target.
    pub fn mean_flight_s_to_target(&self) -> Option<f64> {
        self.mean(|t| t.flight_s, |t| t.outcome == Outcome::Target)
    }

    /// Mean flight time over all trials.
    pub fn mean_flight_s(&self) -> f64 {
        self.mean(|t| t.flight_s, |_| true).unwrap_or(0.0)
    }

    fn mean(&self, f: fn(&AsyncTrial) -> f64, keep: fn(&AsyncTrial) -> bool) -> Option<f64> {
        let xs: Vec<f64> = self.trials.iter().filter(|t| keep(t)).map(f).collect();
        (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
    }
}

/// `trials` trials of the `async` schedule from the scenario's initial cells: trial `t`'s
/// clocks are seeded with `trial_seed(seed, t)` (follower `i`'s clock with
/// `controller::asynchronous::clock_seed(trial_seed(seed, t), i)`).
pub fn simulate_async(
    s: &Scenario,
    trials: usize,
    seed: u64,
    max_steps: u64,
) -> anyhow::Result<(SimulationReport, AsyncSummary)> {
    let targets = s.target_cells();
    let results: Vec<(u64, AsyncTrial)> = (0..trials)
        .into_par_iter()
        .map(|t| {
            let ts = trial_seed(seed, t);
            async_trial(s, s.initial.cells.clone(), &targets, ts, max_steps, true).map(|r| (ts, r))
        })
        .collect::<Result<_, _>>()
        .with_context(|| format!("{}: the async schedule", s.origin))?;
    let report = SimulationReport::from_trials(
        seed,
        max_steps,
        Schedule::Async,
        results
            .iter()
            .enumerate()
            .map(|(t, (ts, r))| Trial {
                trial: t,
                seed: *ts,
                outcome: r.outcome,
                steps: r.steps,
                rounds: None,
            })
            .collect(),
    );
    Ok((
        report,
        AsyncSummary {
            tick_hz: s.run.tick_hz,
            trials: results.into_iter().map(|r| r.1).collect(),
        },
    ))
}

fn async_json(a: &AsyncSummary, r: &SimulationReport) -> serde_json::Value {
    json!({
        "tick_hz": a.tick_hz,
        "mean_contention": a.mean_contention(),
        "mean_flight_s": a.mean_flight_s(),
        "mean_flight_s_to_target": a.mean_flight_s_to_target(),
        "clocks": "follower i's Poisson clock: Xoshiro256++ seeded with controller::asynchronous::clock_seed(trial seed, i), exponential gaps of mean 1/tick_hz; a tick whose follower or partner is held is dropped (contention)",
        "trials": r.trials.iter().zip(&a.trials).map(|(t, x)| json!({
            "trial": t.trial,
            "seed": t.seed,
            "outcome": t.outcome.name(),
            "steps": t.steps,
            "rounds": t.rounds,
            "contention": x.contention,
            "moves": x.moves,
            "flight_s": x.flight_s,
        })).collect::<Vec<_>>(),
    })
}

fn async_text(a: &AsyncSummary) -> String {
    let k = a.trials.len().max(1) as f64;
    let ticks: f64 = a
        .trials
        .iter()
        .map(|t| (t.steps + t.contention) as f64)
        .sum::<f64>()
        / k;
    format!(
        "async      clocks at {} Hz per follower: {:.2} dropped ticks per trial ({:.1} % of the ticks: contention)\nflight     mean {:.2} s in the air to the target ({}), {:.2} s over all trials\n",
        a.tick_hz,
        a.mean_contention(),
        100.0 * a.mean_contention() / ticks.max(f64::MIN_POSITIVE),
        a.mean_flight_s_to_target().unwrap_or(0.0),
        if a.mean_flight_s_to_target().is_some() {
            "trials that reached it"
        } else {
            "none did"
        },
        a.mean_flight_s()
    )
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
        let s = swarm_scenario::Scenario::default_embedded()?;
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
