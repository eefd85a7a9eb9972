//! Golden seeded runs: every scenario in `tests/golden/*.toml` is launched with the real
//! binaries, and its `rounds.jsonl` must match the `tests/golden/<name>.jsonl` recorded from the
//! build before the architecture refactor: the same pairs, the same cells (perceived, true and
//! new), the same contract verdicts, misses, skips, `z` and convergence, and the same true
//! positions before and after each move (to 1e-9 m: the refactor may add the same
//! displacements in another order).
//!
//! Two exceptions, both consequences of that 1e-15 m noise, not of a change of behaviour:
//! - `clearance.min_any_pair` names one pair at the smallest distance; when several pairs are
//!   equally close (a line formation on the lattice), the noise decides which is named, so the
//!   pair is compared through its distance `min_any` only.
//! - A `vision` estimate comes from rendered pixels: a camera 1e-15 m elsewhere can flip the
//!   rounding of a pixel, which moves ORB features and the estimate by up to millimetres, so
//!   `vision` estimates are compared to [`VISION_ESTIMATE_TOLERANCE_M`] (their cells, contract
//!   verdicts and everything else still exactly).
//!
//! The test only compares. To record the files again (only when a change of behaviour is
//! intended and said in the commit): `cargo run -p swarm-e2e --bin golden-record [NAME ...]`.

use serde_json::Value;
use swarm_e2e::WALL_CLOCK_KEYS;

/// Floats (metres, seconds) may differ by this much, absolute plus relative.
const TOLERANCE: f64 = 1e-9;

/// How far a `vision` estimate may move (metres) between builds (see the module docs).
const VISION_ESTIMATE_TOLERANCE_M: f64 = 0.02;

/// What a comparison tolerates.
#[derive(Clone, Copy)]
struct Tolerance {
    /// For floats under a `perceived` key, absolute (metres).
    perceived: f64,
}

const EXACT: Tolerance = Tolerance {
    perceived: TOLERANCE,
};

/// Compares `got` with `want` at `path`: integers, booleans, strings and nulls exactly, floats
/// to [`TOLERANCE`]; every difference is pushed to `diffs`.
fn compare(path: &str, got: &Value, want: &Value, diffs: &mut Vec<String>) {
    compare_with(path, got, want, EXACT, diffs);
}

/// [`compare`] with the tolerance `tol` for estimates (see the module docs; `min_any_pair` is
/// compared through `min_any`).
fn compare_with(path: &str, got: &Value, want: &Value, tol: Tolerance, diffs: &mut Vec<String>) {
    match (got, want) {
        (Value::Number(g), Value::Number(w)) if g.is_f64() || w.is_f64() => {
            let (g, w) = (
                g.as_f64().unwrap_or(f64::NAN),
                w.as_f64().unwrap_or(f64::NAN),
            );
            let limit = if path.contains(".perceived[") {
                tol.perceived
            } else {
                TOLERANCE * (1.0 + w.abs())
            };
            if (g - w).abs() > limit || g.is_nan() != w.is_nan() {
                diffs.push(format!("{path}: {g} != golden {w}"));
            }
        }
        (Value::Object(g), Value::Object(w)) => {
            for k in w.keys().chain(g.keys().filter(|k| !w.contains_key(*k))) {
                if WALL_CLOCK_KEYS.contains(&k.as_str()) || k == "min_any_pair" {
                    continue;
                }
                match (g.get(k), w.get(k)) {
                    (Some(a), Some(b)) => compare_with(&format!("{path}.{k}"), a, b, tol, diffs),
                    (None, Some(_)) => diffs.push(format!("{path}.{k}: missing")),
                    (Some(_), None) => diffs.push(format!("{path}.{k}: not in the golden file")),
                    (None, None) => {}
                }
            }
        }
        (Value::Array(g), Value::Array(w)) => {
            if g.len() != w.len() {
                diffs.push(format!("{path}: {} elements, golden {}", g.len(), w.len()));
            }
            for (i, (a, b)) in g.iter().zip(w).enumerate() {
                compare_with(&format!("{path}[{i}]"), a, b, tol, diffs);
            }
        }
        (g, w) if g == w => {}
        (g, w) => diffs.push(format!("{path}: {g} != golden {w}")),
    }
}

/// Launches `tests/golden/<name>.toml` and compares its rounds with `<name>.jsonl`.
fn golden(name: &str) {
    golden_with(name, name, &[], EXACT);
}

/// Launches `tests/golden/<scenario>.toml` with `extra` arguments and compares its rounds with
/// `tests/golden/<name>.jsonl`. It never records: `golden-record` does.
fn golden_with(name: &str, scenario: &str, extra: &[&str], tol: Tolerance) {
    let got = swarm_e2e::golden::launch(name, scenario, extra);
    let want = swarm_e2e::golden::recorded(name);
    let mut diffs = Vec::new();
    compare_with(
        "rounds",
        &Value::from(got),
        &Value::from(want),
        tol,
        &mut diffs,
    );
    assert!(
        diffs.is_empty(),
        "{name}: {} differences from tests/golden/{name}.jsonl, the first:\n{}",
        diffs.len(),
        diffs[..diffs.len().min(20)].join("\n")
    );
}

#[test]
fn every_golden_case_is_compared_by_a_test_and_has_its_file() {
    // The recorder's cases are the test's: a case added to one is not missed by the other.
    let tested = [
        "exact",
        "contract",
        "lognormal",
        "lognormal-move-from-estimate",
        "dropout",
        "vision",
        "v",
        "circle",
    ];
    let cases: Vec<&str> = swarm_e2e::golden::CASES.iter().map(|c| c.name).collect();
    assert_eq!(cases, tested);
    for c in swarm_e2e::golden::CASES {
        assert!(
            !swarm_e2e::golden::recorded(c.name).is_empty(),
            "{}",
            c.name
        );
    }
}

#[test]
fn exact_perception_records_the_golden_rounds() {
    golden("exact");
}

#[test]
fn contract_perception_records_the_golden_rounds() {
    golden("contract");
}

#[test]
fn lognormal_perception_records_the_golden_rounds() {
    golden("lognormal");
}

#[test]
fn moving_from_the_estimate_records_the_golden_rounds() {
    golden_with(
        "lognormal-move-from-estimate",
        "lognormal",
        &["--move-from", "estimate"],
        EXACT,
    );
}

#[test]
fn stopping_at_the_first_unsafe_round_changes_nothing_inside_the_guarantees() {
    golden_with("contract", "contract-stop", &[], EXACT);
}

#[test]
fn dropout_records_the_golden_rounds() {
    golden("dropout");
}

#[test]
fn vision_perception_records_the_golden_rounds() {
    let tol = Tolerance {
        perceived: VISION_ESTIMATE_TOLERANCE_M,
    };
    golden_with("vision", "vision", &[], tol);
}

#[test]
fn the_v_example_records_the_golden_rounds() {
    golden("v");
}

#[test]
fn the_circle_example_records_the_golden_rounds() {
    golden("circle");
}

#[test]
fn the_comparison_finds_a_moved_position_and_a_changed_cell() {
    let want: Value = serde_json::json!([{"pair": [1, 2], "movers": [{"new_cell": {"k": 3, "s": 4},
        "true_after": [1.0, 2.0]}], "wall_time_s": 1.0}]);
    let mut same = Vec::new();
    let mut timed = want.clone();
    timed[0]["wall_time_s"] = Value::from(9.0);
    compare("r", &timed, &want, &mut same);
    assert_eq!(same, Vec::<String>::new());
    let mut got = want.clone();
    got[0]["movers"][0]["true_after"][1] = Value::from(2.0 + 1e-6);
    got[0]["movers"][0]["new_cell"]["s"] = Value::from(5);
    let mut diffs = Vec::new();
    compare("r", &got, &want, &mut diffs);
    assert_eq!(diffs.len(), 2, "{diffs:?}");
    // A vision estimate 1 cm off passes; 5 cm off, or a true position 1 cm off, does not.
    let want = serde_json::json!({"perceived": [4.0, 0.0], "true_before": [4.0, 0.0]});
    let vision = Tolerance {
        perceived: VISION_ESTIMATE_TOLERANCE_M,
    };
    let mut diffs = Vec::new();
    let near = serde_json::json!({"perceived": [4.01, 0.0], "true_before": [4.0, 0.0]});
    compare_with("m", &near, &want, vision, &mut diffs);
    assert_eq!(diffs, Vec::<String>::new());
    let far = serde_json::json!({"perceived": [4.05, 0.0], "true_before": [4.01, 0.0]});
    compare_with("m", &far, &want, vision, &mut diffs);
    assert_eq!(diffs.len(), 2, "{diffs:?}");
}
