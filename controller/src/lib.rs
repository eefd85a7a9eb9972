//! The mathematics of "Assuring Safety of Vision-Based Swarm Formation Control":
//! the log-polar quantizer, the quantized gossip law (eq. 4), the integer z-system (eq. 5),
//! the theorem checks, an exact verifier for small swarms, a fast simulator and the
//! perception-contract inference.
//!
//! Pure: no I/O, no clock, randomness is passed in (a seed or a generator).
//!
//! ```
//! use controller::{gossip_pair, AngleUpdate, Cell, LogPolarQuantizer, Omega, Polar};
//! let q = LogPolarQuantizer::new(1.25, 16)?;
//! let omega = Omega::new(0.6)?;
//! let target = q.cell(Polar::new(5.0, 0.0))?;
//! let (i, j) = (Cell::new(target.k + 2, 1), Cell::new(target.k - 2, 15));
//! let (i2, j2) = gossip_pair(&q, omega, AngleUpdate::ShortestArc, i, j, target, target);
//! assert_eq!((i2, j2), (target, target));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

/// The `async` schedule: per-follower Poisson clocks, locks and contention, in continuous time.
pub mod asynchronous;
/// Distances between drones over one motion (closed form for straight paths, sampled and
/// refined for log-polar ones): the launch's safety monitor and the verifier use it.
pub mod clearance;
/// Perception-contract inference from calibration samples.
pub mod contract;
/// Safety of the motion that is flown: chords between reachable cells, any two drones, and the
/// capture skew of the schedule (what `swarm check` decides beyond the paper's cells).
pub mod flown;
/// The gossip law (eq. 4) for one pair, on cells and on real values.
pub mod gossip;
/// Motion paths of a mover's relative position (`straight`, `log-polar`).
pub mod motion;
/// The log-polar quantizer, rounding, `ω` and the angular update variants.
pub mod quantizer;
/// Gossip schedules: one pair per round, or a random set of non-disturbing pairs.
pub mod schedule;
/// The fast seeded parallel simulator of the z-system.
pub mod simulate;
/// The paper's theorems checked on one scenario, ending in a single `guaranteed` or
/// `not-guaranteed` verdict.
pub mod theorems;
/// The vehicles that fly the formation: the seam (`Vehicle`), the kinematic default and a
/// quadrotor with Dryden wind.
pub mod vehicle;
/// The exact verifier for small swarms (reachable states, absorbing Markov chain).
pub mod verify;
/// The z-system (eq. 5): index errors and quantized averaging.
pub mod zsystem;

pub use contract::{Contract, ContractError, Coverage, Sample, Unusable};
pub use gossip::{GossipLaw, gossip_one, gossip_pair, gossip_pair_real};
pub use quantizer::{
    AngleUpdate, Cell, LogPolarQuantizer, Omega, OmegaError, Polar, QuantizeError, QuantizerError,
    round_half_away, wrap_0_2pi, wrap_pm_pi,
};
pub use schedule::{Schedule, ScheduleError};
pub use simulate::{Outcome, SimulateError, SimulationReport, Simulator, Trial, trial_seed};
pub use theorems::{CheckInput, CheckReport, Theorem3, TheoremResult, Verdict};
pub use verify::{DEFAULT_MAX_STATES, VerifyError, VerifyProblem, VerifyReport};
pub use zsystem::{ZState, ZSystem};
