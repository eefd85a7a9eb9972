//! Accuracy on rendered pairs without fog at 2 to 10 m separation: in every environment the
//! median relative error of r is under 2 % and the median error of θ under 1°.

mod common;

use vision::{Environment, Pipeline, PipelineOptions, Weather};

fn check(env: Environment, seed: u64) {
    let pairs = common::random_pairs(seed, 16, 2.0, 10.0, 12.0);
    let mut pipeline = Pipeline::new(&PipelineOptions::default()).expect("pipeline");
    let out = common::run(&env, seed, &pairs, &Weather::default(), &mut pipeline);
    let (r, t) = (
        common::median(&out.r_rel),
        common::median(&out.theta_abs).to_degrees(),
    );
    eprintln!(
        "{env}: median |Δr|/r = {:.3} %, median |Δθ| = {t:.3}°, failures {}/{}",
        100.0 * r,
        out.failures,
        pairs.len()
    );
    assert!(
        out.failures <= pairs.len() / 4,
        "{env}: {} of {} pairs failed",
        out.failures,
        pairs.len()
    );
    assert!(
        r < 0.02,
        "{env}: median relative error of r is {:.2} %",
        100.0 * r
    );
    assert!(t < 1.0, "{env}: median error of θ is {t:.3}°");
}

#[test]
fn neighborhood_pairs_are_estimated_within_two_percent_and_one_degree() {
    check(Environment::Neighborhood, 11);
}

#[test]
fn mountain_pairs_are_estimated_within_two_percent_and_one_degree() {
    check(Environment::Mountains, 12);
}

#[test]
fn karst_pairs_are_estimated_within_two_percent_and_one_degree() {
    check(Environment::Karst, 13);
}

#[test]
fn sift_and_akaze_with_flann_also_meet_the_accuracy_bound_in_the_neighborhood() {
    for detector in [vision::Detector::Sift, vision::Detector::Akaze] {
        let pairs = common::random_pairs(21, 8, 2.0, 10.0, 12.0);
        let opts = PipelineOptions {
            matcher: vision::Matcher::Flann,
            ..PipelineOptions::with_detector(detector)
        };
        let mut pipeline = Pipeline::new(&opts).expect("pipeline");
        let out = common::run(
            &Environment::Neighborhood,
            21,
            &pairs,
            &Weather::default(),
            &mut pipeline,
        );
        let (r, t) = (
            common::median(&out.r_rel),
            common::median(&out.theta_abs).to_degrees(),
        );
        assert!(
            r < 0.02 && t < 1.0,
            "{detector:?}: median r error {:.2} %, θ error {t:.2}°",
            100.0 * r
        );
    }
}
