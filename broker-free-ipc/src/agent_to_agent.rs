//! Messages the agents send to each other.
//!
//! Plain `#[repr(C)]` structs with public fields; build them with `Default` and field
//! assignment so that adding a field later breaks nobody.

use iceoryx2::prelude::ZeroCopySend;

use crate::channel::Message;

/// One side of the gossip exchange of a pair: the sender's quantized cell of its perceived
/// relative position, and its target cell.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
pub struct GossipExchange {
    /// The round this exchange belongs to.
    pub round: u64,
    /// The sending agent.
    pub sender: u32,
    /// Radial index `k` of `Q(ŷ_sender)` (radius `a^k`).
    pub cell_k: i32,
    /// Angular index `s` of `Q(ŷ_sender)` (angle `s·θ_b`).
    pub cell_s: i32,
    /// Radial index of the sender's target cell `Q(y*_sender)`.
    pub target_k: i32,
    /// Angular index of the sender's target cell.
    pub target_s: i32,
    /// Non-zero if the sender has no valid estimate this round (e.g. perception failed).
    pub estimate_failed: u32,
}

impl Message for GossipExchange {}

/// A displacement broadcast by a moving agent; every agent behind it adds it to its own motion.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
pub struct Displacement {
    /// The round this displacement belongs to.
    pub round: u64,
    /// The moving agent.
    pub sender: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Displacement along world x, metres.
    pub dx: f64,
    /// Displacement along world y, metres.
    pub dy: f64,
}

impl Message for Displacement {}
