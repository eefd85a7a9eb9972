//! The perception contracts of one (environment, fog) group, inferred with the controller's PC
//! inference, and the Remark 1 check of the inferred quantizer (is Theorem 2's `S_0` non-empty
//! for `d_min`, `d_max` and the target?).

use super::data::Row;
use controller::contract::{self, Unusable};
use controller::theorems::{self, CheckInput};
use controller::{AngleUpdate, Cell, LogPolarQuantizer, Omega, Polar};
use serde::Serialize;
use std::collections::BTreeMap;

/// The safe set and target used by the Remark 1 check.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SafetySpec {
    /// Minimum safe distance, metres.
    pub d_min: f64,
    /// Maximum safe distance, metres.
    pub d_max: f64,
    /// Target distance of every follower, metres.
    pub target: f64,
}

/// Why the safety spec is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value}: expected {expected}")]
pub struct SafetySpecError {
    /// The command-line option at fault (`--d-min`, `--d-max` or `--target`).
    pub key: &'static str,
    /// The value given to it, metres.
    pub value: f64,
    /// What was expected.
    pub expected: &'static str,
}

impl SafetySpec {
    /// Checks `0 < d_min < target < d_max`, all finite.
    pub fn new(d_min: f64, d_max: f64, target: f64) -> Result<SafetySpec, SafetySpecError> {
        if !(d_min.is_finite() && d_min > 0.0) {
            return Err(SafetySpecError {
                key: "--d-min",
                value: d_min,
                expected: "a finite distance > 0",
            });
        }
        if !(d_max.is_finite() && d_max > d_min) {
            return Err(SafetySpecError {
                key: "--d-max",
                value: d_max,
                expected: "a finite distance > --d-min",
            });
        }
        if !(target.is_finite() && d_min < target && target < d_max) {
            return Err(SafetySpecError {
                key: "--target",
                value: target,
                expected: "a distance strictly between --d-min and --d-max",
            });
        }
        Ok(SafetySpec {
            d_min,
            d_max,
            target,
        })
    }
}

/// The Remark 1 verdict for one inferred quantizer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Remark1 {
    /// The number of sectors the check used (`M_p` clamped to `2..=65536`).
    pub sectors: u32,
    /// `S_0`'s open interval of radial index errors.
    pub s0_interval: (i64, i64),
    /// Whether `S_0` is non-empty.
    pub s0_nonempty: bool,
    /// The controller's explanation.
    pub detail: String,
}

/// The contract inferred for one coverage `p`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContractSummary {
    /// Coverage asked for.
    pub p: f64,
    /// `a_p`.
    pub a_p: f64,
    /// `θ_b,p`, radians.
    pub theta_b_p_rad: f64,
    /// `θ_b,p`, degrees.
    pub theta_b_p_deg: f64,
    /// `M_p = floor(2π / θ_b,p)` (`None` when every angular error is 0).
    pub m_p: Option<u64>,
    /// Whether the angular contract is realisable (`M_p >= 2`).
    pub angular_realisable: bool,
    /// Fraction of the estimated samples with `Q(ŷ) = Q(y)` for the quantizer `(a_p, M_p)`.
    pub pc_holds_estimated: f64,
    /// The same fraction over all samples, a failed estimate counting as a violation.
    pub pc_holds_all: f64,
    /// Remark 1 for `(a_p, M_p)`.
    pub remark1: Remark1,
    /// `p` is an in-sample fraction; this is a lower bound on the probability that a new
    /// estimate's errors fall in both bands, at 95 % confidence (DKW, for samples drawn like
    /// the runtime's estimates: `controller::contract::CoverageBound`).
    pub coverage_lower_95: f64,
}

/// Everything inferred from one (environment, fog) group.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupSummary {
    /// The group's environment name, as in the `env` column.
    pub env: String,
    /// The group's fog level, as in the `fog` column.
    pub fog: f64,
    /// Seeds found in the rows.
    pub seeds: Vec<u64>,
    /// Rows in the group's CSV, estimated or not.
    pub samples: usize,
    /// Rows with an estimate.
    pub estimated: usize,
    /// Rows whose estimate failed.
    pub failed: usize,
    /// `failed / samples`.
    pub failure_rate: f64,
    /// Failed estimates by reason (the `failure` column).
    pub failures: BTreeMap<String, usize>,
    /// Estimates whose first model was rejected, so the other model gave them (the `fallback`
    /// column).
    pub fallbacks: usize,
    /// The controller's count of unusable samples by cause.
    pub unusable: Unusable,
    /// Median wall time of a sample, milliseconds.
    pub median_millis: f64,
    /// Median `|ln(r̂/r)|` of the estimated samples.
    pub median_abs_log_error: Option<f64>,
    /// One contract per coverage (empty when no sample was usable).
    pub contracts: Vec<ContractSummary>,
    /// Why no contract could be inferred, if so.
    pub no_contract: Option<String>,
}

/// The quantizer a contract stands for: `(a_p, M_p)` made valid for the controller.
pub fn contract_quantizer(a_p: f64, m_p: Option<u64>) -> Option<LogPolarQuantizer> {
    let a = if a_p > 1.0 { a_p } else { 1.0 + 1e-9 };
    let m = m_p.unwrap_or(65_536).clamp(2, 65_536) as u32;
    LogPolarQuantizer::new(a, m).ok()
}

/// Remark 1: whether Theorem 2's `S_0` is non-empty for `q` and the spec (two followers at the
/// target distance, bearing 0; `S_0` depends only on the radial indices).
pub fn remark1(q: LogPolarQuantizer, safety: &SafetySpec) -> Option<Remark1> {
    let target = q.cell(Polar::new(safety.target, 0.0)).ok()?;
    let targets: [Cell; 2] = [target, target];
    let omega = Omega::new(0.6).ok()?;
    let report = theorems::check(&CheckInput {
        quantizer: q,
        omega,
        update: AngleUpdate::ShortestArc,
        d_min: safety.d_min,
        d_max: safety.d_max,
        targets: &targets,
        initial: &targets,
        snap_displacements_m: &[],
        // Remark 1 is about cells; the motion is a scenario's, not a contract's.
        flight: None,
    });
    let r = report.get("remark1_nonempty")?;
    Some(Remark1 {
        sectors: q.sectors(),
        s0_interval: report.s0_interval,
        s0_nonempty: r.holds,
        detail: r.detail.clone(),
    })
}

/// Infers the contracts of one group's rows for each coverage.
pub fn summarize(
    env: &str,
    fog: f64,
    rows: &[Row],
    coverages: &[f64],
    safety: &SafetySpec,
) -> GroupSummary {
    let samples: Vec<controller::Sample> = rows.iter().map(Row::sample).collect();
    let errors = contract::errors(&samples);
    let mut failures = BTreeMap::new();
    for r in rows.iter().filter(|r| r.r_hat.is_none()) {
        *failures
            .entry(r.failure.clone().unwrap_or_else(|| "unknown".into()))
            .or_insert(0) += 1;
    }
    let failed = rows.iter().filter(|r| r.r_hat.is_none()).count();
    let mut seeds: Vec<u64> = rows.iter().map(|r| r.seed).collect();
    seeds.sort_unstable();
    seeds.dedup();
    let millis: Vec<f64> = rows.iter().map(|r| r.millis).collect();
    let median_millis = contract::quantile(&millis, 0.5).unwrap_or(0.0);
    let mut out = GroupSummary {
        env: env.to_string(),
        fog,
        seeds,
        samples: rows.len(),
        estimated: rows.len() - failed,
        failed,
        failure_rate: if rows.is_empty() {
            0.0
        } else {
            failed as f64 / rows.len() as f64
        },
        failures,
        fallbacks: rows.iter().filter(|r| r.fallback == Some(true)).count(),
        unusable: errors.unusable,
        median_millis,
        median_abs_log_error: contract::quantile(&errors.radial, 0.5),
        contracts: Vec::new(),
        no_contract: None,
    };
    for &p in coverages {
        match contract::infer(&samples, p) {
            Ok(c) => {
                let q = contract_quantizer(c.a_p, c.m_p);
                let (est, all, rem) = match q {
                    Some(q) => {
                        let cov = contract::coverage(&q, &samples);
                        let all = if rows.is_empty() {
                            0.0
                        } else {
                            cov.cell * cov.usable as f64 / rows.len() as f64
                        };
                        (cov.cell, all, remark1(q, safety))
                    }
                    None => (0.0, 0.0, None),
                };
                out.contracts.push(ContractSummary {
                    p,
                    a_p: c.a_p,
                    theta_b_p_rad: c.theta_b_p,
                    theta_b_p_deg: c.theta_b_p.to_degrees(),
                    m_p: c.m_p,
                    angular_realisable: c.m_p.is_none_or(|m| m >= 2),
                    pc_holds_estimated: est,
                    pc_holds_all: all,
                    coverage_lower_95: c.bound.joint_lower,
                    remark1: rem.unwrap_or(Remark1 {
                        sectors: 0,
                        s0_interval: (0, 0),
                        s0_nonempty: false,
                        detail: format!(
                            "the quantizer (a = {}, M = {:?}) could not be checked",
                            c.a_p, c.m_p
                        ),
                    }),
                });
            }
            Err(e) => {
                out.no_contract = Some(e.to_string());
                break;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: u64, r: f64, ratio: Option<f64>, dtheta: f64) -> Row {
        Row {
            index: i,
            env: "karst".into(),
            fog: 0.0,
            seed: 3,
            altitude: 12.0,
            r,
            theta: 1.0,
            x: 0.0,
            y: 0.0,
            r_hat: ratio.map(|k| r * k),
            theta_hat: ratio.map(|_| 1.0 + dtheta),
            x_hat: None,
            y_hat: None,
            failure: ratio.is_none().then(|| "too_few_matches".to_string()),
            failure_detail: None,
            keypoints_pred: None,
            keypoints_cur: None,
            matches: None,
            inliers: None,
            model: None,
            millis: f64::from(i as u32),
            fallback: ratio.map(|_| i.is_multiple_of(10)),
        }
    }

    fn safety() -> SafetySpec {
        SafetySpec::new(2.0, 20.0, 6.0).expect("valid")
    }

    #[test]
    fn failures_are_reported_apart_and_the_contract_covers_the_estimates() {
        // 100 estimates with |ln ratio| = k/1000, k = 1..=100, and 20 failures.
        let mut rows: Vec<Row> = (1..=100)
            .map(|k| row(k, 5.0, Some((f64::from(k as u32) / 1000.0).exp()), 0.0))
            .collect();
        rows.extend((0..20).map(|k| row(200 + k, 18.0, None, 0.0)));
        let s = summarize("karst", 0.0, &rows, &[0.99, 0.90], &safety());
        assert_eq!((s.samples, s.estimated, s.failed), (120, 100, 20));
        assert_eq!(s.failures.get("too_few_matches"), Some(&20));
        // Every tenth estimate fell back; a failed row (no estimate) is no fallback.
        assert_eq!(s.fallbacks, 10);
        assert_eq!(s.unusable.failed_estimate, 20);
        let a99 = s.contracts[0].a_p;
        let a90 = s.contracts[1].a_p;
        assert!((a99 - (2.0 * 0.099f64).exp()).abs() < 1e-9, "{a99}");
        assert!((a90 - (2.0 * 0.090f64).exp()).abs() < 1e-9, "{a90}");
        assert!(a99 > a90);
        assert!((s.failure_rate - 20.0 / 120.0).abs() < 1e-12);
    }

    #[test]
    fn a_coarse_contract_empties_s0_and_a_fine_one_does_not() {
        // ln 2..20 = 2.30; a = 10 gives I(2) = 0, I(20) = 1: nothing strictly inside.
        let coarse = contract_quantizer(10.0, Some(8)).expect("valid");
        let fine = contract_quantizer(1.1, Some(8)).expect("valid");
        let c = remark1(coarse, &safety()).expect("checked");
        let f = remark1(fine, &safety()).expect("checked");
        assert!(!c.s0_nonempty, "{c:?}");
        assert!(f.s0_nonempty, "{f:?}");
    }

    #[test]
    fn a_target_outside_the_safe_set_is_rejected_by_name() {
        let e = SafetySpec::new(2.0, 20.0, 30.0).expect_err("outside");
        assert_eq!(e.key, "--target");
    }

    #[test]
    fn no_estimate_at_all_gives_no_contract_and_says_why() {
        let rows: Vec<Row> = (0..5).map(|k| row(k, 19.0, None, 0.0)).collect();
        let s = summarize("karst", 0.05, &rows, &[0.99], &safety());
        assert!(s.contracts.is_empty());
        assert!(
            s.no_contract
                .as_deref()
                .is_some_and(|m| m.contains("no usable sample")),
            "{:?}",
            s.no_contract
        );
    }
}
