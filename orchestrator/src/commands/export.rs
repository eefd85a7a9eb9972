//! `swarm export RUN --format mcap|parquet|csv [-o FILE]`: a launched run (a folder written by
//! `swarm launch --out RUN`) as a rosbag2 file in MCAP storage (ROS 2 messages in CDR, for
//! `ros2 bag`, RViz and Foxglove) or as one flat table, a row per round per mover (Parquet or
//! CSV, for pandas and polars). Writes `RUN/run.mcap`, `RUN/rounds.parquet` or
//! `RUN/rounds.csv` unless `-o` names the file.
//!
//! Exit code 0 after writing, 2 on bad input (a missing folder or file, a malformed line),
//! with the file and line named.

use super::CommandResult;
use clap::builder::TypedValueParser;
use std::path::PathBuf;
use std::process::ExitCode;
use swarm_export::{Format, Report, export};

/// The export formats (`mcap`, `parquet`, `csv`).
pub fn format() -> impl TypedValueParser<Value = Format> {
    super::cli::one_of(&["mcap", "parquet", "csv"])
}

/// Arguments of `swarm export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The run folder (`swarm launch --out RUN`), with `rounds.jsonl` and `view-header.json`
    /// or `summary.json`.
    pub run: PathBuf,
    /// What to write: `mcap` (a rosbag2 file), `parquet` or `csv` (one row per round per mover).
    #[arg(long, value_name = "FORMAT", value_parser = format())]
    pub format: Format,
    /// The output file [default: RUN/run.mcap, RUN/rounds.parquet or RUN/rounds.csv].
    #[arg(short = 'o', long = "out", value_name = "FILE")]
    pub out: Option<PathBuf>,
}

/// Prints what an export wrote.
pub fn print_report(r: &Report) {
    let what = match r.format {
        Format::Mcap => "messages",
        Format::Parquet | Format::Csv => "rows",
    };
    println!(
        "exported {} rounds ({} {what}, {} bytes) to {}",
        r.rounds,
        r.items,
        r.bytes,
        r.path.display()
    );
    if r.incomplete_bytes > 0 {
        eprintln!(
            "swarm export: warning: the last line of rounds.jsonl is incomplete ({} bytes, a killed run?): left out",
            r.incomplete_bytes
        );
    }
}

/// Runs `swarm export`.
pub fn run(args: &ExportArgs) -> CommandResult {
    let report = export(&args.run, args.format, args.out.as_deref())?;
    print_report(&report);
    Ok(ExitCode::SUCCESS)
}
