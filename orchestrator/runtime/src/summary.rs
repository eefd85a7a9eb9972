//! How a launched run ended: its outcome, what became of every agent process, and
//! `summary.json`.

use super::world::Totals;
use serde::Serialize;
use swarm_scenario::Scenario;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunOutcome {
    /// Reached the target: controller cells equal the target and every true `y_i` is in its
    /// target cell.
    Converged,
    /// Ran the requested number of rounds (`--rounds`).
    RoundsDone,
    /// `run.max_rounds` rounds without converging.
    NotConverged,
    /// Interrupted (Ctrl-C / SIGTERM).
    Interrupted,
    /// An agent exited during the run.
    AgentCrashed,
    /// An agent did not report within the round deadline.
    AgentHung,
    /// Not every agent said hello within the start-up timeout.
    StartupFailed,
    /// A monitor found the agents inconsistent with the world, or IPC failed.
    Error,
    /// Stopped at the first round outside the safe set (`run.on_unsafe = "stop"`).
    Unsafe,
    /// Every drone held its position from the first round outside the safe set
    /// (`run.on_unsafe = "hold"`).
    Held,
    /// Two consecutive agents got farther apart than the geofence, or no estimate succeeded for
    /// `run.max_failed_rounds` rounds in a row.
    Diverged,
}

/// The exit code of `swarm launch` for a run whose recorded rounds left the safe set, unless
/// the run itself failed (codes 2, 3 and 130 win): a run that broke safety never exits 0.
pub const EXIT_UNSAFE: u8 = 4;

impl RunOutcome {
    /// The exit code of `swarm launch` for this outcome when no recorded round left the safe
    /// set ([`Summary::exit_code`] is the code of a run).
    pub fn exit_code(self) -> u8 {
        match self {
            RunOutcome::Converged | RunOutcome::RoundsDone => 0,
            RunOutcome::NotConverged
            | RunOutcome::Unsafe
            | RunOutcome::Held
            | RunOutcome::Diverged => 1,
            RunOutcome::Error => 2,
            RunOutcome::AgentCrashed | RunOutcome::AgentHung | RunOutcome::StartupFailed => 3,
            RunOutcome::Interrupted => 130,
        }
    }
}

impl Summary {
    /// The exit code of `swarm launch`: the outcome's, except that a run whose recorded rounds
    /// left the safe set exits [`EXIT_UNSAFE`] unless the run itself failed (2, 3, 130).
    pub fn exit_code_of(outcome: RunOutcome, safety_violations: u64) -> u8 {
        match outcome.exit_code() {
            0 | 1 if safety_violations > 0 => EXIT_UNSAFE,
            code => code,
        }
    }
}

/// The round that ended a run as `unsafe`, `held` or `diverged`, as `summary.json` gives it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EndEvent {
    /// The round, from 1.
    pub round: u64,
    /// Its gossip pair `(i, i+1)`.
    pub pair: [u32; 2],
    /// The bound that was crossed: `d_min`, `d_max` (the safe set), `geofence_m` or
    /// `max_failed_rounds`.
    pub bound: &'static str,
    /// The distance over the round's motion that crossed it, metres (`None` for
    /// `max_failed_rounds`).
    pub distance_m: Option<f64>,
}

/// How one agent process ended, as `summary.json` lists it.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct AgentEnd {
    /// The agent's id (0 = leader).
    pub agent: u32,
    /// Its process id.
    pub pid: u32,
    /// `exited`, `terminated` (SIGTERM) or `killed` (SIGKILL).
    pub stage: String,
    /// `exit status 0`, `killed by signal 9 (SIGKILL)`, ...
    pub status: String,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The run id the run's resources carried (`--run-id` or a generated one).
    pub run_id: String,
    /// How the run ended; with `safe` it fixes the exit code of `swarm launch`
    /// ([`Summary::exit_code`]).
    pub outcome: RunOutcome,
    /// No recorded round left the safe set (consecutive drones within `(d_min, d_max)`, any
    /// two drones more than `d_min` apart, over every motion). `false` makes the exit code
    /// [`EXIT_UNSAFE`] whatever the outcome and `run.on_unsafe`, unless the run failed.
    pub safe: bool,
    /// Recorded rounds (updates) that left the safe set.
    pub safety_violations: u64,
    /// The exit code of `swarm launch` for this run.
    pub exit_code: u8,
    /// What happened, in words (names the agent and its exit status on a failure).
    pub message: String,
    /// The agent that failed, if any.
    pub failed_agent: Option<u32>,
    /// Its exit status, if it exited.
    pub failed_status: Option<String>,
    /// The round that ended the run as `unsafe`, `held` or `diverged`, and why.
    pub event: Option<EndEvent>,
    /// Rounds completed and recorded (`async`: updates).
    pub rounds: u64,
    /// The round (from 1) after which the run first counted as converged; `None` if never.
    pub converged_at_round: Option<u64>,
    /// Simulated seconds at convergence.
    pub sim_seconds_to_convergence: Option<f64>,
    /// Simulated seconds at the end.
    pub sim_seconds: f64,
    /// Wall-clock seconds of the rounds (start-up and stop excluded).
    pub wall_seconds: f64,
    /// Wall-clock seconds from spawning the first agent to the last agent's hello (all agents
    /// start at once); up to the failure when the start-up failed.
    pub startup_seconds: f64,
    /// Rounds per wall-clock second.
    pub rounds_per_second: f64,
    /// Monitor totals: estimates, contract violations, skipped rounds, safety.
    pub monitors: Totals,
    /// `z` at the end.
    pub final_z: Vec<[i64; 2]>,
    /// Every agent process and how it ended.
    pub agents: Vec<AgentEnd>,
    /// Shared-memory files of the run still present after the stop.
    pub leftover_resources: Vec<String>,
    /// The scheduler's seed (the scenario's seed).
    pub seed: u64,
    /// The scenario as run, nested by section ([`summary_scenario_json`]).
    pub scenario: serde_json::Value,
    /// Versions of `swarm`, iceoryx2 and the Rust edition that made this summary.
    pub versions: serde_json::Value,
    /// What an `async` run adds: updates, contention, capture skew (absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub asynchronous: Option<AsyncStats>,
    /// A launch over several hosts (`--hosts`): each host, its agents and how its part ended
    /// (absent for a launch on one host): `launch::hosts::HostEnd` as JSON, so this module
    /// does not depend on the hosts module (which reads the summary's `AgentEnd`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hosts: Option<Vec<serde_json::Value>>,
    /// A launch over several hosts: what each of the launch's bridges moved (topic, messages,
    /// payload bytes), `launch::hosts::Relayed` as JSON; the `a2a/...` relays are what crossed
    /// between hosts' agents.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bridges: Option<Vec<serde_json::Value>>,
}

/// What `summary.json` adds for an `async` run (`asynchronous`).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct AsyncStats {
    /// `[run] tick_hz`.
    pub tick_hz: f64,
    /// `[perception] delay_ms`: the largest capture delay drawn.
    pub delay_ms: f64,
    /// Updates recorded (moves and stays).
    pub updates: u64,
    /// Updates in which the pair did not move.
    pub stays: u64,
    /// Dropped ticks: the ticking agent or its successor was held by another gossip.
    pub contention: u64,
    /// Updates whose intervals were checked against every earlier update sharing an agent.
    pub exclusion_checked: u64,
    /// Estimates with both captures (each has a skew).
    pub skewed_estimates: u64,
    /// Largest capture skew, milliseconds.
    pub skew_max_ms: f64,
    /// Median capture skew, milliseconds.
    pub skew_median_ms: f64,
    /// Fraction of those estimates during whose skew a drone involved was in motion.
    pub skew_in_motion_fraction: f64,
    /// Largest change of a true relative position over a skew, metres.
    pub skew_drift_max_m: f64,
    /// Largest distance of a skewed truth from the true relative position (the predecessor's
    /// displacement over the skew), metres.
    pub skew_error_max_m: f64,
    /// Largest number of motions in flight at once.
    pub max_concurrent_motions: usize,
}

/// The scenario as run, nested by section with every default filled in, for `summary.json`
/// and the bench report: the scenario's own serialization (`swarm check --json` holds the same).
pub fn summary_scenario_json(s: &Scenario) -> serde_json::Value {
    serde_json::to_value(s).unwrap_or_else(|e| serde_json::json!({ "error": e.to_string() }))
}

/// What the supervisor did to each agent, as text (for the final report).
pub fn describe_endings(agents: &[AgentEnd]) -> String {
    let abnormal: Vec<String> = agents
        .iter()
        .filter(|a| a.stage != "exited" || a.status != "exit status 0")
        .map(|a| format!("agent {} {} ({})", a.agent, a.stage, a.status))
        .collect();
    if abnormal.is_empty() {
        format!("all {} agents exited cleanly", agents.len())
    } else {
        abnormal.join(", ")
    }
}
