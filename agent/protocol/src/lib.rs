//! The protocol of a swarm run, above the transport (`broker-free-ipc`): what the orchestrator
//! and the agents say to each other, on which topic, and what both read before the first round.
//!
//! - [`topics`]: every topic of a run and its one message type, named in one place.
//! - The messages, by direction: [`orchestrator_to_agent`], [`agent_to_agent`],
//!   [`agent_to_orchestrator`]; the plain values they are made of in [`wire`].
//! - [`gossip`]: the `async` schedule's messages (lock protocol, captures, reports).
//! - [`ports`]: the ports the agent and the orchestrator open, generic over the transport.
//! - [`config`]: the run configuration (JSON, written by the orchestrator, read by every agent).
//! - [`motion`]: the paths a mover's relative position travels (the agent's displacement and
//!   the orchestrator's safety monitor follow the same path).
//! - [`seeds`]: the seeds of the round's and each agent's generators.
//! - [`trace`]: the Chrome/Perfetto trace layer every process of a run writes.
//! - [`records`]: the frames record (`frames.jsonl`) the agents write and the viewer reads.
//!
//! ```
//! use swarm_protocol::topics;
//! assert_eq!(topics::command(3).topic().as_str(), "o2a/command/agent-3");
//! assert_eq!(topics::reports(8).topic().as_str(), "a2o/report");
//! ```

/// Messages between the two agents of the active pair.
pub mod agent_to_agent;
/// Messages from the agents to the orchestrator.
pub mod agent_to_orchestrator;
/// The run configuration and the agents' fault-injection flags.
pub mod config;
/// The `async` schedule's lock protocol, captures and reports.
pub mod gossip;
/// Motion paths of a mover's relative position (defined in `controller`, where `swarm check`
/// and `swarm verify` decide safety on the same paths the agents fly).
pub use controller::motion;
/// Messages from the orchestrator to the agents.
pub mod orchestrator_to_agent;
/// The agent's and the orchestrator's ports.
pub mod ports;
/// `frames.jsonl`: the recorded frame pairs and their matches.
pub mod records;
/// Seeds derived from the run's seed.
pub mod seeds;
/// Every topic of a run.
pub mod topics;
/// Chrome/Perfetto trace events from `tracing` spans.
pub mod trace;
/// Plain values messages are made of.
pub mod wire;
