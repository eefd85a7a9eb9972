//! The guarantees under wind (`swarm bench --wind W,... --gains ω,...`): for every (wind, gain)
//! of the sweep, launches of the scenario whose drones are quadrotors (`[vehicle] model =
//! "quadrotor"`, the scenario's other vehicle keys kept) in Dryden wind of that strength
//! (`vehicle.wind_mps`, W20) and with that position-loop natural frequency `ω_n`
//! (`position_gain = ω_n²`, `velocity_gain = 2 ζ ω_n` with the scenario's damping ratio `ζ`).
//!
//! Trial `t` is the scenario seeded `seed + t` (its initial state and its wind seed derive from
//! it) and counts only if `swarm check` calls that scenario `guaranteed` (with the kinematic
//! model and no margin): the study asks whether `guaranteed` still means safe. Each trial flies
//! in-process in the launched runtime's own [`World`] (the vehicles, the sampled safety monitor,
//! the contract monitor) with the launched runtime's [`Scheduler`] and `exact` agents computed as
//! the `agent` binary does (estimate `ŷ = y + seen_shift`, the tilt's shift of the command;
//! `move_from = "cell"`). With `exact` perception every contract violation is the tilt's.
//!
//! The margin: per gain, the largest path error (`max_path_error_m`, over every
//! two drones and sample) seen in the *calibration* half of the trials (even `t`) under the
//! strongest wind, times [`MARGIN_FACTOR`], is the `vehicle.tracking_error_m` that `check` is then
//! run with; the *validation* half (odd `t`) shows whether every trial's error stayed within it
//! and whether its flown distances kept `d_min + e` ... are in the safe set.

mod plot;
#[cfg(test)]
mod tests;

pub use plot::wind_plot;

use controller::Verdict;
use controller::vehicle::{QuadrotorParams, VehicleModel};
use rayon::prelude::*;
use serde::Serialize;
use std::path::Path;
use swarm_protocol::agent_to_orchestrator::{Action, Estimate, Miss, RoundReport, Stay};
use swarm_runtime::initial_relative_positions;
use swarm_runtime::motion::Vec2;
use swarm_runtime::scheduler::Scheduler;
use swarm_runtime::world::{Flight, World};
use swarm_scenario::{Scenario, ScenarioError};

/// The calibrated margin is the largest path error seen, times this.
pub const MARGIN_FACTOR: f64 = 1.25;

/// One launch of the sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WindTrial {
    /// Its index `t` (the scenario is seeded `seed + t`).
    pub trial: usize,
    /// Whether `check` calls the (kinematic) scenario `guaranteed`; the others are not flown.
    pub guaranteed: bool,
    /// Rounds flown.
    pub rounds: u64,
    /// Whether it converged within the budget.
    pub converged: bool,
    /// Rounds outside the safe set.
    pub unsafe_rounds: u64,
    /// Smallest distance of any two drones.
    pub worst_min_any_m: f64,
    /// Largest distance of consecutive drones.
    pub worst_max_consecutive_m: f64,
    /// Estimates made.
    pub estimates: u64,
    /// Estimates in another cell than the truth's (all the tilt's, with `exact` perception).
    pub contract_violations: u64,
    /// Largest path error, metres.
    pub max_path_error_m: f64,
    /// Largest tilt, degrees.
    pub max_tilt_deg: f64,
    /// Flight seconds.
    pub flight_s: f64,
}

/// The trials of one (wind, gain) of the sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WindCell {
    /// `vehicle.wind_mps` (W20), m/s.
    pub wind_mps: f64,
    /// `ω_n`, rad/s.
    pub omega_n: f64,
    /// The trials, guaranteed or not.
    pub trials: Vec<WindTrial>,
}

impl WindCell {
    fn flown(&self) -> impl Iterator<Item = &WindTrial> {
        self.trials.iter().filter(|t| t.guaranteed)
    }
    /// Trials `check` called guaranteed (the ones flown).
    pub fn guaranteed(&self) -> usize {
        self.flown().count()
    }
    /// Share of the flown trials that stayed safe and converged.
    pub fn safe_and_converged(&self) -> f64 {
        let n = self.guaranteed().max(1) as f64;
        self.flown()
            .filter(|t| t.unsafe_rounds == 0 && t.converged)
            .count() as f64
            / n
    }
    /// Share that stayed safe.
    pub fn safe(&self) -> f64 {
        let n = self.guaranteed().max(1) as f64;
        self.flown().filter(|t| t.unsafe_rounds == 0).count() as f64 / n
    }
    /// Smallest distance of any two drones over the flown trials.
    pub fn worst_min_any_m(&self) -> f64 {
        self.flown()
            .map(|t| t.worst_min_any_m)
            .fold(f64::INFINITY, f64::min)
    }
    /// Contract violations per estimate over the flown trials.
    pub fn violation_rate(&self) -> f64 {
        let (v, e) = self.flown().fold((0, 0), |(v, e), t| {
            (v + t.contract_violations, e + t.estimates)
        });
        v as f64 / e.max(1) as f64
    }
    /// Largest path error over the trials with index parity `parity` (0:
    /// calibration, 1: validation).
    pub fn max_path_error_m(&self, parity: usize) -> f64 {
        self.flown()
            .filter(|t| t.trial % 2 == parity)
            .map(|t| t.max_path_error_m)
            .fold(0.0, f64::max)
    }
    /// Largest tilt, degrees.
    pub fn max_tilt_deg(&self) -> f64 {
        self.flown().map(|t| t.max_tilt_deg).fold(0.0, f64::max)
    }
}

/// The margin of one gain, calibrated under the strongest wind, and what `check` says with it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WindMargin {
    /// `ω_n`, rad/s.
    pub omega_n: f64,
    /// The strongest wind of the sweep, m/s.
    pub wind_mps: f64,
    /// `vehicle.tracking_error_m`: [`MARGIN_FACTOR`] × the calibration half's largest relative
    /// tracking error.
    pub tracking_error_m: f64,
    /// The validation half's largest path error (the margin holds if it is no
    /// larger).
    pub validation_error_m: f64,
    /// Whether `check` with that margin still calls the scenario (seeded `seed`) `guaranteed`.
    pub guaranteed_with_margin: bool,
    /// The smallest distance of any two drones over every trial under that wind and gain.
    pub worst_min_any_m: f64,
}

/// Why the study could not run.
#[derive(Debug, thiserror::Error)]
pub enum WindError {
    /// A scenario of the sweep is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A round did not apply (a bug: the agents are computed here).
    #[error("trial {trial}: {message}")]
    World {
        /// The trial.
        trial: usize,
        /// What the world said.
        message: String,
    },
}

/// The sweep's plan: the scenario and its overrides, the winds, the gains, the trials.
#[derive(Debug, Clone)]
pub struct WindPlan<'a> {
    /// The scenario file (`None`: the embedded default).
    pub path: Option<&'a Path>,
    /// `--set` overrides.
    pub overrides: &'a [String],
    /// Winds (W20), m/s.
    pub winds: Vec<f64>,
    /// Natural frequencies `ω_n`, rad/s.
    pub gains: Vec<f64>,
    /// Trials per (wind, gain).
    pub trials: usize,
    /// The first trial's seed.
    pub seed: u64,
    /// Round budget of one trial.
    pub max_rounds: u64,
}

impl WindPlan<'_> {
    /// The scenario of trial `t` under `wind` and `omega_n`, with `margin` as
    /// `vehicle.tracking_error_m`.
    pub fn scenario(
        &self,
        wind: f64,
        omega_n: f64,
        t: usize,
        margin: f64,
    ) -> Result<Scenario, ScenarioError> {
        let base = Scenario::load_with(self.path, self.overrides)?;
        let zeta = match base.vehicle.model {
            VehicleModel::Quadrotor(p) => p.damping_ratio(),
            VehicleModel::Kinematic => QuadrotorParams::DEFAULT.damping_ratio(),
        };
        let mut sets = self.overrides.to_vec();
        sets.extend([
            format!("seed={}", self.seed.wrapping_add(t as u64)),
            "vehicle.model=\"quadrotor\"".to_owned(),
            format!("vehicle.wind_mps={wind:?}"),
            format!("vehicle.position_gain={:?}", omega_n * omega_n),
            format!("vehicle.velocity_gain={:?}", 2.0 * zeta * omega_n),
            format!("vehicle.tracking_error_m={margin:?}"),
        ]);
        Scenario::load_with(self.path, &sets)
    }
}

/// Runs the sweep, one cell per (wind, gain), trials in parallel; `progress` after each cell.
pub fn wind_sweep(
    plan: &WindPlan<'_>,
    progress: &(dyn Fn(&WindCell) + Sync),
) -> Result<Vec<WindCell>, WindError> {
    let mut cells = Vec::new();
    for &omega_n in &plan.gains {
        for &wind in &plan.winds {
            let trials = (0..plan.trials)
                .into_par_iter()
                .map(|t| {
                    let s = plan.scenario(wind, omega_n, t, 0.0)?;
                    wind_trial(&s, t, plan.max_rounds)
                })
                .collect::<Result<Vec<_>, WindError>>()?;
            let cell = WindCell {
                wind_mps: wind,
                omega_n,
                trials,
            };
            progress(&cell);
            cells.push(cell);
        }
    }
    Ok(cells)
}

/// The margins, one per gain, calibrated under the strongest wind of `cells`.
pub fn wind_margins(plan: &WindPlan<'_>, cells: &[WindCell]) -> Result<Vec<WindMargin>, WindError> {
    let strongest = plan.winds.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut out = Vec::new();
    for c in cells.iter().filter(|c| c.wind_mps == strongest) {
        let e = MARGIN_FACTOR * c.max_path_error_m(0);
        let s = plan.scenario(c.wind_mps, c.omega_n, 0, e);
        let guaranteed = match s {
            Ok(s) => s.check_under(s.run.schedule).verdict == Verdict::Guaranteed,
            // A margin of d_min / 2 or more is refused: no guarantee with it.
            Err(_) => false,
        };
        out.push(WindMargin {
            omega_n: c.omega_n,
            wind_mps: c.wind_mps,
            tracking_error_m: e,
            validation_error_m: c.max_path_error_m(1),
            guaranteed_with_margin: guaranteed,
            worst_min_any_m: c.worst_min_any_m(),
        });
    }
    Ok(out)
}

/// Whether `check` calls `s` `guaranteed` when its drones are taken to fly their commanded paths
/// (the kinematic vehicle, no margin): the verdict the study puts to the test. (`check` on the
/// quadrotor scenario itself refuses a dynamic vehicle without `vehicle.tracking_error_m`.)
fn kinematic_verdict(s: &Scenario) -> bool {
    let mut kinematic = s.clone();
    kinematic.vehicle = swarm_scenario::VehicleSection::default();
    kinematic.check_under(kinematic.run.schedule).verdict == Verdict::Guaranteed
}

/// `check` on `s`'s kinematic twin, then (if guaranteed) one launch of it with `exact` agents in the runtime's
/// world, until converged or `max_rounds`.
pub fn wind_trial(s: &Scenario, trial: usize, max_rounds: u64) -> Result<WindTrial, WindError> {
    let guaranteed = kinematic_verdict(s);
    let mut out = WindTrial {
        trial,
        guaranteed,
        rounds: 0,
        converged: false,
        unsafe_rounds: 0,
        worst_min_any_m: f64::INFINITY,
        worst_max_consecutive_m: 0.0,
        estimates: 0,
        contract_violations: 0,
        max_path_error_m: 0.0,
        max_tilt_deg: 0.0,
        flight_s: 0.0,
    };
    if !guaranteed {
        return Ok(out);
    }
    let mut w = World::new(
        Vec2::zeros(),
        &initial_relative_positions(s),
        s.initial_cells(),
        s.target_cells(),
        s.law(),
        Flight {
            d_min: s.safety.d_min,
            d_max: s.safety.d_max,
            path: s.motion,
            max_speed: s.swarm.speed_mps,
            geofence_m: s.safety.geofence_m,
        },
    )
    .with_vehicle(s.vehicle.model, s.vehicle.wind_seed)
    .with_derotation(s.perception.use_attitude);
    let n = w.followers();
    let mut sched = Scheduler::new(s.seed, n as u32);
    while !w.converged() && out.rounds < max_rounds {
        let round = out.rounds + 1;
        let los: Vec<usize> = sched
            .next_set(s.run.schedule)
            .iter()
            .map(|&l| l as usize)
            .collect();
        let reports: Vec<RoundReport> = los
            .iter()
            .flat_map(|&lo| exact_pair(&w, round, lo))
            .collect();
        let refs: Vec<&RoundReport> = reports.iter().collect();
        w.apply_set(round, &los, &refs)
            .map_err(|e| WindError::World {
                trial,
                message: e.to_string(),
            })?;
        out.rounds = round;
    }
    let t = w.totals();
    let v = t.vehicle.unwrap_or_default();
    out.converged = w.converged();
    out.unsafe_rounds = t.safety_violations;
    out.worst_min_any_m = t.worst_min_any_m;
    out.worst_max_consecutive_m = t.worst_max_consecutive_m;
    out.estimates = t.estimates;
    out.contract_violations = t.contract_violations;
    out.max_path_error_m = v.max_path_error_m;
    out.max_tilt_deg = v.max_tilt_deg;
    out.flight_s = w.sim_time_s();
    Ok(out)
}

/// The two reports of the pair `(lo, lo + 1)` by `exact` agents as the `agent` binary computes
/// them from the world's commands: `ŷ = truth + seen_shift`, its cell, eq. 4 with the partner's
/// cell, `by = value(new) − value(cell)` (`move_from = "cell"`).
fn exact_pair(w: &World, round: u64, lo: usize) -> [RoundReport; 2] {
    let q = w.law().quantizer;
    let seen = |k: usize| {
        let c = w.command(round, 0, lo as u32, k as u32);
        let truth = Vec2::from(c.truth.get().unwrap_or_default());
        let y = truth + c.seen_shift.get().map_or(Vec2::zeros(), Vec2::from);
        q.cell_of_cartesian(y.x, y.y).ok().map(|cell| (y, cell))
    };
    let (a, b) = (seen(lo), seen(lo + 1));
    let value = |c: controller::Cell| {
        let (x, y) = q.cartesian(c);
        Vec2::new(x, y)
    };
    let one = |k: usize,
               mine: Option<(Vec2, controller::Cell)>,
               theirs: Option<(Vec2, controller::Cell)>,
               partner: usize| {
        let action = match (mine, theirs) {
            (None, _) => Action::Stayed(Stay::NoEstimate),
            (Some(_), None) => Action::Stayed(Stay::PartnerHasNoEstimate),
            (Some((_, m)), Some((_, t))) => {
                let new = w
                    .law()
                    .one(m, t, w.targets()[k - 1], w.targets()[partner - 1]);
                Action::Moved {
                    to: new.into(),
                    by: (value(new) - value(m)).into(),
                }
            }
        };
        RoundReport {
            round,
            agent: k as u32,
            estimate: match mine {
                Some((y, _)) => Estimate::Seen(y.into()),
                None => Estimate::Missed(Miss::Failed),
            },
            cell: mine.map(|(_, c)| c).into(),
            action,
        }
    };
    [one(lo, a, b, lo + 1), one(lo + 1, b, a, lo)]
}

/// `wind.csv`: one row per trial.
pub fn wind_csv(cells: &[WindCell]) -> String {
    let mut s = String::from(
        "wind_mps,omega_n,trial,guaranteed,rounds,converged,unsafe_rounds,worst_min_any_m,worst_max_consecutive_m,estimates,contract_violations,max_path_error_m,max_tilt_deg,flight_s\n",
    );
    for c in cells {
        for t in &c.trials {
            s.push_str(&format!(
                "{},{},{},{},{},{},{},{:.6},{:.6},{},{},{:.6},{:.3},{:.3}\n",
                c.wind_mps,
                c.omega_n,
                t.trial,
                t.guaranteed,
                t.rounds,
                t.converged,
                t.unsafe_rounds,
                t.worst_min_any_m,
                t.worst_max_consecutive_m,
                t.estimates,
                t.contract_violations,
                t.max_path_error_m,
                t.max_tilt_deg,
                t.flight_s
            ));
        }
    }
    s
}

/// The table `swarm bench --wind` prints (and the guide shows).
pub fn wind_table(cells: &[WindCell], margins: &[WindMargin]) -> String {
    let mut s = String::from(
        "| wind W20 (m/s) | ω_n (rad/s) | guaranteed trials | safe | safe and converged | worst distance (m) | contract violations / estimate | max path error (m) | max tilt (°) |\n|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for c in cells {
        s.push_str(&format!(
            "| {} | {} | {}/{} | {:.0} % | {:.0} % | {:.3} | {:.4} | {:.3} | {:.1} |\n",
            c.wind_mps,
            c.omega_n,
            c.guaranteed(),
            c.trials.len(),
            100.0 * c.safe(),
            100.0 * c.safe_and_converged(),
            c.worst_min_any_m(),
            c.violation_rate(),
            c.max_path_error_m(0).max(c.max_path_error_m(1)),
            c.max_tilt_deg()
        ));
    }
    s.push_str(&format!(
        "\n| ω_n (rad/s) | wind (m/s) | margin tracking_error_m (m) = {MARGIN_FACTOR} × calibration max | validation max (m) | margin holds | check with the margin | worst distance (m) |\n|---:|---:|---:|---:|:--|:--|---:|\n"
    ));
    for m in margins {
        s.push_str(&format!(
            "| {} | {} | {:.3} | {:.3} | {} | {} | {:.3} |\n",
            m.omega_n,
            m.wind_mps,
            m.tracking_error_m,
            m.validation_error_m,
            if m.validation_error_m <= m.tracking_error_m {
                "yes"
            } else {
                "no"
            },
            if m.guaranteed_with_margin {
                "guaranteed"
            } else {
                "not-guaranteed"
            },
            m.worst_min_any_m
        ));
    }
    s
}
