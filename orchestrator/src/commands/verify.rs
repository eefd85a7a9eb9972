//! `swarm verify [SCENARIO.toml] [--json] [--max-states N]`: exact exploration of every state
//! reachable from the scenario's initial state.
//!
//! Exit code 0 when it converges almost surely and stays safe, 1 otherwise, 2 on bad input or
//! a state space over the limit. With `--box R`: exit code 0 when no state that `check` calls
//! `guaranteed` fails to converge, to stay safe, or to reach the target in both coordinates
//! within Theorem 3's proven bound `B(Δ_r) + B(Δ_θ)` expected steps.

use super::CommandResult;
use super::check::{
    check_scenario_json, check_scenario_under, load, merge, scenario_text, theorem3_text,
};
use anyhow::Context;
use controller::verify::{DEFAULT_MAX_STATES, VerifyProblem, VerifyReport, verify};
use controller::zsystem::{ZState, ZSystem};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `swarm verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {
    /// Scenario file (TOML); the embedded default scenario when omitted.
    pub scenario: Option<PathBuf>,
    /// Override a scenario key before validation, e.g. `--set swarm.followers=12` or
    /// `--set run.schedule=parallel` (repeatable; recorded in the output).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Print one JSON object (stable field names: docs/guide/src/json-output.md) instead of the report.
    #[arg(long)]
    pub json: bool,
    /// Refuse state spaces larger than this.
    #[arg(long, default_value_t = DEFAULT_MAX_STATES)]
    pub max_states: usize,
    /// Instead of the scenario's initial state, verify every state of the box of index errors
    /// with radial errors in `-R..=R` and every angular residue, and compare each with the
    /// verdict of `swarm check` (the scenario gives the quantizer, targets and safety).
    #[arg(long, value_name = "R")]
    pub r#box: Option<i64>,
    /// Which pairs gossip in one round: `sequential` (one pair), `parallel` (a seeded random
    /// set of pairs three or more apart) or `async` (verified as its embedded chain, the
    /// sequential one: docs/model.md §5) [default: the scenario's `run.schedule`].
    #[arg(long, value_name = "SCHEDULE", value_parser = super::cli::schedule())]
    pub schedule: Option<controller::Schedule>,
}

/// Runs `swarm verify`.
pub fn run(args: &VerifyArgs) -> CommandResult {
    let s = load(args.scenario.as_deref(), &args.set)?;
    if let Some(radius) = args.r#box {
        return run_box(&s, radius, args);
    }
    let targets = s.target_cells();
    let initial = ZState::from_cells(&s.quantizer, &s.initial.cells, &targets);
    let schedule = args.schedule.unwrap_or(s.run.schedule);
    let offsets = s.initial_offsets();
    let started = std::time::Instant::now();
    let spinner = super::cli::progress(None, "exploring the reachable states");
    let report = verify(&VerifyProblem {
        system: ZSystem::new(s.omega, s.angle_update, s.quantizer.sectors()),
        quantizer: s.quantizer,
        d_min: s.safety.d_min,
        d_max: s.safety.d_max,
        targets: &targets,
        initial: vec![initial],
        max_states: args.max_states,
        schedule,
        motion: Some(controller::verify::VerifyMotion {
            path: s.motion,
            offsets: &offsets,
            stop_at_first_unsafe: false,
        }),
    })
    .with_context(|| format!("{}: exact verification", s.origin));
    spinner.finish_and_clear();
    let report = report?;
    let elapsed = started.elapsed().as_secs_f64();
    let check = check_scenario_under(&s, schedule);
    if args.json {
        let mut v = check_scenario_json(&s);
        merge(&mut v, report_json(&report, elapsed));
        merge(
            &mut v,
            json!({
                "check_verdict": check.verdict.name(),
                "theorem3_bound_steps": check.theorem3.bound_steps,
                "theorem3_proven_bound_steps": check.theorem3.proven_bound_steps,
                "within_proven_bound": report.expected_steps.map(|e| e <= check.theorem3.proven_bound_steps),
                "schedule": schedule.name(),
                "chain": chain_of(schedule),
            }),
        );
        println!(
            "{}",
            serde_json::to_string_pretty(&v).context("encoding the report as JSON")?
        );
    } else {
        print!("{}", scenario_text(&s));
        if schedule == controller::Schedule::Async {
            println!("schedule   {}: {}", schedule.name(), chain_of(schedule));
        }
        print!("{}", report_text(&report, elapsed));
        println!("check      verdict {}", check.verdict.name());
        print!("{}", theorem3_text(&check.theorem3));
        if let Some(e) = report.expected_steps {
            println!(
                "           exact E[T] {e:.6} is {} the proven bound {:.1}",
                if e <= check.theorem3.proven_bound_steps {
                    "within"
                } else {
                    "ABOVE"
                },
                check.theorem3.proven_bound_steps
            );
        }
    }
    Ok(if report.converges && report.safe {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Which chain the verifier explores under `schedule`.
fn chain_of(schedule: controller::Schedule) -> &'static str {
    match schedule {
        controller::Schedule::Sequential => {
            "the sequential chain (one uniformly random pair per step)"
        }
        controller::Schedule::Parallel => {
            "the parallel chain (each round a drawn set of pairs, with its exact probability)"
        }
        controller::Schedule::Async => {
            "the sequential chain: every async update is one pair's sequential step, and with instantaneous gossips the Poisson clocks' embedded chain is the uniform pair choice; E[steps] counts updates, not dropped ticks or time (docs/model.md §5)"
        }
    }
}

/// `--box R`: every state of the box, each compared with the theorem checks.
fn run_box(s: &swarm_scenario::Scenario, radius: i64, args: &VerifyArgs) -> CommandResult {
    if !(0..=64).contains(&radius) {
        anyhow::bail!("--box {radius}: expected a radius in 0..=64");
    }
    let n = s.swarm.followers;
    let m = s.quantizer.sectors();
    let count = (2.0 * radius as f64 + 1.0).powi(n as i32) * f64::from(m).powi(n as i32);
    if count > args.max_states as f64 {
        anyhow::bail!(
            "--box {radius}: the box holds {count:.0} states ({n} followers, M = {m}), over the limit of {} states",
            args.max_states
        );
    }
    let targets = s.target_cells();
    let states = controller::verify::box_states(n, radius, m, false);
    let started = std::time::Instant::now();
    let spinner = super::cli::progress(None, "exploring the reachable states");
    let report = verify(&VerifyProblem {
        system: ZSystem::new(s.omega, s.angle_update, m),
        quantizer: s.quantizer,
        d_min: s.safety.d_min,
        d_max: s.safety.d_max,
        targets: &targets,
        initial: states,
        max_states: args.max_states,
        motion: Some(controller::verify::VerifyMotion {
            path: s.motion,
            offsets: &[],
            stop_at_first_unsafe: false,
        }),
        schedule: args.schedule.unwrap_or(s.run.schedule),
    })
    .with_context(|| format!("{}: exact verification of the box ±{radius}", s.origin));
    spinner.finish_and_clear();
    let report = report?;
    let elapsed = started.elapsed().as_secs_f64();
    let t = BoxTally::of(s, &targets, &report, args);
    if args.json {
        print_box_json(s, radius, &report, &t, elapsed)?;
    } else {
        print_box_text(s, radius, &report, &t, elapsed);
    }
    Ok(if t.failing == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The box's verdicts counted, with `swarm check`'s verdict on each state.
struct BoxTally {
    converging: usize,
    safe: usize,
    guaranteed: usize,
    /// Guaranteed states that fail to converge, to stay safe or to meet the proven bound.
    failing: usize,
    first_failing: Option<ZState>,
    // Theorem 3 on the guaranteed states: the exact E[T] (to z = 0 in both coordinates) against
    // the proven B(Δ_r) + B(Δ_θ) and the paper's B(max(Δ_r, Δ_θ)).
    both_active: usize,
    above_proven: usize,
    above_paper: usize,
    first_above_proven: Option<ZState>,
    first_above_paper: Option<ZState>,
    worst: Option<(f64, ZState)>,
    theorem3: Option<controller::theorems::Theorem3>,
}

impl BoxTally {
    /// Counts `report`'s initial states, each checked by the theorems under the scenario.
    fn of(
        s: &swarm_scenario::Scenario,
        targets: &[controller::Cell],
        report: &VerifyReport,
        args: &VerifyArgs,
    ) -> BoxTally {
        let (mut guaranteed, mut failing, mut converging, mut safe) =
            (0usize, 0usize, 0usize, 0usize);
        let mut first_failing = None;
        let (mut both_active, mut above_proven, mut above_paper) = (0usize, 0usize, 0usize);
        let (mut first_above_proven, mut first_above_paper) = (None, None);
        let mut worst: Option<(f64, ZState)> = None;
        let mut theorem3 = None;
        for v in &report.per_initial {
            converging += usize::from(v.converges);
            safe += usize::from(v.safe);
            let cells = v.state.to_cells(&s.quantizer, targets);
            let c = controller::theorems::check(&controller::theorems::CheckInput {
                quantizer: s.quantizer,
                omega: s.omega,
                update: s.angle_update,
                d_min: s.safety.d_min,
                d_max: s.safety.d_max,
                targets,
                initial: &cells,
                snap_displacements_m: &[],
                flight: Some(s.flight_spec(args.schedule.unwrap_or(s.run.schedule), &[])),
            });
            if c.verdict == controller::theorems::Verdict::Guaranteed {
                guaranteed += 1;
                both_active += usize::from(
                    v.state.radial.iter().any(|&r| r != 0)
                        && v.state.angular.iter().any(|&a| a != 0),
                );
                let e = v.expected_steps.unwrap_or(f64::INFINITY);
                let t3 = &c.theorem3;
                let over_proven = e > t3.proven_bound_steps;
                if over_proven {
                    above_proven += 1;
                    first_above_proven.get_or_insert_with(|| v.state.clone());
                }
                if e > t3.bound_steps {
                    above_paper += 1;
                    first_above_paper.get_or_insert_with(|| v.state.clone());
                }
                if worst.as_ref().is_none_or(|(w, _)| e > *w) {
                    worst = Some((e, v.state.clone()));
                }
                theorem3.get_or_insert_with(|| c.theorem3.clone());
                if !(v.converges && v.safe) || over_proven {
                    failing += 1;
                    first_failing.get_or_insert_with(|| v.state.clone());
                }
            }
        }
        BoxTally {
            converging,
            safe,
            guaranteed,
            failing,
            first_failing,
            both_active,
            above_proven,
            above_paper,
            first_above_proven,
            first_above_paper,
            worst,
            theorem3,
        }
    }
}

/// `--box R --json`: the scenario's check JSON with the box's counts merged in.
fn print_box_json(
    s: &swarm_scenario::Scenario,
    radius: i64,
    report: &VerifyReport,
    t: &BoxTally,
    elapsed: f64,
) -> anyhow::Result<()> {
    let initial_states = report.per_initial.len();
    let mut v = check_scenario_json(s);
    merge(
        &mut v,
        json!({
            "box": {
                "radius": radius,
                "initial_states": initial_states,
                "converging": t.converging,
                "safe": t.safe,
                "guaranteed": t.guaranteed,
                "guaranteed_failing": t.failing,
                "example_guaranteed_failing": t.first_failing,
                "guaranteed_both_coordinates_active": t.both_active,
                "max_expected_steps_guaranteed": t.worst.as_ref().map(|(e, _)| *e),
                "example_max_expected_steps": t.worst.as_ref().map(|(_, s)| s),
                "theorem3_proven_bound_steps": t.theorem3.as_ref().map(|t| t.proven_bound_steps),
                "theorem3_bound_steps": t.theorem3.as_ref().map(|t| t.bound_steps),
                "above_proven_bound": t.above_proven,
                "example_above_proven_bound": t.first_above_proven,
                "above_paper_bound": t.above_paper,
                "example_above_paper_bound": t.first_above_paper,
            },
            "states": report.states,
            "transitions": report.transitions,
            "elapsed_s": elapsed,
        }),
    );
    println!(
        "{}",
        serde_json::to_string_pretty(&v).context("encoding the report as JSON")?
    );
    Ok(())
}

/// `--box R`: the scenario, then the box's counts and Theorem 3 on its guaranteed states.
fn print_box_text(
    s: &swarm_scenario::Scenario,
    radius: i64,
    report: &VerifyReport,
    t: &BoxTally,
    elapsed: f64,
) {
    let initial_states = report.per_initial.len();
    let (converging, safe, guaranteed, failing) = (t.converging, t.safe, t.guaranteed, t.failing);
    let (both_active, above_proven, above_paper) = (t.both_active, t.above_proven, t.above_paper);
    print!("{}", scenario_text(s));
    println!(
        "box        radial errors in ±{radius}, every angular residue: {initial_states} initial states, {} reachable states explored in {elapsed:.3} s",
        report.states
    );
    println!(
        "converge   {converging} of {initial_states} almost surely; safe {safe} of {initial_states}"
    );
    println!(
        "check      {guaranteed} called guaranteed ({both_active} with both coordinates away from the target); {failing} of them fail to converge, to stay safe or to meet Theorem 3's proven bound{}",
        t.first_failing
            .as_ref()
            .map(|f| format!(" (e.g. z_r = {:?}, z_θ = {:?})", f.radial, f.angular))
            .unwrap_or_default()
    );
    if let (Some(t3), Some((e, w))) = (&t.theorem3, &t.worst) {
        println!(
            "Theorem 3  exact E[T] to the target in both coordinates, guaranteed states: at most {e:.3} (z_r = {:?}, z_θ = {:?})",
            w.radial, w.angular
        );
        println!(
            "           proven B(Δ_r) + B(Δ_θ) = {:.1}: {above_proven} states above it",
            t3.proven_bound_steps
        );
        println!(
            "           paper's B(max(Δ_r, Δ_θ)) = {:.1} (not proven for the swarm): {above_paper} states above it{}",
            t3.bound_steps,
            t.first_above_paper
                .as_ref()
                .map(|f| format!(" (e.g. z_r = {:?}, z_θ = {:?})", f.radial, f.angular))
                .unwrap_or_else(|| " on this box".into())
        );
    }
}

fn report_json(r: &VerifyReport, elapsed_s: f64) -> serde_json::Value {
    json!({
        "states": r.states,
        "transitions": r.transitions,
        "converges": r.converges,
        "safe": r.safe,
        "expected_steps": r.expected_steps,
        "expected_rounds": r.expected_rounds,
        "target_reachable": r.target_reachable,
        "stuck_states": r.stuck_states,
        "unsafe_states": r.unsafe_states,
        "example_stuck": r.example_stuck,
        "example_unsafe": r.example_unsafe,
        "motion": r.motion,
        "elapsed_s": elapsed_s,
    })
}

fn report_text(r: &VerifyReport, elapsed_s: f64) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "explored   {} reachable states, {} transitions in {:.3} s",
        r.states, r.transitions, elapsed_s
    );
    if let Some(rounds) = r.expected_rounds {
        let _ = writeln!(
            o,
            "parallel   exact E[rounds] {rounds:.6} (each round updates a set of pairs three or more apart)"
        );
    }
    let _ = writeln!(
        o,
        "converges  {} (almost surely, uniform random pair choice){}",
        if r.converges { "yes" } else { "NO" },
        if r.target_reachable {
            ""
        } else {
            "; the target is never reached"
        }
    );
    if let Some(s) = &r.example_stuck {
        let _ = writeln!(
            o,
            "           {} states cannot reach the target, e.g. z_r = {:?}, z_θ = {:?}",
            r.stuck_states, s.radial, s.angular
        );
    }
    let _ = writeln!(o, "safe       {}", if r.safe { "yes" } else { "NO" });
    if let Some(m) = &r.motion {
        let _ = writeln!(
            o,
            "motion     over every reachable transition as flown: closest consecutive {:.3} m, farthest {:.3} m, closest any two {:.3} m (drones {} and {})",
            m.closest_consecutive_m,
            m.farthest_consecutive_m,
            m.closest_any_m,
            m.closest_any_pair.0,
            m.closest_any_pair.1
        );
        if let Some(s) = &m.example {
            let _ = writeln!(
                o,
                "           {} reachable states start a motion that leaves the safe set, e.g. z_r = {:?}, z_θ = {:?}",
                m.unsafe_states, s.radial, s.angular
            );
        }
    }
    if let Some(s) = &r.example_unsafe {
        let _ = writeln!(
            o,
            "           {} reachable states are unsafe (a cell outside (d_min, d_max) or a motion that leaves the safe set), e.g. z_r = {:?}, z_θ = {:?}",
            r.unsafe_states, s.radial, s.angular
        );
    }
    match r.expected_steps {
        Some(e) => {
            let _ = writeln!(o, "E[steps]   {e:.6} gossip steps to the target (exact)");
        }
        None => {
            let _ = writeln!(
                o,
                "E[steps]   infinite (the target is not reached almost surely)"
            );
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_oversized_state_space_is_an_error_naming_the_limit() {
        let e = run(&VerifyArgs {
            scenario: None,
            set: Vec::new(),
            json: false,
            max_states: 10,
            r#box: None,
            schedule: None,
        })
        .expect_err("the default scenario has more than 10 states");
        assert!(format!("{e:#}").contains("limit of 10 states"), "{e:#}");
    }
}
