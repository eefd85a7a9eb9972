//! The launched swarm: spawning and supervising agent processes, the gossip scheduler,
//! monitors and recording.

/// Motion paths (the same source file as the agent's `agent::motion`, so both agree exactly).
#[path = "../../../agent/src/motion.rs"]
pub mod motion;
/// Distances between agents over a round's motion.
pub mod safety;
