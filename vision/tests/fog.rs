//! Fog degrades perception as in the paper, in every procedural environment: at 12 m altitude
//! and separations of 2 to 10 m, fog 0.01 (visibility ≈ 625 m) barely changes anything, the
//! failure rate never falls as the fog thickens over 0, 0.01, 0.02, 0.03, 0.05, and at 0.05
//! (dense fog, visibility 25 m) almost no features match: at least 90 % of the pairs fail and
//! the median inlier count (a failure counts as 0) is at most 10 % of the clear-weather one.
//!
//! This test (10 pairs per environment) measured, failures / median inliers at fog 0, 0.01,
//! 0.02, 0.03, 0.05: neighborhood 0/245, 0/225, 0/144, 0/47, 10/0; mountains 0/620, 0/581,
//! 0/386, 1/40, 10/0; karst 0/116, 0/86, 0/34, 9/0, 10/0.
//! A release sweep of 20 independent pairs per environment gave, failures / median inliers at
//! fog 0, 0.01, 0.02, 0.03, 0.04, 0.05: neighborhood 0/429, 0/335, 0/230, 0/87, 8/21, 20/0;
//! mountains 0/433, 0/416, 0/244, 8/35, 20/0, 20/0; karst 0/79, 0/58, 0/26, 17/0, 20/0, 20/0.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use vision::{Camera, Environment, Headings, Pipeline, PipelineOptions, Pose, Renderer, Weather};

const FOGS: [f64; 5] = [0.0, 0.01, 0.02, 0.03, 0.05];
const PAIRS: usize = 10;

/// `PAIRS + 1` poses at 12 m with one heading, each 2 to 10 m from the previous one in a random
/// direction: consecutive poses make the pairs (each frame serves two pairs, which halves the
/// rendering in the debug build).
fn chain(seed: u64) -> Vec<Pose> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let (mut x, mut y) = (rng.random_range(-15.0..15.0), rng.random_range(-15.0..15.0));
    let mut poses = vec![Pose::new(x, y, 12.0, heading)];
    for _ in 0..PAIRS {
        let d = rng.random_range(2.0..10.0);
        // Drift back towards the origin so the chain stays over the same few tiles.
        let b = rng.random_range(0.0..std::f64::consts::TAU);
        let (dx, dy) = (d * b.cos() - 0.2 * x, d * b.sin() - 0.2 * y);
        let k = d / dx.hypot(dy);
        (x, y) = (x + k * dx, y + k * dy);
        poses.push(Pose::new(x, y, 12.0, heading));
    }
    poses
}

/// Per fog level: (failures, median inliers with a failure counted as 0).
fn sweep(env: &Environment, seed: u64) -> Vec<(usize, usize)> {
    let poses = chain(seed);
    let mut pipeline = Pipeline::new(&PipelineOptions::default()).expect("pipeline");
    let camera = Camera::default();
    let renderer = Renderer::new(env, seed).expect("renderer");
    FOGS.iter()
        .map(|&fog| {
            let weather = Weather::with_fog(fog);
            let frames: Vec<_> = poses
                .iter()
                .map(|p| renderer.render(&camera, p, &weather).expect("render"))
                .collect();
            let mut inliers: Vec<usize> = (0..PAIRS)
                .map(|k| {
                    let (pred, cur) = (&poses[k], &poses[k + 1]);
                    let d = (cur.x - pred.x).hypot(cur.y - pred.y);
                    assert!((2.0..=10.0).contains(&d), "separation {d}");
                    let altitude = renderer.altitude_above_ground(&camera, pred);
                    let headings = Headings {
                        pred_rad: pred.heading_rad,
                        cur_rad: cur.heading_rad,
                    };
                    let (a, b) = (frames[k].view(), frames[k + 1].view());
                    pipeline
                        .estimate(a, b, &camera, altitude, headings)
                        .map_or(0, |e| e.diagnostics.inliers)
                })
                .collect();
            let failures = inliers.iter().filter(|&&n| n == 0).count();
            inliers.sort_unstable();
            (failures, inliers[inliers.len() / 2])
        })
        .collect()
}

fn check(env: Environment, seed: u64) {
    let out = sweep(&env, seed);
    for (fog, (failures, inliers)) in FOGS.iter().zip(&out) {
        eprintln!("{env} fog {fog}: {failures}/{PAIRS} failed, median inliers {inliers}");
    }
    let (clear_failures, clear_inliers) = out[0];
    assert!(
        clear_failures <= 1,
        "{env}: {clear_failures}/{PAIRS} pairs fail without fog"
    );
    let (light_failures, light_inliers) = out[1];
    assert!(
        light_failures <= clear_failures + 1 && 2 * light_inliers >= clear_inliers,
        "{env}: fog 0.01 is more than a small effect: {light_failures} failures, \
         median inliers {light_inliers} against {clear_inliers} when clear"
    );
    for (k, w) in out.windows(2).enumerate() {
        assert!(
            w[1].0 + 1 >= w[0].0,
            "{env}: failures fell from {} at fog {} to {} at fog {}",
            w[0].0,
            FOGS[k],
            w[1].0,
            FOGS[k + 1]
        );
    }
    let (dense_failures, dense_inliers) = out[FOGS.len() - 1];
    assert!(
        10 * dense_failures >= 9 * PAIRS,
        "{env}: only {dense_failures}/{PAIRS} pairs fail at fog 0.05"
    );
    assert!(
        10 * dense_inliers <= clear_inliers,
        "{env}: median inliers {dense_inliers} at fog 0.05 exceed 10 % of {clear_inliers}"
    );
}

#[test]
fn fog_takes_neighborhood_from_no_effect_to_almost_no_matches() {
    check(Environment::Neighborhood, 5);
}

#[test]
fn fog_takes_mountains_from_no_effect_to_almost_no_matches() {
    check(Environment::Mountains, 6);
}

#[test]
fn fog_takes_karst_from_no_effect_to_almost_no_matches() {
    check(Environment::Karst, 7);
}
