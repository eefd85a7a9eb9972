//! The mathematics of "Assuring Safety of Vision-Based Swarm Formation Control":
//! the log-polar quantizer, the quantized gossip law (eq. 4), the integer z-system (eq. 5),
//! the theorem checks, an exact verifier for small swarms, a fast simulator and the
//! perception-contract inference.
//!
//! Pure: no I/O, no clock, randomness is passed in.
