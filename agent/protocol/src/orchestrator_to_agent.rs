//! What the orchestrator tells an agent: take part in a round, or stop.

use crate::gossip::GossipId;
use crate::wire::Maybe;
use broker_free_ipc::{Message, ZeroCopySend};

/// A command to one agent (each agent has its own command topic, so a round wakes only the
/// agents it needs).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub enum Command {
    /// Take part in one gossip round.
    Round(RoundCommand),
    /// Finish (write what is queued) and exit.
    Stop,
    /// `async` schedule: start the clocks (flight time 0 is when the orchestrator sent this).
    Start,
    /// `async` schedule: the answer to a position query.
    Position(PositionAnswer),
    /// `async` schedule: the motion of the gossip is over; its movers release their locks.
    Arrived(GossipId),
    /// `async` schedule: the orchestrator is alive (sent every second, so that an agent no
    /// gossip needs for a while does not take the quiet for a dead orchestrator).
    Heartbeat,
}

/// The orchestrator's answer to an agent's position query (`async`): the time of the capture
/// in the orchestrator's one clock, and where the agent truly is at that time.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub struct PositionAnswer {
    /// The query's tag.
    pub tag: u64,
    /// Flight seconds since the start of the run's clocks.
    pub time_s: f64,
    /// The agent's true position then, world metres.
    pub position: [f64; 2],
}

impl Message for Command {}

/// One round, as one of the agents `i-1`, `i`, `i+1` of the pair `(i, i+1)` receives it.
///
/// The orchestrator's world is the one owner of the true positions: the command carries the
/// receiving agent's true position (where its camera renders from, for `vision`) and, for the
/// two agents of the pair, their true relative position (what the truth-plus-error models
/// perturb; reported beside the estimate for evaluation). The agent's control acts on its
/// estimate only.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub struct RoundCommand {
    /// The round number, from 1.
    pub round: u64,
    /// The seed of this round's perception generators (each agent mixes in its id).
    pub seed: u64,
    /// The active pair `(i, i+1)`.
    pub pair: [u32; 2],
    /// The receiving agent's true position, world metres.
    pub position: [f64; 2],
    /// The receiving agent's true relative position `y = q_k - q_{k-1}`, world metres: sent to
    /// the two agents of the pair, none to the predecessor `i-1`.
    pub truth: Maybe<[f64; 2]>,
    /// The receiving drone's true camera attitude at the capture, `[roll, pitch]` radians (the
    /// vehicle's, `[vehicle] model = "quadrotor"`): a `vision` camera renders from it and its
    /// frame header carries it. None for the kinematic model (level, or the seeded
    /// `swarm.attitude_sigma_deg` draw).
    pub attitude: Maybe<[f64; 2]>,
    /// For the two agents of the pair under a dynamic vehicle: the shift the two cameras'
    /// tilts make in an estimate that takes them for level, `−h (t_k − t_{k−1})` (`h` the
    /// altitude, `t` each thrust axis' tilt tangent), world metres. The truth-plus-error models
    /// perturb `truth + seen_shift`.
    pub seen_shift: Maybe<[f64; 2]>,
}
