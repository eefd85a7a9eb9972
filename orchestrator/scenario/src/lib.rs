//! Scenario files (TOML): the raw serde form and the validated form every command uses.
//!
//! [`Scenario::load`] reads a file, [`Scenario::from_toml_str`] parses text,
//! [`Scenario::default_embedded`] is the built-in scenario (`examples/default.toml`).
//! Raw structs (`deny_unknown_fields`) are turned into a validated [`Scenario`] before any
//! logic sees them; every error names the file, the key, the value and what was expected.
//! The guide's page `docs/guide/src/scenario.md` documents every key, unit and range, and
//! `docs/schema/scenario.schema.json` is the schema of the file ([`scenario_schema`]).
//!
//! The modules: `raw` (the serde form), `keys` (reading one key), `formation` and `initial`
//! (the two sections with geometry and random draws), `validate` (the other sections and the
//! whole file); each uses only the ones before it.

mod check;
mod formation;
pub mod hosts;
mod initial;
mod keys;
pub mod overrides;
mod raw;
mod validate;
mod vehicle;

pub use formation::{Formation, Shape, SnappedTarget};
pub use initial::{Initial, InitialKind};
pub use vehicle::VehicleSection;

use controller::{AngleUpdate, Cell, GossipLaw, LogPolarQuantizer, Omega};
use serde::Serialize;
use serde::ser::SerializeStruct;
use std::path::{Path, PathBuf};
use swarm_protocol::motion::PathKind;

/// The text of the embedded default scenario (`examples/default.toml`).
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../../examples/default.toml");
/// The origin name of the embedded default scenario in messages.
pub const DEFAULT_ORIGIN: &str = "<embedded default scenario>";

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// A `--set KEY=VALUE` override is malformed or names a key the scenario file does not have.
    #[error("--set {arg}: {reason}")]
    Override {
        /// The override as given.
        arg: String,
        /// What is wrong, with what was expected.
        reason: String,
    },
    /// The file could not be read.
    #[error("{path}: cannot read the scenario file")]
    Read {
        /// The scenario file as given on the command line.
        path: PathBuf,
        /// Why the system refused (missing, no permission, not UTF-8).
        #[source]
        source: std::io::Error,
    },
    /// TOML syntax, a wrong type or an unknown key.
    #[error("{origin}: {}{}{message}", line.map(|l| format!("line {l}: ")).unwrap_or_default(), key.as_ref().map(|k| format!("key {k}: ")).unwrap_or_default())]
    Parse {
        /// The file (or `<embedded default scenario>`).
        origin: String,
        /// The 1-based line of the error, when known.
        line: Option<usize>,
        /// The key the error is at, when it can be located.
        key: Option<String>,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A value out of range or inconsistent with others.
    #[error("{origin}: key {key} = {value}: expected {expected}")]
    Invalid {
        /// The file (or `<embedded default scenario>`).
        origin: String,
        /// The dotted key, e.g. `quantizer.step_radius`.
        key: String,
        /// The rejected value as written.
        value: String,
        /// The accepted values or range.
        expected: String,
    },
}

/// `[swarm]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SwarmSection {
    /// Number of followers `N` (agents `1..=N`; agent 0 is the leader).
    pub followers: usize,
    /// Flight altitude of every drone, metres.
    pub altitude_m: f64,
    /// Speed limit of a drone, metres per second.
    pub speed_mps: f64,
    /// Standard deviation of each frame's camera roll and pitch, degrees (a camera without a
    /// gimbal tilts with the body); 0 = level cameras. Only the `vision` model renders frames.
    pub attitude_sigma_deg: f64,
}

/// `[safety]`: the safe set `d_min < |y_i| < d_max`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Safety {
    /// Minimum safe distance, metres.
    pub d_min: f64,
    /// Maximum distance (communication / sight range), metres.
    pub d_max: f64,
    /// A launched run ends as `diverged` when two consecutive agents get farther apart than
    /// this, and a commanded move longer than this is refused, not flown (metres; default
    /// `10 · d_max`).
    pub geofence_m: f64,
}

/// What a launched run does at its first round outside the safe set (`[run] on_unsafe`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnUnsafe {
    /// Go on: studies of unsafe settings need the whole run (the default).
    Continue,
    /// End the run there, as `unsafe`.
    Stop,
    /// Every drone keeps its position from there on (an emergency hold): the run ends as
    /// `held`.
    Hold,
}

/// How the followers perceive their predecessor: the kind of the agents' `ModelSpec`
/// (`swarm_protocol::config::ModelSpec`). The scenario keeps the kind and the parameters apart
/// because a `ModelSpec` holds what only a launch assembles: the empirical samples read from
/// the CSV, the vision model's world, weather and pipeline from other sections.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PerceptionModel {
    /// `ŷ = y`.
    Exact,
    /// Uniform inside the PC cell of `y` (the PC always holds).
    Contract,
    /// State-dependent log-normal radial error and Gaussian angular error.
    Lognormal,
    /// Errors resampled from a calibration CSV.
    Empirical,
    /// Rendered frames through the OpenCV pipeline.
    Vision,
}

impl PerceptionModel {
    /// Every model, in the order error messages list them.
    pub const ALL: [PerceptionModel; 5] = [
        PerceptionModel::Exact,
        PerceptionModel::Contract,
        PerceptionModel::Lognormal,
        PerceptionModel::Empirical,
        PerceptionModel::Vision,
    ];

    /// The name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            PerceptionModel::Exact => "exact",
            PerceptionModel::Contract => "contract",
            PerceptionModel::Lognormal => "lognormal",
            PerceptionModel::Empirical => "empirical",
            PerceptionModel::Vision => "vision",
        }
    }

    /// The model called `name` in scenario files.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// `[perception]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Perception {
    /// Which model the agents run.
    pub model: PerceptionModel,
    /// Probability in `[0, 1]` that a perception fails (no estimate) in a round.
    pub dropout: f64,
    /// `lognormal`: σ of `ln r̂ - ln r` at `r = 0`.
    pub sigma_r0: f64,
    /// `lognormal`: growth of that σ per metre: `σ(r) = sigma_r0 + sigma_r_slope · r`.
    pub sigma_r_slope: f64,
    /// `lognormal`: σ of the angular error, degrees.
    pub sigma_theta_deg: f64,
    /// `empirical`: the calibration CSV, resolved against the scenario file's folder.
    pub file: Option<PathBuf>,
    /// `vision`: the feature detector.
    pub detector: vision::Detector,
    /// `vision`: de-rotate each frame's matched points by its camera attitude from the IMU
    /// (the frame header's roll and pitch) before estimating.
    pub use_attitude: bool,
    /// The capture skew, milliseconds: the two frames of an estimate may be taken up to this far
    /// apart while the drones fly at up to `swarm.speed_mps`. `swarm check` widens the contract
    /// by what that can change (docs/model.md, "Delay in the contract"); 0 = lock-step captures.
    pub delay_ms: f64,
}

/// `[environment]`: what the cameras of a `vision` run look at.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvironmentSection {
    /// The rendered ground; an `image` ground carries its file (resolved against the scenario
    /// file's folder) and `metres_per_pixel`.
    #[serde(flatten)]
    pub kind: vision::Environment,
    /// Fog density per metre (`>= 0`; 0..0.05 typical).
    pub fog: f64,
}

/// `[run]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Run {
    /// Maximum number of gossip rounds (steps) before giving up.
    pub max_rounds: u64,
    /// Time limit of one round of a launched swarm, milliseconds.
    pub round_timeout_ms: u64,
    /// With `vision` perception: every this many rounds the active pair's frames and inlier
    /// matches are recorded into the run folder (`frames/`, `frames.jsonl`); 0 = never.
    pub frames_every: u64,
    /// What a launched run does at its first unsafe round.
    pub on_unsafe: OnUnsafe,
    /// A launched run ends as `diverged` after this many rounds in a row without a single
    /// successful estimate.
    pub max_failed_rounds: u64,
    /// Which pairs gossip in one round: `sequential` (one pair, the default), `parallel`
    /// (a seeded random set of pairs three or more apart, see `controller::schedule`) or
    /// `async` (no rounds: every follower's own Poisson clock starts its gossips).
    pub schedule: controller::Schedule,
    /// Under `async`: the rate of each follower's Poisson clock, ticks per second of flight.
    pub tick_hz: f64,
    /// Under `async`: the largest capture skew an estimate may have, milliseconds; an estimate
    /// whose two captures are further apart is discarded (the pair stays). `None`: no bound,
    /// and `swarm check` cannot guarantee an `async` swarm whose other pairs can move while a
    /// gossip captures (docs/model.md §7).
    pub max_skew_ms: Option<f64>,
}

/// The default of `run.tick_hz`.
pub const DEFAULT_TICK_HZ: f64 = 2.0;

/// The default of `run.max_failed_rounds`.
pub const DEFAULT_MAX_FAILED_ROUNDS: u64 = 1_000;

/// The default geofence, as a multiple of `safety.d_max`.
pub const DEFAULT_GEOFENCE_PER_D_MAX: f64 = 10.0;

/// The default of `run.frames_every`: every 10th round with `vision` perception, else never.
pub const DEFAULT_FRAMES_EVERY_VISION: u64 = 10;

/// A validated scenario. It serializes as the file is written, nested by section, with every
/// default filled in (`summary.json`'s and `swarm check --json`'s `scenario`).
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Where it came from (file path or `<embedded default scenario>`).
    pub origin: String,
    /// The folder relative paths are resolved against.
    pub base_dir: PathBuf,
    /// `name` (the file's stem when absent).
    pub name: String,
    /// `seed`: the one seed every random choice of a run derives from.
    pub seed: u64,
    /// `[swarm]`.
    pub swarm: SwarmSection,
    /// `[quantizer] step_radius, sectors`.
    pub quantizer: LogPolarQuantizer,
    /// `[quantizer] omega`.
    pub omega: Omega,
    /// `[quantizer] angle_update`.
    pub angle_update: AngleUpdate,
    /// `[safety]`.
    pub safety: Safety,
    /// `[formation]`.
    pub formation: Formation,
    /// `[initial]`.
    pub initial: Initial,
    /// `[perception]`.
    pub perception: Perception,
    /// `[environment]`.
    pub environment: EnvironmentSection,
    /// `[motion] path`: how a drone travels between cells.
    pub motion: PathKind,
    /// `[run]`.
    pub run: Run,
    /// `[vehicle]`.
    pub vehicle: VehicleSection,
    /// The `--set KEY=VALUE` overrides applied to the file, in order (empty: none).
    pub overrides: Vec<String>,
}

/// The JSON Schema of the scenario file (`docs/schema/scenario.schema.json`), from the types it
/// is read into: editors complete and check its keys.
pub fn scenario_schema() -> serde_json::Value {
    serde_json::to_value(schemars::schema_for!(raw::RawScenario)).unwrap_or_default()
}

/// The schema files under `docs/schema/`, by name, as they are written (pretty JSON and a
/// final newline): `scenario.schema.json` and `hosts.schema.json`.
pub fn schema_files() -> Vec<(&'static str, String)> {
    let pretty = |v: serde_json::Value| {
        let mut s = serde_json::to_string_pretty(&v).unwrap_or_default();
        s.push('\n');
        s
    };
    vec![
        ("scenario.schema.json", pretty(scenario_schema())),
        ("hosts.schema.json", pretty(hosts::hosts_schema())),
    ]
}

impl Serialize for Scenario {
    /// Every section derives its own form; only `[quantizer]` (three controller types) and
    /// `[motion]` are assembled here.
    fn serialize<S: serde::Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct QuantizerSection {
            step_radius: f64,
            sectors: u32,
            omega: f64,
            angle_update: AngleUpdate,
        }
        #[derive(Serialize)]
        struct MotionSection {
            path: PathKind,
        }
        let mut st = ser.serialize_struct("Scenario", 14)?;
        st.serialize_field("name", &self.name)?;
        st.serialize_field("origin", &self.origin)?;
        st.serialize_field("seed", &self.seed)?;
        st.serialize_field("swarm", &self.swarm)?;
        st.serialize_field(
            "quantizer",
            &QuantizerSection {
                step_radius: self.quantizer.step_radius(),
                sectors: self.quantizer.sectors(),
                omega: self.omega.get(),
                angle_update: self.angle_update,
            },
        )?;
        st.serialize_field("safety", &self.safety)?;
        st.serialize_field("formation", &self.formation)?;
        st.serialize_field("initial", &self.initial)?;
        st.serialize_field("perception", &self.perception)?;
        st.serialize_field("environment", &self.environment)?;
        st.serialize_field("motion", &MotionSection { path: self.motion })?;
        st.serialize_field("run", &self.run)?;
        st.serialize_field("vehicle", &self.vehicle)?;
        st.serialize_field("overrides", &self.overrides)?;
        st.end()
    }
}

impl Scenario {
    /// Most followers accepted.
    pub const MAX_FOLLOWERS: usize = 10_000;

    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let base = path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        Self::parse(&text, &path.display().to_string(), base, path.file_stem())
    }

    /// The embedded default scenario (8 followers, inside the guarantees, `contract`).
    pub fn default_embedded() -> Result<Self, ScenarioError> {
        Self::parse(
            DEFAULT_SCENARIO_TOML,
            DEFAULT_ORIGIN,
            PathBuf::from("."),
            None,
        )
    }

    /// [`Scenario::load_or_default`] with `--set` overrides applied before validation; every
    /// error names the file and the overrides, and the scenario records them
    /// ([`Scenario::overrides`]).
    pub fn load_with(path: Option<&Path>, overrides: &[String]) -> Result<Self, ScenarioError> {
        if overrides.is_empty() {
            return Self::load_or_default(path);
        }
        let parsed = overrides
            .iter()
            .map(|o| overrides::Override::parse(o))
            .collect::<Result<Vec<_>, _>>()?;
        let (text, origin, base, stem) = match path {
            Some(p) => (
                std::fs::read_to_string(p).map_err(|source| ScenarioError::Read {
                    path: p.to_path_buf(),
                    source,
                })?,
                p.display().to_string(),
                p.parent()
                    .map(Path::to_path_buf)
                    .unwrap_or_else(|| PathBuf::from(".")),
                p.file_stem(),
            ),
            None => (
                DEFAULT_SCENARIO_TOML.to_owned(),
                DEFAULT_ORIGIN.to_owned(),
                PathBuf::from("."),
                None,
            ),
        };
        let text = overrides::apply(&text, &origin, &parsed)?;
        let named = format!("{origin} with --set {}", overrides.join(" --set "));
        let mut s = Self::parse(&text, &named, base, stem).map_err(|e| match e {
            // Lines of the rewritten text are not lines of the file.
            ScenarioError::Parse {
                origin,
                key,
                message,
                ..
            } => ScenarioError::Parse {
                origin,
                line: None,
                key,
                message,
            },
            other => other,
        })?;
        s.origin = origin;
        s.overrides = overrides.to_vec();
        Ok(s)
    }

    /// Loads `path`, or the embedded default scenario when `None`.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ScenarioError> {
        match path {
            Some(p) => Self::load(p),
            None => Self::default_embedded(),
        }
    }

    /// Parses and validates scenario text; `origin` names it in messages and relative paths
    /// are resolved against the current folder.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        Self::parse(text, origin, PathBuf::from("."), None)
    }

    fn parse(
        text: &str,
        origin: &str,
        base_dir: PathBuf,
        stem: Option<&std::ffi::OsStr>,
    ) -> Result<Self, ScenarioError> {
        let raw: raw::RawScenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.to_string(),
            line: e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1),
            key: e.span().and_then(|s| key_at(text, s.start)),
            message: e.message().trim().to_string(),
        })?;
        validate::scenario(&keys::Keys { origin }, raw, base_dir, stem)
    }

    /// The controller's law for this scenario: its quantizer, `ω` and angle update.
    pub fn law(&self) -> GossipLaw {
        GossipLaw::new(self.quantizer, self.omega, self.angle_update)
    }

    /// Target cells `y*`, one per follower.
    pub fn target_cells(&self) -> Vec<Cell> {
        self.formation.targets.iter().map(|t| t.cell).collect()
    }

    /// Per follower, the true initial relative position minus the value of its initial cell
    /// (metres); empty when the initial state was given as cells (every follower starts at its
    /// cell's value).
    pub fn initial_offsets(&self) -> Vec<controller::motion::Vec2> {
        let Some(ps) = &self.initial.positions else {
            return Vec::new();
        };
        ps.iter()
            .zip(&self.initial.cells)
            .map(|(p, c)| {
                let (x, y) = p.to_cartesian();
                let (cx, cy) = self.quantizer.cartesian(*c);
                controller::motion::Vec2::new(x - cx, y - cy)
            })
            .collect()
    }

    /// The motion the runtime flies for this scenario, under `schedule` (the scenario's own
    /// or an override), with the initial `offsets` ([`Scenario::initial_offsets`]): what
    /// `swarm check` decides beyond the cells (docs/model.md §7).
    pub fn flight_spec<'a>(
        &self,
        schedule: controller::Schedule,
        offsets: &'a [controller::motion::Vec2],
    ) -> controller::flown::FlightSpec<'a> {
        use controller::flown::{PerceptionClass, SkewSpec};
        controller::flown::FlightSpec {
            path: self.motion,
            schedule,
            offsets,
            skew: match (schedule, self.run.max_skew_ms) {
                (controller::Schedule::Async, Some(ms)) => SkewSpec::Bounded {
                    max_skew_s: ms / 1e3,
                },
                (controller::Schedule::Async, None) => SkewSpec::Unbounded,
                _ => SkewSpec::AtRest,
            },
            // A tilting camera shifts every estimate by the two tilts (`−h (t_i − t_{i−1})`)
            // unless the estimates de-rotate by the IMU: no model keeps the contract by
            // construction then.
            perception: match self.perception.model {
                _ if !self.vehicle.model.is_kinematic() && !self.perception.use_attitude => {
                    PerceptionClass::Assumed
                }
                PerceptionModel::Exact => PerceptionClass::Exact,
                PerceptionModel::Contract => PerceptionClass::Contract,
                _ => PerceptionClass::Assumed,
            },
            speed_mps: self.swarm.speed_mps,
            tracking_error_m: self.vehicle.tracking_error_m,
            tracks_exactly: self.vehicle.model.is_kinematic(),
        }
    }

    /// Initial cells, one per follower.
    pub fn initial_cells(&self) -> Vec<Cell> {
        self.initial.cells.clone()
    }

    /// Initial radial index errors `z_r,i = k_i - k_i*`.
    pub fn z_radial(&self) -> Vec<i64> {
        self.initial
            .cells
            .iter()
            .zip(&self.formation.targets)
            .map(|(c, t)| i64::from(c.k) - i64::from(t.cell.k))
            .collect()
    }

    /// Initial angular index errors `z_θ,i = s_i - s_i* (mod M)`, in `0..M`.
    pub fn z_angular(&self) -> Vec<u32> {
        self.initial
            .cells
            .iter()
            .zip(&self.formation.targets)
            .map(|(c, t)| self.quantizer.sector_sub(c.s, t.cell.s))
            .collect()
    }

    /// `[I(d_min), I(d_max)]`, the radial indices of the safety bounds.
    pub fn safety_indices(&self) -> (i32, i32) {
        // d_min, d_max are validated finite and > 0.
        let lo = self
            .quantizer
            .radial_index(self.safety.d_min)
            .unwrap_or(i32::MIN);
        let hi = self
            .quantizer
            .radial_index(self.safety.d_max)
            .unwrap_or(i32::MAX);
        (lo, hi)
    }
}

/// Finds the dotted key at byte `pos` of a TOML text: the `key = ...` on that line, prefixed
/// with the innermost `[table]` header above it.
fn key_at(text: &str, pos: usize) -> Option<String> {
    let pos = pos.min(text.len());
    let line_start = text[..pos].rfind('\n').map(|i| i + 1).unwrap_or(0);
    let line = text[line_start..].lines().next().unwrap_or("");
    // An error at a table header (an unknown `[vehicle]`) is about that table, not the one
    // before it.
    if line.trim_start().starts_with('[') {
        let name = line.trim().trim_matches(|c| c == '[' || c == ']').trim();
        return (!name.is_empty()).then(|| name.to_string());
    }
    let header = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim().to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('#') && !k.starts_with('['));
    match (header, key) {
        (Some(h), Some(k)) => Some(format!("{h}.{k}")),
        (None, Some(k)) => Some(k),
        (Some(h), None) => Some(h),
        (None, None) => None,
    }
}

/// Parses `text` as the scenario file `x.toml` (the tests of this module and its children).
#[cfg(test)]
pub(crate) fn parse_test_scenario(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml_str(text, "x.toml")
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::parse_test_scenario as parse;

    #[test]
    fn the_embedded_default_has_eight_followers_and_contract_perception() {
        let s = Scenario::default_embedded().expect("default scenario is valid");
        assert_eq!(s.swarm.followers, 8);
        assert_eq!(s.perception.model, PerceptionModel::Contract);
        assert_eq!(s.initial.cells.len(), 8);
        assert_eq!(s.z_radial().iter().sum::<i64>(), 0);
    }

    #[test]
    fn an_empty_file_takes_every_default() {
        let s = parse("").expect("defaults are valid");
        assert_eq!(s.quantizer.sectors(), 16);
        assert_eq!(s.formation.targets.len(), 8);
    }

    #[test]
    fn an_unknown_key_is_an_error_naming_it() {
        let e = parse("[quantizer]\nstep_radus = 1.5\n").expect_err("invalid");
        let msg = e.to_string();
        assert!(msg.contains("x.toml"), "{msg}");
        assert!(msg.contains("step_radus"), "{msg}");
    }

    #[test]
    fn a_wrong_type_is_an_error_naming_the_key() {
        let e = parse("[swarm]\nfollowers = \"eight\"\n").expect_err("invalid");
        let msg = e.to_string();
        assert!(msg.contains("swarm.followers"), "{msg}");
    }
}
