//! Fog degrades perception as in the paper: the failure rate rises with the fog level, from
//! (almost) none when clear to most pairs at 0.05 (measured on these 10 pairs at HEAD:
//! 0 %, 0 %, 20 %, 70 % at fog 0, 0.02, 0.035, 0.05; the issue's "almost no matched
//! features at 0.05" would need a steeper fog scale).

mod common;

use vision::{Environment, Pipeline, PipelineOptions, Weather};

#[test]
fn the_failure_rate_rises_with_fog() {
    let pairs = common::random_pairs(5, 10, 2.0, 10.0, 12.0);
    let mut pipeline = Pipeline::new(&PipelineOptions::default()).expect("pipeline");
    let mut rates = Vec::new();
    for fog in [0.0, 0.02, 0.035, 0.05] {
        let out = common::run(
            &Environment::Neighborhood,
            5,
            &pairs,
            &Weather::with_fog(fog),
            &mut pipeline,
        );
        rates.push((fog, out.failures as f64 / pairs.len() as f64));
    }
    eprintln!("failure rate by fog: {rates:?}");
    for w in rates.windows(2) {
        assert!(
            w[1].1 >= w[0].1,
            "failure rate fell from {:?} to {:?}",
            w[0],
            w[1]
        );
    }
    assert!(
        rates[0].1 <= 0.1,
        "clear weather fails too often: {:?}",
        rates[0]
    );
    assert!(
        rates[3].1 >= 0.5,
        "fog 0.05 still succeeds too often: {:?}",
        rates[3]
    );
    assert!(
        rates[3].1 >= rates[0].1 + 0.4,
        "fog barely changes the failure rate: {rates:?}"
    );
}
