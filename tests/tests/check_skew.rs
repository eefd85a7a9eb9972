//! End-to-end: how `swarm check` takes a capture delay and the schedule's capture skew
//! (docs/model.md §7). One quantizer is flown and every condition is decided on it: lock-step
//! rounds capture with the drones at rest (a delay moves nothing), `async` needs a bound on the
//! skew (`[run] max_skew_ms`) wherever other pairs can move a predecessor while a gossip
//! captures, and the error that bound allows must fit inside every reachable cell.

use serde_json::Value;
use std::process::{Command, Output};
use swarm_e2e::cli::json;
use swarm_e2e::{Sandbox, Scenario};

fn check(args: &[&str]) -> Output {
    Command::new(swarm_e2e::bin("swarm"))
        .arg("check")
        .args(args)
        .output()
        .expect("the swarm binary starts")
}

fn check_json(sb: &Sandbox, name: &str, text: &str) -> (Option<i32>, Value) {
    let p = sb.write(name, text).display().to_string();
    let out = check(&["--json", &p]);
    (out.status.code(), json(&out))
}

fn theorem<'a>(v: &'a Value, id: &str) -> &'a Value {
    v["theorems"]
        .as_array()
        .and_then(|t| t.iter().find(|t| t["id"] == id))
        .unwrap_or_else(|| panic!("no check {id} in {v:#}"))
}

fn reasons(v: &Value) -> String {
    v["reasons"].to_string()
}

/// The delay scenario: 20 ms at 5 m/s, a = 1.25, M = 16, three followers,
/// z_r = (-1, 0, 1). The old check decided it on a second, widened quantizer (a' = 1.5432,
/// M' = 10) that nobody flies. Now: one verdict on (1.25, 16), the same as without the delay,
/// since sequential rounds capture with the drones at rest.
fn delay_scenario(delay_ms: f64, schedule: &str) -> String {
    Scenario::line("delay", 11, 3)
        .perception(&format!("model = \"exact\"\ndelay_ms = {delay_ms}"))
        .initial("kind = \"explicit\"\nz_radial = [-1, 0, 1]")
        .extra(&format!("schedule = \"{schedule}\""))
        .toml()
}

#[test]
fn a_lock_step_delay_gets_one_verdict_on_the_flown_quantizer() {
    let sb = Sandbox::new("skew-lockstep");
    for schedule in ["sequential", "parallel"] {
        let (c0, v0) = check_json(&sb, "d0.toml", &delay_scenario(0.0, schedule));
        let (c20, v20) = check_json(&sb, "d20.toml", &delay_scenario(20.0, schedule));
        assert_eq!(c0, c20, "{v20:#}");
        assert_eq!(v0["verdict"], v20["verdict"]);
        assert_eq!(v20["verdict"], "guaranteed", "{v20:#}");
        // The flown quantizer's numbers, not a widened one's.
        assert_eq!(v20["scenario"]["quantizer"]["step_radius"], 1.25);
        assert_eq!(v20["scenario"]["quantizer"]["sectors"], 16);
        assert_eq!(v0["i_d_min"], v20["i_d_min"]);
        assert_eq!(v0["s0_interval"], v20["s0_interval"]);
        assert!(v20.get("delay").is_none(), "{v20:#}");
        let skew = theorem(&v20, "capture_skew");
        assert_eq!(skew["holds"], true);
        assert!(
            skew["detail"]
                .as_str()
                .is_some_and(|d| d.contains("at rest")),
            "{skew:#}"
        );
        assert_eq!(
            v20["flight"]["skew_error_m"],
            serde_json::json!([0.0, 0.0, 0.0])
        );
    }
}

#[test]
fn async_without_a_skew_bound_is_not_guaranteed_where_other_pairs_can_move() {
    let sb = Sandbox::new("skew-async");
    let five = |extra: &str| {
        Scenario::line("async", 11, 5)
            .perception("model = \"contract\"")
            .initial("kind = \"explicit\"\nz_radial = [1, -1, 0, 1, -1]")
            .extra(&format!("schedule = \"async\"{extra}"))
            .toml()
    };
    let (code, v) = check_json(&sb, "a5.toml", &five(""));
    assert_eq!(code, Some(1), "{v:#}");
    assert_eq!(v["verdict"], "not-guaranteed");
    assert_eq!(theorem(&v, "capture_skew")["holds"], false);
    assert!(reasons(&v).contains("run.max_skew_ms"), "{v:#}");
    // With a bound whose error fits the cells: 10 ms, one motion ahead at 5 m/s, 0.05 m.
    let (code, v) = check_json(&sb, "a5b.toml", &five("\nmax_skew_ms = 10"));
    assert_eq!(code, Some(0), "{v:#}");
    assert_eq!(theorem(&v, "capture_skew")["holds"], true);
    let eps = v["flight"]["skew_error_m"].as_array().expect("eps");
    assert!(
        (eps[4].as_f64().expect("f64") - 0.05).abs() < 1e-9,
        "{eps:?}"
    );
    // A bound too loose for the cells: 500 ms, 2.5 m at followers 3 to 5.
    let (code, v) = check_json(&sb, "a5c.toml", &five("\nmax_skew_ms = 500"));
    assert_eq!(code, Some(1), "{v:#}");
    assert_eq!(theorem(&v, "capture_skew")["holds"], false);
    assert!(reasons(&v).contains("max_skew_ms = 500"), "{v:#}");
    // Three followers: every other pair shares an agent with a gossip, nothing moves while it
    // captures, and no bound is needed.
    let three = Scenario::line("async3", 11, 3)
        .perception("model = \"contract\"")
        .initial("kind = \"explicit\"\nz_radial = [1, -1, 0]")
        .extra("schedule = \"async\"")
        .toml();
    let (code, v) = check_json(&sb, "a3.toml", &three);
    assert_eq!(code, Some(0), "{v:#}");
    assert!(
        theorem(&v, "capture_skew")["detail"]
            .as_str()
            .is_some_and(|d| d.contains("no other pair can move")),
        "{v:#}"
    );
}

#[test]
fn a_skew_bound_under_a_lock_step_schedule_is_refused_naming_the_key() {
    let sb = Sandbox::new("skew-refused");
    let text = Scenario::line("s", 11, 3).extra("max_skew_ms = 5").toml();
    let p = sb.write("s.toml", &text).display().to_string();
    let out = check(&[&p]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(
            "key run.max_skew_ms = 5: expected no run.max_skew_ms unless run.schedule = \"async\""
        ),
        "{err}"
    );
}

#[test]
fn a_negative_delay_is_refused_naming_the_key_and_value() {
    let sb = Sandbox::new("delayneg");
    let text = Scenario::line("delay", 11, 4)
        .perception("model = \"exact\"\ndelay_ms = -5")
        .toml();
    let p = sb.write("s.toml", &text).display().to_string();
    let out = check(&[&p]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("key perception.delay_ms = -5: expected a number in [0, 60000]"),
        "{err}"
    );
}
