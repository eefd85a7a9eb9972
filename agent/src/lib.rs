//! One drone of the swarm as a process: its body (true pose and kinematics), its camera,
//! its perception, and its part in the gossip protocol.
//!
//! ```
//! use agent::motion::PathKind;
//! let mid = PathKind::Straight.point([0.0, 0.0], [2.0, 0.0], 0.5);
//! assert_eq!(mid, [1.0, 0.0]);
//! ```

/// The body: true position and kinematics.
pub mod body;
/// The camera of the `vision` model.
pub mod camera;
/// Chrome/Perfetto trace events from `tracing` spans.
pub mod chrome_trace;
/// The run configuration (JSON, written by the orchestrator) and fault-injection flags.
pub mod config;
/// Motion paths shared by the agent's body and the orchestrator's safety monitor.
pub mod motion;
/// Truth-plus-error perception models.
pub mod perception;
/// The agent process: ports, round protocol, faults, liveness.
pub mod runtime;
