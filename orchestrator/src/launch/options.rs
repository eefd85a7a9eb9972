//! What a launch is asked to do, and how it can fail before or outside the rounds.

use super::config::{Fault, MoveFrom};
use super::record::RecordError;
use super::supervise::SpawnError;
use crate::scenario::Scenario;
use broker_free_ipc::{NodeOpenError, PortOpenError, RunId};
use std::path::PathBuf;
use std::time::Duration;

/// How to launch a run.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// The validated scenario.
    pub scenario: Scenario,
    /// The run id (IPC prefix).
    pub run_id: RunId,
    /// Folder for `rounds.jsonl`, `summary.json`, the agents' configuration and logs.
    pub out_dir: PathBuf,
    /// The `agent` binary.
    pub agent_bin: PathBuf,
    /// Write a merged Chrome trace of all processes here.
    pub trace: Option<PathBuf>,
    /// What the movers' displacements start from.
    pub move_from: MoveFrom,
    /// Faults to inject, by agent.
    pub faults: Vec<(u32, Fault)>,
    /// Run exactly this many rounds, even after convergence (benchmarks); `None`: stop at
    /// convergence or at `run.max_rounds`.
    pub rounds: Option<u64>,
    /// Print the live line (when stderr is a terminal).
    pub live: bool,
    /// Waiting for all agents to say hello.
    pub startup_timeout: Duration,
    /// Each stage of the staged stop.
    pub stop_grace: Duration,
}

/// Launching failed before any round could run, or the recording failed.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The output folder could not be created or written.
    #[error("cannot write {path}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// The scenario cannot be launched as it is.
    #[error("scenario {origin}: {reason}")]
    Scenario {
        /// Where it came from.
        origin: String,
        /// What is wrong.
        reason: String,
    },
    /// The empirical data set could not be read.
    #[error("{path}: {reason}")]
    Empirical {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Joining the run failed.
    #[error("cannot open run {run}")]
    Open {
        /// The run that could not be joined.
        run: String,
        /// Why.
        #[source]
        source: Box<NodeOpenError>,
    },
    /// A port could not be opened.
    #[error("cannot open a port of run {run}")]
    Port {
        /// The run.
        run: String,
        /// The error.
        #[source]
        source: Box<PortOpenError>,
    },
    /// An agent could not be started.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// Recording failed.
    #[error(transparent)]
    Record(#[from] RecordError),
}

