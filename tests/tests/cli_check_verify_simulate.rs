//! End-to-end: the real `swarm` binary's `check`, `verify` and `simulate` on the shipped
//! examples and on broken scenarios.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")
}

fn swarm(args: &[&str]) -> Output {
    Command::new(swarm_e2e::bin("swarm"))
        .args(args)
        .output()
        .expect("the swarm binary starts")
}

fn example(name: &str) -> String {
    examples().join(name).display().to_string()
}

fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON object ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn check_calls_the_embedded_default_scenario_guaranteed() {
    let out = swarm(&["check"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("verdict    guaranteed"));
    let v = json(&swarm(&["check", "--json"]));
    assert_eq!(v["verdict"], "guaranteed");
    assert_eq!(v["reasons"].as_array().map(Vec::len), Some(0));
    assert_eq!(v["scenario"]["followers"], 8);
    // Δ = max(I(20) − I(2), M − 1) = max(13 − 3, 15) = 15, N = 8: Δ²/8 · N(N²−1)(N−1)/4.
    assert_eq!(v["theorem3"]["delta"], 15);
    assert_eq!(
        v["theorem3"]["bound_steps"],
        225.0 / 8.0 * (8.0 * 63.0 * 7.0) / 4.0
    );
    let theorems = v["theorems"].as_array().expect("theorems");
    let ids: Vec<&str> = theorems.iter().filter_map(|t| t["id"].as_str()).collect();
    assert_eq!(
        ids,
        [
            "targets_on_lattice",
            "target_safe",
            "theorem1_radial",
            "theorem1_angular_paper",
            "angular_sound",
            "theorem2_s0",
            "remark1_nonempty"
        ]
    );
    // Guaranteed: every required condition holds.
    assert!(
        theorems
            .iter()
            .all(|t| t["holds"] == true || t["required"] == false),
        "{theorems:?}"
    );
}

#[test]
fn the_formation_examples_are_guaranteed() {
    for name in [
        "line.toml",
        "v.toml",
        "circle.toml",
        "inside-guarantees.toml",
    ] {
        let out = swarm(&["check", "--json", &example(name)]);
        assert_eq!(out.status.code(), Some(0), "{name}: {}", stderr(&out));
        assert_eq!(json(&out)["verdict"], "guaranteed", "{name}");
    }
}

#[test]
fn the_angular_counterexample_is_not_guaranteed_and_never_converges() {
    let path = example("angular-counterexample.toml");
    let out = swarm(&["check", "--json", &path]);
    assert_eq!(out.status.code(), Some(1));
    let v = json(&out);
    assert_eq!(v["verdict"], "not-guaranteed");
    let paper = v["theorems"]
        .as_array()
        .and_then(|t| t.iter().find(|t| t["id"] == "theorem1_angular_paper"))
        .expect("the paper's angular condition is reported");
    assert_eq!(
        paper["holds"], true,
        "Σ z ≡ 0 (mod M) holds, yet it is not enough"
    );

    let out = swarm(&["verify", "--json", &path]);
    assert_eq!(out.status.code(), Some(1));
    let v = json(&out);
    assert_eq!(v["converges"], false);
    assert_eq!(v["target_reachable"], false);
    assert!(v["expected_steps"].is_null());

    let out = swarm(&[
        "simulate",
        "--json",
        "--trials",
        "5",
        "--max-steps",
        "500",
        &path,
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let v = json(&out);
    assert_eq!(v["outcomes"]["budget"], 5);
}

#[test]
fn verify_gives_the_exact_expectation_and_simulate_agrees_with_it() {
    let path = example("inside-guarantees.toml");
    let out = swarm(&["verify", "--json", &path]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let v = json(&out);
    assert_eq!(v["converges"], true);
    assert_eq!(v["safe"], true);
    let exact = v["expected_steps"].as_f64().expect("finite expectation");
    assert!(v["states"].as_u64().is_some_and(|s| s > 1));

    let out = swarm(&[
        "simulate", "--json", "--trials", "20000", "--seed", "99", &path,
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let s = json(&out);
    assert_eq!(s["seed"], 99);
    assert_eq!(s["outcomes"]["target"], 20000);
    let mean = s["mean_steps"].as_f64().expect("mean");
    let se = s["std_steps"].as_f64().expect("std") / 20000f64.sqrt();
    assert!(
        (mean - exact).abs() <= 5.0 * se,
        "mean {mean} exact {exact} se {se}"
    );
    assert!(s["steps_per_second"].as_f64().is_some_and(|x| x > 0.0));
    let trials = s["trials"].as_array().expect("per-trial list");
    assert_eq!(trials.len(), 20000);
    assert!(
        trials
            .iter()
            .all(|t| t["outcome"] == "target" && t["steps"].as_u64().is_some())
    );
}

#[test]
fn simulate_is_reproducible_from_the_recorded_seed() {
    let a = json(&swarm(&[
        "simulate", "--json", "--trials", "64", "--seed", "5",
    ]));
    let b = json(&swarm(&[
        "simulate",
        "--json",
        "--trials",
        "64",
        "--seed",
        "5",
        "--threads",
        "1",
    ]));
    assert_eq!(a["trials"], b["trials"]);
    assert_eq!(a["seed"], 5);
}

#[test]
fn an_empty_s0_is_accepted_and_check_says_so() {
    let out = swarm(&["check", &example("coarse-quantizer.toml")]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("S_0 IS EMPTY"));
}

fn broken(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write the scenario");
    p.display().to_string()
}

#[test]
fn broken_scenarios_exit_with_code_2_and_name_the_key() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cases = [
        (
            "step.toml",
            "[quantizer]\nstep_radius = 0.9\n",
            "quantizer.step_radius",
        ),
        (
            "unknown.toml",
            "[quantizer]\nstep_radus = 1.5\n",
            "step_radus",
        ),
        (
            "type.toml",
            "[swarm]\nfollowers = \"eight\"\n",
            "swarm.followers",
        ),
        (
            "omega.toml",
            "[quantizer]\nomega = 0.8\n",
            "quantizer.omega",
        ),
        (
            "safety.toml",
            "[safety]\nd_min = 5.0\nd_max = 3.0\n",
            "safety.d_max",
        ),
        (
            "empirical.toml",
            "[perception]\nmodel = \"empirical\"\n",
            "perception.file",
        ),
        (
            "shape.toml",
            "[formation]\nshape = \"square\"\n",
            "formation.shape",
        ),
        (
            "targets.toml",
            "[swarm]\nfollowers = 3\n[formation]\ntargets = [{ k = 1, s = 0 }]\n",
            "formation.targets",
        ),
        ("syntax.toml", "[quantizer\n", "syntax.toml"),
    ];
    for (file, text, key) in cases {
        let path = broken(dir.path(), file, text);
        for cmd in ["check", "verify", "simulate"] {
            let out = swarm(&[cmd, &path]);
            assert_eq!(out.status.code(), Some(2), "{cmd} {file}: {}", stderr(&out));
            let err = stderr(&out);
            assert!(
                err.contains(key),
                "{cmd} {file}: stderr does not name {key}: {err}"
            );
            assert!(
                err.contains(file),
                "{cmd} {file}: stderr does not name the file: {err}"
            );
            assert!(!err.contains("panicked"), "{cmd} {file}: {err}");
        }
    }
    let out = swarm(&["check", "/nonexistent/scenario.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("/nonexistent/scenario.toml"));
}

#[test]
fn verify_refuses_a_state_space_over_the_limit() {
    let out = swarm(&["verify", "--max-states", "100"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("limit of 100 states"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn verify_over_a_box_finds_no_guaranteed_state_that_fails() {
    let path = example("angular-counterexample.toml");
    let out = swarm(&["verify", "--json", "--box", "3", &path]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let v = json(&out);
    assert_eq!(v["box"]["initial_states"], 7 * 7 * 8 * 8);
    assert!(v["box"]["guaranteed"].as_u64().is_some_and(|g| g > 0));
    assert_eq!(v["box"]["guaranteed_failing"], 0);
    // Under `paper` most of the box does not converge: the comparison is not vacuous.
    assert!(
        v["box"]["converging"]
            .as_u64()
            .is_some_and(|c| c < 7 * 7 * 8 * 8)
    );
}
