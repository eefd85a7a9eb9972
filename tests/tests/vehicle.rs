//! End-to-end: a launched swarm whose drones are quadrotors in Dryden wind (`[vehicle] model =
//! "quadrotor"`): real `swarm` and `agent` processes, the world integrating the vehicles.
//! The summary records the wind's seed and the dynamics' totals, every round records what was
//! flown, the same seed repeats the run, and a bad `[vehicle]` key is refused by name.

use serde_json::Value;
use std::time::Duration;
use swarm_e2e::{Launched, Scenario};

const WATCHDOG: Duration = Duration::from_secs(300);

fn quad_scenario(seed: u64, wind: f64) -> String {
    Scenario::line("quad", seed, 4)
        .perception("model = \"exact\"")
        .max_rounds(150)
        .extra(&format!(
            "\n[vehicle]\nmodel = \"quadrotor\"\nwind_mps = {wind:?}\nwind_direction_deg = 30\n"
        ))
        .toml()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// The rounds without the wall-clock fields (`wall_time_s`, `round_ms`), which no seed fixes.
fn without_wall_time(mut rounds: Vec<Value>) -> Vec<Value> {
    for r in &mut rounds {
        if let Some(o) = r.as_object_mut() {
            o.remove("wall_time_s");
            o.remove("round_ms");
        }
    }
    rounds
}

#[test]
fn a_quadrotor_launch_records_its_wind_seed_and_what_every_round_flew() {
    let run = Launched::run("quad-wind", Some(&quad_scenario(7, 6.0)), &[], WATCHDOG);
    assert!(run.out.status.code().is_some(), "{}", run.out.stderr);
    let summary = run.summary();
    let vehicle = &summary["scenario"]["vehicle"];
    assert_eq!(vehicle["model"], "quadrotor", "{vehicle}");
    assert!(vehicle["wind_seed"].as_u64().is_some(), "{vehicle}");
    assert_eq!(f(&vehicle["wind"]["speed_mps"]), 6.0);
    let totals = &summary["monitors"]["vehicle"];
    assert!(f(&totals["max_tilt_deg"]) > 0.0, "{totals}");
    assert!(f(&totals["max_tracking_error_m"]) > 0.0, "{totals}");
    let rounds = run.rounds();
    assert!(!rounds.is_empty());
    let mut t = 0.0;
    for r in &rounds {
        let flown = &r["flown"];
        let secs = f(&flown["seconds"]);
        assert!(secs > 0.0 && f(&flown["samples"]) >= 1.0, "{r}");
        assert!(f(&flown["sampling_bound_m"]) < 0.05, "{r}");
        // Simulated time is the flown time, round by round.
        t += secs;
        assert!((f(&r["sim_time_s"]) - t).abs() < 1e-6, "{r}");
        // A round counts as safe only with the sampling bound kept from d_min and d_max.
        let c = &r["clearance"];
        let miss = f(&flown["sampling_bound_m"]);
        let safe = f(&c["min_consecutive"]) - miss > 2.0
            && f(&c["max_consecutive"]) + miss < 20.0
            && f(&c["min_any"]) - miss > 2.0;
        assert_eq!(r["safe"].as_bool(), Some(safe), "{r}");
    }
    // Exact perception sees the truth shifted by the two cameras' tilts (at most 2 h tan 35°,
    // h = 12 m), so estimates differ from the truth, and a contract violation can only be the
    // tilt's.
    let mut shifted = 0;
    for m in rounds
        .iter()
        .flat_map(|r| r["movers"].as_array().expect("movers"))
    {
        if let (Some(p), Some(t)) = (m["perceived"].as_array(), m["true_before"].as_array()) {
            let d = (f(&p[0]) - f(&t[0])).hypot(f(&p[1]) - f(&t[1]));
            assert!(d <= 2.0 * 12.0 * 35f64.to_radians().tan(), "{m}");
            shifted += usize::from(d > 1e-6);
        }
    }
    assert!(shifted > 0, "no estimate carried a tilt's shift");
    // The same seed flies the same gusts: the same rounds, bit for bit.
    let again = Launched::run(
        "quad-wind-again",
        Some(&quad_scenario(7, 6.0)),
        &[],
        WATCHDOG,
    );
    assert_eq!(without_wall_time(again.rounds()), without_wall_time(rounds));
    // Another seed, other gusts.
    let other = Launched::run(
        "quad-wind-other",
        Some(&quad_scenario(8, 6.0)),
        &[],
        WATCHDOG,
    );
    assert_ne!(
        other.summary()["scenario"]["vehicle"]["wind_seed"],
        vehicle["wind_seed"]
    );
}

#[test]
fn a_bad_vehicle_key_is_refused_with_its_name_and_value() {
    let text = quad_scenario(1, 6.0).replace("wind_mps = 6.0", "wind_mps = -3.0");
    let run = Launched::run("quad-bad", Some(&text), &[], WATCHDOG);
    assert_eq!(run.out.status.code(), Some(2), "{}", run.out.stderr);
    assert!(
        run.out.stderr.contains("vehicle.wind_mps = -3"),
        "{}",
        run.out.stderr
    );
}

#[test]
fn check_widens_the_flown_motion_by_the_tracking_margin() {
    let check = |e: &str| {
        swarm_e2e::run(
            &swarm_e2e::bin("swarm"),
            &[
                "check",
                "--json",
                "--set",
                &format!("vehicle.tracking_error_m={e}"),
            ],
            WATCHDOG,
        )
    };
    // The embedded default's closest chord is 2.819 m, d_min = 2 m: 0.5 m of margin fits, 0.9 m
    // does not.
    let ok = check("0.5");
    assert_eq!(ok.status.code(), Some(0), "{}", ok.stderr);
    let v: Value = serde_json::from_str(&ok.stdout).expect("json");
    assert_eq!(v["verdict"], "guaranteed");
    let checks = v["flight"]["checks"].as_array().expect("checks");
    let t = checks
        .iter()
        .find(|c| c["id"] == "vehicle_tracking")
        .expect("vehicle_tracking");
    assert_eq!(t["holds"], true, "{t}");
    let bad = check("0.9");
    assert_eq!(bad.status.code(), Some(1), "{}", bad.stderr);
    let v: Value = serde_json::from_str(&bad.stdout).expect("json");
    assert_eq!(v["verdict"], "not-guaranteed");
    let c = v["flight"]["checks"]
        .as_array()
        .expect("checks")
        .iter()
        .find(|c| c["id"] == "motion_consecutive")
        .cloned()
        .expect("motion_consecutive");
    assert_eq!(c["holds"], false, "{c}");
}

#[test]
fn check_refuses_a_quadrotor_without_a_tracking_margin_and_takes_one_that_fits() {
    // The embedded default, guaranteed with the kinematic vehicle: as quadrotors its drones do
    // not fly the commanded paths the theorems are about, and without a bound on how far they
    // stray `check` must not say `guaranteed`.
    let check = |sets: &[&str]| {
        let mut args = vec!["check", "--json"];
        for s in sets {
            args.extend(["--set", s]);
        }
        let out = swarm_e2e::run(&swarm_e2e::bin("swarm"), &args, WATCHDOG);
        let v: Value = serde_json::from_str(&out.stdout).expect("json");
        (out.status.code(), v)
    };
    let (code, v) = check(&[]);
    assert_eq!((code, v["verdict"].as_str()), (Some(0), Some("guaranteed")));
    let (code, v) = check(&["vehicle.model=\"quadrotor\""]);
    assert_eq!(code, Some(1), "{v:#}");
    assert_eq!(v["verdict"], "not-guaranteed");
    let t = v["flight"]["checks"]
        .as_array()
        .expect("checks")
        .iter()
        .find(|c| c["id"] == "vehicle_tracking")
        .cloned()
        .expect("vehicle_tracking");
    assert_eq!(t["holds"], false, "{t}");
    assert!(
        t["reason"]
            .as_str()
            .is_some_and(|r| r.contains("vehicle.tracking_error_m")),
        "{t}"
    );
    // With a margin that fits (and estimates de-rotated by the IMU, so the contract holds by
    // construction for `exact` perception), the quadrotor swarm is guaranteed again.
    let (code, v) = check(&[
        "vehicle.model=\"quadrotor\"",
        "vehicle.tracking_error_m=0.5",
        "perception.use_attitude=true",
    ]);
    assert_eq!(
        (code, v["verdict"].as_str()),
        (Some(0), Some("guaranteed")),
        "{v:#}"
    );
}
