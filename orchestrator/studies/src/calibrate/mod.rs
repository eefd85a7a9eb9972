//! The perception-contract study of the paper's §IV (`swarm calibrate`).
//!
//! The predecessor hovers at the origin, the follower at seeded uniform points of an annulus;
//! both downward frames are rendered ([`vision::Renderer`]) and the OpenCV pipeline estimates
//! the relative position. Every sample is one CSV [`data::Row`] (written as soon as it is
//! finished), the controller's PC inference gives `a_p`, `θ_b,p`, `M_p` per coverage `p`, and the
//! figures (Fig. 4, 6, 7, 8) are drawn from the CSVs.
//!
//! ```no_run
//! use swarm_studies::calibrate::{data, infer};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let rows = data::read_rows(std::path::Path::new("calib/samples-neighborhood-fog0.csv"))?;
//! let safety = infer::SafetySpec::new(2.0, 20.0, 6.0)?;
//! let s = infer::summarize("neighborhood", 0.0, &rows, &[0.99, 0.90], &safety);
//! println!("a_99 = {}, S_0 non-empty: {}", s.contracts[0].a_p, s.contracts[0].remark1.s0_nonempty);
//! # Ok(()) }
//! ```

/// The CSV row, its writer and reader.
pub mod data;
/// Contract inference per group and the Remark 1 check.
pub mod infer;
/// Fig. 5: feature matches per environment and fog level.
pub mod matches;
/// Fig. 4, 7, 8 with plotters.
pub mod plots;
/// The sampler: positions, frames, the pipeline.
pub mod sample;
/// The whole study: parallel sampling, analysis, `summary.json`.
pub mod study;
/// The tilt study: contract and error against camera roll and pitch, with and without
/// de-rotation by the IMU's attitude.
pub mod tilt;
