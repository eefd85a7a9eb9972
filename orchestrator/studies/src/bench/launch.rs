//! `launch` rows: real swarms (one `agent` process per drone) through the runtime's
//! [`swarm_runtime::run::launch`], one run per trial, on the same trial seeds and initial
//! states as the `simulate` rows.
//!
//! A launched run's pairs come from its own scheduler ([`Scheduler`](swarm_runtime::scheduler::Scheduler), seeded by the trial
//! seed), not from the simulator's stream, so the two modes agree in distribution, not trial by
//! trial. To check the launched swarm trial by trial, each trial is also *replayed*: the
//! z-system driven by the same scheduler's pair sequence. Whenever the perception contract holds
//! (`exact`, `contract`), the launched run must converge at exactly the replay's step.

use super::instance::{Instance, Variant};
use super::report::{Mode, Row, TrialRecord};
use super::simulate::trial_seeds;
use broker_free_ipc::RunId;
use controller::theorems::Verdict;
use controller::{ZState, ZSystem};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Duration;
use swarm_runtime::config::MoveFrom;
use swarm_runtime::options::{default_startup_timeout, default_stop_grace};
use swarm_runtime::scheduler::Scheduler;
use swarm_runtime::{LaunchError, LaunchOptions, RunOutcome, launch};
use swarm_scenario::{Initial, InitialKind, PerceptionModel};

/// How launched trials run.
#[derive(Debug, Clone)]
pub struct LaunchSettings {
    /// Override of the scenario's perception model.
    pub perception: Option<PerceptionModel>,
    /// The `agent` binary.
    pub agent_bin: PathBuf,
    /// Folder of the runs' recordings (one sub-folder per trial).
    pub out_dir: PathBuf,
    /// Most rounds of one launched run.
    pub max_rounds: u64,
    /// Agents' start-up time limit (`None`: [`default_startup_timeout`] of the row's N).
    pub startup_timeout: Option<Duration>,
    /// Grace period of each stage of the staged stop.
    pub stop_grace: Duration,
}

/// Why a launched trial failed.
#[derive(Debug, thiserror::Error)]
pub enum LaunchRowError {
    /// The runtime could not run the swarm.
    #[error("{followers} followers, {variant} trial {trial} (seed {seed}): the launch failed")]
    Launch {
        /// `N`.
        followers: usize,
        /// Variant name.
        variant: &'static str,
        /// Trial index.
        trial: usize,
        /// Trial seed.
        seed: u64,
        /// The runtime's error.
        #[source]
        source: Box<LaunchError>,
    },
    /// The run ended other than converged or out of rounds.
    #[error(
        "{followers} followers, {variant} trial {trial} (seed {seed}): the launched run ended {outcome}: {message} (recording in {dir})"
    )]
    Run {
        /// `N`.
        followers: usize,
        /// Variant name.
        variant: &'static str,
        /// Trial index.
        trial: usize,
        /// Trial seed.
        seed: u64,
        /// The run's outcome as written in `summary.json` (e.g. `agent-crashed`).
        outcome: String,
        /// The runtime's message.
        message: String,
        /// The trial's recording folder (`n{N}-{variant}-t{trial}`), kept for inspection.
        dir: String,
    },
}

/// Steps the z-system needs from `z` to the target under the launched scheduler's pairs
/// (`None` if not within `budget`).
pub fn replay(system: ZSystem, z: &ZState, seed: u64, budget: u64) -> Option<u64> {
    let n = z.len();
    let mut s = z.clone();
    if s.is_target() {
        return Some(0);
    }
    let mut sched = Scheduler::new(seed, n as u32);
    for step in 1..=budget {
        let lo = sched.next_pair() as usize;
        system.step(&mut s, lo - 1);
        if s.is_target() {
            return Some(step);
        }
    }
    None
}

/// Runs `trials` launched swarms of `inst` under `variant`, one after another.
#[allow(clippy::too_many_arguments)]
pub fn launch_row(
    inst: &Instance,
    variant: Variant,
    trials: usize,
    seed: u64,
    budget: u64,
    settings: &LaunchSettings,
    interrupt: &AtomicBool,
    tick: &dyn Fn(),
) -> Result<Row, LaunchRowError> {
    let n = inst.followers;
    let budget = budget.min(settings.max_rounds.max(1));
    let mut records = Vec::with_capacity(trials);
    let (mut wall, mut rounds, mut contract, mut safety) = (0.0, 0u64, 0u64, 0u64);
    let mut agree = 0usize;
    let mut model = None;
    for (t, s) in trial_seeds(seed, n, variant, trials)
        .into_iter()
        .enumerate()
    {
        let z = inst.draw(variant, s);
        let guaranteed = inst.check_flown(&z).verdict == Verdict::Guaranteed;
        let mut sc = inst.scenario.clone();
        sc.name = format!("bench-n{n}-{}-t{t}", variant.name());
        sc.seed = s;
        sc.initial = Initial {
            kind: InitialKind::Explicit,
            cells: z.to_cells(&sc.quantizer, &inst.targets),
            positions: None,
        };
        sc.run.max_rounds = budget;
        if let Some(p) = settings.perception {
            sc.perception.model = p;
        }
        model = Some(sc.perception.model.name());
        let dir = settings
            .out_dir
            .join(format!("n{n}-{}-t{t}", variant.name()));
        let opts = LaunchOptions {
            scenario: sc,
            run_id: RunId::unique(&format!("bench{n}t{t}")),
            out_dir: dir.clone(),
            agent_bin: settings.agent_bin.clone(),
            trace: None,
            move_from: MoveFrom::Cell,
            faults: Vec::new(),
            rounds: None,
            live: false,
            startup_timeout: settings
                .startup_timeout
                .unwrap_or_else(|| default_startup_timeout(n)),
            stop_grace: settings.stop_grace.max(default_stop_grace(n)),
        };
        tracing::info!(followers = n, trial = t, seed = s, dir = %dir.display(), "launching");
        let summary = launch(&opts, interrupt).map_err(|source| LaunchRowError::Launch {
            followers: n,
            variant: variant.name(),
            trial: t,
            seed: s,
            source: Box::new(source),
        })?;
        let outcome = match summary.outcome {
            RunOutcome::Converged => "converged",
            RunOutcome::NotConverged => "not-converged",
            // Ended by the run's own guards: counted as such, not an error of the bench.
            RunOutcome::Unsafe => "unsafe",
            RunOutcome::Held => "held",
            RunOutcome::Diverged => "diverged",
            other => {
                return Err(LaunchRowError::Run {
                    followers: n,
                    variant: variant.name(),
                    trial: t,
                    seed: s,
                    outcome: serde_json::to_value(other)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_owned))
                        .unwrap_or_else(|| format!("{other:?}")),
                    message: summary.message,
                    dir: dir.display().to_string(),
                });
            }
        };
        let steps = summary.converged_at_round.unwrap_or(summary.rounds);
        let replayed = replay(inst.system, &z, s, budget);
        if summary.converged_at_round.is_some() && replayed == Some(steps) {
            agree += 1;
        }
        wall += summary.wall_seconds;
        rounds += summary.rounds;
        contract += summary.monitors.contract_violations;
        safety += summary.monitors.safety_violations;
        records.push(TrialRecord {
            trial: t,
            seed: s,
            outcome,
            steps,
            guaranteed,
            replay_steps: replayed,
            wall_s: Some(summary.wall_seconds),
            rounds_per_s: Some(summary.rounds_per_second),
        });
        tick();
    }
    let k = records.len().max(1) as f64;
    let mut row = Row::from_trials(Mode::Launch, variant, inst, seed, budget, records);
    row.wall_s = wall;
    row.wall_per_round_ms = (rounds > 0).then(|| 1000.0 * wall / rounds as f64);
    row.replay_agree = Some(agree as f64 / k);
    row.contract_violations = Some(contract);
    row.safety_violations = Some(safety);
    row.perception = model;
    Ok(row)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::instance::ScenarioSource;

    #[test]
    fn the_replay_reaches_the_target_and_is_reproducible() -> Result<(), Box<dyn std::error::Error>>
    {
        let src = ScenarioSource::load(None)?;
        let inst = Instance::new(&src, 6)?;
        let z = inst.draw(Variant::Inside, 11);
        let a = replay(inst.system, &z, 5, 10_000_000).ok_or("no convergence")?;
        assert_eq!(Some(a), replay(inst.system, &z, 5, 10_000_000));
        if !z.is_target() {
            assert!(a > 0);
            assert_eq!(replay(inst.system, &z, 5, a - 1), None);
        }
        Ok(())
    }
}
