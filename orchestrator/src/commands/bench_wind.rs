//! `swarm bench --wind W,... [--gains ω,...]`: the arguments and the report of the wind study
//! (`swarm_studies::bench::wind`).

use super::CommandResult;
use anyhow::Context;
use serde_json::json;
use std::process::ExitCode;
use std::time::Instant;
use swarm_studies::bench::report::write_json;
use swarm_studies::bench::wind::{
    MARGIN_FACTOR, WindCell, WindPlan, wind_csv, wind_margins, wind_plot, wind_sweep, wind_table,
};

/// What `swarm bench --wind` was asked (from its arguments).
pub struct WindArgs<'a> {
    /// The scenario file.
    pub scenario: Option<&'a std::path::Path>,
    /// `--set` overrides.
    pub set: &'a [String],
    /// `--wind`.
    pub wind: Vec<f64>,
    /// `--gains`.
    pub gains: Vec<f64>,
    /// `--trials`.
    pub trials: usize,
    /// `--wind-max-rounds`.
    pub wind_max_rounds: u64,
    /// `--out`.
    pub out: &'a std::path::Path,
    /// The worker threads.
    pub pool: rayon::ThreadPool,
}

/// Runs the wind study.
pub fn run_wind(args: &WindArgs<'_>, seed: u64, started: Instant) -> CommandResult {
    for (flag, vals, ok) in [
        (
            "--wind",
            &args.wind,
            (|v: f64| (0.0..=60.0).contains(&v)) as fn(f64) -> bool,
        ),
        ("--gains", &args.gains, |v: f64| v.is_finite() && v > 0.0),
    ] {
        if let Some(v) = vals.iter().find(|v| !ok(**v)) {
            anyhow::bail!(
                "{flag} {v}: expected {}",
                if flag == "--wind" {
                    "wind speeds in [0, 60] m/s"
                } else {
                    "natural frequencies > 0 rad/s"
                }
            );
        }
    }
    if args.trials == 0 {
        anyhow::bail!("--trials 0: expected at least 1 trial per (wind, gain)");
    }
    std::fs::create_dir_all(args.out)
        .with_context(|| format!("{}: cannot create the output folder", args.out.display()))?;
    let plan = WindPlan {
        path: args.scenario,
        overrides: args.set,
        winds: args.wind.clone(),
        gains: args.gains.clone(),
        trials: args.trials,
        seed,
        max_rounds: args.wind_max_rounds,
    };
    let base = plan.scenario(0.0, args.gains[0], 0, 0.0)?;
    let pool = &args.pool;
    let threads = pool.current_num_threads();
    let quiet = super::cli::global().quiet;
    let progress = |c: &WindCell| {
        if !quiet {
            eprintln!(
                "wind {:>5} m/s, ω_n {:>4} rad/s: {}/{} guaranteed, {:.0} % safe and converged, worst {:.3} m, path error {:.3} m ({:.1} s)",
                c.wind_mps,
                c.omega_n,
                c.guaranteed(),
                c.trials.len(),
                100.0 * c.safe_and_converged(),
                c.worst_min_any_m(),
                c.max_path_error_m(0).max(c.max_path_error_m(1)),
                started.elapsed().as_secs_f64()
            );
        }
    };
    let cells = pool.install(|| wind_sweep(&plan, &progress))?;
    let margins = wind_margins(&plan, &cells)?;
    let csv = args.out.join("wind.csv");
    let json_path = args.out.join("wind.json");
    let png = args.out.join("wind.png");
    let svg = args.out.join("wind.svg");
    std::fs::write(&csv, wind_csv(&cells))
        .with_context(|| format!("cannot write {}", csv.display()))?;
    let title = format!(
        "{}: quadrotors in Dryden wind, {} trials per point, seed {seed}, {} m/s, d_min {} m",
        base.name, args.trials, base.swarm.speed_mps, base.safety.d_min
    );
    wind_plot(&png, &svg, &title, &cells, &margins, base.safety.d_min)?;
    let elapsed = started.elapsed().as_secs_f64();
    let doc = json!({
        "seed": seed,
        "scenario": swarm_runtime::summary_scenario_json(&base),
        "rule": {
            "trial": "trial t is the scenario seeded seed + t with [vehicle] model = quadrotor, wind_mps = the wind, position_gain = ω_n², velocity_gain = 2 ζ ω_n; flown only if check calls it guaranteed; exact agents (ŷ = truth + the tilt's shift), move_from = cell, the runtime's world and scheduler",
            "margin": format!("vehicle.tracking_error_m = {MARGIN_FACTOR} × the largest path error of the even trials under the strongest wind; the odd trials validate it"),
        },
        "trials": args.trials,
        "threads": threads,
        "elapsed_s": elapsed,
        "margins": margins,
        "cells": cells,
    });
    write_json(&json_path, &doc)?;
    print!("{}", wind_table(&cells, &margins));
    println!(
        "\nwrote {}, {}, {}, {} ({elapsed:.1} s, {threads} threads, seed {seed})",
        csv.display(),
        json_path.display(),
        png.display(),
        svg.display()
    );
    Ok(ExitCode::SUCCESS)
}
