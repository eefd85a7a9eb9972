//! The launched swarm: spawning and supervising agent processes, driving the rounds, the world
//! that owns the true positions and checks every round, and recording.
//!
//! [`launch`] runs one swarm ([`run`]): it writes the agents' configuration ([`agents`]),
//! spawns `agent` processes `0..=N` (agent 0 is the leader), drives lock-step rounds
//! (docs/model.md §3) with pairs drawn by the [`scheduler`] ([`driver`]), checks and applies every
//! round in the [`world`] (perception contract, eq. 4, the true positions, safety over the
//! motion, convergence), records `rounds.jsonl` ([`record`]), stops the agents in stages
//! ([`stop`], [`supervise`]) and writes `summary.json` ([`summary`]).
//!
//! Modules, each using only those listed before it: `clock`, `supervise`, `scheduler`, `safety`,
//! `record`, `world`, `flight`, `options`, `agents`, `summary`, `driver`, `asynchronous`, `stop`,
//! `run`.

/// The protocol's run configuration, motion paths and trace layer, as the agents read them.
pub use swarm_protocol::{config, motion, trace};

/// The agents' run configuration, built from the scenario.
pub mod agents;
/// The world's drones as vehicles: set-points commanded, steps, flown positions.
pub mod airframes;
/// The `async` schedule: answering queries, checking and timing every gossip's update.
pub mod asynchronous;
/// A host's clock offset, estimated NTP-style at registration.
pub mod clock;
/// The control messages between a launch and its hosts, and which topics cross hosts.
pub mod control;
/// One round after another: command the pair, wait for its reports, check and record them.
pub mod driver;
/// Where the agents run: on this machine or over hosts ([`fleet::Placement`], [`fleet::Fleet`]).
pub mod fleet;
/// The continuous-time world of an `async` run.
pub mod flight;
/// `swarm host`: the process on every machine of a multi-host swarm.
pub mod host;
/// The open-file limit a launch needs, raised before anything is opened.
pub mod limits;
/// What a launch is asked to do, and its errors.
pub mod options;
/// Recording: `rounds.jsonl`.
pub mod record;
/// One launched run.
pub mod run;
/// Distances between agents over a round's motion.
pub use controller::clearance as safety;
/// Which pair `(i, i+1)` gossips in each round, drawn from the scenario's seed.
pub mod scheduler;
/// The staged stop and the removal of the run's resources.
pub mod stop;
/// How a run ended, and `summary.json`.
pub mod summary;
/// Spawning, watching and stopping agent processes.
pub mod supervise;
/// The world: the true positions and the monitors.
pub mod world;

pub use agents::{agent_config, initial_relative_positions, read_empirical};
pub use fleet::Placement;
pub use options::{LaunchError, LaunchOptions};
pub use run::{launch, launch_on};
pub use summary::{AgentEnd, RunOutcome, Summary, describe_endings, summary_scenario_json};

/// What this build is: the version, the git commit it was built from and its profile, and the
/// versions of the main dependencies (`swarm --version`, `summary.json`'s `versions`).
pub mod build_info {
    /// The crate version.
    pub const VERSION: &str = env!("CARGO_PKG_VERSION");
    /// The git commit (12 hex digits, `-dirty` when the work tree had changes), or `unknown`.
    pub const COMMIT: &str = env!("SWARM_GIT_COMMIT");
    /// The cargo profile: `debug`, `release`.
    pub const PROFILE: &str = env!("SWARM_BUILD_PROFILE");
    /// `name=version` of iceoryx2, zenoh, opencv (the crate) and rerun, as Cargo.lock resolved
    /// them for this build.
    pub const DEPENDENCIES: &str = env!("SWARM_DEP_VERSIONS");

    /// `0.1.0 (commit 1a2b3c4d5e6f, release build)`.
    pub fn long_version() -> String {
        format!("{VERSION} (commit {COMMIT}, {PROFILE} build)")
    }

    /// The `versions` object of `summary.json`: these facts, with the OpenCV library the
    /// vision pipeline runs on.
    pub fn versions_json() -> serde_json::Value {
        let mut v = serde_json::json!({
            "swarm": VERSION,
            "commit": COMMIT,
            "profile": PROFILE,
            "opencv_library": vision::opencv_library_version(),
            "rustc_edition": "2024",
        });
        for pair in DEPENDENCIES.split(',') {
            if let Some((name, version)) = pair.split_once('=') {
                v[name] = serde_json::Value::String(version.to_owned());
            }
        }
        v
    }
}
