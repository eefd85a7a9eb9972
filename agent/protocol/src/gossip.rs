//! The `async` schedule's messages (docs/model.md, "The async schedule"): the lock protocol and
//! the captures between neighbouring agents, and what an agent tells the orchestrator (position
//! queries, dropped ticks, its part of a finished gossip).
//!
//! Every agent publishes on its own peer topic ([`crate::topics::peer`]), read by its two
//! neighbours; a message names its addressee (`to`), so each neighbour keeps only its own.

use crate::agent_to_orchestrator::{Action, Estimate};
use crate::wire::{MaybeCell, WireCell};
use broker_free_ipc::{Message, ZeroCopySend};

/// A gossip of the pair `(initiator, initiator + 1)`: the initiator's id and its own count of
/// the gossips it started (from 1). Unique in a run.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Default,
    ZeroCopySend,
    zerocopy::TryFromBytes,
)]
pub struct GossipId {
    /// The follower whose clock ticked, `i` of the pair `(i, i+1)`.
    pub initiator: u32,
    /// Its count of started gossips, from 1.
    pub counter: u32,
}

impl GossipId {
    /// One number for the gossip (the frames of its captures carry it in their `round` field).
    pub fn key(self) -> u64 {
        (u64::from(self.initiator) << 32) | u64::from(self.counter)
    }

    /// The pair `(i, i+1)`.
    pub fn pair(self) -> [u32; 2] {
        [self.initiator, self.initiator + 1]
    }
}

impl std::fmt::Display for GossipId {
    /// `(i, i+1)#c`: the pair and the initiator's count.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "({}, {})#{}",
            self.initiator,
            self.initiator + 1,
            self.counter
        )
    }
}

/// What one agent tells a neighbour.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub enum PeerBody {
    /// The initiator asks its successor to join the gossip (the initiator holds itself).
    LockRequest,
    /// The successor was free and is now held by the gossip.
    Grant,
    /// The successor is held by another gossip: the tick is dropped (contention).
    Busy,
    /// A mover asks its predecessor to capture (a frame, for `vision`) for the gossip.
    CaptureRequest,
    /// The predecessor's capture for the gossip: the orchestrator's time of it and the true
    /// position it was taken at (evaluation-only for `vision`, which sends its frame before
    /// this; the truth-plus-error models perturb the skewed truth built from it).
    Captured {
        /// Flight seconds of the capture (the orchestrator's clock).
        time_s: f64,
        /// The capturing agent's true position then, world metres.
        position: [f64; 2],
    },
    /// A mover's `Q(ŷ)` (none without an estimate) and its target cell.
    Exchange {
        /// `Q(ŷ_sender)`.
        cell: MaybeCell,
        /// `Q(y*_sender)`.
        target: WireCell,
    },
}

/// One message between neighbours.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub struct PeerMessage {
    /// The sender.
    pub from: u32,
    /// The addressee (a neighbour of the sender).
    pub to: u32,
    /// The gossip it belongs to.
    pub gossip: GossipId,
    /// What it says.
    pub body: PeerBody,
}

impl Message for PeerMessage {}

/// Why an agent asks the orchestrator where it is.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, zerocopy::TryFromBytes)]
pub enum CaptureFor {
    /// Its own capture as a mover of the gossip.
    Own,
    /// The capture its successor (a mover of the gossip) asked for.
    Successor,
}

/// A mover's part of a finished gossip: its two capture times, its estimate and what it did.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub struct GossipReport {
    /// The gossip.
    pub gossip: GossipId,
    /// The reporting mover (`i` or `i+1`).
    pub agent: u32,
    /// Flight seconds of its own capture; negative when it has none.
    pub own_capture_s: f64,
    /// Flight seconds of its predecessor's capture; negative when none arrived.
    pub pred_capture_s: f64,
    /// Its estimate, or why there is none.
    pub estimate: Estimate,
    /// `Q(ŷ)`.
    pub cell: MaybeCell,
    /// What it did.
    pub action: Action,
}

/// What an agent of an `async` run tells the orchestrator.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub enum AsyncReport {
    /// "My true position now": answered at once with [`crate::orchestrator_to_agent::Command::Position`].
    Query {
        /// The asking agent.
        agent: u32,
        /// Its tag, echoed in the answer.
        tag: u64,
        /// The gossip the capture is for.
        gossip: GossipId,
        /// Whose capture it is.
        purpose: CaptureFor,
    },
    /// A tick of `agent`'s clock was dropped: it or its successor was held (contention).
    Contention {
        /// The agent whose tick was dropped.
        agent: u32,
    },
    /// A mover's part of a finished gossip.
    Update(GossipReport),
}

impl Message for AsyncReport {}
