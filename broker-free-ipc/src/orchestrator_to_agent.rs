//! Messages the orchestrator sends to the agents.
//!
//! Plain `#[repr(C)]` structs with public fields; build them with `Default` and field
//! assignment so that adding a field later breaks nobody.

use iceoryx2::prelude::ZeroCopySend;

use crate::channel::Message;

/// What a [`RoundCommand`] asks the agents to do. A raw code (not a Rust enum) because it is read
/// from shared memory; unknown codes are representable and reported by [`CommandKind::name`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
pub struct CommandKind(pub u32);

impl CommandKind {
    /// Start the run: agents take their initial pose and announce readiness.
    pub const START: Self = Self(1);
    /// Execute one gossip round with the active pair.
    pub const ROUND: Self = Self(2);
    /// Stop: agents finish, send `Exiting` and exit.
    pub const STOP: Self = Self(3);

    /// The name of a known kind, `None` for an unknown code.
    pub fn name(self) -> Option<&'static str> {
        match self {
            Self::START => Some("start"),
            Self::ROUND => Some("round"),
            Self::STOP => Some("stop"),
            _ => None,
        }
    }
}

/// The perception model the orchestrator injects into the agents (raw code, see [`CommandKind`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
pub struct PerceptionModelKind(pub u32);

impl PerceptionModelKind {
    /// The true relative position, exactly.
    pub const EXACT: Self = Self(1);
    /// Uniform inside the true cell: the perception contract always holds.
    pub const CONTRACT: Self = Self(2);
    /// Log-normal radial and normal angular error, growing with the range.
    pub const LOGNORMAL: Self = Self(3);
    /// Errors resampled from a calibration data set.
    pub const EMPIRICAL: Self = Self(4);
    /// Rendered frames through the OpenCV pipeline.
    pub const VISION: Self = Self(5);

    /// The name of a known model, `None` for an unknown code.
    pub fn name(self) -> Option<&'static str> {
        match self {
            Self::EXACT => Some("exact"),
            Self::CONTRACT => Some("contract"),
            Self::LOGNORMAL => Some("lognormal"),
            Self::EMPIRICAL => Some("empirical"),
            Self::VISION => Some("vision"),
            _ => None,
        }
    }
}

/// The orchestrator's command for one round, broadcast to every agent.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
pub struct RoundCommand {
    /// The round number (gossip step), from 0.
    pub round: u64,
    /// The seed of the perception model's generator for this round (recorded in the results).
    pub seed: u64,
    /// The active pair's lower agent `i` (the pair is `(i, i+1)`).
    pub pair_lo: u32,
    /// The active pair's upper agent `i+1`.
    pub pair_hi: u32,
    /// Start, round or stop.
    pub kind: CommandKind,
    /// The perception model to use this round.
    pub model: PerceptionModelKind,
    /// Probability that a perception fails (dropout), in `[0, 1]`.
    pub dropout: f64,
    /// Log-normal model: standard deviation of `ln r̂ - ln r` at range 0.
    pub sigma_log_r: f64,
    /// Log-normal model: growth of that standard deviation per metre of range.
    pub sigma_log_r_per_m: f64,
    /// Log-normal model: standard deviation of the angular error, radians.
    pub sigma_theta: f64,
    /// Added by the runtime: the displacement, x, metres, the receiving agent's body has followed
    /// since its previous command (the sum of the displacements of the movers ahead of it); it
    /// applies it before acting. Lets a round address only the agents that must act.
    pub follow_dx: f64,
    /// Added by the runtime: the follow displacement, y, metres (see `follow_dx`).
    pub follow_dy: f64,
}

impl Message for RoundCommand {}
