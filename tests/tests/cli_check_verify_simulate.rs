//! End-to-end: the real `swarm` binary's `check`, `verify` and `simulate` on the shipped
//! examples and on broken scenarios.

use std::path::Path;
use std::process::Command;
use swarm_e2e::cli::{example, json, stderr, swarm};

#[test]
fn check_calls_the_embedded_default_scenario_guaranteed() {
    let out = swarm(&["check"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("verdict    guaranteed"));
    let v = json(&swarm(&["check", "--json"]));
    assert_eq!(v["verdict"], "guaranteed");
    assert_eq!(v["reasons"].as_array().map(Vec::len), Some(0));
    assert_eq!(v["scenario"]["swarm"]["followers"], 8);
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
            "remark1_nonempty",
            "omega_ties",
            "motion_consecutive",
            "motion_any_pair",
            "capture_skew"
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
fn the_formation_examples_get_the_verdict_of_the_motion_they_fly() {
    for name in ["line.toml", "inside-guarantees.toml", "default.toml"] {
        let out = swarm(&["check", "--json", &example(name)]);
        assert_eq!(out.status.code(), Some(0), "{name}: {}", stderr(&out));
        assert_eq!(json(&out)["verdict"], "guaranteed", "{name}");
    }
    // The V and the circle keep consecutive drones safe, but two drones that are not
    // consecutive can meet (the V: exactly, in a reachable motion; the circle's last drone
    // closes the ring next to the leader): not guaranteed, and the reason says so.
    for name in ["v.toml", "circle.toml"] {
        let out = swarm(&["check", "--json", &example(name)]);
        assert_eq!(out.status.code(), Some(1), "{name}: {}", stderr(&out));
        let v = json(&out);
        assert_eq!(v["verdict"], "not-guaranteed", "{name}");
        assert_eq!(theorem(&v, "motion_consecutive")["holds"], true, "{name}");
        assert_eq!(theorem(&v, "motion_any_pair")["holds"], false, "{name}");
        assert!(
            v["reasons"].to_string().contains("not consecutive"),
            "{name}: {:#}",
            v["reasons"]
        );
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

/// A line scenario of three followers (`a = 1.25`, `M = 16`) with `d_min`, the spacing and
/// explicit radial index errors `z_r` (angular errors 0), written to a temp dir.
fn theorem_scenario(dir: &Path, d_min: f64, spacing: f64, z_r: [i64; 3]) -> String {
    let text = format!(
        "name = \"theorems\"\nseed = 1\n[swarm]\nfollowers = 3\n[quantizer]\nstep_radius = 1.25\n\
         sectors = 16\nomega = 0.6\n[safety]\nd_min = {d_min}\nd_max = 20.0\n[formation]\n\
         shape = \"line\"\nspacing_m = {spacing}\nheading_deg = 180.0\n[initial]\n\
         kind = \"explicit\"\nz_radial = {z_r:?}\nz_angular = [0, 0, 0]\n"
    );
    let p = dir.join(format!("s-{d_min}-{spacing}-{}.toml", z_r[0]));
    std::fs::write(&p, text).expect("write scenario");
    p.display().to_string()
}

fn theorem<'a>(v: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    v["theorems"]
        .as_array()
        .and_then(|t| t.iter().find(|t| t["id"] == id))
        .unwrap_or_else(|| panic!("no check {id}: {v:#}"))
}

/// `round(log_1.25 r)`, the radial index, computed here.
fn radial_index(r: f64) -> i64 {
    (r.ln() / 1.25f64.ln()).round() as i64
}

#[test]
fn targets_outside_the_safe_set_are_refused_by_check_naming_the_followers_and_bounds() {
    let dir = tempfile::tempdir().expect("tempdir");
    // 2 m snaps to 1.25^3 = 1.95 m < d_min; 22 m to 1.25^14 = 22.7 m > d_max; 5 m to 4.77 m.
    for (spacing, safe) in [(2.0, false), (22.0, false), (5.0, true)] {
        let p = theorem_scenario(dir.path(), 2.0, spacing, [0, 0, 0]);
        let out = swarm(&["check", "--json", &p]);
        let v = json(&out);
        let t = theorem(&v, "target_safe");
        assert_eq!(t["holds"], safe, "spacing {spacing}: {t}");
        assert_eq!(t["required"], true);
        let reason = "the target is not in the safe set: followers [1, 2, 3] have target radii outside (2, 20) m";
        let reasons: Vec<&str> = v["reasons"]
            .as_array()
            .expect("reasons")
            .iter()
            .filter_map(|r| r.as_str())
            .collect();
        assert_eq!(reasons.contains(&reason), !safe, "{reasons:?}");
        let want = if safe { "guaranteed" } else { "not-guaranteed" };
        assert_eq!(v["verdict"], want, "spacing {spacing}: {reasons:?}");
        assert_eq!(out.status.code(), Some(if safe { 0 } else { 1 }));
    }
    // The bound is open: a target radius exactly at d_min (1.25^4 = 2.44140625 m, exact in
    // binary) is outside the safe set, one a centimetre above d_min inside.
    for (d_min, safe) in [(2.44140625, false), (2.43, true)] {
        let p = theorem_scenario(dir.path(), d_min, 2.44140625, [0, 0, 0]);
        let v = json(&swarm(&["check", "--json", &p]));
        assert_eq!(theorem(&v, "target_safe")["holds"], safe, "d_min {d_min}");
    }
    // The text report says it too.
    let p = theorem_scenario(dir.path(), 2.0, 2.0, [0, 0, 0]);
    let out = swarm(&["check", &p]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("[FAIL] target y* in the safe set"), "{text}");
    assert!(text.contains("targets of followers [1, 2, 3] lie outside the safe set"));
}

#[test]
fn initial_radial_errors_at_the_open_ends_of_s0_are_refused_and_just_inside_accepted() {
    let dir = tempfile::tempdir().expect("tempdir");
    // S_0 = (I(d_min) - I(r*), I(d_max) - I(r*)) for the common target 5 m -> 1.25^7.
    let target = radial_index(5.0);
    let (lo, hi) = (radial_index(2.0) - target, radial_index(20.0) - target);
    assert_eq!((lo, hi), (-4, 6), "the scenario's S_0");
    let cases = [
        ([lo, 2, -lo - 2], false),
        ([lo + 1, 2, -lo - 3], true),
        ([hi, -3, 3 - hi], false),
        ([hi - 1, -3, 4 - hi], true),
    ];
    for (z, inside) in cases {
        assert_eq!(z.iter().sum::<i64>(), 0, "{z:?}: Theorem 1 holds");
        let p = theorem_scenario(dir.path(), 2.0, 5.0, z);
        let out = swarm(&["check", "--json", &p]);
        let v = json(&out);
        assert_eq!(v["s0_interval"], serde_json::json!([lo, hi]));
        let t = theorem(&v, "theorem2_s0");
        assert_eq!(t["holds"], inside, "z_r = {z:?}: {t}");
        let verdict = if inside {
            "guaranteed"
        } else {
            "not-guaranteed"
        };
        assert_eq!(v["verdict"], verdict, "z_r = {z:?}: {:#}", v["reasons"]);
        assert_eq!(out.status.code(), Some(if inside { 0 } else { 1 }));
        if !inside {
            let reason = format!(
                "Theorem 2 fails: radial errors of followers [1] lie outside S_0 = ({lo}, {hi})"
            );
            // The first reason is Theorem 2's; a cell on the edge of S_0 may also let a
            // straight chord cut inside d_min (a reason of its own).
            assert_eq!(v["reasons"][0], serde_json::json!(reason), "z_r = {z:?}");
        }
    }
}

#[test]
fn random_initial_states_are_drawn_strictly_inside_a_narrow_s0() {
    // d_min = 3.3 m, d_max = 7.5 m around targets at 1.25^7 = 4.77 m: S_0 = (-2, 2), so only
    // -1, 0, 1 are allowed; a wide spread would draw its ends if the open bounds were not kept.
    let dir = tempfile::tempdir().expect("tempdir");
    let target = radial_index(5.0);
    let (lo, hi) = (radial_index(3.3) - target, radial_index(7.5) - target);
    assert_eq!((lo, hi), (-2, 2));
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..12 {
        let text = format!(
            "name = \"s0\"\nseed = {seed}\n[swarm]\nfollowers = 4\n[quantizer]\nstep_radius = 1.25\n\
             sectors = 16\nomega = 0.6\n[safety]\nd_min = 3.3\nd_max = 7.5\n[formation]\n\
             shape = \"line\"\nspacing_m = 5.0\nheading_deg = 180.0\n[initial]\n\
             kind = \"random\"\nradial_spread = 6\n"
        );
        let p = dir.path().join(format!("r{seed}.toml"));
        std::fs::write(&p, text).expect("write");
        let v = json(&swarm(&["check", "--json", &p.display().to_string()]));
        for (c, t) in v["initial"]
            .as_array()
            .expect("initial")
            .iter()
            .zip(v["targets"].as_array().expect("targets"))
        {
            let z = c["k"].as_i64().expect("k") - t["cell"]["k"].as_i64().expect("k");
            assert!(
                lo < z && z < hi,
                "seed {seed}: z_r = {z} outside ({lo}, {hi})"
            );
            seen.insert(z);
        }
        assert_eq!(theorem(&v, "theorem2_s0")["holds"], true, "seed {seed}");
    }
    // The draws are not all at 0: the check above is not vacuous.
    assert!(seen.len() >= 2, "{seen:?}");
}

/// Three followers, `M = 8`, shortest-arc: the box holds guaranteed states that move in both
/// coordinates, so Theorem 3 is held against the time to converge in both.
const BOTH_COORDINATES: &str = r#"name = "box-both-coordinates"
seed = 2

[swarm]
followers = 3

[quantizer]
step_radius = 1.25
sectors = 8
omega = 0.6
angle_update = "shortest-arc"

[safety]
d_min = 2.0
d_max = 20.0

[formation]
shape = "explicit"
targets = [{ k = 7, s = 0 }, { k = 7, s = 0 }, { k = 7, s = 0 }]

[initial]
kind = "explicit"
z_radial = [1, -1, 0]
z_angular = [0, 1, 7]
"#;

#[test]
fn verify_over_a_box_holds_every_guaranteed_state_to_the_proven_theorem3_bound() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = broken(dir.path(), "both.toml", BOTH_COORDINATES);
    let out = swarm(&["verify", "--json", "--box", "3", &path]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let v = json(&out);
    let b = &v["box"];
    assert_eq!(b["initial_states"], 7 * 7 * 7 * 8 * 8 * 8);
    assert!(
        b["guaranteed_both_coordinates_active"]
            .as_u64()
            .is_some_and(|g| g > 0),
        "{b}"
    );
    // B(Δ) = Δ²/8 · N(N²-1)(N-1)/4 with N = 3 (factor 12): Δ_r = I(20) - I(2) = 10, Δ_θ = 7.
    let proven = b["theorem3_proven_bound_steps"]
        .as_f64()
        .expect("proven bound");
    assert!(
        (proven - (100.0 + 49.0) / 8.0 * 12.0).abs() < 1e-9,
        "{proven}"
    );
    assert!((b["theorem3_bound_steps"].as_f64().unwrap_or(0.0) - 100.0 / 8.0 * 12.0).abs() < 1e-9);
    let worst = b["max_expected_steps_guaranteed"]
        .as_f64()
        .expect("finite E[T]");
    assert!(worst > 0.0 && worst <= proven, "{worst} vs {proven}");
    assert_eq!(b["above_proven_bound"], 0);
    assert_eq!(b["guaranteed_failing"], 0);
    // The paper's single-span bound is not proven, and on this box it is not exceeded either.
    assert_eq!(b["above_paper_bound"], 0);

    // The single-state report says the exact E[T] is within the proven bound.
    let out = swarm(&["verify", &path]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("is within the proven bound"), "{text}");
    assert!(text.contains("not proven for the swarm"), "{text}");
}

#[test]
fn check_says_in_the_verdict_line_when_snapping_moved_a_target_far_and_mentions_ties() {
    let dir = tempfile::tempdir().expect("temp dir");
    // a = 2 (radii 1, 2, 4, 8, ...): targets at 8 m are lattice points; follower 2's at 5.6 m
    // snaps to 4 m, a move of 1.6 m, 29 % of its distance. ω = 0.625 = 5/8 has ties at d = 4.
    let text = BOTH_COORDINATES
        .replace("step_radius = 1.25", "step_radius = 2.0")
        .replace("omega = 0.6", "omega = 0.625")
        .replace(
            "targets = [{ k = 7, s = 0 }, { k = 7, s = 0 }, { k = 7, s = 0 }]",
            "targets = [{ r = 8.0, theta_deg = 0.0 }, { r = 5.6, theta_deg = 0.0 }, { r = 8.0, theta_deg = 0.0 }]",
        )
        .replace("d_min = 2.0", "d_min = 1.0")
        .replace("d_max = 20.0", "d_max = 40.0")
        .replace("z_radial = [1, -1, 0]", "z_radial = [0, 0, 0]");
    let path = broken(dir.path(), "snap.toml", &text);
    let out = swarm(&["check", &path]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let verdict = stdout
        .lines()
        .find(|l| l.starts_with("verdict"))
        .unwrap_or_else(|| panic!("no verdict line: {stdout}{}", stderr(&out)));
    assert!(
        verdict.contains("follower 2") && verdict.contains("more than 10 %"),
        "{verdict}"
    );
    assert!(!verdict.contains("follower 1"), "{verdict}");
    assert!(
        stdout.contains("ω = 0.625 has ties: ω · 4 = 2.5"),
        "{stdout}"
    );
    let v = json(&swarm(&["check", "--json", &path]));
    let large = v["large_snaps"].as_array().expect("large_snaps");
    assert_eq!(large.len(), 1, "{large:?}");
    assert_eq!(large[0]["follower"], 2);
    assert!(large[0]["fraction"].as_f64().is_some_and(|f| f > 0.1));
    let ties = v["theorems"]
        .as_array()
        .and_then(|t| t.iter().find(|t| t["id"] == "omega_ties"))
        .expect("omega_ties");
    assert_eq!(ties["holds"], false);
}

/// A report command whose reader has gone (`swarm check --json | head -0`) ends as `cat` does,
/// by SIGPIPE, not by a panic ("failed printing to stdout") and exit 101.
#[test]
fn a_report_command_whose_reader_closed_ends_by_sigpipe_without_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    for args in [
        vec!["check", "--json"],
        vec!["simulate", "--trials", "2", "--json"],
    ] {
        let (reader, writer) = std::io::pipe().expect("a pipe");
        drop(reader);
        let out = Command::new(swarm_e2e::bin("swarm"))
            .args(&args)
            .stdout(writer)
            .stderr(std::process::Stdio::piped())
            .output()
            .expect("the swarm binary starts");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.signal(),
            Some(13),
            "swarm {args:?}: {:?}, stderr: {stderr}",
            out.status
        );
        assert!(!stderr.contains("panicked"), "swarm {args:?}: {stderr}");
    }
}

#[test]
fn simulate_and_verify_take_the_parallel_schedule_and_a_bad_schedule_names_the_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Six followers of the default line with errors the verifier can explore.
    let text = "name = \"par\"\nseed = 3\n[swarm]\nfollowers = 6\n[initial]\nkind = \"explicit\"\nz_radial = [2, -1, -2, 0, 2, -1]\nz_angular = [1, 0, 0, 15, 0, 0]\n[run]\nschedule = \"parallel\"\n";
    let path = dir.path().join("par.toml");
    std::fs::write(&path, text).expect("write");
    let p = path.display().to_string();
    let v = json(&swarm(&["verify", &p, "--json"]));
    assert_eq!(v["converges"], true, "{v:#}");
    let (steps, rounds) = (
        v["expected_steps"].as_f64().expect("steps"),
        v["expected_rounds"]
            .as_f64()
            .expect("parallel: expected rounds"),
    );
    assert!(rounds < steps, "{rounds} rounds, {steps} steps");
    let seq = json(&swarm(&[
        "verify",
        &p,
        "--json",
        "--schedule",
        "sequential",
    ]));
    assert_eq!(seq["expected_rounds"], serde_json::Value::Null);
    let s = json(&swarm(&[
        "simulate", &p, "--json", "--trials", "4000", "--seed", "9",
    ]));
    assert_eq!(s["schedule"], "parallel");
    let mean_rounds = s["mean_rounds"].as_f64().expect("mean_rounds");
    let trial_rounds: Vec<f64> = s["trials"]
        .as_array()
        .expect("trials")
        .iter()
        .map(|t| t["rounds"].as_f64().expect("rounds per trial"))
        .collect();
    let sd = {
        let m = trial_rounds.iter().sum::<f64>() / trial_rounds.len() as f64;
        (trial_rounds.iter().map(|r| (r - m).powi(2)).sum::<f64>()
            / (trial_rounds.len() as f64 - 1.0))
            .sqrt()
    };
    // The simulator's mean rounds within 5 standard errors of the verifier's exact value.
    assert!(
        (mean_rounds - rounds).abs() < 5.0 * sd / 4000f64.sqrt(),
        "{mean_rounds} vs {rounds}"
    );
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[run]\nschedule = \"lockstep\"\n").expect("write");
    let out = swarm(&["simulate", &bad.display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    let e = stderr(&out);
    assert!(
        e.contains("run.schedule")
            && e.contains("\"lockstep\"")
            && e.contains("\"sequential\", \"parallel\", \"async\""),
        "{e}"
    );
}

/// Sum over `v["trials"]` of the field `key`.
fn trial_sum(v: &serde_json::Value, key: &str) -> f64 {
    v["trials"]
        .as_array()
        .expect("trials")
        .iter()
        .map(|t| {
            t[key]
                .as_f64()
                .unwrap_or_else(|| panic!("trial without {key}: {t}"))
        })
        .sum()
}

#[test]
fn simulate_async_reports_contention_and_flight_time_and_the_tick_rate_sets_the_contention() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = |p: &str, extra: &[&str]| {
        let mut args = vec!["simulate", p, "--json", "--seed", "5"];
        args.extend_from_slice(extra);
        let out = swarm(&args);
        assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
        json(&out)
    };
    let default = example("default.toml");
    let a = run(&default, &["--schedule", "async", "--trials", "300"]);
    assert_eq!(a["schedule"], "async");
    assert_eq!(a["seed"], 5);
    assert_eq!(a["tick_hz"], 2.0);
    assert_eq!(a["outcomes"]["target"], 300, "{}", a["outcomes"]);
    let trials = a["trials"].as_array().expect("trials");
    for t in trials {
        let (steps, moves) = (t["steps"].as_u64(), t["moves"].as_u64());
        assert!(moves <= steps && moves > Some(0), "{t}");
        assert!(t["flight_s"].as_f64().is_some_and(|f| f > 0.0), "{t}");
        assert!(t["contention"].as_u64().is_some(), "{t}");
    }
    let mean = |key: &str| trial_sum(&a, key) / 300.0;
    assert!(
        (a["mean_contention"].as_f64().expect("mean_contention") - mean("contention")).abs() < 1e-9
    );
    assert!(
        (a["mean_flight_s_to_target"].as_f64().expect("flight") - mean("flight_s")).abs() < 1e-9
    );
    // Reproducible from the seed: the same trials again.
    let again = run(&default, &["--schedule", "async", "--trials", "300"]);
    assert_eq!(a["trials"], again["trials"]);

    // A slow clock (0.01 Hz against gossips of ~0.1 s): almost no contention, much more time
    // in the air (waiting for ticks), and the steps of the sequential chain.
    let slow = dir.path().join("slow.toml");
    let text = std::fs::read_to_string(&default)
        .expect("default.toml")
        .replace("[run]\n", "[run]\ntick_hz = 0.01\n");
    std::fs::write(&slow, text).expect("write");
    let slow = slow.display().to_string();
    let s = run(&slow, &["--schedule", "async", "--trials", "2000"]);
    assert_eq!(s["tick_hz"], 0.01);
    let frac = |v: &serde_json::Value| {
        let c = trial_sum(v, "contention");
        c / (c + trial_sum(v, "steps"))
    };
    // Measured: 46 % of the ticks dropped at 2 Hz, under 1 % at 0.01 Hz.
    assert!(
        frac(&a) > 0.2 && frac(&s) < 0.02,
        "{} {}",
        frac(&a),
        frac(&s)
    );
    assert!(
        s["mean_flight_s"].as_f64().expect("slow")
            > 20.0 * a["mean_flight_s"].as_f64().expect("fast")
    );
    let q = run(&slow, &["--schedule", "sequential", "--trials", "2000"]);
    let se = |v: &serde_json::Value| v["std_steps"].as_f64().expect("std") / 2000f64.sqrt();
    let (ms, mq) = (
        s["mean_steps"].as_f64().expect("async"),
        q["mean_steps"].as_f64().expect("sequential"),
    );
    let tol = 4.5 * (se(&s).powi(2) + se(&q).powi(2)).sqrt();
    assert!(
        (ms - mq).abs() < tol,
        "async {ms}, sequential {mq}, tolerance {tol}"
    );

    // A bad tick rate names the key.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[run]\nschedule = \"async\"\ntick_hz = 0\n").expect("write");
    let out = swarm(&["simulate", &bad.display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("run.tick_hz = 0"), "{}", stderr(&out));
}

#[test]
fn verify_async_reports_the_sequential_chain_and_says_so() {
    let dir = tempfile::tempdir().expect("tempdir");
    let text = "name = \"asy\"\nseed = 3\n[swarm]\nfollowers = 6\n[initial]\nkind = \"explicit\"\nz_radial = [2, -1, -2, 0, 2, -1]\nz_angular = [1, 0, 0, 15, 0, 0]\n[run]\nschedule = \"async\"\n";
    let path = dir.path().join("asy.toml");
    std::fs::write(&path, text).expect("write");
    let p = path.display().to_string();
    let a = json(&swarm(&["verify", &p, "--json"]));
    let s = json(&swarm(&[
        "verify",
        &p,
        "--json",
        "--schedule",
        "sequential",
    ]));
    assert_eq!(a["schedule"], "async");
    assert_eq!(s["schedule"], "sequential");
    assert!(
        a["expected_steps"].as_f64().is_some_and(|e| e > 0.0),
        "{a:#}"
    );
    assert_eq!(a["expected_steps"], s["expected_steps"]);
    assert_eq!(a["expected_rounds"], serde_json::Value::Null);
    assert!(
        a["chain"]
            .as_str()
            .is_some_and(|c| c.starts_with("the sequential chain")),
        "{a:#}"
    );
    let out = swarm(&["verify", &p]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("schedule   async: the sequential chain"),
        "{text}"
    );
    // The sequential report stays as it was: no schedule line.
    let out = swarm(&["verify", &p, "--schedule", "sequential"]);
    assert!(!String::from_utf8_lossy(&out.stdout).contains("schedule   "));
}

#[test]
fn simulate_async_takes_a_swarm_of_1024_followers() {
    let dir = tempfile::tempdir().expect("tempdir");
    let text = std::fs::read_to_string(example("default.toml"))
        .expect("default.toml")
        .replace("followers = 8", "followers = 1024");
    let path = dir.path().join("big.toml");
    std::fs::write(&path, text).expect("write");
    let p = path.display().to_string();
    let out = swarm(&[
        "simulate",
        &p,
        "--json",
        "--schedule",
        "async",
        "--trials",
        "2",
        "--max-steps",
        "20000",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let v = json(&out);
    assert_eq!(v["scenario"]["swarm"]["followers"], 1024);
    assert_eq!(v["schedule"], "async");
    // Far from convergence (~1e9 gossips): both trials end on the budget, with contention and
    // a positive, finite flight time.
    assert_eq!(v["outcomes"]["budget"], 2, "{}", v["outcomes"]);
    for t in v["trials"].as_array().expect("trials") {
        assert_eq!(t["steps"], 20000, "{t}");
        assert!(t["contention"].as_u64().is_some_and(|c| c > 0), "{t}");
        assert!(
            t["flight_s"]
                .as_f64()
                .is_some_and(|f| f > 0.0 && f.is_finite()),
            "{t}"
        );
    }
}
