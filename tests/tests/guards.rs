//! End-to-end tests of the run's guards outside the guarantees (`run.on_unsafe`,
//! `safety.geofence_m`, `run.max_failed_rounds`): real `swarm` and `agent` processes, each test
//! with its own temp dir and run id. The round each run ends at is checked against an
//! independent reading of `rounds.jsonl` (the clearance distances against the scenario's
//! bounds), not against the `safe` flag the world wrote.

use serde_json::Value;
use std::time::Duration;
use swarm_e2e::Launched;

const WATCHDOG: Duration = Duration::from_secs(240);
const D_MIN: f64 = 2.0;
const D_MAX: f64 = 20.0;

/// Outside the guarantees: a coarse quantizer (`a = 1.5`, `M = 8`), spacing 2.5 m near `d_min`,
/// and a large `lognormal` error, seed 3.
fn unstable(run: &str, safety: &str) -> String {
    format!(
        r#"name = "unstable"
seed = 3

[swarm]
followers = 6

[quantizer]
step_radius = 1.5
sectors = 8
omega = 0.6

[safety]
d_min = {D_MIN}
d_max = {D_MAX}
{safety}

[formation]
shape = "line"
spacing_m = 2.5
heading_deg = 180.0

[perception]
model = "lognormal"
sigma_r0 = 0.4
sigma_r_slope = 0.0
sigma_theta_deg = 20.0

[run]
max_rounds = 400
round_timeout_ms = 20000
{run}
"#
    )
}

fn launch(tag: &str, scenario: &str) -> Launched {
    Launched::run(tag, Some(scenario), &[], WATCHDOG)
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

/// Whether a round's clearance leaves the safe set, computed here from its distances.
fn leaves_safe_set(r: &Value) -> bool {
    let c = &r["clearance"];
    f(&c["min_consecutive"]) <= D_MIN
        || f(&c["max_consecutive"]) >= D_MAX
        || f(&c["min_any"]) <= D_MIN
}

/// The run ended at its first round outside the safe set, with that round in `summary.json`.
fn assert_ends_at_first_unsafe_round(l: &Launched, outcome: &str) {
    let s = l.summary();
    assert_eq!(s["outcome"], outcome, "{s:#}\n{}", l.out.stderr);
    // The run broke safety: exit code 4 whatever run.on_unsafe did about it.
    assert_eq!(l.out.status.code(), Some(4), "{}", l.out.stderr);
    assert_eq!(s["safe"], false, "{s:#}");
    let rounds = l.rounds();
    let first = rounds
        .iter()
        .position(leaves_safe_set)
        .expect("the scenario leaves the safe set");
    assert_eq!(
        rounds.len(),
        first + 1,
        "the run went on after round {}",
        first + 1
    );
    let last = &rounds[first];
    let e = &s["event"];
    assert_eq!(e["round"], last["round"], "{s:#}");
    assert_eq!(e["pair"], last["pair"]);
    let c = &last["clearance"];
    let d = f(&e["distance_m"]);
    let named = match e["bound"].as_str().expect("bound") {
        "d_min" => [f(&c["min_consecutive"]), f(&c["min_any"])].contains(&d) && d <= D_MIN,
        "d_max" => d == f(&c["max_consecutive"]) && d >= D_MAX,
        other => panic!("bound {other}"),
    };
    assert!(named, "event {e} against clearance {c}");
    assert_eq!(s["rounds"].as_u64(), Some(rounds.len() as u64));
}

#[test]
fn on_unsafe_stop_ends_the_run_at_its_first_unsafe_round() {
    let l = launch("g-stop", &unstable("on_unsafe = \"stop\"", ""));
    assert_ends_at_first_unsafe_round(&l, "unsafe");
    assert!(
        l.summary()["message"]
            .as_str()
            .expect("message")
            .contains("left the safe set")
    );
}

#[test]
fn on_unsafe_hold_holds_every_drone_from_its_first_unsafe_round() {
    let l = launch("g-hold", &unstable("on_unsafe = \"hold\"", ""));
    assert_ends_at_first_unsafe_round(&l, "held");
    let s = l.summary();
    assert!(
        s["message"]
            .as_str()
            .expect("message")
            .contains("every drone holds its position"),
        "{s:#}"
    );
    // The same seeded swarm without the guard: the held run is its prefix up to the first
    // unsafe round, so holding changed nothing before it and nothing flew after it.
    let free = launch("g-hold-free", &unstable("", ""));
    let (held, flown) = (
        swarm_e2e::seeded_rounds(&l.out_dir()),
        swarm_e2e::seeded_rounds(&free.out_dir()),
    );
    assert!(
        flown.len() > held.len(),
        "the unguarded run went on past the unsafe round ({} rounds against {})",
        flown.len(),
        held.len()
    );
    assert_eq!(
        held[..],
        flown[..held.len()],
        "the held run is the free run's prefix"
    );
    // Every drone is where the unsafe round left it: the controller state at the end is that
    // round's, and each mover of that round ends at its `true_after`, not at a later cell.
    let last = held.last().expect("a round");
    assert_eq!(s["final_z"], last["z"], "{s:#}");
    // Held, not killed: every agent was stopped by the launch and exited by itself.
    for a in s["agents"].as_array().expect("agents") {
        assert_eq!(a["stage"], "exited", "{a}");
    }
}

#[test]
fn a_swarm_that_flies_apart_ends_as_diverged_at_the_geofence_and_long_moves_are_refused() {
    let geofence = 30.0;
    let l = launch(
        "g-fence",
        &unstable("", &format!("geofence_m = {geofence}")),
    );
    let s = l.summary();
    assert_eq!(s["outcome"], "diverged", "{s:#}\n{}", l.out.stderr);
    let rounds = l.rounds();
    let first = rounds
        .iter()
        .position(|r| f(&r["clearance"]["max_consecutive"]) > geofence)
        .expect("the swarm flies apart");
    assert_eq!(rounds.len(), first + 1);
    assert_eq!(s["event"]["bound"], "geofence_m");
    assert_eq!(s["event"]["round"], rounds[first]["round"]);
    assert_eq!(
        f(&s["event"]["distance_m"]),
        f(&rounds[first]["clearance"]["max_consecutive"])
    );
    // A move is refused exactly when it is longer than the geofence, and then not flown.
    let mut refused = 0;
    for r in &rounds {
        for m in r["movers"].as_array().expect("movers") {
            let d = &m["displacement"];
            let long = f(&d[0]).hypot(f(&d[1])) > geofence;
            assert_eq!(m["miss"] == "move-refused", long, "{m}");
            if long {
                refused += 1;
                let (a, b) = (&m["true_after"], &m["true_before"]);
                let moved = (f(&a[0]) - f(&b[0])).hypot(f(&a[1]) - f(&b[1]));
                assert!(moved < 1e-9, "a refused move was flown: {m}");
            }
        }
    }
    assert_eq!(s["monitors"]["refused_moves"].as_u64(), Some(refused));
}

#[test]
fn a_swarm_that_sees_nothing_ends_as_diverged_after_max_failed_rounds() {
    let scenario = unstable("max_failed_rounds = 5", "").replace(
        "model = \"lognormal\"",
        "model = \"contract\"\ndropout = 1.0",
    );
    let l = launch("g-blind", &scenario);
    let s = l.summary();
    assert_eq!(s["outcome"], "diverged", "{s:#}\n{}", l.out.stderr);
    let rounds = l.rounds();
    assert_eq!(rounds.len(), 5);
    for r in &rounds {
        assert_eq!(r["skipped"], true);
        assert!(
            r["movers"]
                .as_array()
                .expect("movers")
                .iter()
                .all(|m| m["perceived"].is_null())
        );
    }
    assert_eq!(s["event"]["bound"], "max_failed_rounds");
    assert_eq!(s["event"]["round"], 5);
}

#[test]
fn an_unknown_on_unsafe_policy_is_an_error_naming_the_key() {
    let l = launch("g-bad", &unstable("on_unsafe = \"panic\"", ""));
    assert_eq!(l.out.status.code(), Some(2), "{}", l.out.stderr);
    assert!(l.out.stderr.contains("run.on_unsafe"), "{}", l.out.stderr);
    assert!(l.out.stderr.contains("panic"), "{}", l.out.stderr);
}

#[test]
fn under_async_on_unsafe_stop_ends_the_run_at_the_first_unsafe_update() {
    let l = async_guarded("stop", "g-async-stop");
    assert_eq!(l.summary()["outcome"], "unsafe");
}

#[test]
fn under_async_on_unsafe_hold_holds_every_drone_at_the_first_unsafe_update() {
    let l = async_guarded("hold", "g-async-hold");
    let s = l.summary();
    assert_eq!(s["outcome"], "held");
    let last = l.rounds().pop().expect("an update");
    // The drones stay where the update left them: the controller state at the end is that
    // update's, and every agent was stopped, not killed.
    assert_eq!(s["final_z"], last["z"], "{s:#}");
    for a in s["agents"].as_array().expect("agents") {
        assert_eq!(a["stage"], "exited", "{a}");
    }
}

/// The unstable swarm gossiping on its own clocks under `run.on_unsafe = policy`: the guard
/// checks every update as it is recorded (at its motion's end), ends the run there and names
/// it; the run broke safety, so it exits 4.
fn async_guarded(policy: &str, tag: &str) -> Launched {
    let text = unstable(
        &format!("on_unsafe = \"{policy}\"\nschedule = \"async\"\ntick_hz = 8.0"),
        "",
    )
    .replace("followers = 6", "followers = 6\nspeed_mps = 40.0");
    let l = launch(tag, &text);
    let s = l.summary();
    assert_eq!(l.out.status.code(), Some(4), "{s:#}\n{}", l.out.stderr);
    let rounds = l.rounds();
    let last = rounds.last().expect("an update was recorded");
    assert!(leaves_safe_set(last), "the last update is safe: {last:#}");
    // Updates are recorded in the order their motions end: the guard ended the run at the
    // first recorded update that left the safe set.
    assert!(
        rounds[..rounds.len() - 1]
            .iter()
            .all(|r| !leaves_safe_set(r)),
        "an earlier update already left the safe set"
    );
    assert_eq!(s["event"]["round"], last["seq"], "{s:#}");
    assert_eq!(s["event"]["pair"], last["pair"]);
    l
}
