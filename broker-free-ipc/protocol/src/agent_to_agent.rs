//! What the two agents of the active pair tell each other.

use crate::wire::{MaybeCell, WireCell};
use broker_free_ipc::{Message, ZeroCopySend};

/// One side of the pair's gossip: the sender's quantized estimate `Q(ŷ)` (none when its
/// perception failed) and its target cell `Q(y*)`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
pub struct GossipExchange {
    /// The round number (from 1) this exchange belongs to; a receiver skips other rounds'.
    pub round: u64,
    /// Id of the sending agent, `i` or `i+1` of the active pair.
    pub sender: u32,
    /// `Q(ŷ_sender)`, or none: without both estimates neither agent moves.
    pub cell: MaybeCell,
    /// The sender's target cell `Q(y*_sender)`.
    pub target: WireCell,
}

impl Message for GossipExchange {}
