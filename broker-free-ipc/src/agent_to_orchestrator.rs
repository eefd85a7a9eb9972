//! Messages the agents send to the orchestrator.
//!
//! Plain `#[repr(C)]` structs with public fields; build them with `Default` and field
//! assignment so that adding a field later breaks nobody.

use iceoryx2::prelude::ZeroCopySend;

use crate::channel::Message;

/// Bit flags of a [`Report`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
pub struct ReportFlags(pub u32);

impl ReportFlags {
    /// No flag set.
    pub const NONE: Self = Self(0);
    /// The agent could not estimate its relative position this round.
    pub const ESTIMATE_FAILED: Self = Self(1 << 0);
    /// The agent was part of the active pair and moved.
    pub const MOVED: Self = Self(1 << 1);
    /// The agent did not receive its partner's gossip in time.
    pub const GOSSIP_TIMEOUT: Self = Self(1 << 2);
    /// The agent did not receive its predecessor's frame in time.
    pub const FRAME_TIMEOUT: Self = Self(1 << 3);

    /// Whether every bit of `other` is set.
    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// `self` with the bits of `other` set.
    pub fn with(self, other: Self) -> Self {
        Self(self.0 | other.0)
    }
}

/// An agent's report at the end of a round.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
pub struct Report {
    /// The round reported on.
    pub round: u64,
    /// The reporting agent.
    pub agent: u32,
    /// Status flags.
    pub flags: ReportFlags,
    /// Perceived range `r̂` to the predecessor, metres.
    pub perceived_r: f64,
    /// Perceived bearing `θ̂` to the predecessor, radians (world frame).
    pub perceived_theta: f64,
    /// Radial index of `Q(ŷ)`.
    pub cell_k: i32,
    /// Angular index of `Q(ŷ)`.
    pub cell_s: i32,
    /// EVALUATION ONLY: true relative position `y = q_i - q_{i-1}`, x, metres (from the simulator;
    /// an agent's control must never use it).
    pub true_dx: f64,
    /// EVALUATION ONLY: true relative position, y, metres.
    pub true_dy: f64,
    /// The displacement this agent applied in this round, x, metres.
    pub moved_dx: f64,
    /// The displacement this agent applied in this round, y, metres.
    pub moved_dy: f64,
    /// Added by the runtime: radial index of the agent's new controller cell after the round.
    pub new_cell_k: i32,
    /// Added by the runtime: angular index of the agent's new controller cell.
    pub new_cell_s: i32,
    /// Added by the runtime: EVALUATION ONLY: the agent's own true position after the round, x.
    pub position_x: f64,
    /// Added by the runtime: EVALUATION ONLY: the agent's own true position after the round, y.
    pub position_y: f64,
    /// Added by the runtime: the length of the path its body travelled this round, metres.
    pub path_length_m: f64,
}

impl Message for Report {}

/// An agent announces itself (sent once its ports are open, and again after `START`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
pub struct Hello {
    /// The agent.
    pub agent: u32,
    /// Its process id.
    pub pid: u32,
    /// Non-zero once the agent is ready for rounds (after `START`).
    pub ready: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

impl Message for Hello {}

/// Why an agent exits (raw code, read from shared memory).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
pub struct ExitReason(pub u32);

impl ExitReason {
    /// The orchestrator asked it to stop.
    pub const STOP_REQUESTED: Self = Self(1);
    /// It received a termination signal.
    pub const SIGNAL: Self = Self(2);
    /// An unrecoverable error.
    pub const ERROR: Self = Self(3);
}

/// An agent announces that it is about to exit.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
pub struct Exiting {
    /// The last round the agent took part in.
    pub round: u64,
    /// The agent.
    pub agent: u32,
    /// Why it exits.
    pub reason: ExitReason,
}

impl Message for Exiting {}
