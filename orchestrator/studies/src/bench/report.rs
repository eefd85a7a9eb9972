//! Rows, fits and the output files: `bench.csv`, `bench.json` and the text table.

use super::instance::{Instance, Variant};
use super::stats::{LogLogFit, StepStats, loglog_fit, n3_log_n};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Where a row's steps come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// The in-process simulator of the z-system.
    Simulate,
    /// Real launched swarms (one process per drone).
    Launch,
}

impl Mode {
    /// `simulate` or `launch`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Simulate => "simulate",
            Mode::Launch => "launch",
        }
    }
}

/// One trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialRecord {
    /// Trial index.
    pub trial: usize,
    /// Its seed (initial state and pair choices derive from it).
    pub seed: u64,
    /// `target`, `equilibrium` or `budget` (launch: `converged`, `not-converged`, `unsafe`,
    /// `held`, `diverged`).
    pub outcome: &'static str,
    /// Gossip steps (rounds) to the end of the trial.
    pub steps: u64,
    /// The drawn initial state satisfies every sufficient condition (`swarm check` verdict).
    pub guaranteed: bool,
    /// Launch: the z-system driven by the launched scheduler's pair sequence, steps to target.
    pub replay_steps: Option<u64>,
    /// Launch: wall seconds of the rounds.
    pub wall_s: Option<f64>,
    /// Launch: rounds per wall second.
    pub rounds_per_s: Option<f64>,
}

/// One (mode, variant, N) measurement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// Simulate or launch.
    pub mode: Mode,
    /// Inside or outside the theorems.
    pub variant: Variant,
    /// Followers.
    pub n: usize,
    /// Step budget per trial.
    pub budget: u64,
    /// The bench seed the row's trial seeds derive from.
    pub seed: u64,
    /// Step statistics over all trials (to the end of each trial).
    pub stats: StepStats,
    /// Fraction of trials that reached the target.
    pub frac_target: f64,
    /// Fraction that ended in a closed set without the target (never converge).
    pub frac_equilibrium: f64,
    /// Fraction not converged within the budget.
    pub frac_budget: f64,
    /// Launched trials the run's own guards ended: `unsafe`, `held` or `diverged` (0 for
    /// simulated rows).
    pub frac_guard_ended: f64,
    /// Fraction of drawn initial states the theorem checks call `guaranteed`.
    pub frac_guaranteed: f64,
    /// Theorem 3's bound as the paper states it, `B(max(Δ_r, Δ_θ))`: it bounds each
    /// coordinate's expected convergence time, not proven for the swarm (both coordinates).
    pub bound: f64,
    /// The bound proven for the swarm, `B(Δ_r) + B(Δ_θ)` (`controller::theorems::Theorem3`).
    pub bound_proven: f64,
    /// `Δ` of Theorem 3 (the paper's single span, `max(Δ_r, Δ_θ)`).
    pub delta: i64,
    /// `Δ_r = I(d_max) - I(d_min)`.
    pub radial_span: i64,
    /// `Δ_θ = M - 1`.
    pub angular_span: i64,
    /// Whether the bound applies to the row's initial states (every one guaranteed).
    pub bound_applies: bool,
    /// `bound / mean`: how loose Theorem 3 is.
    pub bound_over_mean: f64,
    /// The verifier's exact `E[T]` of the `inside` distribution (small N).
    pub exact: Option<f64>,
    /// `(mean - exact) / se`.
    pub exact_z: Option<f64>,
    /// Why there is no exact value.
    pub exact_note: Option<String>,
    /// `mean / (N³ ln N)`: flat if the mean grows like Etesami and Başar's bound.
    pub mean_over_n3logn: f64,
    /// Wall seconds of the row.
    pub wall_s: f64,
    /// Simulate: steps per wall second.
    pub steps_per_s: Option<f64>,
    /// Launch: mean wall milliseconds per round.
    pub wall_per_round_ms: Option<f64>,
    /// Launch: fraction of trials whose converged round equals the z-system replay.
    pub replay_agree: Option<f64>,
    /// Launch (mode `both`): fraction of trials whose steps equal the simulate row's trial with
    /// the same seed.
    pub simulate_agree: Option<f64>,
    /// Launch: perception-contract violations over all trials.
    pub contract_violations: Option<u64>,
    /// Launch: rounds with a safety violation over all trials.
    pub safety_violations: Option<u64>,
    /// Launch: the perception model.
    pub perception: Option<&'static str>,
    /// Every trial.
    pub trials: Vec<TrialRecord>,
}

impl Row {
    /// The row of `records` (at least one) on `inst`.
    pub fn from_trials(
        mode: Mode,
        variant: Variant,
        inst: &Instance,
        seed: u64,
        budget: u64,
        records: Vec<TrialRecord>,
    ) -> Self {
        let steps: Vec<u64> = records.iter().map(|r| r.steps).collect();
        let stats = StepStats::of(&steps).unwrap_or(StepStats {
            trials: 0,
            mean: f64::NAN,
            std: 0.0,
            se: 0.0,
            median: f64::NAN,
            p95: f64::NAN,
            max: f64::NAN,
        });
        let k = records.len().max(1) as f64;
        let frac =
            |f: &dyn Fn(&TrialRecord) -> bool| records.iter().filter(|r| f(r)).count() as f64 / k;
        let n = inst.followers as f64;
        let frac_guaranteed = frac(&|r| r.guaranteed);
        Self {
            mode,
            variant,
            n: inst.followers,
            budget,
            seed,
            frac_target: frac(&|r| r.outcome == "target" || r.outcome == "converged"),
            frac_equilibrium: frac(&|r| r.outcome == "equilibrium"),
            frac_budget: frac(&|r| r.outcome == "budget" || r.outcome == "not-converged"),
            frac_guard_ended: frac(&|r| matches!(r.outcome, "unsafe" | "held" | "diverged")),
            frac_guaranteed,
            bound: inst.theorem3.bound_steps,
            bound_proven: inst.theorem3.proven_bound_steps,
            delta: inst.theorem3.delta,
            radial_span: inst.theorem3.radial_span,
            angular_span: inst.theorem3.angular_span,
            bound_applies: frac_guaranteed == 1.0,
            bound_over_mean: inst.theorem3.bound_steps / stats.mean,
            exact: None,
            exact_z: None,
            exact_note: None,
            mean_over_n3logn: stats.mean / n3_log_n(n),
            wall_s: 0.0,
            steps_per_s: None,
            wall_per_round_ms: None,
            replay_agree: None,
            simulate_agree: None,
            contract_violations: None,
            safety_violations: None,
            perception: None,
            stats,
            trials: records,
        }
    }

    /// Sets the exact value and its z-score.
    pub fn set_exact(&mut self, exact: f64) {
        self.exact = Some(exact);
        self.exact_z = Some(if self.stats.se > 0.0 {
            (self.stats.mean - exact) / self.stats.se
        } else if (self.stats.mean - exact).abs() < 1e-9 {
            0.0
        } else {
            f64::INFINITY
        });
    }
}

/// The fitted growth exponent of one series, beside the bound's and `N³ ln N`'s on the same N.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeriesFit {
    /// Simulate or launch.
    pub mode: Mode,
    /// Inside or outside.
    pub variant: Variant,
    /// Fit of the measured mean over every N.
    pub mean: LogLogFit,
    /// Fit of the mean over the larger half of the N values (the asymptotic exponent).
    pub mean_upper: Option<LogLogFit>,
    /// Fit of Theorem 3's bound over the same N.
    pub bound: Option<LogLogFit>,
    /// Fit of `N³ ln N` over the same N (Etesami and Başar's shape).
    pub n3logn: Option<LogLogFit>,
    /// Fit of `N³ ln N` over the larger half.
    pub n3logn_upper: Option<LogLogFit>,
    /// Least-squares `c` of `mean ≈ c · N³ ln N` (in log space).
    pub n3logn_constant: Option<f64>,
}

/// The fits of every (mode, variant) series with at least two N.
pub fn fits(rows: &[Row]) -> Vec<SeriesFit> {
    let mut out = Vec::new();
    for mode in [Mode::Simulate, Mode::Launch] {
        for variant in [Variant::Inside, Variant::Outside] {
            let mut rs: Vec<&Row> = rows
                .iter()
                .filter(|r| r.mode == mode && r.variant == variant && r.stats.mean > 0.0)
                .collect();
            rs.sort_by_key(|r| r.n);
            let pts = |f: &dyn Fn(&Row) -> f64, rs: &[&Row]| -> Vec<(f64, f64)> {
                rs.iter().map(|r| (r.n as f64, f(r))).collect()
            };
            let Some(mean) = loglog_fit(&pts(&|r| r.stats.mean, &rs)) else {
                continue;
            };
            let upper = &rs[rs.len() / 2..];
            let upper = if upper.len() >= 2 {
                upper
            } else {
                &rs[rs.len().saturating_sub(2)..]
            };
            let logs: Vec<f64> = rs
                .iter()
                .map(|r| (r.stats.mean / n3_log_n(r.n as f64)).ln())
                .filter(|v| v.is_finite())
                .collect();
            out.push(SeriesFit {
                mode,
                variant,
                mean,
                mean_upper: loglog_fit(&pts(&|r| r.stats.mean, upper)),
                bound: loglog_fit(&pts(&|r| r.bound, &rs)),
                n3logn: loglog_fit(&pts(&|r| n3_log_n(r.n as f64), &rs)),
                n3logn_upper: loglog_fit(&pts(&|r| n3_log_n(r.n as f64), upper)),
                n3logn_constant: (!logs.is_empty())
                    .then(|| (logs.iter().sum::<f64>() / logs.len() as f64).exp()),
            });
        }
    }
    out
}

/// The CSV header.
pub const CSV_HEADER: [&str; 34] = [
    "mode",
    "variant",
    "n",
    "trials",
    "budget",
    "mean",
    "std",
    "se",
    "median",
    "p95",
    "max",
    "frac_target",
    "frac_equilibrium",
    "frac_not_converged_budget",
    "frac_guard_ended",
    "frac_guaranteed",
    "bound_theorem3",
    "bound_proven",
    "delta",
    "bound_applies",
    "bound_over_mean",
    "exact",
    "exact_z",
    "mean_over_n3logn",
    "wall_s",
    "steps_per_s",
    "wall_per_round_ms",
    "replay_agree",
    "simulate_agree",
    "contract_violations",
    "safety_violations",
    "perception",
    "seed",
    "exact_note",
];

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

/// Writes `bench.csv`.
pub fn write_csv(path: &Path, rows: &[Row]) -> Result<(), OutputError> {
    let err = |source: csv::Error| OutputError::Csv {
        path: path.to_path_buf(),
        source,
    };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    w.write_record(CSV_HEADER).map_err(err)?;
    for r in rows {
        let s = &r.stats;
        w.write_record([
            r.mode.name().to_string(),
            r.variant.name().to_string(),
            r.n.to_string(),
            s.trials.to_string(),
            r.budget.to_string(),
            s.mean.to_string(),
            s.std.to_string(),
            s.se.to_string(),
            s.median.to_string(),
            s.p95.to_string(),
            s.max.to_string(),
            r.frac_target.to_string(),
            r.frac_equilibrium.to_string(),
            r.frac_budget.to_string(),
            r.frac_guard_ended.to_string(),
            r.frac_guaranteed.to_string(),
            r.bound.to_string(),
            r.bound_proven.to_string(),
            r.delta.to_string(),
            r.bound_applies.to_string(),
            r.bound_over_mean.to_string(),
            opt(r.exact),
            opt(r.exact_z),
            r.mean_over_n3logn.to_string(),
            r.wall_s.to_string(),
            opt(r.steps_per_s),
            opt(r.wall_per_round_ms),
            opt(r.replay_agree),
            opt(r.simulate_agree),
            opt(r.contract_violations),
            opt(r.safety_violations),
            opt(r.perception),
            r.seed.to_string(),
            opt(r.exact_note.clone()),
        ])
        .map_err(err)?;
    }
    w.flush().map_err(|source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Why an output file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Writing the CSV failed.
    #[error("{path}: cannot write the CSV")]
    Csv {
        /// The CSV file being written (`bench.csv` in the output folder).
        path: PathBuf,
        /// Why creating it or writing a record failed.
        #[source]
        source: csv::Error,
    },
    /// Writing a file failed.
    #[error("{path}: cannot write")]
    Io {
        /// The file being written: `bench.csv` when flushing it failed, or the JSON file.
        path: PathBuf,
        /// Why the flush or the write failed.
        #[source]
        source: std::io::Error,
    },
    /// Encoding JSON failed.
    #[error("{path}: cannot encode the JSON")]
    Json {
        /// The JSON file that was to be written (`bench.json`).
        path: PathBuf,
        /// Why serializing the value to pretty JSON failed (nothing was written).
        #[source]
        source: serde_json::Error,
    },
}

/// Writes `value` as pretty JSON to `path`.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), OutputError> {
    let text = serde_json::to_string_pretty(value).map_err(|source| OutputError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    std::fs::write(path, text + "\n").map_err(|source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn sig(x: f64) -> String {
    if !x.is_finite() {
        return "-".into();
    }
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-2..1e6).contains(&a) {
        format!("{x:.3e}")
    } else if a >= 100.0 {
        format!("{x:.0}")
    } else {
        format!("{x:.3}")
    }
}

/// The table printed at the end (also the table of the guide's bench page).
pub fn table_text(rows: &[Row], fits: &[SeriesFit]) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "| mode | variant | N | trials | mean | median | p95 | max | not conv. | paper's bound | proven bound | bound/mean | exact E[T] | z | mean/(N³lnN) | wall/round |"
    );
    let _ = writeln!(
        o,
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for r in rows {
        let s = &r.stats;
        let not_conv = 1.0 - r.frac_target;
        let _ = writeln!(
            o,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {}{} | {}{} | {} | {} | {} | {} | {} |",
            r.mode.name(),
            r.variant.name(),
            r.n,
            s.trials,
            sig(s.mean),
            sig(s.median),
            sig(s.p95),
            sig(s.max),
            if not_conv == 0.0 {
                "0".to_string()
            } else {
                format!(
                    "{:.0}% ({:.0}% eq., {:.0}% budget)",
                    100.0 * not_conv,
                    100.0 * r.frac_equilibrium,
                    100.0 * r.frac_budget
                )
            },
            sig(r.bound),
            if r.bound_applies { "" } else { " (n/a)" },
            sig(r.bound_proven),
            if r.bound_applies { "" } else { " (n/a)" },
            sig(r.bound_over_mean),
            r.exact.map(sig).unwrap_or_else(|| "-".into()),
            r.exact_z
                .map(|z| format!("{z:+.2}"))
                .unwrap_or_else(|| "-".into()),
            sig(r.mean_over_n3logn),
            r.wall_per_round_ms
                .map(|w| format!("{w:.2} ms"))
                .unwrap_or_else(|| "-".into()),
        );
    }
    for f in fits {
        let _ = writeln!(
            o,
            "\n{} {}: fitted exponent of the mean {:.3} over N = {}..{} ({} sizes){}; Theorem 3 bound {} ; N³ ln N {}{}",
            f.mode.name(),
            f.variant.name(),
            f.mean.slope,
            f.mean.x_min,
            f.mean.x_max,
            f.mean.points,
            f.mean_upper
                .map(|u| format!(", {:.3} over N = {}..{}", u.slope, u.x_min, u.x_max))
                .unwrap_or_default(),
            f.bound
                .map(|b| format!("{:.3}", b.slope))
                .unwrap_or_else(|| "-".into()),
            f.n3logn
                .map(|b| format!("{:.3}", b.slope))
                .unwrap_or_else(|| "-".into()),
            f.n3logn_upper
                .map(|b| format!(" ({:.3} over the larger half)", b.slope))
                .unwrap_or_default(),
        );
    }
    o
}
