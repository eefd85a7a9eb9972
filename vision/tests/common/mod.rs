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

/// Outcome of running the pipeline over pairs: relative errors of r, absolute errors of θ
/// (radians), and the number of failures.
pub(crate) struct Outcome {
    pub(crate) r_rel: Vec<f64>,
    pub(crate) theta_abs: Vec<f64>,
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
        r_rel: Vec::new(),
        theta_abs: Vec::new(),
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
                    e.r.is_finite() && e.theta.is_finite(),
                    "non-finite estimate {e:?}"
                );
                let r = p.dx.hypot(p.dy);
                out.r_rel.push((e.r - r).abs() / r);
                out.theta_abs
                    .push(wrap_pi(e.theta - p.dy.atan2(p.dx)).abs());
            }
            Err(_) => out.failures += 1,
        }
    }
    out
}

pub(crate) fn median(v: &[f64]) -> f64 {
    assert!(!v.is_empty(), "no successful estimates");
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}
