//! Perception-contract (PC) inference from samples `(r, θ, r̂, θ̂)`.
//!
//! The radial PC holds for a sample iff `|ln r̂ - ln r| <= ½ ln a`, so the smallest `a` covering
//! a fraction `p` of the samples is `a_p = exp(2 · quantile_p |ln(r̂/r)|)`; angularly
//! `θ_b,p = 2 · quantile_p |wrap(θ̂ - θ)|` (errors wrapped to `[-π, π)`) and
//! `M_p = floor(2π / θ_b,p)`. `quantile_p` is the order statistic `x_(⌈p·n⌉)` of the `n` usable
//! samples: the smallest value that at least a fraction `p` of the samples do not exceed.
//!
//! Unusable samples (non-finite values, `r <= 0` or `r̂ <= 0`, failed estimates) are counted
//! and reported, never dropped silently.

use crate::quantizer::{LogPolarQuantizer, wrap_pm_pi};
use serde::Serialize;
use std::f64::consts::TAU;

/// One calibration sample: the true relative position and its estimate (`None` when the
/// perception failed).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// True distance, metres.
    pub r: f64,
    /// True bearing, radians.
    pub theta: f64,
    /// The estimate `(r̂, θ̂)`, or `None` when the estimator failed.
    pub estimate: Option<(f64, f64)>,
}

/// Counts of samples that could not be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Unusable {
    /// A value was NaN or infinite.
    pub non_finite: usize,
    /// `r <= 0` or `r̂ <= 0`.
    pub non_positive_radius: usize,
    /// The estimate is `None`: the estimator failed on that sample.
    pub failed_estimate: usize,
}

impl Unusable {
    /// All unusable samples.
    pub fn total(&self) -> usize {
        self.non_finite + self.non_positive_radius + self.failed_estimate
    }
}

/// Errors of the usable samples, and the unusable counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Errors {
    /// `|ln(r̂ / r)|` of each usable sample.
    pub radial: Vec<f64>,
    /// `|wrap(θ̂ - θ)|` of each usable sample, radians.
    pub angular: Vec<f64>,
    /// The true radius of each usable sample (for coverage by a quantizer).
    pub samples: Vec<Sample>,
    /// Unusable samples.
    pub unusable: Unusable,
}

/// Splits samples into usable errors and counted unusable ones.
pub fn errors(samples: &[Sample]) -> Errors {
    let mut out = Errors {
        radial: Vec::new(),
        angular: Vec::new(),
        samples: Vec::new(),
        unusable: Unusable::default(),
    };
    for s in samples {
        let Some((rh, th)) = s.estimate else {
            out.unusable.failed_estimate += 1;
            continue;
        };
        if !(s.r.is_finite() && s.theta.is_finite() && rh.is_finite() && th.is_finite()) {
            out.unusable.non_finite += 1;
            continue;
        }
        if s.r <= 0.0 || rh <= 0.0 {
            out.unusable.non_positive_radius += 1;
            continue;
        }
        out.radial.push((rh / s.r).ln().abs());
        out.angular.push(wrap_pm_pi(th - s.theta).abs());
        out.samples.push(*s);
    }
    out
}

/// Why a contract cannot be inferred.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContractError {
    /// `p` outside `(0, 1]`.
    #[error("coverage p = {p}: expected a number in (0, 1]")]
    Coverage {
        /// The coverage as given, so the message can quote it.
        p: f64,
    },
    /// No usable sample.
    #[error("no usable sample among {total} ({unusable:?})")]
    NoSamples {
        /// Number of samples given, every one unusable.
        total: usize,
        /// Why they were unusable.
        unusable: Unusable,
    },
}

/// The inferred contract for one coverage `p`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Contract {
    /// The coverage this contract was inferred for, in `(0, 1]`: the fraction of usable
    /// samples its PCs must cover.
    pub p: f64,
    /// `a_p`: the smallest step radius whose radial PC covers at least `p` of the samples.
    pub a_p: f64,
    /// `θ_b,p`: the smallest step angle whose angular PC covers at least `p`, radians.
    pub theta_b_p: f64,
    /// `M_p = floor(2π / θ_b,p)` (`None` when `θ_b,p = 0`: any `M` works).
    pub m_p: Option<u64>,
    /// Usable samples.
    pub usable: usize,
    /// Unusable samples, by cause.
    pub unusable: Unusable,
    /// What `p` promises beyond the samples ([`CoverageBound`]).
    pub bound: CoverageBound,
}

/// The confidence of [`CoverageBound`].
pub const COVERAGE_CONFIDENCE: f64 = 0.95;

/// A finite-sample lower bound on the coverage of an inferred contract.
///
/// `p` is an in-sample fraction: at least `p` of *these* samples fall inside the bands. It says
/// nothing by itself about the next estimate. If the samples are independent draws from the
/// distribution the runtime's estimates come from (same scenes, distances, weather and
/// pipeline), the one-sided Dvoretzky–Kiefer–Wolfowitz inequality (Massart's constant) bounds
/// the true probability that an error falls in a band, uniformly over bands, so also for the
/// data-chosen ones: with confidence `1 − α`, `F(x) >= F_n(x) − ε` for every `x`, with
/// `ε = sqrt(ln(1/α) / (2n))`. Taking `α/2` per coordinate, the probability that both errors
/// fall in their bands is at least `cov_r + cov_θ − 1` of the two per-coordinate bounds. It
/// promises nothing for conditions the samples did not cover (another environment, fog,
/// distance range or attitude), nor about the truth lying near a cell's edge (the band
/// condition is about the error only, docs/model.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CoverageBound {
    /// The confidence `1 − α`.
    pub confidence: f64,
    /// `ε` per coordinate (at `α/2`).
    pub epsilon: f64,
    /// In-sample fraction of radial errors inside the radial band (`>= p`).
    pub radial_in_sample: f64,
    /// In-sample fraction of angular errors inside the angular band (`>= p`).
    pub angular_in_sample: f64,
    /// Lower bound on the probability that a radial error is inside the band.
    pub radial_lower: f64,
    /// Lower bound on the probability that an angular error is inside the band.
    pub angular_lower: f64,
    /// Lower bound on the probability that both are (the contract's coverage).
    pub joint_lower: f64,
}

impl CoverageBound {
    /// The bound for `n` samples with in-sample fractions `radial`, `angular`.
    pub fn new(n: usize, radial: f64, angular: f64, confidence: f64) -> Self {
        let alpha = (1.0 - confidence).clamp(1e-12, 1.0);
        let epsilon = if n == 0 {
            1.0
        } else {
            ((2.0 / alpha).ln() / (2.0 * n as f64)).sqrt()
        };
        let (r, a) = ((radial - epsilon).max(0.0), (angular - epsilon).max(0.0));
        Self {
            confidence,
            epsilon,
            radial_in_sample: radial,
            angular_in_sample: angular,
            radial_lower: r,
            angular_lower: a,
            joint_lower: (r + a - 1.0).max(0.0),
        }
    }
}

/// The `⌈p·n⌉`-th smallest value (1-based) of `values`.
pub fn quantile(values: &[f64], p: f64) -> Option<f64> {
    if values.is_empty() || !(p > 0.0 && p <= 1.0) {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    Some(v[rank - 1])
}

/// Infers `a_p`, `θ_b,p`, `M_p` from the samples.
pub fn infer(samples: &[Sample], p: f64) -> Result<Contract, ContractError> {
    if !(p > 0.0 && p <= 1.0) {
        return Err(ContractError::Coverage { p });
    }
    let e = errors(samples);
    let (Some(qr), Some(qa)) = (quantile(&e.radial, p), quantile(&e.angular, p)) else {
        return Err(ContractError::NoSamples {
            total: samples.len(),
            unusable: e.unusable,
        });
    };
    let theta_b_p = 2.0 * qa;
    let within = |v: &[f64], q: f64| v.iter().filter(|&&x| x <= q).count() as f64 / v.len() as f64;
    let bound = CoverageBound::new(
        e.radial.len(),
        within(&e.radial, qr),
        within(&e.angular, qa),
        COVERAGE_CONFIDENCE,
    );
    Ok(Contract {
        p,
        a_p: (2.0 * qr).exp(),
        theta_b_p,
        m_p: if theta_b_p > 0.0 {
            Some((TAU / theta_b_p).floor() as u64)
        } else {
            None
        },
        usable: e.radial.len(),
        unusable: e.unusable,
        bound,
    })
}

/// How much of the samples a quantizer covers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Coverage {
    /// Fraction of usable samples with `|ln(r̂/r)| <= ½ ln a` (the radial tolerance band).
    pub radial_band: f64,
    /// Fraction with `|wrap(θ̂ - θ)| <= θ_b / 2`.
    pub angular_band: f64,
    /// Fraction with `I(r̂) = I(r)`.
    pub radial_cell: f64,
    /// Fraction with `I(θ̂) = I(θ)`.
    pub angular_cell: f64,
    /// Fraction with `Q(ŷ) = Q(y)`: the PC holds for the sample.
    pub cell: f64,
    /// Usable samples.
    pub usable: usize,
    /// Unusable samples, by cause.
    pub unusable: Unusable,
}

/// Fraction of radial errors within the band of step radius `a`.
pub fn radial_band_coverage(radial_errors: &[f64], a: f64) -> f64 {
    if radial_errors.is_empty() {
        return 0.0;
    }
    let half = 0.5 * a.ln();
    radial_errors.iter().filter(|&&e| e <= half).count() as f64 / radial_errors.len() as f64
}

/// The coverage of `q` on the samples.
pub fn coverage(q: &LogPolarQuantizer, samples: &[Sample]) -> Coverage {
    let e = errors(samples);
    let n = e.samples.len();
    let frac = |c: usize| if n == 0 { 0.0 } else { c as f64 / n as f64 };
    let half_b = q.step_angle() / 2.0;
    let (mut rc, mut ac, mut both) = (0, 0, 0);
    for s in &e.samples {
        let Some((rh, th)) = s.estimate else { continue };
        let r_ok = matches!((q.radial_index(s.r), q.radial_index(rh)), (Ok(x), Ok(y)) if x == y);
        let a_ok =
            matches!((q.angular_index(s.theta), q.angular_index(th)), (Ok(x), Ok(y)) if x == y);
        rc += usize::from(r_ok);
        ac += usize::from(a_ok);
        both += usize::from(r_ok && a_ok);
    }
    Coverage {
        radial_band: radial_band_coverage(&e.radial, q.step_radius()),
        angular_band: frac(e.angular.iter().filter(|&&x| x <= half_b).count()),
        radial_cell: frac(rc),
        angular_cell: frac(ac),
        cell: frac(both),
        usable: n,
        unusable: e.unusable,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn unusable_samples_are_counted_by_cause() {
        let s = [
            Sample {
                r: 5.0,
                theta: 0.0,
                estimate: Some((5.1, 0.01)),
            },
            Sample {
                r: 5.0,
                theta: 0.0,
                estimate: None,
            },
            Sample {
                r: f64::NAN,
                theta: 0.0,
                estimate: Some((5.1, 0.01)),
            },
            Sample {
                r: 5.0,
                theta: 0.0,
                estimate: Some((-1.0, 0.0)),
            },
            Sample {
                r: 0.0,
                theta: 0.0,
                estimate: Some((1.0, 0.0)),
            },
        ];
        let c = infer(&s, 0.9).expect("one usable sample");
        assert_eq!(c.usable, 1);
        assert_eq!(
            c.unusable,
            Unusable {
                non_finite: 1,
                non_positive_radius: 2,
                failed_estimate: 1
            }
        );
        assert!((c.a_p - (2.0 * (5.1f64 / 5.0).ln()).exp()).abs() < 1e-12);
    }

    #[test]
    fn no_usable_sample_is_an_error_not_a_nan() {
        let s = [Sample {
            r: 5.0,
            theta: 0.0,
            estimate: None,
        }];
        assert!(matches!(
            infer(&s, 0.9),
            Err(ContractError::NoSamples { total: 1, .. })
        ));
        assert!(matches!(
            infer(&[], 1.5),
            Err(ContractError::Coverage { .. })
        ));
    }

    #[test]
    fn angular_errors_are_wrapped_across_zero() {
        let s = [Sample {
            r: 5.0,
            theta: 0.01,
            estimate: Some((5.0, TAU - 0.01)),
        }];
        let c = infer(&s, 1.0).expect("usable");
        assert!((c.theta_b_p - 0.04).abs() < 1e-9, "{}", c.theta_b_p);
        assert_eq!(c.m_p, Some((TAU / 0.04).floor() as u64));
    }

    proptest! {
        #[test]
        fn a_p_covers_at_least_p_and_a_slightly_smaller_a_covers_fewer(
            errs in proptest::collection::vec(-0.5f64..0.5, 1..200),
            p in 0.05f64..1.0,
        ) {
            let samples: Vec<Sample> = errs
                .iter()
                .enumerate()
                .map(|(i, e)| {
                    let r = 2.0 + i as f64 * 0.1;
                    Sample { r, theta: 0.0, estimate: Some((r * e.exp(), 0.0)) }
                })
                .collect();
            let c = infer(&samples, p).expect("usable");
            let e = errors(&samples);
            let cov = radial_band_coverage(&e.radial, c.a_p * (1.0 + 1e-12));
            prop_assert!(cov >= p - 1e-12, "a_p = {} covers {cov} < p = {p}", c.a_p);
            let smaller = radial_band_coverage(&e.radial, c.a_p * (1.0 - 1e-9));
            prop_assert!(smaller < p, "a slightly smaller a covers {smaller} >= p = {p}");
        }
    }

    #[test]
    fn the_coverage_bound_is_below_the_in_sample_fraction_and_tightens_with_more_samples() {
        let b = CoverageBound::new(1000, 0.99, 0.99, 0.95);
        // ε = sqrt(ln(40) / 2000) = 0.0429.
        assert!((b.epsilon - (40f64.ln() / 2000.0).sqrt()).abs() < 1e-12);
        assert!(b.radial_lower < 0.99 && b.joint_lower < b.radial_lower);
        let big = CoverageBound::new(100_000, 0.99, 0.99, 0.95);
        assert!(big.joint_lower > b.joint_lower && big.joint_lower > 0.97);
        assert_eq!(CoverageBound::new(0, 1.0, 1.0, 0.95).joint_lower, 0.0);
    }

    /// The bound holds in repeated experiments: over 400 draws of 300 samples from a known
    /// error distribution, the true coverage of the inferred band is below the bound in at most
    /// about 5 % of them (here: at most 10 %, a loose margin for the test's own randomness).
    #[test]
    fn the_coverage_bound_holds_in_at_least_95_percent_of_repeated_experiments() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
        let mut misses = 0;
        for _ in 0..400 {
            // |ln r̂/r| uniform in [0, 0.2): the true coverage of a band q is q / 0.2.
            let samples: Vec<Sample> = (0..300)
                .map(|_| {
                    let e: f64 = rng.random_range(-0.2..0.2);
                    let t: f64 = rng.random_range(-0.1..0.1);
                    Sample {
                        r: 5.0,
                        theta: 0.0,
                        estimate: Some((5.0 * e.exp(), t)),
                    }
                })
                .collect();
            let c = infer(&samples, 0.9).expect("contract");
            let true_radial = (0.5 * c.a_p.ln() / 0.2).min(1.0);
            if true_radial < c.bound.radial_lower {
                misses += 1;
            }
        }
        assert!(misses <= 40, "{misses} of 400");
    }
}
