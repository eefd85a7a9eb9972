//! Perception models that are defined as the truth plus an error: pure functions of the true
//! relative position, their parameters and a seeded generator (`exact`, `contract`,
//! `lognormal`, `empirical`, each with a `dropout`), and [`Miss`](crate::noise::Miss), why a perception has no
//! estimate. A failed estimate makes the gossip pair skip the round.

use controller::{LogPolarQuantizer, Polar};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use swarm_protocol::agent_to_orchestrator::Miss as WireMiss;
use swarm_protocol::config::{ErrorSample, ModelSpec, PerceptionSpec, SigmaSpec};
use swarm_protocol::motion::Vec2;

/// Why there is no estimate this round.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Miss {
    /// The dropout draw (probability `perception.dropout`) removed this estimate.
    #[error("dropout")]
    Dropout,
    /// The model's estimate failed (an empirical sample without an estimate, a vision failure).
    #[error("the estimate failed")]
    Failed,
    /// The true relative position is at the origin or not finite: nothing to perceive.
    #[error("degenerate true relative position")]
    Degenerate,
    /// The predecessor's frame did not arrive within the peer deadline.
    #[error("the predecessor's frame did not arrive in time")]
    FrameTimeout,
    /// `async`: the two captures were further apart than `run.max_skew_ms`.
    #[error("the two captures were further apart than run.max_skew_ms")]
    Skew,
}

impl Miss {
    /// As the round report says it.
    pub fn wire(self) -> WireMiss {
        match self {
            Self::Dropout => WireMiss::Dropout,
            Self::Failed | Self::Degenerate => WireMiss::Failed,
            Self::FrameTimeout => WireMiss::FrameTimeout,
            Self::Skew => WireMiss::Skew,
        }
    }
}

/// Building a truth-plus-error model failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PerceptionBuildError {
    /// The dropout probability is not in `[0, 1]`.
    #[error("perception.dropout = {value}: expected a probability in [0, 1]")]
    Dropout {
        /// `perception.dropout` as given, so the message can quote it.
        value: f64,
    },
    /// A standard deviation parameter is negative or not finite.
    #[error("perception.{key} = {value}: expected a finite number >= 0")]
    Sigma {
        /// Which parameter, named as in the configuration (`sigma_log_r`, `sigma_theta_per_m`,
        /// ...).
        key: &'static str,
        /// The value as given, so the message can quote it.
        value: f64,
    },
    /// The empirical data set is empty: there is nothing to resample.
    #[error("empirical perception: the data set has no samples")]
    EmptySamples,
    /// An empirical sample is not finite or has `r <= 0`.
    #[error("empirical perception: sample {index} ({sample:?}) is not finite or has r <= 0")]
    BadSample {
        /// Its index in the data set.
        index: usize,
        /// The sample as given, so the message can quote it.
        sample: ErrorSample,
    },
    /// `vision` has no truth-plus-error form.
    #[error("the vision model estimates from frames, not from the truth")]
    Vision,
}

/// How many nearest samples (in `ln r`) the empirical model draws from.
pub const EMPIRICAL_NEIGHBOURS: usize = 16;

/// A validated truth-plus-error model with its dropout.
#[derive(Debug, Clone)]
pub struct NoiseModel {
    kind: Kind,
    dropout: f64,
    quantizer: LogPolarQuantizer,
}

#[derive(Debug, Clone)]
enum Kind {
    Exact,
    Contract,
    Lognormal { r: SigmaSpec, theta: SigmaSpec },
    Empirical { samples: Vec<ErrorSample> },
}

fn check_sigma(key: &'static str, value: f64) -> Result<(), PerceptionBuildError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(PerceptionBuildError::Sigma { key, value })
    }
}

impl NoiseModel {
    /// Validates a perception spec for the quantizer `quantizer` (used by `contract`).
    pub fn new(
        spec: &PerceptionSpec,
        quantizer: LogPolarQuantizer,
    ) -> Result<Self, PerceptionBuildError> {
        if !(spec.dropout.is_finite() && (0.0..=1.0).contains(&spec.dropout)) {
            return Err(PerceptionBuildError::Dropout {
                value: spec.dropout,
            });
        }
        let kind = match &spec.model {
            ModelSpec::Exact => Kind::Exact,
            ModelSpec::Contract => Kind::Contract,
            ModelSpec::Lognormal {
                sigma_r,
                sigma_theta,
            } => {
                check_sigma("sigma_log_r", sigma_r.base)?;
                check_sigma("sigma_log_r_per_m", sigma_r.per_metre)?;
                check_sigma("sigma_theta", sigma_theta.base)?;
                check_sigma("sigma_theta_per_m", sigma_theta.per_metre)?;
                Kind::Lognormal {
                    r: *sigma_r,
                    theta: *sigma_theta,
                }
            }
            ModelSpec::Empirical { samples } => {
                if samples.is_empty() {
                    return Err(PerceptionBuildError::EmptySamples);
                }
                for (index, s) in samples.iter().enumerate() {
                    let finite_opt = |v: Option<f64>| v.is_none_or(f64::is_finite);
                    if !(s.r.is_finite()
                        && s.r > 0.0
                        && finite_opt(s.ln_ratio)
                        && finite_opt(s.dtheta))
                    {
                        return Err(PerceptionBuildError::BadSample { index, sample: *s });
                    }
                }
                let mut sorted = samples.clone();
                sorted.sort_by(|a, b| a.r.total_cmp(&b.r));
                Kind::Empirical { samples: sorted }
            }
            ModelSpec::Vision(_) => return Err(PerceptionBuildError::Vision),
        };
        Ok(Self {
            kind,
            dropout: spec.dropout,
            quantizer,
        })
    }

    /// The model's name as in scenario files.
    pub fn name(&self) -> &'static str {
        match self.kind {
            Kind::Exact => "exact",
            Kind::Contract => "contract",
            Kind::Lognormal { .. } => "lognormal",
            Kind::Empirical { .. } => "empirical",
        }
    }

    /// The estimate `ŷ` of the true relative position `truth` (cartesian, metres).
    pub fn perceive(&self, truth: Vec2, rng: &mut impl Rng) -> Result<Vec2, Miss> {
        if self.dropout > 0.0 && rng.random::<f64>() < self.dropout {
            return Err(Miss::Dropout);
        }
        let p = Polar::from_cartesian(truth.x, truth.y);
        if !(p.r.is_finite() && p.r > 0.0 && p.theta.is_finite()) {
            return Err(Miss::Degenerate);
        }
        let est = match &self.kind {
            Kind::Exact => return Ok(truth),
            Kind::Contract => self.inside_cell(p, rng)?,
            Kind::Lognormal { r, theta } => {
                let n1: f64 = StandardNormal.sample(rng);
                let n2: f64 = StandardNormal.sample(rng);
                let sr = r.base + r.per_metre * p.r;
                let st = theta.base + theta.per_metre * p.r;
                Polar::new(p.r * (sr * n1).exp(), p.theta + st * n2)
            }
            Kind::Empirical { samples } => {
                let s = nearest_sample(samples, p.r, rng);
                match (s.ln_ratio, s.dtheta) {
                    (Some(l), Some(d)) => Polar::new(p.r * l.exp(), p.theta + d),
                    _ => return Err(Miss::Failed),
                }
            }
        };
        let (x, y) = est.to_cartesian();
        Ok(Vec2::new(x, y))
    }

    /// A point drawn uniformly (in `ln r` and `θ`) strictly inside the cell of `p`.
    fn inside_cell(&self, p: Polar, rng: &mut impl Rng) -> Result<Polar, Miss> {
        let q = &self.quantizer;
        let cell = q.cell(p).map_err(|_| Miss::Degenerate)?;
        let ln_a = q.step_radius().ln();
        let tb = q.step_angle();
        // Stay 1e-6 of a cell away from its borders, where rounding could flip the cell.
        let margin = 1e-6;
        for _ in 0..32 {
            let u: f64 = rng.random_range(-0.5 + margin..0.5 - margin);
            let v: f64 = rng.random_range(-0.5 + margin..0.5 - margin);
            let r = ((f64::from(cell.k) + u) * ln_a).exp();
            let theta = (f64::from(cell.s) + v) * tb;
            let est = Polar::new(r, theta);
            if q.cell(est).ok() == Some(cell) {
                return Ok(est);
            }
        }
        // Practically unreachable; the cell's centre satisfies the contract by definition.
        Ok(q.value(cell))
    }
}

/// One of the [`EMPIRICAL_NEIGHBOURS`] samples nearest to `r` in `ln r`, uniformly.
fn nearest_sample<'a>(sorted: &'a [ErrorSample], r: f64, rng: &mut impl Rng) -> &'a ErrorSample {
    let k = EMPIRICAL_NEIGHBOURS.min(sorted.len());
    let pos = sorted.partition_point(|s| s.r < r);
    // Grow a window [lo, hi) of k samples around pos, taking the nearer side each time.
    let (mut lo, mut hi) = (pos, pos);
    while hi - lo < k {
        let left = (lo > 0).then(|| (r.ln() - sorted[lo - 1].r.ln()).abs());
        let right = (hi < sorted.len()).then(|| (sorted[hi].r.ln() - r.ln()).abs());
        match (left, right) {
            (Some(l), Some(rt)) if l <= rt => lo -= 1,
            (Some(_), None) => lo -= 1,
            _ => hi += 1,
        }
    }
    &sorted[rng.random_range(lo..hi)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::Cell;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn q() -> LogPolarQuantizer {
        LogPolarQuantizer::new(1.25, 16).expect("valid quantizer")
    }

    fn model(model: ModelSpec, dropout: f64) -> NoiseModel {
        NoiseModel::new(&PerceptionSpec { model, dropout }, q()).expect("valid model")
    }

    #[test]
    fn exact_perception_returns_the_truth() {
        let m = model(ModelSpec::Exact, 0.0);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        assert_eq!(
            m.perceive(Vec2::new(3.0, -4.0), &mut rng),
            Ok(Vec2::new(3.0, -4.0))
        );
    }

    #[test]
    fn dropout_one_always_misses_and_zero_never_does() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let all = model(ModelSpec::Exact, 1.0);
        let none = model(ModelSpec::Contract, 0.0);
        let cell = q().cell_of_cartesian(5.0, 0.0).expect("cell");
        let mut moved = 0;
        for _ in 0..100 {
            assert_eq!(
                all.perceive(Vec2::new(5.0, 0.0), &mut rng),
                Err(Miss::Dropout)
            );
            let e = none
                .perceive(Vec2::new(5.0, 0.0), &mut rng)
                .expect("dropout 0 never misses");
            assert_eq!(q().cell_of_cartesian(e[0], e[1]), Ok(cell), "{e:?}");
            moved += usize::from(e != Vec2::new(5.0, 0.0));
        }
        // The contract model draws inside the cell, not the truth itself.
        assert_eq!(moved, 100);
    }

    #[test]
    fn an_invalid_dropout_is_rejected_with_its_value() {
        let e = NoiseModel::new(
            &PerceptionSpec {
                model: ModelSpec::Exact,
                dropout: 1.5,
            },
            q(),
        )
        .expect_err("dropout 1.5 is invalid");
        assert!(e.to_string().contains("1.5"), "{e}");
    }

    #[test]
    fn lognormal_errors_leave_the_cell_as_often_as_their_sigma_says() {
        let m = model(
            ModelSpec::Lognormal {
                sigma_r: SigmaSpec {
                    base: 0.5,
                    per_metre: 0.0,
                },
                sigma_theta: SigmaSpec {
                    base: 0.5,
                    per_metre: 0.0,
                },
            },
            0.0,
        );
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let truth = Vec2::new(5.0, 1.0);
        let cell = q().cell_of_cartesian(5.0, 1.0).expect("cell");
        assert_eq!(cell, Cell::new(7, 1));
        // ln r = 1.62905 lies in cell 7's [6.5, 7.5] · ln 1.25 = [1.45043, 1.67357] and
        // θ = 0.19740 in sector 1's [0.5, 1.5] · 2π/16 = [0.19635, 0.58905]; with σ = 0.5 in
        // both (Φ the normal CDF):
        //   P(radial index kept) = Φ(0.04452/0.5) − Φ(−0.17862/0.5) = 0.17502,
        //   P(angular index kept) = Φ(0.39165/0.5) − Φ(−0.00105/0.5) = 0.28411,
        //   P(cell left) = 1 − 0.17502 · 0.28411 = 0.95027.
        // With n = 100 000 draws the standard deviations of these frequencies are 0.0012,
        // 0.0014 and 0.0007; the bounds are 4.5 of them (0.0054, 0.0064, 0.0031). A bias of
        // 8 % in any frequency (0.014, 0.023, 0.076) fails, and so does σ off by 8 % (σ = 0.54
        // moves the first two to 0.1624 and 0.2666: by 0.0126 and 0.0175). Measured with seed
        // 3: 0.17420, 0.28380, 0.95116.
        let n: i32 = 100_000;
        let (mut radial_kept, mut angular_kept, mut left) = (0, 0, 0);
        for _ in 0..n {
            let e = m.perceive(truth, &mut rng).expect("no dropout");
            let got = q().cell_of_cartesian(e[0], e[1]).expect("quantizable");
            radial_kept += usize::from(got.k == cell.k);
            angular_kept += usize::from(got.s == cell.s);
            left += usize::from(got != cell);
        }
        let freq = |c: usize| c as f64 / f64::from(n);
        for (what, c, p, tol) in [
            ("radial index kept", radial_kept, 0.17502, 0.0054),
            ("angular index kept", angular_kept, 0.28411, 0.0064),
            ("cell left", left, 0.95027, 0.0031),
        ] {
            assert!(
                (freq(c) - p).abs() < tol,
                "{what}: {c} of {n} = {:.4}, expected {p} ± {tol}",
                freq(c)
            );
        }
    }

    #[test]
    fn empirical_failures_are_misses_and_errors_are_applied_to_the_truth() {
        let samples = vec![
            ErrorSample::from_estimate(5.0, 0.0, Some((5.5, 0.1))),
            ErrorSample::from_estimate(50.0, 0.0, None),
        ];
        let m = NoiseModel::new(
            &PerceptionSpec {
                model: ModelSpec::Empirical { samples },
                dropout: 0.0,
            },
            q(),
        )
        .expect("valid");
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        // Both samples are among the 16 nearest: each is drawn with probability 1/2; the failed
        // one is a miss, the other carries +10 %, +0.1 rad.
        let (mut ok, mut failed) = (0, 0);
        let n: i32 = 5000;
        for _ in 0..n {
            match m.perceive(Vec2::new(10.0, 0.0), &mut rng) {
                Ok(e) => {
                    let p = Polar::from_cartesian(e[0], e[1]);
                    assert!(
                        (p.r - 11.0).abs() < 1e-9 && (p.theta - 0.1).abs() < 1e-9,
                        "{p:?}"
                    );
                    ok += 1;
                }
                Err(Miss::Failed) => failed += 1,
                Err(other) => panic!("unexpected miss {other:?}"),
            }
        }
        // Binomial(5000, 1/2): σ = 35.4 draws; the bound is 4.5 σ = 159. A bias of 8 % (200
        // draws either way) fails.
        assert_eq!(ok + failed, n);
        assert!((ok - n / 2).abs() < 159, "ok {ok} failed {failed} of {n}");
    }

    #[test]
    fn the_nearest_window_holds_the_closest_samples() {
        let sorted: Vec<ErrorSample> = (1..=100)
            .map(|i| ErrorSample::from_estimate(f64::from(i), 0.0, Some((f64::from(i), 0.0))))
            .collect();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
        // Nearest in ln r: 58 (ln(58/50) = 0.148) is nearer than 43 (0.151), 43 than 59
        // (0.166), so the 16 are 43..=58. Every one of them is drawn in 500 draws (a given one
        // is missed with probability (15/16)^500 < 1e-14).
        let mut drawn = std::collections::BTreeSet::new();
        for _ in 0..500 {
            let s = nearest_sample(&sorted, 50.0, &mut rng);
            drawn.insert(s.r as u32);
        }
        assert_eq!(drawn, (43..=58).collect(), "{drawn:?}");
    }

    proptest! {
        #[test]
        fn contract_perception_always_keeps_the_cell(
            r in 0.3..60.0f64, theta in -7.0..7.0f64, seed in any::<u64>(),
        ) {
            let m = model(ModelSpec::Contract, 0.0);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let truth = Vec2::new(r * theta.cos(), r * theta.sin());
            let e = m.perceive(truth, &mut rng).expect("no dropout");
            let want = q().cell_of_cartesian(truth[0], truth[1]).expect("every r > 0 has a cell");
            prop_assert_eq!(q().cell_of_cartesian(e[0], e[1]), Ok(want));
        }
    }
}
