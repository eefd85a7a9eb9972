//! Seeded Dryden turbulence at low altitude (MIL-F-8785C §3.7.3, the form MIL-HDBK-1797 keeps
//! for altitudes below 1,000 ft), plus the mean wind.
//!
//! # The model
//! `W20` is the mean wind 20 ft (6.096 m) above ground ([`WindParams::speed_mps`]). At the
//! drones' altitude `h` (clamped to the model's 10–1,000 ft, 3.048–304.8 m):
//!
//! - mean wind `W(h) = W20 · ln(h / z0) / ln(20 ft / z0)`, `z0` = 0.15 ft (0.0457 m);
//! - intensities `σ_w = 0.1 W20`, `σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4`;
//! - scale lengths `L_u = L_v = h / (0.177 + 0.000823 h)^1.2` (`h` and `L` in feet).
//!
//! The drones hold their altitude, so only the horizontal gusts act: `u` along the mean wind,
//! `v` across it. Taylor's frozen field passes them at `V = max(W(h), 1 m/s)` (a hovering drone's
//! airspeed is the mean wind; the floor keeps the correlation time finite in calm air), so in
//! time the Dryden spectra are those of
//!
//! - `u`: `σ_u √(2T/π) / (1 + T s)` with `T = L_u / V`: correlation `R_u(τ) = σ_u² e^{−τ/T}`;
//! - `v`: `σ_v √(T/π) (1 + √3 T s) / (1 + T s)²`: `R_v(τ) = σ_v² e^{−τ/T} (1 − τ / (2T))`.
//!
//! # Discretization
//! Each filter is discretized *exactly* for the step `dt` it is built with: `u` is the AR(1)
//! `u ← e^{−dt/T} u + σ_u √(1 − e^{−2dt/T}) η`; `v` is a two-state linear system whose transition
//! `Φ = e^{A dt}` and noise covariance `Q = ∫₀^dt e^{Aτ} B Bᵀ e^{Aᵀτ} dτ` come from one matrix
//! exponential (Van Loan's method), with `η ~ N(0, 1)` from a seeded xoshiro256++. Both start in
//! their stationary distribution. The sampled sequence therefore has exactly the variance and the
//! correlation above at the sample times, whatever `dt` (the tests measure both). Between samples
//! the gust is held (zero-order hold).

use crate::motion::Vec2;
use nalgebra::{Matrix2, Matrix4, Vector2};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

/// One foot, metres.
pub const FOOT_M: f64 = 0.3048;
/// The surface roughness `z0` of the mean-wind profile, metres (0.15 ft).
pub const Z0_M: f64 = 0.15 * FOOT_M;
/// The frozen field's smallest speed, m/s (see the module docs).
pub const MIN_FROZEN_SPEED_MPS: f64 = 1.0;

/// The wind of a run (the scenario's `[vehicle]` wind keys).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WindParams {
    /// Mean wind 6.096 m (20 ft) above ground, `W20`, m/s (≥ 0).
    pub speed_mps: f64,
    /// The direction the mean wind blows towards, degrees counter-clockwise from world `x`.
    pub direction_deg: f64,
    /// Whether the Dryden gusts are added to the mean.
    pub turbulence: bool,
}

impl WindParams {
    /// No wind.
    pub const CALM: WindParams = WindParams {
        speed_mps: 0.0,
        direction_deg: 0.0,
        turbulence: true,
    };
}

/// The low-altitude Dryden parameters at one altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrydenAxis {
    /// Mean wind at the altitude, m/s.
    pub mean_mps: f64,
    /// `σ_u = σ_v`, m/s.
    pub sigma_mps: f64,
    /// `L_u = L_v`, metres.
    pub scale_m: f64,
    /// The correlation time `T = L / V`, seconds.
    pub time_s: f64,
}

impl DrydenAxis {
    /// The parameters for the mean wind `w20` (m/s at 20 ft) at altitude `altitude_m`.
    pub fn at(w20: f64, altitude_m: f64) -> Self {
        let h_m = altitude_m.clamp(10.0 * FOOT_M, 1000.0 * FOOT_M);
        let h_ft = h_m / FOOT_M;
        let base = 0.177 + 0.000823 * h_ft;
        let sigma_w = 0.1 * w20;
        let sigma = sigma_w / base.powf(0.4);
        let scale_m = h_ft / base.powf(1.2) * FOOT_M;
        let mean = w20 * (h_m / Z0_M).ln() / ((20.0 * FOOT_M) / Z0_M).ln();
        let v = mean.max(MIN_FROZEN_SPEED_MPS);
        Self {
            mean_mps: mean,
            sigma_mps: sigma,
            scale_m,
            time_s: scale_m / v,
        }
    }
}

/// One drone's wind: the mean plus seeded Dryden gusts, sampled every `dt`.
#[derive(Debug, Clone)]
pub struct Dryden {
    axis: DrydenAxis,
    along: Vec2,
    turbulence: bool,
    rng: Xoshiro256PlusPlus,
    // u: AR(1)
    a_u: f64,
    b_u: f64,
    u: f64,
    // v: two states, output c·x
    phi: Matrix2<f64>,
    chol: Matrix2<f64>,
    c: Vector2<f64>,
    x: Vector2<f64>,
}

impl Dryden {
    /// The wind `params` at `altitude_m`, sampled every `dt` seconds (> 0), seeded `seed`.
    pub fn new(params: WindParams, altitude_m: f64, dt: f64, seed: u64) -> Self {
        let axis = DrydenAxis::at(params.speed_mps, altitude_m);
        let dir = params.direction_deg.to_radians();
        let t = axis.time_s;
        let sigma = axis.sigma_mps;
        let a_u = (-dt / t).exp();
        let b_u = sigma * (1.0 - a_u * a_u).max(0.0).sqrt();
        // v: x1' = x2, x2' = −x1/T² − 2 x2/T + w (unit intensity); y = σ√T (x1 + √3 T x2) / T².
        let a = Matrix2::new(0.0, 1.0, -1.0 / (t * t), -2.0 / t);
        let bbt = Matrix2::new(0.0, 0.0, 0.0, 1.0);
        let (phi, q) = van_loan(&a, &bbt, dt);
        let chol = q.cholesky().map(|c| c.l()).unwrap_or_else(|| {
            Matrix2::new(
                q[(0, 0)].max(0.0).sqrt(),
                0.0,
                0.0,
                q[(1, 1)].max(0.0).sqrt(),
            )
        });
        let c = Vector2::new(1.0, 3f64.sqrt() * t) * (sigma * t.sqrt() / (t * t));
        let p = stationary(&phi, &q);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let u = sigma * normal(&mut rng);
        let p_chol = p.cholesky().map(|c| c.l()).unwrap_or_else(|| {
            Matrix2::new(
                p[(0, 0)].max(0.0).sqrt(),
                0.0,
                0.0,
                p[(1, 1)].max(0.0).sqrt(),
            )
        });
        let x = p_chol * Vector2::new(normal(&mut rng), normal(&mut rng));
        Self {
            axis,
            along: Vec2::new(dir.cos(), dir.sin()),
            turbulence: params.turbulence,
            rng,
            a_u,
            b_u,
            u,
            phi,
            chol,
            c,
            x,
        }
    }

    /// The Dryden parameters in use.
    pub fn axis(&self) -> DrydenAxis {
        self.axis
    }

    /// The gusts now `(u, v)`, m/s: along and across the mean wind.
    pub fn gust(&self) -> (f64, f64) {
        if self.turbulence {
            (self.u, self.c.dot(&self.x))
        } else {
            (0.0, 0.0)
        }
    }

    /// The wind now (mean plus gusts), world axes, m/s.
    pub fn wind(&self) -> Vec2 {
        let (u, v) = self.gust();
        let across = Vec2::new(-self.along.y, self.along.x);
        self.along * (self.axis.mean_mps + u) + across * v
    }

    /// Advances the gusts by one step of the `dt` the wind was built with.
    pub fn advance(&mut self) {
        let e = normal(&mut self.rng);
        self.u = self.a_u * self.u + self.b_u * e;
        let w = Vector2::new(normal(&mut self.rng), normal(&mut self.rng));
        self.x = self.phi * self.x + self.chol * w;
    }
}

fn normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
    StandardNormal.sample(rng)
}

/// `(Φ, Q)` of `x' = A x + w`, `E[w wᵀ] = W δ`, over `dt`: Van Loan's block exponential.
fn van_loan(a: &Matrix2<f64>, w: &Matrix2<f64>, dt: f64) -> (Matrix2<f64>, Matrix2<f64>) {
    let mut m = Matrix4::zeros();
    m.fixed_view_mut::<2, 2>(0, 0).copy_from(&(-a * dt));
    m.fixed_view_mut::<2, 2>(0, 2).copy_from(&(w * dt));
    m.fixed_view_mut::<2, 2>(2, 2)
        .copy_from(&(a.transpose() * dt));
    let e = m.exp();
    let phi = e.fixed_view::<2, 2>(2, 2).transpose();
    let q = phi * e.fixed_view::<2, 2>(0, 2);
    let q = (q + q.transpose()) * 0.5;
    (phi, q)
}

/// The stationary covariance `P = Φ P Φᵀ + Q` (doubling: `P ← P + Φ P Φᵀ`, `Φ ← Φ²`).
fn stationary(phi: &Matrix2<f64>, q: &Matrix2<f64>) -> Matrix2<f64> {
    let (mut p, mut f) = (*q, *phi);
    for _ in 0..64 {
        p += f * p * f.transpose();
        f = f * f;
        if f.abs().max() < 1e-300 {
            break;
        }
    }
    (p + p.transpose()) * 0.5
}
