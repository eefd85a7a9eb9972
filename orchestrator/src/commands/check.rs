//! `swarm check [SCENARIO.toml] [--json]`: the paper's theorems on a scenario, one verdict.
//!
//! Exit code 0 when the verdict is `guaranteed`, 1 when `not-guaranteed`, 2 on bad input.

use super::CommandResult;
use anyhow::Context;
use controller::theorems::{CheckReport, Verdict};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::process::ExitCode;
use swarm_scenario::Scenario;

/// Arguments of `swarm check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Scenario file (TOML); the embedded default scenario when omitted.
    pub scenario: Option<PathBuf>,
    /// Override a scenario key before validation, e.g. `--set swarm.followers=12` or
    /// `--set run.schedule=parallel` (repeatable; recorded in the output).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Print one JSON object (stable field names: docs/guide/src/json-output.md) instead of the report.
    #[arg(long)]
    pub json: bool,
}

/// Runs `swarm check`.
pub fn run(args: &CheckArgs) -> CommandResult {
    let scenario = load(args.scenario.as_deref(), &args.set)?;
    let report = check_scenario(&scenario);
    let large = large_snaps(&scenario);
    if args.json {
        let mut v = check_scenario_json(&scenario);
        merge(
            &mut v,
            check_json(&report).context("encoding the report as JSON")?,
        );
        merge(
            &mut v,
            json!({ "large_snaps": large.iter().map(|l| json!({
                "follower": l.follower,
                "displacement_m": l.displacement_m,
                "distance_m": l.distance_m,
                "fraction": l.fraction(),
            })).collect::<Vec<_>>() }),
        );
        println!(
            "{}",
            serde_json::to_string_pretty(&v).context("encoding the report as JSON")?
        );
    } else {
        print!("{}", scenario_text(&scenario));
        print!("{}", check_text(&report, &large));
    }
    Ok(match report.verdict {
        Verdict::Guaranteed => ExitCode::SUCCESS,
        Verdict::NotGuaranteed => ExitCode::from(1),
    })
}

/// Loads the scenario or the embedded default, with context for the error message.
pub(crate) fn load(path: Option<&std::path::Path>, set: &[String]) -> anyhow::Result<Scenario> {
    Ok(Scenario::load_with(path, set)?)
}

/// The theorem checks (Theorems 1 and 2, the safe target) on the scenario's snapped targets
/// and initial cells, and the checks of the motion the runtime flies under the scenario's
/// schedule (chords, any two drones, capture skew: docs/model.md §7): what `swarm check`
/// prints and `verify`/`simulate` include.
pub fn check_scenario(s: &Scenario) -> CheckReport {
    check_scenario_under(s, s.run.schedule)
}

/// [`check_scenario`] under `schedule` instead of the scenario's own (`--schedule`).
pub fn check_scenario_under(s: &Scenario, schedule: controller::Schedule) -> CheckReport {
    s.check_under(schedule)
}

/// Snapping moves a target by more than this fraction of its distance: `check` says so in its
/// verdict line.
pub const LARGE_SNAP_FRACTION: f64 = 0.10;

/// A target that snapping to the lattice moved by more than [`LARGE_SNAP_FRACTION`] of its
/// distance.
#[derive(Debug, Clone, PartialEq)]
pub struct LargeSnap {
    /// Follower number (1-based).
    pub follower: usize,
    /// How far the target moved, metres.
    pub displacement_m: f64,
    /// The target's distance as given, metres.
    pub distance_m: f64,
}

impl LargeSnap {
    /// `displacement_m / distance_m`.
    pub fn fraction(&self) -> f64 {
        self.displacement_m / self.distance_m
    }
}

/// The targets of `s` that snapping moved by more than [`LARGE_SNAP_FRACTION`] of their distance.
pub fn large_snaps(s: &Scenario) -> Vec<LargeSnap> {
    s.formation
        .targets
        .iter()
        .enumerate()
        .map(|(i, t)| LargeSnap {
            follower: i + 1,
            displacement_m: t.displacement_m,
            distance_m: t.given.r,
        })
        .filter(|l| l.displacement_m > LARGE_SNAP_FRACTION * l.distance_m)
        .collect()
}

pub(crate) fn merge(into: &mut Value, from: Value) {
    if let (Value::Object(a), Value::Object(b)) = (into, from) {
        a.extend(b);
    }
}

fn polar_json(p: controller::Polar) -> Value {
    json!({ "r": p.r, "theta_deg": p.theta.to_degrees() })
}

/// The scenario keys of `swarm check`, `verify` and `simulate --json`: `scenario` (the
/// scenario's own serialization, nested by section as in `summary.json`), `targets`,
/// `initial`, `z_radial`, `z_angular`.
pub(crate) fn check_scenario_json(s: &Scenario) -> Value {
    json!({
        "scenario": swarm_runtime::summary_scenario_json(s),
        "targets": s.formation.targets.iter().enumerate().map(|(i, t)| json!({
            "follower": i + 1,
            "given": polar_json(t.given),
            "cell": { "k": t.cell.k, "s": t.cell.s },
            "snapped": polar_json(t.snapped),
            "displacement_m": t.displacement_m,
        })).collect::<Vec<_>>(),
        "initial": s.initial.cells.iter().map(|c| json!({ "k": c.k, "s": c.s })).collect::<Vec<_>>(),
        "z_radial": s.z_radial(),
        "z_angular": s.z_angular(),
    })
}

fn check_json(r: &CheckReport) -> serde_json::Result<Value> {
    serde_json::to_value(r)
}

/// The readable scenario header (name, quantizer, safe band, targets, initial cells) that
/// `check`, `verify` and `simulate` print before their results.
pub(crate) fn scenario_text(s: &Scenario) -> String {
    use std::fmt::Write;
    let q = &s.quantizer;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "scenario   {} ({}), {} followers, seed {}",
        s.name, s.origin, s.swarm.followers, s.seed
    );
    let _ = writeln!(
        o,
        "quantizer  a = {}, M = {} (θ_b = {:.3}°), ω = {}, angle update {}",
        q.step_radius(),
        q.sectors(),
        q.step_angle().to_degrees(),
        s.omega,
        s.angle_update
    );
    let (lo, hi) = s.safety_indices();
    let _ = writeln!(
        o,
        "safety     d_min = {} m, d_max = {} m  (I(d_min) = {lo}, I(d_max) = {hi})",
        s.safety.d_min, s.safety.d_max
    );
    let _ = writeln!(
        o,
        "formation  {} , targets snapped to the lattice:",
        s.formation.shape.name()
    );
    let _ = writeln!(
        o,
        "  follower   given r, θ            cell          snapped r, θ        moved   initial cell   z_r  z_θ"
    );
    let (zr, za) = (s.z_radial(), s.z_angular());
    for (i, t) in s.formation.targets.iter().enumerate() {
        let c = s.initial.cells[i];
        let _ = writeln!(
            o,
            "  {:>8}   {:>7.3} m {:>7.2}°   {:<13} {:>7.3} m {:>7.2}°  {:>6.3} m  {:<13} {:>4} {:>4}",
            i + 1,
            t.given.r,
            controller::wrap_0_2pi(t.given.theta).to_degrees(),
            t.cell.to_string(),
            t.snapped.r,
            t.snapped.theta.to_degrees(),
            t.displacement_m,
            c.to_string(),
            zr[i],
            za[i]
        );
    }
    o
}

/// The Theorem 3 lines of `check` (and `verify`): each coordinate's bound, the bound proven for
/// the swarm, and the paper's single-span bound, saying which is which.
pub(crate) fn theorem3_text(t3: &controller::theorems::Theorem3) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    if t3.exact_two_followers {
        let _ = writeln!(
            o,
            "Theorem 3  N = 2: the one pair gossips every step, so the steps are exact, not a bound in expectation: at most {:.0} radial (Δ_r = {}) and {:.0} angular (Δ_θ = {}); the swarm takes at most {:.0} gossip steps{} (the transcribed B(Δ) = Δ²/8 · N(N²-1)(N-1)/4 does not hold for N = 2: B(2) = 0.75 where z = (1, -1) takes 1 step)",
            t3.radial_bound_steps,
            t3.radial_span,
            t3.angular_bound_steps,
            t3.angular_span,
            t3.proven_bound_steps,
            if t3.applies {
                ""
            } else {
                " (does not apply: not guaranteed)"
            }
        );
        return o;
    }
    let _ = writeln!(
        o,
        "Theorem 3  given Kashyap, Başar and Srikant's Lemma 7 as the paper transcribes it, B(Δ) = Δ²/8 · N(N²-1)(N-1)/4 gossip steps, N = {}; per coordinate: E[T_r] <= B(Δ_r = I(d_max) - I(d_min) = {}) = {:.1}, E[T_θ] <= B(Δ_θ = M - 1 = {}) = {:.1}",
        t3.followers,
        t3.radial_span,
        t3.radial_bound_steps,
        t3.angular_span,
        t3.angular_bound_steps
    );
    let _ = writeln!(
        o,
        "           swarm (both coordinates): E[T] = E[max(T_r, T_θ)] <= E[T_r] + E[T_θ] <= {:.1} gossip steps (proven, given Lemma 7){}",
        t3.proven_bound_steps,
        if t3.applies {
            ""
        } else {
            " (does not apply: not guaranteed)"
        }
    );
    let _ = writeln!(
        o,
        "           the paper's B(max(Δ_r, Δ_θ)) = B({}) = {:.1} bounds each coordinate, not both together: not proven for the swarm",
        t3.delta, t3.bound_steps
    );
    o
}

fn check_text(r: &CheckReport, large: &[LargeSnap]) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let _ = writeln!(o, "checks");
    for t in &r.theorems {
        let mark = match (t.holds, t.required) {
            (true, _) => "ok  ",
            (false, true) => "FAIL",
            (false, false) => "no  ",
        };
        let _ = writeln!(o, "  [{mark}] {}", t.title);
        let _ = writeln!(o, "         {}", t.detail);
    }
    o.push_str(&theorem3_text(&r.theorem3));
    let snaps = if large.is_empty() {
        String::new()
    } else {
        format!(
            " for the snapped targets: snapping moved {} by more than {:.0} % of the distance ({})",
            if large.len() == 1 {
                "one target".to_string()
            } else {
                format!("{} targets", large.len())
            },
            100.0 * LARGE_SNAP_FRACTION,
            large
                .iter()
                .map(|l| format!(
                    "follower {}: {:.3} m of {:.3} m, {:.0} %",
                    l.follower,
                    l.displacement_m,
                    l.distance_m,
                    100.0 * l.fraction()
                ))
                .collect::<Vec<_>>()
                .join("; ")
        )
    };
    let assumed = r.flight.as_ref().is_some_and(|f| {
        f.perception == controller::flown::PerceptionClass::Assumed
            && r.verdict == Verdict::Guaranteed
    });
    let given = if assumed {
        ", given the perception contract (this perception model does not keep it by construction; `swarm launch` monitors it)"
    } else {
        ""
    };
    let _ = writeln!(o, "verdict    {}{given}{snaps}", r.verdict.name());
    for reason in &r.reasons {
        let _ = writeln!(o, "  - {reason}");
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_scenario_is_guaranteed() -> anyhow::Result<()> {
        let s = Scenario::default_embedded()?;
        let r = check_scenario(&s);
        assert_eq!(r.verdict, Verdict::Guaranteed, "{:?}", r.reasons);
        Ok(())
    }

    #[test]
    fn the_json_carries_the_documented_fields() -> anyhow::Result<()> {
        let s = Scenario::default_embedded()?;
        let mut v = check_scenario_json(&s);
        merge(&mut v, check_json(&check_scenario(&s))?);
        for key in [
            "verdict", "reasons", "theorems", "theorem3", "targets", "scenario", "z_radial",
        ] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        assert!(
            v["theorem3"]["bound_steps"]
                .as_f64()
                .is_some_and(|b| b > 0.0)
        );
        assert_eq!(v["verdict"], "guaranteed");
        Ok(())
    }

    #[test]
    fn the_check_report_is_written_with_the_documented_keys_only() -> anyhow::Result<()> {
        let s = Scenario::default_embedded()?;
        let v = check_json(&check_scenario(&s))?;
        let keys = |v: &Value| -> Vec<String> {
            v.as_object()
                .map(|o| o.keys().cloned().collect())
                .unwrap_or_default()
        };
        assert_eq!(
            keys(&v),
            [
                "flight",
                "i_d_max",
                "i_d_min",
                "reasons",
                "s0_interval",
                "theorem3",
                "theorems",
                "verdict",
                "z_angular_lifted"
            ]
        );
        assert_eq!(
            keys(&v["theorem3"]),
            [
                "angular_bound_steps",
                "angular_span",
                "applies",
                "bound_steps",
                "delta",
                "exact_two_followers",
                "followers",
                "proven_bound_steps",
                "radial_bound_steps",
                "radial_span"
            ]
        );
        assert_eq!(
            keys(&v["theorems"][0]),
            ["detail", "holds", "id", "required", "title"]
        );
        assert_eq!(v["s0_interval"].as_array().map(Vec::len), Some(2));
        Ok(())
    }
}
