//! The fast in-process simulator of the quantized formation (the z-system of eq. 5 on both
//! coordinates): a seeded uniform choice among the `N-1` adjacent pairs per step, many
//! independent trials in parallel (rayon), each ending as
//! [`Outcome::Target`] (controller state equals `y*`), [`Outcome::Equilibrium`] (in a closed set
//! that cannot reach the target: ξ of Proposition 1 radially, a swap-only set angularly) or
//! [`Outcome::Budget`] (step limit hit).
//!
//! Trial `t` uses its own Xoshiro256++ generator seeded with [`trial_seed`]`(seed, t)`, so one
//! recorded seed reproduces every trial whatever the thread count.
//!
//! The inner loop uses Lemire's bounded draw, precomputed tables of `round(ω·d)` for both
//! coordinates, an incrementally maintained count of non-zero errors (target detection in
//! O(1)), and looks for an equilibrium only after steps that change the multiset of errors
//! (swaps and no-ops cannot enter or leave these sets).

use crate::quantizer::{AngleUpdate, Omega};
use crate::schedule::{ParallelSampler, Schedule};
use crate::zsystem::{ZState, ZSystem, at_equilibrium, lift_angular};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::Serialize;

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// Every index error is zero: the controller state equals `y*`.
    Target,
    /// A closed set of states that never reaches the target.
    Equilibrium,
    /// The step budget (`max_steps`) ran out before the target or an equilibrium.
    Budget,
}

impl Outcome {
    /// `target`, `equilibrium` or `budget`.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Target => "target",
            Outcome::Equilibrium => "equilibrium",
            Outcome::Budget => "budget",
        }
    }
}

/// One trial's result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trial {
    /// Trial index, from 0; with the report's seed it fixes the trial's generator.
    pub trial: usize,
    /// The seed of its generator (`trial_seed(seed, trial)`).
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Gossip steps taken (to the target, into the equilibrium set, or the budget): pair
    /// updates, whatever the schedule.
    pub steps: u64,
    /// Rounds taken under the `parallel` schedule (several steps per round); `None` under
    /// `sequential`, where a round is one step.
    pub rounds: Option<u64>,
}

/// All trials and their statistics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationReport {
    /// The one seed every trial's generator derives from (`trial_seed(seed, trial)`), so a
    /// report is reproducible.
    pub seed: u64,
    /// Step budget per trial.
    pub max_steps: u64,
    /// Every trial.
    pub trials: Vec<Trial>,
    /// Trials that reached the target.
    pub target: usize,
    /// Trials that ended in an equilibrium.
    pub equilibrium: usize,
    /// Trials that hit the budget.
    pub budget: usize,
    /// Mean steps over all trials.
    pub mean_steps: f64,
    /// Mean steps over the trials that reached the target (`None` if none did).
    pub mean_steps_to_target: Option<f64>,
    /// Sample standard deviation of the steps of all trials.
    pub std_steps: f64,
    /// Total gossip steps simulated.
    pub total_steps: u64,
    /// The schedule the trials ran under.
    pub schedule: Schedule,
    /// Mean rounds over all trials (`parallel` only; `None` under `sequential`).
    pub mean_rounds: Option<f64>,
}

/// Why a simulation could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimulateError {
    /// Bad input.
    #[error("simulator input: {0}")]
    Input(String),
}

/// The seed of trial `t`: SplitMix64 of `seed + t · golden-gamma`.
pub fn trial_seed(seed: u64, trial: usize) -> u64 {
    let mut z = seed.wrapping_add(
        (trial as u64)
            .wrapping_add(1)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15),
    );
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

pub use crate::schedule::bounded;

/// A prepared simulation: tables and the initial state, reusable across trials.
#[derive(Debug, Clone)]
pub struct Simulator {
    n: usize,
    m: u32,
    omega: Omega,
    update: AngleUpdate,
    radial0: Vec<i32>,
    angular0: Vec<u32>,
    width: i32,
    radial_table: Vec<i32>,
    angular_table: Vec<u32>,
    radial_active: bool,
    angular_active: bool,
    check_equilibrium: bool,
    max_steps: u64,
    schedule: Schedule,
}

impl Simulator {
    /// Prepares the tables for `system` from `initial` with a step budget.
    pub fn new(system: ZSystem, initial: &ZState, max_steps: u64) -> Result<Self, SimulateError> {
        let n = initial.len();
        if n < 2 {
            return Err(SimulateError::Input(format!(
                "{n} followers: expected at least 2"
            )));
        }
        if initial.angular.len() != n {
            return Err(SimulateError::Input(
                "radial and angular errors differ in length".into(),
            ));
        }
        let m = system.sectors;
        if initial.angular.iter().any(|&a| a >= m) {
            return Err(SimulateError::Input(format!(
                "angular errors {:?}: expected residues in 0..{m}",
                initial.angular
            )));
        }
        let (lo, hi) = (
            initial.radial.iter().copied().min().unwrap_or(0),
            initial.radial.iter().copied().max().unwrap_or(0),
        );
        // The window never widens: every difference stays within ±(hi - lo).
        let limit = i64::from(i32::MAX / 4);
        if lo < -limit || hi > limit || hi - lo > 1 << 24 {
            return Err(SimulateError::Input(format!(
                "radial errors span {lo}..={hi}: expected a span of at most 2^24"
            )));
        }
        let width = (hi - lo) as i32;
        let radial_table = (-width..=width)
            .map(|d| system.omega.round_times(i64::from(d)) as i32)
            .collect();
        let mm = i64::from(m);
        let angular_table = (-mm..mm)
            .map(|d| {
                system
                    .omega
                    .round_times(system.update.normalize(d, m))
                    .rem_euclid(mm) as u32
            })
            .collect();
        let radial_active = initial.radial.iter().any(|&z| z != 0);
        let angular_active = initial.angular.iter().any(|&z| z != 0);
        let sum: i64 = initial.radial.iter().sum();
        let angular_sound = !angular_active
            || (system.update == AngleUpdate::ShortestArc
                && lift_angular(&initial.angular, m).is_some());
        // With Σ z_r = 0 and a zero-sum narrow angular lift, the only closed set is the target.
        let check_equilibrium = !(sum == 0 && angular_sound);
        Ok(Self {
            n,
            m,
            omega: system.omega,
            update: system.update,
            radial0: initial.radial.iter().map(|&z| z as i32).collect(),
            angular0: initial.angular.clone(),
            width,
            radial_table,
            angular_table,
            radial_active,
            angular_active,
            check_equilibrium,
            max_steps,
            schedule: Schedule::Sequential,
        })
    }

    /// The same simulation under `schedule` (the budget still counts steps, i.e. pair
    /// updates: a parallel round that crosses it is finished).
    pub fn with_schedule(mut self, schedule: Schedule) -> Self {
        self.schedule = schedule;
        self
    }

    /// Runs one trial with the generator seeded by `seed`: its outcome, steps, and rounds
    /// (`None` under `sequential`).
    pub fn run_trial_rounds(&self, seed: u64) -> (Outcome, u64, Option<u64>) {
        match self.schedule {
            // Without flight times (z-space only) async gossips are instantaneous, and then the
            // clocks' embedded chain is the sequential one. `swarm simulate --schedule async`
            // times the gossips with the scenario's geometry instead (the orchestrator's
            // `bench::flight::async_trial`, on `controller::asynchronous::AsyncClocks`).
            Schedule::Sequential | Schedule::Async => {
                let (o, s) = self.run_trial(seed);
                (o, s, None)
            }
            Schedule::Parallel => {
                let (o, s, r) = self.run_parallel(seed);
                (o, s, Some(r))
            }
        }
    }

    /// A trial under the `parallel` schedule: every round draws a set
    /// ([`ParallelSampler::draw`]) and applies eq. 5 to each of its pairs (they commute).
    fn run_parallel(&self, seed: u64) -> (Outcome, u64, u64) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let system = ZSystem::new(self.omega, self.update, self.m);
        let mut state = ZState {
            radial: self.radial0.iter().map(|&z| i64::from(z)).collect(),
            angular: self.angular0.clone(),
        };
        if state.is_target() {
            return (Outcome::Target, 0, 0);
        }
        if self.check_equilibrium && at_equilibrium(self.update, self.m, &state) {
            return (Outcome::Equilibrium, 0, 0);
        }
        let mut sampler = ParallelSampler::default();
        let (mut steps, mut rounds) = (0u64, 0u64);
        while steps < self.max_steps {
            let set = sampler.draw(&mut rng, self.n - 1);
            rounds += 1;
            let before = state.clone();
            for &p in set {
                system.step(&mut state, p);
            }
            steps += set.len() as u64;
            if state.is_target() {
                return (Outcome::Target, steps, rounds);
            }
            if self.check_equilibrium
                && state != before
                && at_equilibrium(self.update, self.m, &state)
            {
                return (Outcome::Equilibrium, steps, rounds);
            }
        }
        (Outcome::Budget, steps, rounds)
    }

    /// Runs one trial with the generator seeded by `seed`.
    pub fn run_trial(&self, seed: u64) -> (Outcome, u64) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        match (
            self.radial_active,
            self.angular_active,
            self.check_equilibrium,
        ) {
            (false, false, _) => (Outcome::Target, 0),
            (true, false, false) => self.run::<true, false, false>(&mut rng),
            (false, true, false) => self.run::<false, true, false>(&mut rng),
            (true, true, false) => self.run::<true, true, false>(&mut rng),
            (true, false, true) => self.run::<true, false, true>(&mut rng),
            (false, true, true) => self.run::<false, true, true>(&mut rng),
            (true, true, true) => self.run::<true, true, true>(&mut rng),
        }
    }

    /// The inner loop, specialised on which coordinates move (`R`, `A`) and whether an
    /// equilibrium other than the target is possible (`EQ`).
    fn run<const R: bool, const A: bool, const EQ: bool>(
        &self,
        rng: &mut Xoshiro256PlusPlus,
    ) -> (Outcome, u64) {
        let mut r = self.radial0.clone();
        let mut a = self.angular0.clone();
        let pairs = (self.n - 1) as u64;
        let w = self.width;
        let m = self.m;
        let rt = &self.radial_table[..];
        let at = &self.angular_table[..];
        let mut nonzero: i64 = r.iter().filter(|&&z| z != 0).count() as i64
            + a.iter().filter(|&&z| z != 0).count() as i64;
        let mut steps = 0u64;
        if EQ && self.trapped(&r, &a) {
            return (Outcome::Equilibrium, 0);
        }
        while steps < self.max_steps {
            let i = bounded(rng, pairs) as usize;
            steps += 1;
            let mut changed = false;
            if R {
                let (x, y) = (r[i], r[i + 1]);
                let d = y - x;
                let (nx, ny) = (x + rt[(d + w) as usize], y + rt[(w - d) as usize]);
                nonzero +=
                    i64::from(nx != 0) + i64::from(ny != 0) - i64::from(x != 0) - i64::from(y != 0);
                r[i] = nx;
                r[i + 1] = ny;
                changed |= nx != y || ny != x;
            }
            if A {
                let (x, y) = (a[i], a[i + 1]);
                let d = y as i32 - x as i32;
                let mut nx = x + at[(d + m as i32) as usize];
                if nx >= m {
                    nx -= m;
                }
                let mut ny = y + at[(m as i32 - d) as usize];
                if ny >= m {
                    ny -= m;
                }
                nonzero +=
                    i64::from(nx != 0) + i64::from(ny != 0) - i64::from(x != 0) - i64::from(y != 0);
                a[i] = nx;
                a[i + 1] = ny;
                changed |= nx != y || ny != x;
            }
            if nonzero == 0 {
                return (Outcome::Target, steps);
            }
            if EQ && changed && self.trapped(&r, &a) {
                return (Outcome::Equilibrium, steps);
            }
        }
        (Outcome::Budget, steps)
    }

    fn trapped(&self, r: &[i32], a: &[u32]) -> bool {
        let state = ZState {
            radial: r.iter().map(|&z| i64::from(z)).collect(),
            angular: a.to_vec(),
        };
        at_equilibrium(self.update, self.m, &state)
    }

    /// Runs `trials` independent trials in parallel (on the current rayon pool).
    pub fn simulate(&self, trials: usize, seed: u64) -> SimulationReport {
        self.simulate_observed(trials, seed, &|| {})
    }

    /// [`Simulator::simulate`], calling `done` after each trial (from the worker that ran it):
    /// a progress bar's hook. The trials and their results are the same.
    pub fn simulate_observed(
        &self,
        trials: usize,
        seed: u64,
        done: &(dyn Fn() + Sync),
    ) -> SimulationReport {
        let results: Vec<Trial> = (0..trials)
            .into_par_iter()
            .map(|t| {
                let s = trial_seed(seed, t);
                let (outcome, steps, rounds) = self.run_trial_rounds(s);
                done();
                Trial {
                    trial: t,
                    seed: s,
                    outcome,
                    steps,
                    rounds,
                }
            })
            .collect();
        summarize(seed, self.max_steps, self.schedule, results)
    }
}

impl SimulationReport {
    /// The report of `trials` run elsewhere (e.g. `async` trials timed with the scenario's
    /// geometry by the orchestrator), with the statistics computed as [`Simulator::simulate`]
    /// computes them.
    pub fn from_trials(
        seed: u64,
        max_steps: u64,
        schedule: Schedule,
        trials: Vec<Trial>,
    ) -> SimulationReport {
        summarize(seed, max_steps, schedule, trials)
    }
}

fn summarize(
    seed: u64,
    max_steps: u64,
    schedule: Schedule,
    trials: Vec<Trial>,
) -> SimulationReport {
    let count = |o| trials.iter().filter(|t| t.outcome == o).count();
    let k = trials.len() as f64;
    let total: u64 = trials.iter().map(|t| t.steps).sum();
    let mean = if trials.is_empty() {
        0.0
    } else {
        total as f64 / k
    };
    let var = if trials.len() > 1 {
        trials
            .iter()
            .map(|t| (t.steps as f64 - mean).powi(2))
            .sum::<f64>()
            / (k - 1.0)
    } else {
        0.0
    };
    let to_target: Vec<f64> = trials
        .iter()
        .filter(|t| t.outcome == Outcome::Target)
        .map(|t| t.steps as f64)
        .collect();
    SimulationReport {
        seed,
        max_steps,
        target: count(Outcome::Target),
        equilibrium: count(Outcome::Equilibrium),
        budget: count(Outcome::Budget),
        mean_steps: mean,
        mean_steps_to_target: if to_target.is_empty() {
            None
        } else {
            Some(to_target.iter().sum::<f64>() / to_target.len() as f64)
        },
        std_steps: var.sqrt(),
        total_steps: total,
        schedule,
        mean_rounds: (schedule == Schedule::Parallel && !trials.is_empty()).then(|| {
            trials
                .iter()
                .map(|t| t.rounds.unwrap_or(0) as f64)
                .sum::<f64>()
                / k
        }),
        trials,
    }
}

/// Simulates `trials` trials of `system` from `initial`, seeded by `seed`.
pub fn simulate(
    system: ZSystem,
    initial: &ZState,
    max_steps: u64,
    trials: usize,
    seed: u64,
) -> Result<SimulationReport, SimulateError> {
    Ok(Simulator::new(system, initial, max_steps)?.simulate(trials, seed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quantizer::{Cell, LogPolarQuantizer, Omega};
    use crate::verify::{DEFAULT_MAX_STATES, VerifyProblem, verify};

    fn system(update: AngleUpdate, m: u32) -> ZSystem {
        ZSystem::new(Omega::new(0.6).expect("valid"), update, m)
    }

    #[test]
    fn the_same_seed_reproduces_every_trial() -> Result<(), SimulateError> {
        let s = ZState {
            radial: vec![3, -1, -2, 0, 1, -1],
            angular: vec![1, 15, 0, 2, 14, 0],
        };
        let a = simulate(system(AngleUpdate::ShortestArc, 16), &s, 1_000_000, 50, 42)?;
        let b = simulate(system(AngleUpdate::ShortestArc, 16), &s, 1_000_000, 50, 42)?;
        assert_eq!(a, b);
        assert_eq!(a.target, 50);
        let c = simulate(system(AngleUpdate::ShortestArc, 16), &s, 1_000_000, 50, 43)?;
        assert_ne!(a.trials, c.trials);
        Ok(())
    }

    #[test]
    fn each_outcome_is_reported() -> Result<(), SimulateError> {
        let sys = system(AngleUpdate::ShortestArc, 8);
        // Σ z_r = 1: ends in ξ.
        let e = simulate(
            sys,
            &ZState {
                radial: vec![3, -2, 0],
                angular: vec![0; 3],
            },
            1_000_000,
            20,
            1,
        )?;
        assert_eq!(e.equilibrium, 20);
        // Angular (4, 4): a fixed point that is not the target.
        let f = simulate(
            sys,
            &ZState {
                radial: vec![0, 0],
                angular: vec![4, 4],
            },
            1_000_000,
            5,
            1,
        )?;
        assert_eq!(f.equilibrium, 5);
        assert!(f.trials.iter().all(|t| t.steps == 0));
        // The paper counterexample cycles forever: budget.
        let p = simulate(
            system(AngleUpdate::Paper, 8),
            &ZState {
                radial: vec![0, 0],
                angular: vec![1, 7],
            },
            1000,
            3,
            1,
        )?;
        assert_eq!(p.budget, 3);
        assert!(p.trials.iter().all(|t| t.steps == 1000));
        Ok(())
    }

    #[test]
    fn the_simulated_mean_agrees_with_the_exact_expectation()
    -> Result<(), Box<dyn std::error::Error>> {
        let q = LogPolarQuantizer::new(1.25, 8)?;
        let targets = [Cell::new(7, 0); 4];
        for (update, s) in [
            (
                AngleUpdate::ShortestArc,
                ZState {
                    radial: vec![3, -1, -2, 0],
                    angular: vec![1, 0, 7, 0],
                },
            ),
            (
                AngleUpdate::ShortestArc,
                ZState {
                    radial: vec![2, 2, -1, -3],
                    angular: vec![0, 0, 0, 0],
                },
            ),
        ] {
            let exact = verify(&VerifyProblem {
                system: system(update, 8),
                quantizer: q,
                d_min: 0.1,
                d_max: 100.0,
                targets: &targets,
                initial: vec![s.clone()],
                max_states: DEFAULT_MAX_STATES,
                schedule: Default::default(),
                motion: None,
            })?
            .expected_steps
            .ok_or("expected steps are finite")?;
            let k = 40_000;
            let sim = simulate(system(update, 8), &s, 10_000_000, k, 2026)?;
            assert_eq!(sim.target, k);
            // 5 standard errors: a false failure has probability below 1e-6.
            let tol = 5.0 * sim.std_steps / (k as f64).sqrt();
            assert!(
                (sim.mean_steps - exact).abs() <= tol,
                "mean {} exact {} tol {}",
                sim.mean_steps,
                exact,
                tol
            );
        }
        Ok(())
    }

    #[test]
    fn the_bounded_draw_stays_in_range_and_hits_every_value() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let mut seen = [0u32; 7];
        for _ in 0..70_000 {
            let v = bounded(&mut rng, 7) as usize;
            seen[v] += 1;
        }
        // Each count is Binomial(70 000, 1/7): mean 10 000, σ = 92.6. The bound is 4.5 σ
        // (417); a value drawn 8 % too often or too rarely (800) fails.
        assert!(seen.iter().all(|&c| c.abs_diff(10_000) < 417), "{seen:?}");
    }
}
