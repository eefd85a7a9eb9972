//! `swarm bench`: convergence time against the swarm size `N`, beside Theorem 3's bound, the
//! verifier's exact expectation (small `N`) and the fitted growth exponent.
//!
//! - [`instance`]: the scaling rule (the scenario with `N` followers) and the two initial-state
//!   distributions (`inside` Theorems 1 and 2, `outside` them);
//! - [`simulate`]: rows measured by the controller's simulator;
//! - [`launch`]: rows measured on real launched swarms;
//! - [`exact`]: the exact `E[T]` of the `inside` distribution by the verifier;
//! - [`stats`], [`report`], [`plot`]: statistics, fits, `bench.csv` / `bench.json`, the plot.
//!
//! ```
//! use swarm_studies::bench::instance::{Instance, ScenarioSource, Variant};
//! use swarm_studies::bench::simulate::{budget, simulate_row};
//! let source = ScenarioSource::load(None)?; // the embedded default scenario
//! let inst = Instance::new(&source, 4)?;
//! let row = simulate_row(&inst, Variant::Inside, 50, 7, budget(&inst, 1.0, None), &|| {})?;
//! assert_eq!(row.frac_target, 1.0);
//! assert!(row.stats.mean < row.bound);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

/// The exact expectation by the verifier.
pub mod exact;
/// Flight time to converge under each schedule.
pub mod flight;
/// The scaling rule and the initial-state distributions.
pub mod instance;
/// Rows on real launched swarms.
pub mod launch;
/// The log-log plot.
pub mod plot;
/// Rows, fits, CSV, JSON and the table.
pub mod report;
/// Rows by the in-process simulator.
pub mod simulate;
/// Statistics and the log-log fit.
pub mod stats;
/// The guarantees under wind: quadrotor launches against wind strength and controller gain.
pub mod wind;
