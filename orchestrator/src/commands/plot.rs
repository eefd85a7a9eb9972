//! `swarm plot RUN [-o DIR] [--x rounds|time]`: the figure of one launched run (a folder
//! written by `swarm launch --out RUN`): formation error, `z` per follower, consecutive
//! distances against `d_min`/`d_max` and the perception contract's verdicts. Writes `run.png`
//! and `run.svg` into `DIR` (default `RUN/plots/`).
//!
//! Exit code 0 after drawing, 2 on bad input (a missing folder or file, a malformed line, no
//! rounds), with the file and line named.

use super::CommandResult;
use std::path::PathBuf;
use std::process::ExitCode;
use swarm_studies::run_plot::{Kind, XAxis, plot_run};

/// What the x axis counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum XArg {
    /// Rounds (`async` runs: updates, in the order their motions ended).
    Rounds,
    /// Simulated seconds (`async` runs: flight seconds).
    Time,
}

/// Arguments of `swarm plot`.
#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// The run folder (`swarm launch --out RUN`), with `rounds.jsonl` and `summary.json`.
    pub run: PathBuf,
    /// Output folder [default: RUN/plots].
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// The x axis: rounds or simulated seconds.
    #[arg(long = "x", value_enum, default_value_t = XArg::Rounds)]
    pub x: XArg,
}

/// Runs `swarm plot`.
pub fn run(args: &PlotArgs) -> CommandResult {
    let out = args.out.clone().unwrap_or_else(|| args.run.join("plots"));
    let x = match args.x {
        XArg::Rounds => XAxis::Rounds,
        XArg::Time => XAxis::Time,
    };
    let plotted = plot_run(&args.run, &out, x)?;
    let unit = match plotted.kind {
        Kind::LockStep => "rounds",
        Kind::Async => "updates",
    };
    println!(
        "plotted {} {unit} of {} (summary.json: {} rounds)",
        plotted.points,
        args.run.display(),
        plotted.summary_rounds
    );
    for f in &plotted.files {
        println!("wrote {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}
