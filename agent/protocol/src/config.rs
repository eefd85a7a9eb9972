//! The run configuration every agent of a run reads (a JSON file written by the orchestrator),
//! and the fault-injection flags of the agent's command line.
//!
//! The configuration holds no true pose: the orchestrator's world owns the true positions and
//! sends each agent its own with every round command.

use crate::motion::PathKind;
use controller::{AngleUpdate, Cell};
use serde::{Deserialize, Serialize};

/// Whether this build accepts the test aids: `--fault` (of `swarm launch` and `agent`, which
/// breaks a run on purpose) and `SWARM_TEST_CLOCK_SKEW_US` (`crate::trace::CLOCK_SKEW_ENV`,
/// which makes a process read its clock off). Debug builds, which the tests run, accept them;
/// release builds, which users fly, refuse `--fault` with an error and ignore the variable with
/// a warning.
pub const TEST_AIDS: bool = cfg!(debug_assertions);

/// Everything an agent needs besides its id and initial position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentConfig {
    /// The run id: the IPC prefix of every resource of the run.
    pub run_id: String,
    /// Number of followers `N` (agents are `0..=N`).
    pub followers: u32,
    /// The run's seed; each agent derives its perception generator from it and its id.
    pub seed: u64,
    /// Quantizer step radius `a`.
    pub step_radius: f64,
    /// Quantizer sectors `M`.
    pub sectors: u32,
    /// Gossip weight `ω`.
    pub omega: f64,
    /// Angular update variant.
    pub angle_update: AngleUpdate,
    /// Target cells `Q(y_i*)` for `i = 1..=N` (element `i - 1`).
    pub targets: Vec<Cell>,
    /// How an agent's estimate is produced from the truth its commands carry (or from frames).
    pub perception: PerceptionSpec,
    /// The motion path of a mover's relative position.
    pub path: PathKind,
    /// What the displacement is computed from.
    pub move_from: MoveFrom,
    /// Flight altitude, metres (the camera's height above the ground).
    pub altitude_m: f64,
    /// Deadlines of the agent's waits.
    pub waits: Waits,
    /// Recording the active pair's camera frames and matches (`vision` perception only);
    /// `None`: nothing is recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<FrameRecording>,
    /// The `async` schedule's clocks and capture delay; `None`: the orchestrator drives
    /// lock-step rounds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub asynchronous: Option<AsyncSpec>,
    /// The agents of this host when the run spans several (`swarm host` sets it); `None`: every
    /// agent is on one host. A `vision` agent whose predecessor or successor is not listed
    /// sends or receives feature packets ([`crate::topics::features`]) instead of frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hosted: Option<Vec<u32>>,
}

impl AgentConfig {
    /// Whether agent `agent` runs on another host than this configuration's agents.
    pub fn elsewhere(&self, agent: u32) -> bool {
        self.hosted.as_ref().is_some_and(|h| !h.contains(&agent))
    }
}

/// How the agents of an `async` run gossip on their own (docs/model.md, "The async schedule").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AsyncSpec {
    /// Rate of every follower `1..N-1`'s Poisson clock, ticks per second (`[run] tick_hz`).
    pub tick_hz: f64,
    /// Each capture is delayed by a seeded uniform draw in `[0, delay_ms]` milliseconds
    /// (`[perception] delay_ms`).
    pub capture_delay_ms: f64,
    /// An estimate whose two captures are further apart than this (milliseconds, the
    /// orchestrator's clock) is discarded: the mover exchanges no estimate and the pair stays
    /// (`[run] max_skew_ms`; `None`: no bound).
    #[serde(default)]
    pub max_skew_ms: Option<f64>,
}

/// Where and how often the follower of the active pair records the two frames it estimated
/// from and the inlier matches: every `every`-th round, `dir/frames/round-RRRRRR.{pred,cur}.png`
/// and one line of `dir/frames.jsonl`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameRecording {
    /// The run folder; frames go to `dir/frames/`, their index to `dir/frames.jsonl`.
    pub dir: std::path::PathBuf,
    /// Record the rounds that are multiples of this (>= 1).
    pub every: u64,
}

impl FrameRecording {
    /// Whether round `round` (from 1) is recorded.
    pub fn records(&self, round: u64) -> bool {
        self.every > 0 && round > 0 && round.is_multiple_of(self.every)
    }
}

/// What a mover's displacement `δ = value(new) - start` starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum MoveFrom {
    /// `start = Q(ŷ)`, the value of the perceived cell: the paper's model, in which the state
    /// lives on the lattice `W` and is "unaffected by perception errors whenever the perception
    /// contract holds". A body on the lattice stays on it exactly while the contract holds.
    #[default]
    Cell,
    /// `start = ŷ`, the raw estimate (step 4 of one round read literally, docs/model.md §3): the perception
    /// error becomes an actuation error `y' = value(new) + (y - ŷ)`, which can leave the new
    /// cell even when the contract holds.
    Estimate,
}

impl MoveFrom {
    /// Parses `cell` or `estimate`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "cell" => Ok(Self::Cell),
            "estimate" => Ok(Self::Estimate),
            _ => Err(format!("{s:?}: expected cell or estimate")),
        }
    }

    /// The spelling used by [`MoveFrom::parse`].
    pub fn name(self) -> &'static str {
        match self {
            Self::Cell => "cell",
            Self::Estimate => "estimate",
        }
    }
}

/// Deadlines of an agent's blocking waits, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waits {
    /// Waiting for the predecessor's frame or the partner's gossip within a round.
    pub peer_ms: u64,
    /// Without any command for this long the agent checks that its orchestrator is alive.
    pub liveness_poll_ms: u64,
    /// Without any command for this long the agent gives up and exits.
    pub silence_ms: u64,
}

impl Default for Waits {
    fn default() -> Self {
        Self {
            peer_ms: 5_000,
            liveness_poll_ms: 250,
            silence_ms: 60_000,
        }
    }
}

/// How estimates are produced: a model and, on top of it, a random dropout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceptionSpec {
    /// Which error model turns the truth (or the frames) into an estimate.
    pub model: ModelSpec,
    /// Probability that an estimate is dropped, on top of the model.
    pub dropout: f64,
}

/// A standard deviation growing linearly with the range: `base + per_metre · r`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigmaSpec {
    /// At range 0.
    pub base: f64,
    /// Growth per metre of range.
    pub per_metre: f64,
}

/// One recorded perception error: the true range, `ln(r̂ / r)` and `wrap(θ̂ - θ)`; `None` when
/// the estimate failed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorSample {
    /// True range, metres.
    pub r: f64,
    /// `ln(r̂ / r)`, `None` if the estimate failed.
    pub ln_ratio: Option<f64>,
    /// `wrap(θ̂ - θ)` in `[-π, π)`, `None` if the estimate failed.
    pub dtheta: Option<f64>,
}

impl ErrorSample {
    /// The sample of a true `(r, θ)` and an estimate `(r̂, θ̂)`; `None` for a failed estimate.
    pub fn from_estimate(r: f64, theta: f64, estimate: Option<(f64, f64)>) -> Self {
        let (ln_ratio, dtheta) = match estimate {
            Some((rh, th)) => (
                Some((rh / r).ln()),
                Some(controller::wrap_pm_pi(th - theta)),
            ),
            None => (None, None),
        };
        Self {
            r,
            ln_ratio,
            dtheta,
        }
    }
}

/// The perception models the orchestrator can inject (JSON: tagged by `kind`, kebab-case).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ModelSpec {
    /// The estimate is the true relative position, without error.
    Exact,
    /// Uniform inside the true cell (the perception contract always holds).
    Contract,
    /// `r̂ = r · exp(σ_r(r) n₁)`, `θ̂ = θ + σ_θ(r) n₂`, `n` standard normal.
    Lognormal {
        /// `σ_r(r)` of `ln r̂ - ln r`.
        sigma_r: SigmaSpec,
        /// `σ_θ(r)`, radians.
        sigma_theta: SigmaSpec,
    },
    /// Errors resampled from a recorded data set (nearest samples in `ln r`).
    Empirical {
        /// The recorded errors to draw from (an agent refuses an empty set at start).
        samples: Vec<ErrorSample>,
    },
    /// Frames rendered at the true poses and estimated by the vision pipeline.
    Vision(VisionSpec),
}

/// The rendered world and the pipeline of the `vision` model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionSpec {
    /// The procedural ground the downward cameras see.
    pub environment: vision::Environment,
    /// Seed of the procedural environment (every agent renders the same world).
    pub seed: u64,
    /// Fog, sun and sensor noise.
    pub weather: vision::Weather,
    /// Resolution and field of view of every agent's downward camera.
    pub camera: vision::Camera,
    /// The relative-pose pipeline's options (detector, matcher, thresholds; `use_attitude`
    /// de-rotates by the frames' IMU attitudes).
    pub pipeline: vision::PipelineOptions,
    /// Standard deviation of every frame's camera roll and pitch, degrees (`[swarm]
    /// attitude_sigma_deg`; drawn per frame and drone from `seeds::attitude_seed`; 0: level
    /// cameras, nothing drawn).
    #[serde(default)]
    pub attitude_sigma_deg: f64,
}

/// A fault the agent injects into itself (for the supervision tests). Rounds count from 1;
/// "after round K" means: on the first command of a round later than `K`, so a run whose
/// faulty agent takes part in every round records exactly `K` rounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Fault {
    /// Exit with status 3 on the first command of a round after `K`, before doing anything.
    CrashAfterRound(u64),
    /// Abort (SIGABRT) on the first command of a round after `K`.
    AbortAfterRound(u64),
    /// Ignore the stop request (and SIGTERM) and keep waiting.
    IgnoreStop,
    /// From the first round after `K` on, receive commands but never answer (a hang).
    SilentAfterRound(u64),
    /// Join the run (open every port), then exit with status 3 before saying hello.
    ExitBeforeHello,
    /// Join the run and never say hello: wait, silent, until ended by a signal.
    NoHello,
    /// `async` only: grant a lock request also while held by a gossip whose motion is in
    /// flight (this agent then takes part in two gossips at once: for the mutual-exclusion
    /// monitor's test).
    IgnoreLock,
}

impl Fault {
    /// Parses `crash-after-round=K`, `abort-after-round=K`, `ignore-stop`, `silent-after-round=K`,
    /// `exit-before-hello`, `no-hello`, `ignore-lock`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (name, value) = match s.split_once('=') {
            Some((n, v)) => (n, Some(v)),
            None => (s, None),
        };
        let round = || -> Result<u64, String> {
            let v = value.ok_or_else(|| format!("fault {s:?}: expected {name}=ROUND"))?;
            v.parse::<u64>()
                .map_err(|e| format!("fault {s:?}: round {v:?} is not a number ({e})"))
        };
        match name {
            "crash-after-round" => Ok(Self::CrashAfterRound(round()?)),
            "abort-after-round" => Ok(Self::AbortAfterRound(round()?)),
            "silent-after-round" => Ok(Self::SilentAfterRound(round()?)),
            "ignore-stop" if value.is_none() => Ok(Self::IgnoreStop),
            "exit-before-hello" if value.is_none() => Ok(Self::ExitBeforeHello),
            "no-hello" if value.is_none() => Ok(Self::NoHello),
            "ignore-lock" if value.is_none() => Ok(Self::IgnoreLock),
            _ => Err(format!(
                "fault {s:?}: expected crash-after-round=K, abort-after-round=K, silent-after-round=K, ignore-stop, exit-before-hello, no-hello or ignore-lock"
            )),
        }
    }

    /// The command-line spelling (inverse of [`Fault::parse`]).
    pub fn to_arg(self) -> String {
        match self {
            Self::CrashAfterRound(k) => format!("crash-after-round={k}"),
            Self::AbortAfterRound(k) => format!("abort-after-round={k}"),
            Self::SilentAfterRound(k) => format!("silent-after-round={k}"),
            Self::IgnoreStop => "ignore-stop".to_owned(),
            Self::ExitBeforeHello => "exit-before-hello".to_owned(),
            Self::NoHello => "no-hello".to_owned(),
            Self::IgnoreLock => "ignore-lock".to_owned(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_flags_round_trip_through_their_spelling() {
        for f in [
            Fault::CrashAfterRound(4),
            Fault::AbortAfterRound(2),
            Fault::SilentAfterRound(9),
            Fault::IgnoreStop,
            Fault::ExitBeforeHello,
            Fault::NoHello,
            Fault::IgnoreLock,
        ] {
            assert_eq!(Fault::parse(&f.to_arg()), Ok(f));
        }
    }

    #[test]
    fn a_fault_without_its_round_is_an_error_naming_it() {
        let e = Fault::parse("crash-after-round").expect_err("missing round");
        assert!(e.contains("crash-after-round=ROUND"), "{e}");
        assert!(Fault::parse("explode").is_err());
    }
}
