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

/// The gossip law (eq. 4) for one pair, on cells and on real values.
pub mod gossip;
/// The log-polar quantizer, rounding, `ω` and the angular update variants.
pub mod quantizer;

pub use gossip::{GossipLaw, gossip_one, gossip_pair, gossip_pair_real};
pub use quantizer::{
    AngleUpdate, Cell, LogPolarQuantizer, Omega, OmegaError, Polar, QuantizeError, QuantizerError,
    round_half_away, wrap_0_2pi, wrap_pm_pi,
};
