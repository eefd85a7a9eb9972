//! What an agent tells the orchestrator: that it is ready, and what it did in a round.

use crate::wire::{MaybeCell, WireCell};
use broker_free_ipc::{Message, ZeroCopySend};

/// Why a mover has no estimate.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, zerocopy::TryFromBytes)]
pub enum Miss {
    /// The injected dropout (probability `dropout` of the run's perception) removed the
    /// estimate.
    Dropout,
    /// The perception failed: no consistent estimate, an estimate whose cell is undefined, or
    /// a frame that could not be rendered.
    Failed,
    /// The predecessor's frame did not arrive within the peer deadline.
    FrameTimeout,
    /// `async`: the two captures of the estimate were further apart than `run.max_skew_ms`.
    Skew,
}

/// Why a mover did not move.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, zerocopy::TryFromBytes)]
pub enum Stay {
    /// It has no estimate of its own.
    NoEstimate,
    /// Its partner said it has none.
    PartnerHasNoEstimate,
    /// Its partner's gossip did not arrive within the peer deadline.
    GossipTimeout,
}

/// An estimate `ŷ = q_k - q_{k-1}` (world metres), or why there is none.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub enum Estimate {
    /// The estimated `ŷ`, world metres.
    Seen([f64; 2]),
    /// Why there is none.
    Missed(Miss),
}

impl Estimate {
    /// The estimate, if any.
    pub fn value(self) -> Option<[f64; 2]> {
        match self {
            Self::Seen(e) => Some(e),
            Self::Missed(_) => None,
        }
    }
}

/// What a mover did in its round.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub enum Action {
    /// Moved to the cell `to` (eq. 4) by the displacement `by` (world metres) computed from its
    /// belief: `value(to) - start`, `start` being `Q(ŷ)` or `ŷ` (the run's `move_from`).
    Moved {
        /// The controller cell `Q(y)` moved to, as eq. 4 gave it.
        to: WireCell,
        /// The displacement `value(to) - start` applied, world metres.
        by: [f64; 2],
    },
    /// Did not move.
    Stayed(Stay),
}

/// A mover's report at the end of a round.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub struct RoundReport {
    /// The number (from 1) of the command's round this reports on.
    pub round: u64,
    /// Id of the reporting mover, `i` or `i+1` of the active pair.
    pub agent: u32,
    /// Its estimate, or why there is none.
    pub estimate: Estimate,
    /// `Q(ŷ)`, none without an estimate.
    pub cell: MaybeCell,
    /// What it did.
    pub action: Action,
}

impl Message for RoundReport {}

/// An agent has opened its ports and is ready for rounds.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, zerocopy::TryFromBytes)]
pub struct Hello {
    /// Id of the agent that is ready (its `--id`).
    pub agent: u32,
    /// Its OS process id (`std::process::id()` in the agent).
    pub pid: u32,
}

impl Message for Hello {}
