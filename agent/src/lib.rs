//! One drone of the swarm as a process: its body (true pose and kinematics), its camera,
//! its perception, and its part in the gossip protocol.
//!
//! ```
//! use agent::motion::PathKind;
//! let mid = PathKind::Straight.point([0.0, 0.0], [2.0, 0.0], 0.5);
//! assert_eq!(mid, [1.0, 0.0]);
//! ```

/// Motion paths shared by the agent's body and the orchestrator's safety monitor.
pub mod motion;
