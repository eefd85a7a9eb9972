//! The launched swarm: spawning and supervising agent processes, the gossip scheduler,
//! monitors and recording.
//!
//! [`run::launch`] runs one swarm: it writes the agents' configuration, spawns `agent` processes
//! `0..=N` (agent 0 is the leader), drives lock-step rounds (DESIGN.md §3) with pairs drawn by
//! the [`scheduler`], checks every round in the [`world`] model (perception contract, eq. 4,
//! positions, safety over the motion, convergence), records `rounds.jsonl` and `summary.json`
//! ([`record`]), and stops the agents in stages ([`supervise`]).

/// Chrome/Perfetto trace events (the same source file as `agent::chrome_trace`).
#[path = "../../../agent/src/chrome_trace.rs"]
pub mod chrome_trace;
/// The run configuration shared with the agents (the same source file as `agent::config`).
#[path = "../../../agent/src/config.rs"]
pub mod config;
/// Motion paths (the same source file as the agent's `agent::motion`, so both agree exactly).
#[path = "../../../agent/src/motion.rs"]
pub mod motion;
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
