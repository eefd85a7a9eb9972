//! What the two agents of the active pair tell each other.

use crate::wire::{MaybeCell, WireCell};
use broker_free_ipc::{Message, ZeroCopySend};

/// One side of the pair's gossip: the sender's quantized estimate `Q(ŷ)` (none when its
/// perception failed) and its target cell `Q(y*)`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
pub struct GossipExchange {
    /// The round this exchange belongs to.
    pub round: u64,
    /// The sending agent.
    pub sender: u32,
    /// `Q(ŷ_sender)`, or none: without both estimates neither agent moves.
    pub cell: MaybeCell,
    /// The sender's target cell `Q(y*_sender)`.
    pub target: WireCell,
}

impl Message for GossipExchange {}
