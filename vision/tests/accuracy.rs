//! Accuracy on rendered pairs against the perception contract of the default quantizer
//! (a = 1.25, M = 16: `|ln(r̂/r)| <= ½ ln a = 0.1116` and `|Δθ| <= θ_b / 2 = 11.25°`), in every
//! environment (the three procedural ones and the orthophoto `aero1.jpg`), at 2 to 10 m and at
//! 10 to 20 m separation (12 m altitude, d_max = 20 m), clear and in light fog (0.01).
//!
//! The contract lives on the 90 and 99 % quantiles of the errors (DESIGN.md §1:
//! `a_p = exp(2 · quantile_p |ln(r̂/r)|)`, `θ_b,p = 2 · quantile_p |Δθ|`), so each case checks,
//! besides the number of failed estimates and of estimates outside the contract, the median,
//! the 90 % and the 99 % quantile (the largest of 16) of `|ln(r̂/r)|` and `|Δθ|` over every
//! estimate, those outside the contract included (a tail taken over the estimates inside alone
//! could never exceed the contract's edge). Each bound is about three times what this test measured
//! (debug build, the figures are in a comment next to it), so a regression of a few times
//! fails; a gross outlier (an estimate outside the contract) is counted, never averaged away.
//! The measured figures read: failed pairs, estimates outside the contract; the 50, 90 and 99 %
//! quantiles of `|ln(r̂/r)|` in per cent, then of `|Δθ|` in degrees.
//!
//! At 10 to 20 m the two 24 × 18 m footprints overlap little or not at all, so a third to a half
//! of the pairs fail (measured 5 to 7 of 16; at most 8 allowed); what is estimated must still
//! meet the contract. Karst has gross outliers at 2 to 10 m (two of 16 clear, one in fog: the
//! forest canopy's repeated texture gives a consistent wrong match); they are counted at the
//! measured number, so one more fails.

mod common;

use common::quantile;
use vision::{Detector, Environment, Matcher, Pipeline, PipelineOptions, Weather};

/// OpenCV's aerial photograph (Debian package `opencv-doc`), 640×480 px.
const AERO1: &str = "/usr/share/doc/opencv-doc/examples/data/aero1.jpg";

/// `aero1.jpg` as the ground, 8 cm per pixel (51 × 38 m, mirrored beyond its edges).
fn orthophoto() -> Environment {
    Environment::Image {
        path: AERO1.into(),
        metres_per_pixel: 0.08,
    }
}

/// What a case may not exceed. Errors in per cent of `ln(r̂/r)` (≈ relative error of r) and
/// degrees.
struct Bounds {
    failures: usize,
    outside_contract: usize,
    r: [f64; 3],
    theta: [f64; 3],
}

const QUANTILES: [f64; 3] = [0.5, 0.9, 0.99];

fn check(
    env: Environment,
    seed: u64,
    n: usize,
    (d_min, d_max): (f64, f64),
    weather: &Weather,
    options: &PipelineOptions,
    bounds: &Bounds,
) {
    let pairs = common::random_pairs(seed, n, d_min, d_max, 12.0);
    let mut pipeline = Pipeline::new(options).expect("pipeline");
    let out = common::run(&env, seed, &pairs, weather, &mut pipeline);
    let (half_ln_a, half_sector) = (0.5 * 1.25f64.ln(), std::f64::consts::PI / 16.0);
    // The quantiles are over every estimate, those outside the contract included: an outlier
    // is counted and it moves the tail (over the ones inside alone, a bound at the contract's
    // edge could never fail).
    let r: Vec<f64> = out.ln_ratio.iter().map(|l| 100.0 * l.abs()).collect();
    let theta: Vec<f64> = out.theta_err.iter().map(|t| t.abs().to_degrees()).collect();
    let outside = out
        .ln_ratio
        .iter()
        .zip(&out.theta_err)
        .filter(|(l, t)| !(l.abs() <= half_ln_a && t.abs() <= half_sector))
        .count();
    let what = format!(
        "{env} at {d_min}-{d_max} m, fog {}, {:?}",
        weather.fog, options.detector
    );
    let rq = QUANTILES.map(|p| quantile(&r, p));
    let tq = QUANTILES.map(|p| quantile(&theta, p));
    eprintln!(
        "{what}: {} of {n} failed, {outside} outside the contract; |ln(r̂/r)| % q50/q90/q99 {:.3} {:.3} {:.3}; |Δθ|° {:.4} {:.4} {:.4}",
        out.failures, rq[0], rq[1], rq[2], tq[0], tq[1], tq[2]
    );
    assert!(
        out.failures <= bounds.failures,
        "{what}: {} of {n} pairs failed, at most {} allowed",
        out.failures,
        bounds.failures
    );
    assert!(
        outside <= bounds.outside_contract,
        "{what}: {outside} estimates outside the contract (ln errors {:?}, θ errors {:?}), at most {} allowed",
        out.ln_ratio,
        out.theta_err,
        bounds.outside_contract
    );
    for k in 0..3 {
        assert!(
            rq[k] < bounds.r[k],
            "{what}: the {} % quantile of |ln(r̂/r)| is {:.3} %, bound {} %",
            100.0 * QUANTILES[k],
            rq[k],
            bounds.r[k]
        );
        assert!(
            tq[k] < bounds.theta[k],
            "{what}: the {} % quantile of |Δθ| is {:.4}°, bound {}°",
            100.0 * QUANTILES[k],
            tq[k],
            bounds.theta[k]
        );
    }
}

fn clear() -> Weather {
    Weather::default()
}

fn light_fog() -> Weather {
    Weather::with_fog(0.01)
}

const NEAR: (f64, f64) = (2.0, 10.0);
const FAR: (f64, f64) = (10.0, 20.0);

#[test]
fn neighborhood_pairs_at_2_to_10_m_are_estimated_with_a_tight_tail() {
    // Measured: 0 failed, 0 outside; |ln| % 0.066 0.200 0.213; |Δθ|° 0.0203 0.0818 0.1297.
    let b = Bounds {
        failures: 0,
        outside_contract: 0,
        r: [0.2, 0.6, 0.65],
        theta: [0.06, 0.25, 0.4],
    };
    check(
        Environment::Neighborhood,
        11,
        16,
        NEAR,
        &clear(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn mountain_pairs_at_2_to_10_m_are_estimated_with_a_tight_tail() {
    // Measured: 0 failed, 0 outside; |ln| % 0.279 1.723 2.058; |Δθ|° 0.0520 0.1241 0.1438.
    let b = Bounds {
        failures: 0,
        outside_contract: 0,
        r: [0.85, 5.2, 6.2],
        theta: [0.16, 0.38, 0.45],
    };
    check(
        Environment::Mountains,
        12,
        16,
        NEAR,
        &clear(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn karst_pairs_at_2_to_10_m_are_estimated_with_a_tight_tail_but_two_gross_outliers() {
    // Measured over every estimate: 0 failed, 2 outside (r 9.59 m seen as 15.38 m, 9.81 m as
    // 6.32 m); |ln| % 0.137 44.010 47.251 (the two largest of 16 are the outliers); |Δθ|° 0.0281
    // 0.1417 0.1447. The outliers' tail is held at 1.2 times its measured size, the rest at
    // about three times.
    let b = Bounds {
        failures: 0,
        outside_contract: 2,
        r: [0.42, 53.0, 57.0],
        theta: [0.09, 0.43, 0.45],
    };
    check(
        Environment::Karst,
        13,
        16,
        NEAR,
        &clear(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn orthophoto_pairs_at_2_to_10_m_are_estimated_with_a_tight_tail() {
    // Measured: 0 failed, 0 outside; |ln| % 0.041 0.279 0.489; |Δθ|° 0.0177 0.0785 0.3098.
    let b = Bounds {
        failures: 0,
        outside_contract: 0,
        r: [0.13, 0.85, 1.5],
        theta: [0.055, 0.24, 0.93],
    };
    check(
        orthophoto(),
        14,
        16,
        NEAR,
        &clear(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn neighborhood_pairs_at_10_to_20_m_fail_often_but_meet_the_contract_when_estimated() {
    // Measured: 5 failed, 0 outside; |ln| % 0.123 0.275 0.360; |Δθ|° 0.0077 0.0186 0.0236.
    let b = Bounds {
        failures: 8,
        outside_contract: 0,
        r: [0.37, 0.83, 1.1],
        theta: [0.025, 0.056, 0.071],
    };
    check(
        Environment::Neighborhood,
        31,
        16,
        FAR,
        &clear(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn mountain_pairs_at_10_to_20_m_fail_often_and_carry_a_scale_error_of_a_few_percent() {
    // Measured: 7 failed, 0 outside; |ln| % 4.279 10.631 10.631; |Δθ|° 0.0131 0.0216 0.0216. The
    // radial tail is 5 % inside the contract's 11.16 %, so the contract is its bound; the median
    // gets twice the measured value.
    let b = Bounds {
        failures: 8,
        outside_contract: 0,
        r: [8.6, 11.16, 11.16],
        theta: [0.04, 0.065, 0.065],
    };
    check(
        Environment::Mountains,
        32,
        16,
        FAR,
        &clear(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn karst_pairs_at_10_to_20_m_fail_often_but_meet_the_contract_when_estimated() {
    // Measured: 7 failed, 0 outside; |ln| % 0.268 0.995 0.995; |Δθ|° 0.0267 0.1077 0.1077.
    let b = Bounds {
        failures: 8,
        outside_contract: 0,
        r: [0.8, 3.0, 3.0],
        theta: [0.08, 0.33, 0.33],
    };
    check(
        Environment::Karst,
        33,
        16,
        FAR,
        &clear(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn orthophoto_pairs_at_10_to_20_m_fail_often_but_meet_the_contract_when_estimated() {
    // Measured: 5 failed, 0 outside; |ln| % 0.078 0.300 0.478; |Δθ|° 0.0190 0.0519 0.0669.
    let b = Bounds {
        failures: 8,
        outside_contract: 0,
        r: [0.24, 0.9, 1.5],
        theta: [0.057, 0.16, 0.2],
    };
    check(
        orthophoto(),
        34,
        16,
        FAR,
        &clear(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn neighborhood_pairs_in_light_fog_are_estimated_with_a_tight_tail() {
    // Measured: 0 failed, 0 outside; |ln| % 0.053 0.163 0.289; |Δθ|° 0.0173 0.0632 0.0698.
    let b = Bounds {
        failures: 0,
        outside_contract: 0,
        r: [0.16, 0.49, 0.87],
        theta: [0.052, 0.19, 0.21],
    };
    check(
        Environment::Neighborhood,
        41,
        16,
        NEAR,
        &light_fog(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn mountain_pairs_in_light_fog_are_estimated_with_a_tight_tail() {
    // Measured: 0 failed, 0 outside; |ln| % 1.079 1.987 3.848; |Δθ|° 0.0287 0.0588 0.0669. Three
    // times the radial q99 would pass the contract's 11.16 %: that is its bound.
    let b = Bounds {
        failures: 0,
        outside_contract: 0,
        r: [3.3, 6.0, 11.16],
        theta: [0.087, 0.18, 0.2],
    };
    check(
        Environment::Mountains,
        42,
        16,
        NEAR,
        &light_fog(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn karst_pairs_in_light_fog_are_estimated_with_a_tight_tail_but_one_gross_outlier() {
    // Measured over every estimate: 1 failed, 1 outside (r 9.56 m seen as 94.04 m); |ln| %
    // 0.118 0.622 228.606 (the largest of 15 is the outlier); |Δθ|° 0.0336 0.1214 0.2127. The
    // outlier's tail is held at 1.2 times its measured size, the rest at about three times.
    let b = Bounds {
        failures: 1,
        outside_contract: 1,
        r: [0.36, 1.9, 275.0],
        theta: [0.1, 0.37, 0.64],
    };
    check(
        Environment::Karst,
        43,
        16,
        NEAR,
        &light_fog(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn orthophoto_pairs_in_light_fog_are_estimated_with_a_tight_tail() {
    // Measured: 0 failed, 0 outside; |ln| % 0.077 0.260 0.277; |Δθ|° 0.0288 0.0576 0.1172.
    let b = Bounds {
        failures: 0,
        outside_contract: 0,
        r: [0.24, 0.78, 0.84],
        theta: [0.087, 0.18, 0.36],
    };
    check(
        orthophoto(),
        44,
        16,
        NEAR,
        &light_fog(),
        &PipelineOptions::default(),
        &b,
    );
}

#[test]
fn sift_with_flann_meets_the_contract_with_a_tight_tail_in_the_neighborhood() {
    let opts = PipelineOptions {
        matcher: Matcher::Flann,
        ..PipelineOptions::with_detector(Detector::Sift)
    };
    // Measured: 0 of 8 failed, 0 outside; |ln| % 0.009 0.040 0.040; |Δθ|° 0.0017 0.0077 0.0077.
    let b = Bounds {
        failures: 0,
        outside_contract: 0,
        r: [0.027, 0.12, 0.12],
        theta: [0.0051, 0.023, 0.023],
    };
    check(Environment::Neighborhood, 21, 8, NEAR, &clear(), &opts, &b);
}

#[test]
fn akaze_with_flann_meets_the_contract_with_a_tight_tail_in_the_neighborhood() {
    let opts = PipelineOptions {
        matcher: Matcher::Flann,
        ..PipelineOptions::with_detector(Detector::Akaze)
    };
    // Measured: 0 of 8 failed, 0 outside; |ln| % 0.005 0.017 0.017; |Δθ|° 0.0006 0.0025 0.0025.
    let b = Bounds {
        failures: 0,
        outside_contract: 0,
        r: [0.015, 0.051, 0.051],
        theta: [0.0018, 0.0075, 0.0075],
    };
    check(Environment::Neighborhood, 21, 8, NEAR, &clear(), &opts, &b);
}
