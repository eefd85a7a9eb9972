//! Helpers shared by the integration tests: seeded random pairs of poses and their frames.
//! (Each test binary uses a different subset.)
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use vision::{Camera, Environment, Headings, Pipeline, Pose, Renderer, Weather, wrap_pi};

/// One pair: the predecessor's pose and the current drone's, the true offset.
pub(crate) struct Pair {
    pub(crate) pred: Pose,
    pub(crate) cur: Pose,
    pub(crate) dx: f64,
    pub(crate) dy: f64,
}

/// `n` pairs with separations uniform in `[d_min, d_max]`, any direction and heading.
pub(crate) fn random_pairs(
    seed: u64,
    n: usize,
    d_min: f64,
    d_max: f64,
    altitude: f64,
) -> Vec<Pair> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let (x, y) = (rng.random_range(-15.0..15.0), rng.random_range(-15.0..15.0));
            let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let d = rng.random_range(d_min..d_max);
            let b = rng.random_range(0.0..std::f64::consts::TAU);
            let (dx, dy) = (d * b.cos(), d * b.sin());
            Pair {
                pred: Pose::new(x, y, altitude, heading),
                cur: Pose::new(x + dx, y + dy, altitude, heading),
                dx,
                dy,
            }
        })
        .collect()
}

/// Outcome of running the pipeline over pairs: per successful estimate the signed errors the
/// perception contract is stated in, `ln(r̂/r)` and `wrap(θ̂ − θ)` (radians), and the number of
/// failures.
pub(crate) struct Outcome {
    pub(crate) ln_ratio: Vec<f64>,
    pub(crate) theta_err: Vec<f64>,
    pub(crate) failures: usize,
}

pub(crate) fn run(
    env: &Environment,
    seed: u64,
    pairs: &[Pair],
    weather: &Weather,
    pipeline: &mut Pipeline,
) -> Outcome {
    let camera = Camera::default();
    let renderer = Renderer::new(env, seed).expect("renderer");
    let mut out = Outcome {
        ln_ratio: Vec::new(),
        theta_err: Vec::new(),
        failures: 0,
    };
    for p in pairs {
        let a = renderer
            .render(&camera, &p.pred, weather)
            .expect("render pred");
        let b = renderer
            .render(&camera, &p.cur, weather)
            .expect("render cur");
        let altitude = renderer.altitude_above_ground(&camera, &p.pred);
        let headings = Headings {
            pred_rad: p.pred.heading_rad,
            cur_rad: p.cur.heading_rad,
        };
        match pipeline.estimate(a.view(), b.view(), &camera, altitude, headings) {
            Ok(e) => {
                assert!(
                    e.r.is_finite() && e.theta.is_finite() && e.r > 0.0,
                    "non-finite or non-positive estimate {e:?}"
                );
                out.ln_ratio.push((e.r / p.dx.hypot(p.dy)).ln());
                out.theta_err.push(wrap_pi(e.theta - p.dy.atan2(p.dx)));
            }
            Err(_) => out.failures += 1,
        }
    }
    out
}

/// The nearest-rank quantile: the smallest value that at least a fraction `p` of `v` do not
/// exceed (the definition `a_p` and `θ_b,p` use).
pub(crate) fn quantile(v: &[f64], p: f64) -> f64 {
    assert!(!v.is_empty(), "no successful estimates");
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = (p * s.len() as f64).ceil() as usize;
    s[rank.clamp(1, s.len()) - 1]
}
