//! The launched swarm: spawning and supervising agent processes, the gossip scheduler,
//! monitors and recording.
