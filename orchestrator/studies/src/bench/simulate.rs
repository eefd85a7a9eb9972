//! `simulate` rows: the controller's in-process simulator, one trial per drawn initial state.

use super::instance::{Instance, Variant, row_seed};
use super::report::{Mode, Row, TrialRecord};
use controller::simulate::{SimulateError, Simulator};
use controller::theorems::Verdict;
use controller::trial_seed;
use rayon::prelude::*;
use std::time::Instant;

/// The step budget of one trial: `factor ×` Theorem 3's bound, at most `cap`, at least 1.
pub fn budget(inst: &Instance, factor: f64, cap: Option<u64>) -> u64 {
    let b = (inst.theorem3.bound_steps * factor).ceil();
    let b = if b.is_finite() && b >= 1.0 {
        if b >= u64::MAX as f64 {
            u64::MAX
        } else {
            b as u64
        }
    } else {
        1
    };
    cap.map_or(b, |c| b.min(c.max(1)))
}

/// Why a `simulate` row could not be measured.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimulateRowError {
    /// The simulator refused a drawn initial state.
    #[error(
        "{followers} followers, {variant} trial {trial} (seed {seed}): the simulator refused the initial state"
    )]
    Simulator {
        /// `N`.
        followers: usize,
        /// The variant's name.
        variant: &'static str,
        /// Trial index.
        trial: usize,
        /// Its seed.
        seed: u64,
        /// The simulator's error.
        #[source]
        source: SimulateError,
    },
}

/// The `trials` seeds of row `(n, variant)`, derived from [`row_seed`]; simulated and launched
/// rows use the same ones.
pub fn trial_seeds(seed: u64, n: usize, variant: Variant, trials: usize) -> Vec<u64> {
    let rs = row_seed(seed, n, variant);
    (0..trials).map(|t| trial_seed(rs, t)).collect()
}

/// Runs `trials` trials of `inst` under `variant` on the current rayon pool; `tick` is called
/// after each trial (for the progress bar).
pub fn simulate_row(
    inst: &Instance,
    variant: Variant,
    trials: usize,
    seed: u64,
    budget: u64,
    tick: &(dyn Fn() + Sync),
) -> Result<Row, SimulateRowError> {
    let n = inst.followers;
    let seeds = trial_seeds(seed, n, variant, trials);
    let started = Instant::now();
    let records: Vec<TrialRecord> = seeds
        .par_iter()
        .enumerate()
        .map(|(t, &s)| {
            let z = inst.draw(variant, s);
            let guaranteed = inst.check(&z).verdict == Verdict::Guaranteed;
            let sim = Simulator::new(inst.system, &z, budget).map_err(|source| {
                SimulateRowError::Simulator {
                    followers: n,
                    variant: variant.name(),
                    trial: t,
                    seed: s,
                    source,
                }
            })?;
            // The pairs come from `trial_seed(s, 0)`: exactly the stream a launched swarm with
            // seed `s` draws (`launch::scheduler`), so both modes see the same pairs.
            let (outcome, steps) = sim.run_trial(trial_seed(s, 0));
            tick();
            Ok(TrialRecord {
                trial: t,
                seed: s,
                outcome: outcome.name(),
                steps,
                guaranteed,
                replay_steps: None,
                wall_s: None,
                rounds_per_s: None,
            })
        })
        .collect::<Result<_, _>>()?;
    let wall = started.elapsed().as_secs_f64();
    let total: u64 = records.iter().map(|r| r.steps).sum();
    let mut row = Row::from_trials(Mode::Simulate, variant, inst, seed, budget, records);
    row.wall_s = wall;
    row.steps_per_s = (wall > 0.0).then(|| total as f64 / wall);
    Ok(row)
}
