//! Looking at a swarm in [Rerun](https://rerun.io): live (`swarm view` follows a running
//! swarm's `rounds.jsonl`) or after the fact (`swarm replay` turns a run folder into a
//! recording).
//!
//! The swarm never waits for a viewer: `swarm launch` only appends flushed lines to
//! `rounds.jsonl` (and writes [`header::HEADER_FILE`] at its start); the viewer is a separate
//! process that reads the file. A viewer that attaches late first reads every round so far
//! (the current state), then follows. When serving, Rerun's gRPC server keeps the recording
//! for viewers that connect late, dropping the oldest data beyond its memory limit.
//!
//! The pure part ([`header`], [`rounds`], [`frames`], [`state`], [`follow`]) builds without Rerun; the
//! Rerun part ([`rerun_sink`], [`rrd`]) needs the `rerun` cargo feature (on by default).
//!
//! ```
//! use swarm_viewer::{header::RunHeader, state::WorldState};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let scenario = swarm_scenario::Scenario::default_embedded()?;
//! let state = WorldState::new(RunHeader::from_scenario(&scenario, "demo", std::process::id()));
//! let first = state.initial_frame();
//! assert_eq!(first.positions.len(), scenario.swarm.followers + 1);
//! # Ok(())
//! # }
//! ```

/// Driving a sink from a run folder: replay, or follow a running swarm.
pub mod follow;
/// Reading `frames.jsonl`: the active pair's camera frames and matches of `vision` runs.
pub mod frames;
/// `view-header.json`: a run's static facts for a viewer.
pub mod header;
/// What `swarm launch` does for viewers (`--view`).
pub mod hook;
/// The Rerun sink, the blueprint and the recording stream's targets.
#[cfg(feature = "rerun")]
pub mod rerun_sink;
/// Reading `rounds.jsonl` as it grows.
pub mod rounds;
/// Reading `.rrd` recordings back.
#[cfg(feature = "rerun")]
pub mod rrd;
/// The world rebuilt from the header and the rounds: positions, trails, events, per round.
pub mod state;
/// Following a growing JSON-lines file.
pub mod tail;
/// Rerun's web viewer served beside the gRPC server (`swarm view --web`).
#[cfg(feature = "web")]
pub mod web;

/// How to get the viewer when this binary was built without it.
pub const NOT_BUILT: &str = "this swarm was built without the `rerun` feature; rebuild with it (it is on by default): cargo build -p orchestrator --features rerun";

/// What `--web` says when this binary was built without the web viewer.
pub const WEB_NOT_BUILT: &str = "this swarm was built without the `web` feature (the web viewer); rebuild with it (it is on by default): cargo build -p orchestrator --features web";

/// How to install the matching viewer.
pub const INSTALL_VIEWER: &str = "pip install rerun-sdk==0.36.3 (the viewer must match the SDK version 0.36.3; headless it also needs a Vulkan driver, e.g. Debian's mesa-vulkan-drivers)";
