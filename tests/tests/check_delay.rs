//! End-to-end: `swarm check` with a capture skew (`[perception] delay_ms`): the contract widened
//! by the largest change of a relative position over the skew, Theorem 2 and Remark 1 decided
//! again on the widened cells (docs/model.md, "Delay in the contract").

use serde_json::Value;
use std::process::{Command, Output};
use swarm_e2e::{Sandbox, Scenario};

/// Four followers in a line, 5 m apart, exact perception, flying at up to 5 m/s (the helper's
/// `swarm.speed_mps`), d_min = 2 m, a = 1.25, M = 16; `delay` lines appended to `[perception]`.
fn scenario(sb: &Sandbox, name: &str, delay: Option<&str>) -> String {
    let perception = match delay {
        Some(d) => format!("model = \"exact\"\n{d}"),
        None => "model = \"exact\"".to_owned(),
    };
    let text = Scenario::line("delay", 11, 4)
        .perception(&perception)
        .toml();
    sb.write(name, &text).display().to_string()
}

fn check(args: &[&str]) -> Output {
    Command::new(swarm_e2e::bin("swarm"))
        .arg("check")
        .args(args)
        .output()
        .expect("the swarm binary starts")
}

fn json(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON object ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The `scenario.origin` field names the file; two files of the same scenario differ only there.
fn without_origin(mut v: Value) -> Value {
    v["scenario"]["origin"] = Value::Null;
    v
}

#[test]
fn a_delay_of_zero_leaves_the_report_exactly_as_without_one() {
    let sb = Sandbox::new("delay0");
    let plain = scenario(&sb, "plain.toml", None);
    let zero = scenario(&sb, "zero.toml", Some("delay_ms = 0"));
    let (a, b) = (check(&["--json", &plain]), check(&["--json", &zero]));
    assert_eq!(a.status.code(), Some(0));
    assert_eq!(b.status.code(), Some(0));
    let (va, vb) = (json(&a), json(&b));
    assert_eq!(va["verdict"], "guaranteed");
    assert!(vb.get("delay").is_none(), "{vb:#}");
    assert_eq!(without_origin(va), without_origin(vb));
    let (ta, tb) = (stdout(&check(&[&plain])), stdout(&check(&[&zero])));
    assert_eq!(ta.replace(&plain, "X"), tb.replace(&zero, "X"));
    assert!(!tb.contains("delay_ms") && !tb.contains("inflated"), "{tb}");
}

#[test]
fn a_small_delay_prints_the_inflated_cells_and_keeps_the_guarantee() {
    let sb = Sandbox::new("delay20");
    let p = scenario(&sb, "s.toml", Some("delay_ms = 20"));
    let out = check(&["--json", &p]);
    assert_eq!(out.status.code(), Some(0), "{}", stdout(&out));
    let v = json(&out);
    assert_eq!(v["verdict"], "guaranteed", "{v:#}");
    let d = &v["delay"];
    assert_eq!(d["holds"], true);
    // Computed here from the geometry: ε = 2 · 5 m/s · 0.02 s = 0.2 m at d_min = 2 m.
    let x: f64 = 0.2 / 2.0;
    let a_inflated = 1.25 * (-2.0 * (1.0 - x).ln()).exp();
    let theta_inflated = std::f64::consts::TAU / 16.0 + 2.0 * x.asin();
    let got = |k: &str| d["cells"][k].as_f64().expect(k);
    assert!(
        (got("step_radius_inflated") - a_inflated).abs() < 1e-9,
        "{d:#}"
    );
    assert!(
        (got("step_angle_inflated_deg") - theta_inflated.to_degrees()).abs() < 1e-9,
        "{d:#}"
    );
    assert_eq!(
        d["cells"]["sectors_inflated"],
        (std::f64::consts::TAU / theta_inflated).floor() as u64
    );
    let ids: Vec<&str> = d["theorems"]
        .as_array()
        .expect("theorems")
        .iter()
        .map(|t| t["id"].as_str().expect("id"))
        .collect();
    assert_eq!(ids, ["delay_theorem2_s0", "delay_remark1_nonempty"]);
    let text = stdout(&check(&[&p]));
    assert!(
        text.contains(&format!(
            "inflated cells: a = 1.25 -> a' = {a_inflated:.4}, θ_b = 22.500° -> θ_b' = {:.3}°",
            theta_inflated.to_degrees()
        )),
        "{text}"
    );
}

#[test]
fn a_delay_flips_the_verdict_to_not_guaranteed_with_the_reason_naming_it() {
    let sb = Sandbox::new("delay150");
    let without = scenario(&sb, "without.toml", None);
    assert_eq!(json(&check(&["--json", &without]))["verdict"], "guaranteed");
    // ε = 1.5 m at d_min = 2 m: δ_r = ln 4, a' = 1.25 · 16 = 20, and S_0 is empty.
    let p = scenario(&sb, "s.toml", Some("delay_ms = 150"));
    let out = check(&["--json", &p]);
    assert_eq!(out.status.code(), Some(1), "{}", stdout(&out));
    let v = json(&out);
    assert_eq!(v["verdict"], "not-guaranteed");
    assert_eq!(v["theorem3"]["applies"], false);
    let reasons: Vec<&str> = v["reasons"]
        .as_array()
        .expect("reasons")
        .iter()
        .map(|r| r.as_str().expect("reason"))
        .collect();
    assert_eq!(reasons.len(), 1, "{reasons:?}");
    assert!(
        reasons[0].starts_with(
            "with perception.delay_ms = 150 at swarm.speed_mps = 5 the contract widens to a' = 20.0000, M' = 3"
        ) && reasons[0].contains("Remark 1 fails on the widened cells: S_0 IS EMPTY"),
        "{reasons:?}"
    );
    assert_eq!(v["delay"]["holds"], false);
    // Every check without the delay still holds: the delay alone flipped the verdict.
    for t in v["theorems"].as_array().expect("theorems") {
        assert!(t["holds"] == true || t["required"] == false, "{t:#}");
    }
    let text = stdout(&check(&[&p]));
    assert!(
        text.contains("verdict    not-guaranteed\n  - with perception.delay_ms = 150"),
        "{text}"
    );
}

#[test]
fn a_delay_long_enough_to_reach_the_leader_has_no_bound_and_says_so() {
    let sb = Sandbox::new("delay250");
    let p = scenario(&sb, "s.toml", Some("delay_ms = 250"));
    let out = check(&["--json", &p]);
    assert_eq!(out.status.code(), Some(1));
    let v = json(&out);
    assert_eq!(v["verdict"], "not-guaranteed");
    assert_eq!(v["delay"]["bound"], Value::Null);
    let reason = v["reasons"][0].as_str().expect("reason");
    assert!(
        reason.contains("perception.delay_ms = 250")
            && reason.contains("ε = 2·v·τ = 2.5 m within the skew, not less than d_min = 2 m"),
        "{reason}"
    );
}

#[test]
fn a_negative_delay_is_refused_naming_the_key_and_value() {
    let sb = Sandbox::new("delayneg");
    let p = scenario(&sb, "s.toml", Some("delay_ms = -5"));
    let out = check(&[&p]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("key perception.delay_ms = -5: expected a number in [0, 60000]"),
        "{err}"
    );
}
