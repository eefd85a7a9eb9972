//! The falsification campaign as a test (docs/model.md §7; `benchmarks/falsify.sh` runs
//! hundreds): random scenarios drawn by `swarm_e2e::falsify`, each with three seeds, and the
//! issue's own counterexamples (a straight chord that cuts inside `d_min`, a V whose
//! non-consecutive drones meet). Everything `swarm check` calls `guaranteed` is launched as
//! real processes and must converge with no safety and no contract violation; `swarm verify`
//! must agree on the small ones. The campaign must also guarantee and launch a fair number of
//! scenarios, so that it cannot pass by calling everything `not-guaranteed`.

use std::time::Duration;
use swarm_e2e::falsify::{Spec, Tally, Trial, campaign, trial};

const WATCHDOG: Duration = Duration::from_secs(600);

/// The issue's chord: `guaranteed` by the old check, and seeds 1, 3 and 4 fly a straight chord
/// 1.906 m from the predecessor (d_min = 2 m).
const CHORD: &str = "[swarm]\nfollowers = 3\nspeed_mps = 5.0\n[quantizer]\nstep_radius = 1.25\nsectors = 16\nomega = 0.6\n[safety]\nd_min = 2.0\nd_max = 20.0\n[formation]\nshape = \"explicit\"\ntargets = [{ k = 7, s = 0 }, { k = 7, s = 0 }, { k = 7, s = 0 }]\n[initial]\nkind = \"explicit\"\nz_radial = [-3, -2, 5]\nz_angular = [13, 3, 0]\n[perception]\nmodel = \"exact\"\n[motion]\npath = \"straight\"\n";

/// The issue's seven-line V: `guaranteed for the snapped targets` by the old check, and its
/// launch with seed 0 brought agents 1 and 3 within 0.068 m.
const V: &str = "[swarm]\nfollowers = 5\n[formation]\nshape = \"v\"\nspacing_m = 3.0\n";

fn fixed(index: usize, body: &str) -> Spec {
    Spec {
        index,
        followers: 0,
        shape: "fixed",
        path: "straight",
        schedule: "sequential",
        perception: "exact",
        delay_ms: 0.0,
        max_skew_ms: None,
        body: body.to_owned(),
    }
}

fn report(trials: &[Trial]) -> String {
    trials
        .iter()
        .filter(|t| t.failure.is_some())
        .map(|t| {
            format!(
                "scenario {} seed {}: {}\n{}",
                t.index,
                t.seed,
                t.failure.as_deref().unwrap_or(""),
                t.toml
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_issue_counterexamples_are_not_guaranteed_or_fly_clean() {
    let mut trials = Vec::new();
    for seed in [1, 2, 3, 4] {
        trials.push(trial(&fixed(1000, CHORD), seed, WATCHDOG));
    }
    for seed in [0, 1, 2] {
        trials.push(trial(&fixed(1001, V), seed, WATCHDOG));
    }
    assert!(
        trials.iter().all(|t| t.failure.is_none()),
        "false guarantees:\n{}",
        report(&trials)
    );
    // Both are refused, for the reason that matters.
    for t in &trials {
        assert_eq!(t.verdict, "not-guaranteed", "{t:?}");
    }
    assert!(
        trials[..4]
            .iter()
            .all(|t| t.failed_checks.iter().any(|c| c == "motion_consecutive"))
    );
    assert!(
        trials[4..]
            .iter()
            .all(|t| t.failed_checks.iter().any(|c| c == "motion_any_pair"))
    );
}

#[test]
fn every_guaranteed_random_scenario_flies_safe_and_converges() {
    let scenarios = 24;
    let trials = campaign(2026, scenarios, &[1, 2, 3], 2, WATCHDOG, &|_| {});
    let tally = Tally::of(scenarios, &trials);
    println!("{}", tally.table());
    assert_eq!(tally.false_guaranteed, 0, "{}", report(&trials));
    assert_eq!(tally.checked, 3 * scenarios);
    // Not vacuous: many are guaranteed and flown, some are refused, the verifier saw some.
    assert!(tally.guaranteed >= 20, "{tally:?}");
    assert!(tally.guaranteed < tally.checked, "{tally:?}");
    assert!(tally.verified >= 5, "{tally:?}");
}
