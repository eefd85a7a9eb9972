//! One drone of the swarm as a process (`agent`): its camera, its perception, and its part in
//! the gossip protocol. The true positions are not the agent's: the orchestrator's world owns
//! them and sends each agent its own with every round command.
//!
//! Modules, each using only those listed before it: `noise`, `camera`, `error`, `perception`,
//! `round`, `asynchronous`, `runtime`.
//!
//! ```
//! use agent::noise::Miss;
//! assert_eq!(Miss::Dropout.to_string(), "dropout");
//! ```

/// The agent's part of an `async` run: its clock, the lock protocol, its gossips.
pub mod asynchronous;
/// The onboard camera of the `vision` model and the frame recorder.
pub mod camera;
/// The agent's error type.
pub mod error;
/// Truth-plus-error perception models, and why a perception has no estimate.
pub mod noise;
/// What the agent perceives with: a truth-plus-error model or the vision pipeline.
pub mod perception;
/// The agent's part of one round.
pub mod round;
/// The agent process: start, serve, faults, liveness, leave.
pub mod runtime;
