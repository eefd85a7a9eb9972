//! Studies over many runs: the perception-contract calibration of the paper's §IV
//! (`swarm calibrate`: [`calibrate`]) and the convergence benchmark (`swarm bench`: [`bench`]),
//! with their figures ([`plot`]); and the figure of one launched run (`swarm plot`:
//! [`run_plot`]).

pub mod bench;
pub mod calibrate;
pub mod plot;
/// The figure of one launched run (`swarm plot`).
pub mod run_plot;
