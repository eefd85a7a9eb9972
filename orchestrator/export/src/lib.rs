//! A recorded run in the formats other tools read: a rosbag2 file (MCAP storage, ROS 2
//! messages in CDR with their schemas) for `ros2 bag`, RViz and Foxglove, and one flat table
//! (Parquet or CSV, a row per round per mover) for pandas and polars.
//!
//! It reads only the run folder `swarm launch --out` writes (`view-header.json` or
//! `summary.json`, `rounds.jsonl`, `frames.jsonl` and its PNGs), like the viewer, so it can
//! export a finished run or one that was killed.
//!
//! ```no_run
//! use swarm_export::{Format, export};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let report = export(std::path::Path::new("runs/demo"), Format::Mcap, None)?;
//! println!("{} rounds in {}", report.rounds, report.path.display());
//! # Ok(())
//! # }
//! ```
//!
//! Modules, each using only those listed before it: `ros`, `run`, `table`, `parquet`, `live`.

use std::path::{Path, PathBuf};

/// Live ROS 2 topics over Zenoh, as rmw_zenoh publishes them.
pub mod live;
/// The flat table as a Parquet file.
pub mod parquet;
/// The run as ROS 2 messages and as a rosbag2 file.
pub mod ros;
/// Reading a run folder.
pub mod run;
/// The flat table: its columns and rows, and the CSV.
pub mod table;

/// What to export to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// A rosbag2 file in MCAP storage (`run.mcap`).
    Mcap,
    /// A Parquet file, one row per round per mover (`rounds.parquet`).
    Parquet,
    /// The same table as CSV (`rounds.csv`).
    Csv,
}

impl Format {
    /// Every format, in the order `--format` lists them.
    pub const ALL: [Format; 3] = [Format::Mcap, Format::Parquet, Format::Csv];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Format::Mcap => "mcap",
            Format::Parquet => "parquet",
            Format::Csv => "csv",
        }
    }

    /// The file it writes into the run folder when no output is given.
    pub fn default_file(self) -> &'static str {
        match self {
            Format::Mcap => "run.mcap",
            Format::Parquet => "rounds.parquet",
            Format::Csv => "rounds.csv",
        }
    }
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Format::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| format!("unknown export format {s:?}: expected mcap, parquet or csv"))
    }
}

/// Exporting a run failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The run folder is not a folder.
    #[error("run folder {dir} does not exist (expected a folder written by `swarm launch --out`)")]
    NoRun {
        /// The folder given.
        dir: PathBuf,
    },
    /// The folder has no `rounds.jsonl`.
    #[error("{path} does not exist: not a launched run (expected one JSON line per round)")]
    NoRounds {
        /// The missing file.
        path: PathBuf,
    },
    /// The run's header (the scenario's facts) is missing or wrong.
    #[error(transparent)]
    Header(#[from] swarm_viewer::header::HeaderError),
    /// A line of `rounds.jsonl` is not a round.
    #[error(transparent)]
    Rounds(#[from] swarm_viewer::rounds::RoundsError),
    /// A line of `frames.jsonl` is not a frame record.
    #[error(transparent)]
    Frames(#[from] swarm_viewer::frames::FramesError),
    /// A recorded frame's PNG could not be read.
    #[error("cannot read the frame of round {round} ({path})")]
    Frame {
        /// A PNG named by `frames.jsonl`.
        path: PathBuf,
        /// Its round.
        round: u64,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The output could not be written.
    #[error("cannot write {path}")]
    Write {
        /// The output file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("cannot write the bag {path}")]
    Mcap {
        /// The output file.
        path: PathBuf,
        /// The MCAP writer's error.
        #[source]
        source: mcap::McapError,
    },
    /// The Parquet writer failed.
    #[error("cannot write the Parquet file {path}")]
    Parquet {
        /// The output file.
        path: PathBuf,
        /// The Parquet writer's error.
        #[source]
        source: ::parquet::errors::ParquetError,
    },
    /// The CSV writer failed.
    #[error("cannot write the CSV file {path}")]
    Csv {
        /// The output file.
        path: PathBuf,
        /// The CSV writer's error.
        #[source]
        source: csv::Error,
    },
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The file written.
    pub path: PathBuf,
    /// The format.
    pub format: Format,
    /// Rounds exported.
    pub rounds: u64,
    /// Table rows (Parquet, CSV) or messages (MCAP).
    pub items: u64,
    /// The file's size, bytes.
    pub bytes: u64,
    /// Bytes of an incomplete last line of `rounds.jsonl` that were left out (a killed run).
    pub incomplete_bytes: usize,
}

/// Exports the run in `dir` as `format` to `out` (by default [`Format::default_file`] in `dir`).
pub fn export(dir: &Path, format: Format, out: Option<&Path>) -> Result<Report, ExportError> {
    let run = run::Run::read(dir)?;
    let path = out.map_or_else(|| dir.join(format.default_file()), Path::to_path_buf);
    let items = match format {
        Format::Mcap => ros::bag::write_bag(&run, &path)?.messages,
        Format::Parquet => {
            let rows = table::rows(&run);
            parquet::write_parquet(&rows, &path)?;
            rows.len() as u64
        }
        Format::Csv => {
            let rows = table::rows(&run);
            table::write_csv(&rows, &path)?;
            rows.len() as u64
        }
    };
    let bytes = std::fs::metadata(&path)
        .map(|m| m.len())
        .map_err(|source| ExportError::Write {
            path: path.clone(),
            source,
        })?;
    Ok(Report {
        path,
        format,
        rounds: run.steps.len() as u64,
        items,
        bytes,
        incomplete_bytes: run.incomplete_bytes,
    })
}
