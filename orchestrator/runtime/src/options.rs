//! What a launch is asked to do, and how it can fail before or outside the rounds.

use super::config::{Fault, MoveFrom};
use super::record::RecordError;
use super::supervise::SpawnError;
use broker_free_ipc::{NodeOpenError, PortOpenError, RunId};
use std::path::PathBuf;
use std::time::Duration;
use swarm_scenario::Scenario;

/// How to launch a run.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// The scenario to run, already validated; the agents' configuration is built from it.
    pub scenario: Scenario,
    /// The run id (IPC prefix).
    pub run_id: RunId,
    /// Folder for `rounds.jsonl`, `summary.json`, the agents' configuration and logs.
    pub out_dir: PathBuf,
    /// The `agent` binary to spawn for every agent (`--agent-bin`, else the one beside `swarm`).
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

/// The default start-up deadline of a swarm of `followers` followers: 30 s up to 64 followers
/// (as it always was), and 0.5 s more for every agent beyond: the agents start at once, and on
/// two busy cores opening each agent's ports is what takes the time (guide, docs/guide/src/performance.md, "Scale on one host").
pub fn default_startup_timeout(followers: usize) -> Duration {
    Duration::from_millis(30_000 + 500 * followers.saturating_sub(64) as u64)
}

/// The default grace of each stage of the staged stop for `followers` followers: 2 s up to 64
/// followers (as it always was), and 250 ms more for every agent beyond. The agents close their
/// ports at once when asked to stop, and on two busy cores 81 debug-build agents take 3–5 s to
/// do so (guide, docs/guide/src/performance.md, "Scale on one host"); a stage also lasts as long as agents keep exiting.
pub fn default_stop_grace(followers: usize) -> Duration {
    Duration::from_millis(2_000 + 250 * followers.saturating_sub(64) as u64)
}

/// Launching failed before any round could run, or the recording failed.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// A file of the run folder (or the folder itself) could not be created or written.
    #[error("cannot write {path}")]
    Io {
        /// The file or folder being written.
        path: PathBuf,
        /// Why the OS refused.
        #[source]
        source: std::io::Error,
    },
    /// The scenario is valid but cannot be launched as it is (e.g. more followers than the IPC
    /// limits admit, an empirical model without its data file).
    #[error("scenario {origin}: {reason}")]
    Scenario {
        /// Where the scenario came from (its file, or the embedded default).
        origin: String,
        /// What is wrong, naming the scenario key.
        reason: String,
    },
    /// The empirical perception data set (a CSV) could not be read or parsed.
    #[error("{path}: {reason}")]
    Empirical {
        /// The CSV file named by the scenario.
        path: PathBuf,
        /// What is wrong with it (unreadable, a missing column, a bad row).
        reason: String,
    },
    /// Joining the run failed.
    #[error("cannot open run {run}")]
    Open {
        /// The run that could not be joined.
        run: String,
        /// Why the orchestrator's node could not be opened.
        #[source]
        source: Box<NodeOpenError>,
    },
    /// A port could not be opened.
    #[error("cannot open a port of run {run}")]
    Port {
        /// The run whose orchestrator port could not be opened.
        run: String,
        /// Which port iceoryx2 refused, and why.
        #[source]
        source: Box<PortOpenError>,
    },
    /// An agent could not be started.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// Writing `rounds.jsonl` or a JSON file of the run folder (e.g. `summary.json`) failed.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The process may not open as many files as the launch needs, and cannot raise its limit.
    #[error(
        "{agents} agents over hosts need about {needed} open files in `swarm launch`, but its \
         limit (RLIMIT_NOFILE) is {limit} and could not be raised: raise it (`ulimit -n \
         {needed}`, or the hard limit `nofile` in /etc/security/limits.conf) or launch fewer \
         agents"
    )]
    OpenFiles {
        /// Agents of the launch (followers and the leader).
        agents: u64,
        /// File descriptors the launch needs for them.
        needed: u64,
        /// The soft limit in force.
        limit: u64,
    },
    /// A launch over hosts could not start on every host (a `launch::hosts::HostsError`,
    /// boxed as an error so this module does not depend on the hosts module).
    #[error(transparent)]
    Hosts(Box<dyn std::error::Error + Send + Sync>),
}
