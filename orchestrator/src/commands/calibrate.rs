//! `swarm calibrate`: the paper's §IV perception-contract study (see [`crate::calibrate`]).

use super::CommandResult;
use anyhow::{Context, bail, ensure};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;
use swarm_studies::calibrate::infer::SafetySpec;
use swarm_studies::calibrate::study::{self, StudyConfig, StudyReport};
use swarm_studies::calibrate::tilt::{self, TiltConfig, TiltReport};
use vision::{Camera, Detector, Environment, PipelineOptions};

/// Arguments of `swarm calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// Environments (`neighborhood`, `mountains`, `karst`); repeat or separate with commas.
    #[arg(long = "env", value_delimiter = ',', num_args = 1.., default_value = "neighborhood",
          value_parser = ["neighborhood", "mountains", "karst"])]
    pub envs: Vec<String>,
    /// Fog levels (0 clear; the paper's range is 0..0.05); repeat or separate with commas.
    #[arg(long = "fog", value_delimiter = ',', num_args = 1.., default_value = "0")]
    pub fogs: Vec<f64>,
    /// Samples of the first (environment, fog) group.
    #[arg(long, default_value_t = 10_000)]
    pub samples: u64,
    /// Samples of every other group (default: --samples).
    #[arg(long)]
    pub other_samples: Option<u64>,
    /// Inner radius of the sampled annulus, metres.
    #[arg(long, default_value_t = 2.0)]
    pub r_min: f64,
    /// Outer radius of the sampled annulus, metres.
    #[arg(long, default_value_t = 20.0)]
    pub r_max: f64,
    /// Altitude of both drones above the datum, metres.
    #[arg(long, default_value_t = 12.0)]
    pub altitude: f64,
    /// Seed of the positions and the scenes (recorded in every row).
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Coverages p to infer contracts for (first drawn solid, second dashed).
    #[arg(long, value_delimiter = ',', num_args = 1.., default_value = "0.99,0.90")]
    pub coverage: Vec<f64>,
    /// d_min of the safe set, metres (Remark 1 check).
    #[arg(long, default_value_t = 2.0)]
    pub d_min: f64,
    /// d_max of the safe set, metres (Remark 1 check).
    #[arg(long, default_value_t = 20.0)]
    pub d_max: f64,
    /// Target distance of the followers, metres (default: sqrt(d_min · d_max)).
    #[arg(long)]
    pub target: Option<f64>,
    /// Feature detector.
    #[arg(long, default_value = "orb", value_parser = super::cli::DETECTORS.to_vec())]
    pub detector: String,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// Output folder: one CSV per group, summary.json, the figures.
    #[arg(long, default_value = "calib")]
    pub out: PathBuf,
    /// Do not sample: read the CSVs already in --out and redraw the figures and summary.
    #[arg(long)]
    pub replot: bool,
    /// Skip Fig. 5 (the match grid renders and estimates one pair per tile).
    #[arg(long)]
    pub no_fig5: bool,
    /// Tilt study instead of the fog study: camera roll and pitch ~ N(0, σ) per drone for each
    /// σ given (degrees, e.g. 0,1,2,5), in the first --env at the first --fog, --samples per
    /// level; every sample is estimated both level and de-rotated by the IMU attitude. Writes
    /// tilt-table.{csv,md}, calib-fig6-tilt.{png,svg} and tilt-summary.json.
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    pub tilt: Vec<f64>,
}

fn config(args: &CalibrateArgs) -> anyhow::Result<StudyConfig> {
    let mut envs: Vec<Environment> = Vec::new();
    for e in &args.envs {
        let env: Environment = e.parse().with_context(|| format!("--env {e:?}"))?;
        ensure!(
            !envs.contains(&env),
            "--env {e:?} is given twice: expected each environment once"
        );
        envs.push(env);
    }
    ensure!(!args.fogs.is_empty(), "--fog: expected at least one level");
    for (i, f) in args.fogs.iter().enumerate() {
        ensure!(
            f.is_finite() && (0.0..=1.0).contains(f),
            "--fog {f}: expected a fog level in [0, 1]"
        );
        ensure!(
            !args.fogs[..i].contains(f),
            "--fog {f} is given twice: expected each level once"
        );
    }
    for p in &args.coverage {
        ensure!(
            p.is_finite() && *p > 0.0 && *p <= 1.0,
            "--coverage {p}: expected a fraction in (0, 1]"
        );
    }
    ensure!(args.samples >= 1, "--samples 0: expected at least 1");
    ensure!(
        args.other_samples != Some(0),
        "--other-samples 0: expected at least 1"
    );
    ensure!(
        args.altitude.is_finite() && args.altitude > 0.0,
        "--altitude {}: expected metres > 0",
        args.altitude
    );
    ensure!(
        args.r_min.is_finite()
            && args.r_max.is_finite()
            && 0.0 < args.r_min
            && args.r_min < args.r_max,
        "--r-min {} --r-max {}: expected finite 0 < r_min < r_max",
        args.r_min,
        args.r_max
    );
    let target = args.target.unwrap_or((args.d_min * args.d_max).sqrt());
    let safety = SafetySpec::new(args.d_min, args.d_max, target)?;
    let detector: Detector = args
        .detector
        .parse()
        .with_context(|| format!("--detector {:?}", args.detector))?;
    Ok(StudyConfig {
        envs,
        fogs: args.fogs.clone(),
        samples: args.samples,
        other_samples: args.other_samples.unwrap_or(args.samples),
        r_min: args.r_min,
        r_max: args.r_max,
        altitude: args.altitude,
        seed: args.seed,
        coverages: args.coverage.clone(),
        safety,
        camera: Camera::default(),
        options: PipelineOptions::with_detector(detector),
        out: args.out.clone(),
    })
}

/// The samples' progress bar with its ETA; hidden with `--quiet` or when stderr is not a
/// terminal.
fn progress_bar(total: u64) -> anyhow::Result<ProgressBar> {
    let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
    if super::cli::global().quiet || !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} samples, {per_sec}, ETA {eta_precise} {msg}",
        )
        .context("progress bar template")?
        .progress_chars("=> "),
    );
    Ok(bar)
}

fn print_report(report: &StudyReport) {
    let s = &report.config.safety;
    println!(
        "perception contracts (d_min = {} m, d_max = {} m, target = {:.3} m for Remark 1):",
        s.d_min, s.d_max, s.target
    );
    println!(
        "{:<13} {:>7} {:>7} {:>7}  {:>5} {:>10} {:>9} {:>6} {:>8} {:>10}  S_0 (Remark 1)",
        "env", "fog", "samples", "failed", "p", "a_p", "θ_b,p(°)", "M_p", "PC held", "p >= (95%)"
    );
    for g in &report.groups {
        let s = &g.summary;
        if s.contracts.is_empty() {
            println!(
                "{:<13} {:>7} {:>7} {:>7}  no contract: {}",
                s.env,
                s.fog,
                s.samples,
                s.failed,
                s.no_contract.as_deref().unwrap_or("?")
            );
        }
        for c in &s.contracts {
            println!(
                "{:<13} {:>7} {:>7} {:>7}  {:>5} {:>10.4} {:>9.3} {:>6} {:>7.1}% {:>9.1}%  {}",
                s.env,
                s.fog,
                s.samples,
                s.failed,
                c.p,
                c.a_p,
                c.theta_b_p_deg,
                c.m_p.map_or("any".to_string(), |m| m.to_string()),
                c.pc_holds_all * 100.0,
                c.coverage_lower_95 * 100.0,
                if c.remark1.s0_nonempty {
                    format!("non-empty {:?}", c.remark1.s0_interval)
                } else {
                    format!("EMPTY {:?}", c.remark1.s0_interval)
                }
            );
        }
        if s.estimated > 0 {
            println!(
                "{:<13} {:>7} model fallbacks: {} of {} estimates (the first model rejected, the other used)",
                "", "", s.fallbacks, s.estimated
            );
        }
        if !s.failures.is_empty() {
            let f: Vec<String> = s.failures.iter().map(|(k, v)| format!("{k} {v}")).collect();
            println!("{:<13} {:>7} failed estimates: {}", "", "", f.join(", "));
        }
        if let Some(run) = &g.run {
            println!(
                "{:<13} {:>7} sampled in {:.1} s ({:.1} samples/s on {} threads)",
                "", "", run.wall_seconds, run.samples_per_second, run.threads
            );
        }
    }
    println!(
        "(PC held: Q(ŷ) = Q(y) for the inferred (a_p, M_p), over all samples, a failure counting as a violation;\n p is the fraction of these samples inside the bands; p >= (95%): the probability that a new estimate's errors fall in both bands is at least this, with 95 % confidence, for estimates drawn like these samples (DKW))"
    );
    for f in &report.figures {
        println!("figure: {}", f.display());
    }
    println!(
        "summary: {}",
        report.config.out.join("summary.json").display()
    );
}

fn tilt_config(args: &CalibrateArgs, study: StudyConfig) -> anyhow::Result<TiltConfig> {
    ensure!(
        !args.replot,
        "--replot with --tilt: the tilt study has no replot; run it again"
    );
    for (i, t) in args.tilt.iter().enumerate() {
        ensure!(
            t.is_finite() && (0.0..=10.0).contains(t),
            "--tilt {t}: expected a standard deviation in [0, 10] degrees"
        );
        ensure!(
            !args.tilt[..i].contains(t),
            "--tilt {t} is given twice: expected each level once"
        );
    }
    let env = study
        .envs
        .first()
        .cloned()
        .context("--env: expected an environment")?;
    Ok(TiltConfig {
        env,
        fog: study.fogs[0],
        tilts_deg: args.tilt.clone(),
        samples: study.samples,
        r_min: study.r_min,
        r_max: study.r_max,
        altitude: study.altitude,
        seed: study.seed,
        coverages: study.coverages,
        safety: study.safety,
        camera: study.camera,
        options: study.options,
        out: study.out,
    })
}

fn print_tilt_report(report: &TiltReport) {
    let c = &report.config;
    println!(
        "contract vs camera tilt ({} fog {}, {} samples per level, roll and pitch ~ N(0, σ) per drone; p = {}):",
        c.env.name(),
        c.fog,
        c.samples,
        c.coverages.first().copied().unwrap_or(0.99)
    );
    println!(
        "{:>6} {:<6} {:>7} {:>6} {:>10} {:>11} {:>9} {:>9} {:>6} {:>8}  S_0",
        "σ(°)",
        "mode",
        "samples",
        "failed",
        "err(m)",
        "med|ln r̂/r|",
        "a_p",
        "θ_b,p(°)",
        "M_p",
        "PC held"
    );
    for g in &report.groups {
        let s = &g.summary;
        let opt = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
        let c = s.contracts.first();
        println!(
            "{:>6} {:<6} {:>7} {:>6} {:>10} {:>11} {:>9} {:>9} {:>6} {:>8}  {}",
            g.tilt_deg,
            g.mode.name(),
            s.samples,
            s.failed,
            opt(g.mean_error_m, 3),
            opt(s.median_abs_log_error, 4),
            opt(c.map(|c| c.a_p), 4),
            opt(c.map(|c| c.theta_b_p_deg), 3),
            c.and_then(|c| c.m_p).map_or("-".into(), |m| m.to_string()),
            c.map_or("-".into(), |c| format!("{:.1}%", c.pc_holds_all * 100.0)),
            c.map_or("-", |c| if c.remark1.s0_nonempty {
                "non-empty"
            } else {
                "EMPTY"
            }),
        );
    }
    println!("sampled in {:.1} s", report.wall_seconds);
    for f in &report.files {
        println!("written: {}", f.display());
    }
}

/// Runs `swarm calibrate`.
pub fn run(args: &CalibrateArgs) -> CommandResult {
    let config = config(args)?;
    if !args.tilt.is_empty() {
        let tilt = tilt_config(args, config)?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(args.jobs)
            .build()
            .context("cannot start the worker threads")?;
        let bar = progress_bar(tilt.samples * tilt.tilts_deg.len() as u64)?;
        let report = pool
            .install(|| tilt::run(&tilt, &bar))
            .context("tilt study failed")?;
        bar.finish_and_clear();
        print_tilt_report(&report);
        return Ok(ExitCode::SUCCESS);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs)
        .build()
        .context("cannot start the worker threads")?;
    let runs = if args.replot {
        if !config.out.is_dir() {
            bail!(
                "--replot: {} is not a folder with calibration CSVs",
                config.out.display()
            );
        }
        Vec::new()
    } else {
        let bar = progress_bar(config.total_samples())?;
        let runs = pool
            .install(|| study::sample_all(&config, &bar))
            .context("sampling failed")?;
        bar.finish_and_clear();
        runs
    };
    let tiles = if args.no_fig5 {
        Vec::new()
    } else {
        study::match_tiles(&config).context("Fig. 5 (feature matches)")?
    };
    let report = study::analyse(&config, &runs, &tiles).context("analysis failed")?;
    print_report(&report);
    Ok(ExitCode::SUCCESS)
}
