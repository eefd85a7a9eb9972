//! Studies over many runs: the perception-contract calibration of the paper's §IV
//! (`swarm calibrate`: [`calibrate`]) and the convergence benchmark (`swarm bench`: [`bench`]),
//! with their figures ([`plot`]).

pub mod bench;
pub mod calibrate;
pub mod plot;
