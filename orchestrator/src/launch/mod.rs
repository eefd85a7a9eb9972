//! The launched swarm: spawning and supervising agent processes, the gossip scheduler,
//! monitors and recording.
//!
//! [`run::launch`] runs one swarm: it writes the agents' configuration, spawns `agent` processes
//! `0..=N` (agent 0 is the leader), drives lock-step rounds (DESIGN.md §3) with pairs drawn by
//! the [`scheduler`], checks every round in the [`world`] model (perception contract, eq. 4,
//! positions, safety over the motion, convergence), records `rounds.jsonl` and `summary.json`
//! ([`record`]), and stops the agents in stages ([`supervise`]).

/// The agents' own modules, re-exported so the orchestrator and the agents share one definition:
/// the Chrome/Perfetto trace layer, the run configuration and the motion paths.
pub use agent::{chrome_trace, config, motion};
/// Recording: `rounds.jsonl` and `summary.json`.
pub mod record;
/// One launched run.
pub mod run;
/// Distances between agents over a round's motion.
pub mod safety;
/// The gossip scheduler.
pub mod scheduler;
/// Spawning, watching and stopping agent processes.
pub mod supervise;
/// The world model and the monitors.
pub mod world;
