//! Scenario files (TOML): the raw serde form and the validated form every command uses.
//!
//! [`Scenario::load`] reads a file, [`Scenario::from_toml_str`] parses text,
//! [`Scenario::default_embedded`] is the built-in scenario (`examples/default.toml`).
//! Raw structs (`deny_unknown_fields`) are turned into a validated [`Scenario`] before any
//! logic sees them; every error names the file, the key, the value and what was expected.
//! The README section `docs/readme/controller.md` documents every key, unit and range.

use controller::{AngleUpdate, Cell, GossipLaw, LogPolarQuantizer, Omega, Polar};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Deserialize;
use std::f64::consts::PI;
use std::fmt;
use std::path::{Path, PathBuf};

/// The text of the embedded default scenario (`examples/default.toml`).
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../examples/default.toml");
/// The origin name of the embedded default scenario in messages.
pub const DEFAULT_ORIGIN: &str = "<embedded default scenario>";

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{path}: cannot read the scenario file")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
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
        /// The file.
        origin: String,
        /// The dotted key, e.g. `quantizer.step_radius`.
        key: String,
        /// The rejected value as written.
        value: String,
        /// What was expected.
        expected: String,
    },
}

// ---------------------------------------------------------------- raw (serde) form

/// A number in TOML: integer or float.
#[derive(Debug, Clone, Copy)]
struct Num(f64);

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Num;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a number")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Num, E> {
                Ok(Num(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
        }
        d.deserialize_any(V)
    }
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: Option<String>,
    seed: Option<u64>,
    #[serde(default)]
    swarm: RawSwarm,
    #[serde(default)]
    quantizer: RawQuantizer,
    #[serde(default)]
    safety: RawSafety,
    #[serde(default)]
    formation: RawFormation,
    #[serde(default)]
    initial: RawInitial,
    #[serde(default)]
    perception: RawPerception,
    #[serde(default)]
    environment: RawEnvironment,
    #[serde(default)]
    motion: RawMotion,
    #[serde(default)]
    run: RawRun,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSwarm {
    followers: Option<i64>,
    altitude_m: Option<Num>,
    speed_mps: Option<Num>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawQuantizer {
    step_radius: Option<Num>,
    sectors: Option<i64>,
    omega: Option<Num>,
    angle_update: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSafety {
    d_min: Option<Num>,
    d_max: Option<Num>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFormation {
    shape: Option<String>,
    spacing_m: Option<Num>,
    heading_deg: Option<Num>,
    half_angle_deg: Option<Num>,
    targets: Option<Vec<RawPoint>>,
}

/// A point given either as polar `{ r, theta_deg }` or as a cell `{ k, s }`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPoint {
    r: Option<Num>,
    theta_deg: Option<Num>,
    k: Option<i64>,
    s: Option<i64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInitial {
    kind: Option<String>,
    radial_spread: Option<i64>,
    angular_spread: Option<i64>,
    zero_sum: Option<bool>,
    sigma_m: Option<Num>,
    z_radial: Option<Vec<i64>>,
    z_angular: Option<Vec<i64>>,
    positions: Option<Vec<RawPoint>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPerception {
    model: Option<String>,
    dropout: Option<Num>,
    sigma_r0: Option<Num>,
    sigma_r_slope: Option<Num>,
    sigma_theta_deg: Option<Num>,
    file: Option<String>,
    detector: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnvironment {
    kind: Option<String>,
    fog: Option<Num>,
    image: Option<String>,
    metres_per_pixel: Option<Num>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMotion {
    path: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRun {
    max_rounds: Option<i64>,
    round_timeout_ms: Option<i64>,
    frames_every: Option<i64>,
}

// ---------------------------------------------------------------- validated form

/// `[swarm]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Swarm {
    /// Number of followers `N` (agents `1..=N`; agent 0 is the leader).
    pub followers: usize,
    /// Flight altitude of every drone, metres.
    pub altitude_m: f64,
    /// Speed limit of a drone, metres per second.
    pub speed_mps: f64,
}

/// `[safety]`: the safe set `d_min < |y_i| < d_max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Safety {
    /// Minimum safe distance, metres.
    pub d_min: f64,
    /// Maximum distance (communication / sight range), metres.
    pub d_max: f64,
}

/// The formation shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// All followers in a straight line.
    Line,
    /// Alternating on two arms at `heading ± half_angle`.
    V,
    /// Leader and followers equally spaced on a circle.
    Circle,
    /// Targets listed one by one.
    Explicit,
}

impl Shape {
    /// The name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Shape::Line => "line",
            Shape::V => "v",
            Shape::Circle => "circle",
            Shape::Explicit => "explicit",
        }
    }
}

/// One target as given and as snapped to the lattice.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SnappedTarget {
    /// The value given (or derived from the shape); for targets given as cells, the cell value.
    pub given: Polar,
    /// The lattice cell.
    pub cell: Cell,
    /// The cell's value.
    pub snapped: Polar,
    /// Distance between the given and the snapped value, metres.
    pub displacement_m: f64,
}

/// `[formation]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Formation {
    /// The shape.
    pub shape: Shape,
    /// Spacing between consecutive drones, metres (line, v, circle).
    pub spacing_m: f64,
    /// Direction of the formation, degrees, world frame (0 = +x).
    pub heading_deg: f64,
    /// Half opening angle of a V, degrees.
    pub half_angle_deg: f64,
    /// Target relative positions, snapped (one per follower).
    pub targets: Vec<SnappedTarget>,
}

/// How the initial state was given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitialKind {
    /// Random index errors inside `S_0`, reproducible from the seed.
    Random,
    /// Listed index errors or positions.
    Explicit,
    /// The target perturbed by Gaussian noise (metres), reproducible from the seed.
    Perturbed,
}

impl InitialKind {
    /// The name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            InitialKind::Random => "random",
            InitialKind::Explicit => "explicit",
            InitialKind::Perturbed => "perturbed",
        }
    }
}

/// `[initial]`: the initial relative positions, as cells.
#[derive(Debug, Clone, PartialEq)]
pub struct Initial {
    /// How it was given.
    pub kind: InitialKind,
    /// Initial cells, one per follower.
    pub cells: Vec<Cell>,
    /// Initial positions when given as polar values (explicit positions, perturbed).
    pub positions: Option<Vec<Polar>>,
}

/// Perception models.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
}

/// Feature detectors of the vision pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detector {
    /// ORB.
    Orb,
    /// SIFT.
    Sift,
    /// AKAZE.
    Akaze,
}

impl Detector {
    /// The name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Detector::Orb => "orb",
            Detector::Sift => "sift",
            Detector::Akaze => "akaze",
        }
    }
}

/// `[perception]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Perception {
    /// The model.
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
    pub detector: Detector,
}

/// Rendered environments.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnvironmentKind {
    /// Procedural suburban neighbourhood.
    Neighborhood,
    /// Procedural mountains.
    Mountains,
    /// Procedural karst.
    Karst,
    /// A ground image from a file.
    Image,
}

impl EnvironmentKind {
    /// The name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            EnvironmentKind::Neighborhood => "neighborhood",
            EnvironmentKind::Mountains => "mountains",
            EnvironmentKind::Karst => "karst",
            EnvironmentKind::Image => "image",
        }
    }
}

/// `[environment]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Environment {
    /// The kind.
    pub kind: EnvironmentKind,
    /// Fog density per metre (`>= 0`; 0..0.05 typical).
    pub fog: f64,
    /// `image`: the ground image, resolved against the scenario file's folder.
    pub image: Option<PathBuf>,
    /// Ground resolution of the environment texture, metres per pixel.
    pub metres_per_pixel: f64,
}

/// Motion paths between cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionPath {
    /// A straight segment.
    Straight,
    /// Interpolation in log-polar coordinates.
    LogPolar,
}

impl MotionPath {
    /// The name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            MotionPath::Straight => "straight",
            MotionPath::LogPolar => "log-polar",
        }
    }
}

/// `[run]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    /// Maximum number of gossip rounds (steps) before giving up.
    pub max_rounds: u64,
    /// Time limit of one round of a launched swarm, milliseconds.
    pub round_timeout_ms: u64,
    /// With `vision` perception: every this many rounds the active pair's frames and inlier
    /// matches are recorded into the run folder (`frames/`, `frames.jsonl`); 0 = never.
    pub frames_every: u64,
}

/// The default of `run.frames_every`: every 10th round with `vision` perception, else never.
pub const DEFAULT_FRAMES_EVERY_VISION: u64 = 10;

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Where it came from (file path or `<embedded default scenario>`).
    pub origin: String,
    /// The folder relative paths are resolved against.
    pub base_dir: PathBuf,
    /// `name`.
    pub name: String,
    /// `seed`: the one seed every random choice of a run derives from.
    pub seed: u64,
    /// `[swarm]`.
    pub swarm: Swarm,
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
    pub environment: Environment,
    /// `[motion]`.
    pub motion: MotionPath,
    /// `[run]`.
    pub run: Run,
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
        let raw: RawScenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.to_string(),
            line: e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1),
            key: e.span().and_then(|s| key_at(text, s.start)),
            message: e.message().trim().to_string(),
        })?;
        Validator { origin }.scenario(raw, base_dir, stem)
    }

    /// The gossip law of this scenario.
    pub fn law(&self) -> GossipLaw {
        GossipLaw::new(self.quantizer, self.omega, self.angle_update)
    }

    /// Target cells `y*`, one per follower.
    pub fn target_cells(&self) -> Vec<Cell> {
        self.formation.targets.iter().map(|t| t.cell).collect()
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

struct Validator<'a> {
    origin: &'a str,
}

impl Validator<'_> {
    fn err(&self, key: &str, value: impl fmt::Display, expected: &str) -> ScenarioError {
        ScenarioError::Invalid {
            origin: self.origin.to_string(),
            key: key.to_string(),
            value: value.to_string(),
            expected: expected.to_string(),
        }
    }

    fn num(
        &self,
        key: &str,
        v: Option<Num>,
        default: f64,
        ok: impl Fn(f64) -> bool,
        expected: &str,
    ) -> Result<f64, ScenarioError> {
        let x = v.map(|n| n.0).unwrap_or(default);
        if x.is_finite() && ok(x) {
            Ok(x)
        } else {
            Err(self.err(key, x, expected))
        }
    }

    fn int(
        &self,
        key: &str,
        v: Option<i64>,
        default: i64,
        range: std::ops::RangeInclusive<i64>,
    ) -> Result<i64, ScenarioError> {
        let x = v.unwrap_or(default);
        if range.contains(&x) {
            Ok(x)
        } else {
            let expected = if *range.end() == i64::MAX {
                format!("an integer >= {}", range.start())
            } else {
                format!("an integer in {}..={}", range.start(), range.end())
            };
            Err(self.err(key, x, &expected))
        }
    }

    fn choice<T: Copy>(
        &self,
        key: &str,
        v: Option<&str>,
        default: T,
        options: &[(&str, T)],
    ) -> Result<T, ScenarioError> {
        let Some(v) = v else { return Ok(default) };
        options
            .iter()
            .find(|(n, _)| *n == v)
            .map(|(_, t)| *t)
            .ok_or_else(|| {
                let names: Vec<String> = options.iter().map(|(n, _)| format!("\"{n}\"")).collect();
                self.err(
                    key,
                    format!("\"{v}\""),
                    &format!("one of {}", names.join(", ")),
                )
            })
    }

    fn scenario(
        &self,
        raw: RawScenario,
        base_dir: PathBuf,
        stem: Option<&std::ffi::OsStr>,
    ) -> Result<Scenario, ScenarioError> {
        let name = match raw.name {
            Some(n) if n.trim().is_empty() => {
                return Err(self.err("name", "\"\"", "a non-empty string"));
            }
            Some(n) => n,
            None => stem
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "default".to_string()),
        };
        let seed = raw.seed.unwrap_or(0);

        let followers = self.int(
            "swarm.followers",
            raw.swarm.followers,
            8,
            2..=Scenario::MAX_FOLLOWERS as i64,
        )? as usize;
        let swarm = Swarm {
            followers,
            altitude_m: self.num(
                "swarm.altitude_m",
                raw.swarm.altitude_m,
                12.0,
                |x| x > 0.0,
                "a number > 0 (metres)",
            )?,
            speed_mps: self.num(
                "swarm.speed_mps",
                raw.swarm.speed_mps,
                5.0,
                |x| x > 0.0,
                "a number > 0 (metres per second)",
            )?,
        };

        let a = self.num(
            "quantizer.step_radius",
            raw.quantizer.step_radius,
            1.25,
            |x| x > 1.0,
            "a number > 1",
        )?;
        let m = self.int(
            "quantizer.sectors",
            raw.quantizer.sectors,
            16,
            2..=i64::from(LogPolarQuantizer::MAX_SECTORS),
        )? as u32;
        let quantizer = LogPolarQuantizer::new(a, m)
            .map_err(|e| self.err("quantizer", format!("a={a}, M={m}"), &e.to_string()))?;
        let w = self.num(
            "quantizer.omega",
            raw.quantizer.omega,
            0.6,
            |x| x > 0.5 && x < 0.75,
            "a number in the open interval (0.5, 0.75)",
        )?;
        let omega = Omega::new(w).map_err(|_| {
            self.err(
                "quantizer.omega",
                w,
                "a number in the open interval (0.5, 0.75)",
            )
        })?;
        let angle_update = self.choice(
            "quantizer.angle_update",
            raw.quantizer.angle_update.as_deref(),
            AngleUpdate::ShortestArc,
            &[
                ("paper", AngleUpdate::Paper),
                ("shortest-arc", AngleUpdate::ShortestArc),
            ],
        )?;

        let d_min = self.num(
            "safety.d_min",
            raw.safety.d_min,
            2.0,
            |x| x > 0.0,
            "a number > 0 (metres)",
        )?;
        let d_max = self.num(
            "safety.d_max",
            raw.safety.d_max,
            20.0,
            |x| x > d_min,
            &format!("a number > safety.d_min = {d_min} (metres)"),
        )?;
        let safety = Safety { d_min, d_max };

        let formation = self.formation(raw.formation, &quantizer, followers)?;
        let initial = self.initial(raw.initial, &quantizer, &formation, safety, seed)?;

        let p = raw.perception;
        let model = self.choice(
            "perception.model",
            p.model.as_deref(),
            PerceptionModel::Contract,
            &[
                ("exact", PerceptionModel::Exact),
                ("contract", PerceptionModel::Contract),
                ("lognormal", PerceptionModel::Lognormal),
                ("empirical", PerceptionModel::Empirical),
                ("vision", PerceptionModel::Vision),
            ],
        )?;
        let file = p.file.as_ref().map(|f| base_dir.join(f));
        if model == PerceptionModel::Empirical {
            match &file {
                None => {
                    return Err(self.err(
                        "perception.file",
                        "(missing)",
                        "a calibration CSV path when perception.model = \"empirical\"",
                    ));
                }
                Some(f) if !f.is_file() => {
                    return Err(self.err(
                        "perception.file",
                        format!("\"{}\"", f.display()),
                        "an existing CSV file (relative to the scenario file)",
                    ));
                }
                Some(_) => {}
            }
        }
        let perception = Perception {
            model,
            dropout: self.num(
                "perception.dropout",
                p.dropout,
                0.0,
                |x| (0.0..=1.0).contains(&x),
                "a probability in [0, 1]",
            )?,
            sigma_r0: self.num(
                "perception.sigma_r0",
                p.sigma_r0,
                0.02,
                |x| x >= 0.0,
                "a number >= 0 (sigma of ln r)",
            )?,
            sigma_r_slope: self.num(
                "perception.sigma_r_slope",
                p.sigma_r_slope,
                0.005,
                |x| x >= 0.0,
                "a number >= 0 (per metre)",
            )?,
            sigma_theta_deg: self.num(
                "perception.sigma_theta_deg",
                p.sigma_theta_deg,
                1.0,
                |x| x >= 0.0,
                "a number >= 0 (degrees)",
            )?,
            file,
            detector: self.choice(
                "perception.detector",
                p.detector.as_deref(),
                Detector::Orb,
                &[
                    ("orb", Detector::Orb),
                    ("sift", Detector::Sift),
                    ("akaze", Detector::Akaze),
                ],
            )?,
        };

        let e = raw.environment;
        let kind = self.choice(
            "environment.kind",
            e.kind.as_deref(),
            EnvironmentKind::Neighborhood,
            &[
                ("neighborhood", EnvironmentKind::Neighborhood),
                ("mountains", EnvironmentKind::Mountains),
                ("karst", EnvironmentKind::Karst),
                ("image", EnvironmentKind::Image),
            ],
        )?;
        let image = e.image.as_ref().map(|f| base_dir.join(f));
        if kind == EnvironmentKind::Image {
            match &image {
                None => {
                    return Err(self.err(
                        "environment.image",
                        "(missing)",
                        "an image path when environment.kind = \"image\"",
                    ));
                }
                Some(f) if !f.is_file() => {
                    return Err(self.err(
                        "environment.image",
                        format!("\"{}\"", f.display()),
                        "an existing image file (relative to the scenario file)",
                    ));
                }
                Some(_) => {}
            }
        }
        let environment = Environment {
            kind,
            fog: self.num(
                "environment.fog",
                e.fog,
                0.0,
                |x| x >= 0.0,
                "a number >= 0 (per metre; 0..0.05 typical)",
            )?,
            image,
            metres_per_pixel: self.num(
                "environment.metres_per_pixel",
                e.metres_per_pixel,
                0.1,
                |x| x > 0.0,
                "a number > 0 (metres per pixel)",
            )?,
        };

        let motion = self.choice(
            "motion.path",
            raw.motion.path.as_deref(),
            MotionPath::Straight,
            &[
                ("straight", MotionPath::Straight),
                ("log-polar", MotionPath::LogPolar),
            ],
        )?;
        let run = Run {
            max_rounds: self.int("run.max_rounds", raw.run.max_rounds, 100_000, 1..=i64::MAX)?
                as u64,
            round_timeout_ms: self.int(
                "run.round_timeout_ms",
                raw.run.round_timeout_ms,
                5_000,
                1..=i64::MAX,
            )? as u64,
            frames_every: {
                let vision = perception.model == PerceptionModel::Vision;
                let default = if vision {
                    DEFAULT_FRAMES_EVERY_VISION as i64
                } else {
                    0
                };
                let k = self.int(
                    "run.frames_every",
                    raw.run.frames_every,
                    default,
                    0..=i64::MAX,
                )?;
                if k > 0 && !vision {
                    return Err(self.err(
                        "run.frames_every",
                        k,
                        "0 (camera frames are recorded only with perception.model = \"vision\")",
                    ));
                }
                k as u64
            },
        };

        Ok(Scenario {
            origin: self.origin.to_string(),
            base_dir,
            name,
            seed,
            swarm,
            quantizer,
            omega,
            angle_update,
            safety,
            formation,
            initial,
            perception,
            environment,
            motion,
            run,
        })
    }

    /// A point `{r, theta_deg}` or `{k, s}`; returns the polar value given and the cell.
    fn point(
        &self,
        key: &str,
        p: &RawPoint,
        q: &LogPolarQuantizer,
    ) -> Result<(Polar, Cell), ScenarioError> {
        match (p.r, p.theta_deg, p.k, p.s) {
            (Some(r), Some(t), None, None) => {
                let r = self.num(
                    &format!("{key}.r"),
                    Some(r),
                    0.0,
                    |x| x > 0.0,
                    "a number > 0 (metres)",
                )?;
                let t = self.num(
                    &format!("{key}.theta_deg"),
                    Some(t),
                    0.0,
                    |_| true,
                    "a finite number (degrees)",
                )?;
                let given = Polar::new(r, t.to_radians());
                let cell = q
                    .cell(given)
                    .map_err(|e| self.err(&format!("{key}.r"), r, &e.to_string()))?;
                Ok((given, cell))
            }
            (None, None, Some(k), Some(s)) => {
                let k = self.int(
                    &format!("{key}.k"),
                    Some(k),
                    0,
                    i64::from(i32::MIN)..=i64::from(i32::MAX),
                )? as i32;
                let s = self.int(
                    &format!("{key}.s"),
                    Some(s),
                    0,
                    0..=i64::from(q.sectors()) - 1,
                )? as u32;
                let cell = Cell::new(k, s);
                Ok((q.value(cell), cell))
            }
            _ => Err(self.err(
                key,
                format!("{{{}}}", present_keys(p).join(", ")),
                "either { r, theta_deg } (metres, degrees) or { k, s } (cell indices)",
            )),
        }
    }

    fn formation(
        &self,
        f: RawFormation,
        q: &LogPolarQuantizer,
        n: usize,
    ) -> Result<Formation, ScenarioError> {
        let shape = self.choice(
            "formation.shape",
            f.shape.as_deref(),
            if f.targets.is_some() {
                Shape::Explicit
            } else {
                Shape::Line
            },
            &[
                ("line", Shape::Line),
                ("v", Shape::V),
                ("circle", Shape::Circle),
                ("explicit", Shape::Explicit),
            ],
        )?;
        let spacing_m = self.num(
            "formation.spacing_m",
            f.spacing_m,
            5.0,
            |x| x > 0.0,
            "a number > 0 (metres)",
        )?;
        let heading_deg = self.num(
            "formation.heading_deg",
            f.heading_deg,
            0.0,
            |_| true,
            "a finite number (degrees)",
        )?;
        let half_angle_deg = self.num(
            "formation.half_angle_deg",
            f.half_angle_deg,
            30.0,
            |x| x > 0.0 && x < 90.0,
            "a number in (0, 90) (degrees)",
        )?;
        let unit = |deg: f64| {
            let t = deg.to_radians();
            (t.cos(), t.sin())
        };
        let mut given: Vec<(Polar, Option<Cell>)> = Vec::with_capacity(n);
        match shape {
            Shape::Explicit => {
                let Some(targets) = f.targets else {
                    return Err(self.err(
                        "formation.targets",
                        "(missing)",
                        "a list of targets when formation.shape = \"explicit\"",
                    ));
                };
                if targets.len() != n {
                    return Err(self.err(
                        "formation.targets",
                        format!("a list of {}", targets.len()),
                        &format!("one target per follower (swarm.followers = {n})"),
                    ));
                }
                for (i, p) in targets.iter().enumerate() {
                    let (polar, cell) = self.point(&format!("formation.targets[{i}]"), p, q)?;
                    given.push((polar, Some(cell)));
                }
            }
            _ => {
                if f.targets.is_some() {
                    return Err(self.err("formation.targets", "(a list)", &format!("no targets list unless formation.shape = \"explicit\" (shape is \"{}\")", shape.name())));
                }
                // Absolute positions p_0 = 0 (leader) .. p_N, then y_i = p_i - p_{i-1}.
                let mut pos = vec![(0.0f64, 0.0f64); n + 1];
                for (i, p) in pos.iter_mut().enumerate().skip(1) {
                    *p = match shape {
                        Shape::Line => {
                            let (ux, uy) = unit(heading_deg);
                            (ux * spacing_m * i as f64, uy * spacing_m * i as f64)
                        }
                        Shape::V => {
                            let side = if i % 2 == 1 { 1.0 } else { -1.0 };
                            let (ux, uy) = unit(heading_deg + side * half_angle_deg);
                            let d = spacing_m * i.div_ceil(2) as f64;
                            (ux * d, uy * d)
                        }
                        _ => {
                            // Circle through all N+1 drones, chord = spacing.
                            let step = 2.0 * PI / (n + 1) as f64;
                            let radius = spacing_m / (2.0 * (step / 2.0).sin());
                            let h = heading_deg.to_radians();
                            let c = (radius * h.cos(), radius * h.sin());
                            let a0 = h + PI;
                            let a = a0 + step * i as f64;
                            (c.0 + radius * a.cos(), c.1 + radius * a.sin())
                        }
                    };
                }
                for i in 1..=n {
                    let (dx, dy) = (pos[i].0 - pos[i - 1].0, pos[i].1 - pos[i - 1].1);
                    given.push((Polar::from_cartesian(dx, dy), None));
                }
            }
        }
        let mut targets = Vec::with_capacity(n);
        for (i, (polar, cell)) in given.into_iter().enumerate() {
            let cell = match cell {
                Some(c) => c,
                None => q.cell(polar).map_err(|e| {
                    self.err(
                        &format!("formation (target of follower {})", i + 1),
                        format!("r={}", polar.r),
                        &e.to_string(),
                    )
                })?,
            };
            let snapped = q.value(cell);
            let (gx, gy) = polar.to_cartesian();
            let (sx, sy) = snapped.to_cartesian();
            targets.push(SnappedTarget {
                given: polar,
                cell,
                snapped,
                displacement_m: (gx - sx).hypot(gy - sy),
            });
        }
        Ok(Formation {
            shape,
            spacing_m,
            heading_deg,
            half_angle_deg,
            targets,
        })
    }

    fn initial(
        &self,
        r: RawInitial,
        q: &LogPolarQuantizer,
        formation: &Formation,
        safety: Safety,
        seed: u64,
    ) -> Result<Initial, ScenarioError> {
        let n = formation.targets.len();
        let explicit_given = r.z_radial.is_some() || r.z_angular.is_some() || r.positions.is_some();
        let kind = self.choice(
            "initial.kind",
            r.kind.as_deref(),
            if explicit_given {
                InitialKind::Explicit
            } else {
                InitialKind::Random
            },
            &[
                ("random", InitialKind::Random),
                ("explicit", InitialKind::Explicit),
                ("perturbed", InitialKind::Perturbed),
            ],
        )?;
        let targets: Vec<Cell> = formation.targets.iter().map(|t| t.cell).collect();
        let m = q.sectors();
        let only = |key: &str, present: bool, for_kind: &str| -> Result<(), ScenarioError> {
            if present {
                Err(self.err(
                    &format!("initial.{key}"),
                    "(set)",
                    &format!(
                        "no {key} unless initial.kind = \"{for_kind}\" (kind is \"{}\")",
                        kind.name()
                    ),
                ))
            } else {
                Ok(())
            }
        };
        if kind != InitialKind::Explicit {
            only("z_radial", r.z_radial.is_some(), "explicit")?;
            only("z_angular", r.z_angular.is_some(), "explicit")?;
            only("positions", r.positions.is_some(), "explicit")?;
        }
        if kind != InitialKind::Random {
            only("radial_spread", r.radial_spread.is_some(), "random")?;
            only("angular_spread", r.angular_spread.is_some(), "random")?;
            only("zero_sum", r.zero_sum.is_some(), "random")?;
        }
        if kind != InitialKind::Perturbed {
            only("sigma_m", r.sigma_m.is_some(), "perturbed")?;
        }
        // A separate stream from the seed, so that runtime draws do not shift the initial state.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x1a17_1a17_5eed_0001);
        match kind {
            InitialKind::Random => {
                let spread =
                    self.int("initial.radial_spread", r.radial_spread, 2, 0..=1_000_000)?;
                let default_ang = ((i64::from(m) + 3) / 4 - 1).max(0);
                let ang = self.int(
                    "initial.angular_spread",
                    r.angular_spread,
                    default_ang,
                    0..=i64::from(m),
                )?;
                let zero_sum = r.zero_sum.unwrap_or(true);
                // Radial errors inside S_0 (Theorem 2) when it is not empty, else within ±spread.
                let (lo_i, hi_i) = (
                    q.radial_index(safety.d_min).unwrap_or(i32::MIN),
                    q.radial_index(safety.d_max).unwrap_or(i32::MAX),
                );
                let min_t = targets.iter().map(|c| c.k).min().unwrap_or(0);
                let max_t = targets.iter().map(|c| c.k).max().unwrap_or(0);
                let s0_lo = i64::from(lo_i) - i64::from(min_t) + 1;
                let s0_hi = i64::from(hi_i) - i64::from(max_t) - 1;
                let (mut lo, mut hi) = (s0_lo.max(-spread), s0_hi.min(spread));
                if lo > hi {
                    (lo, hi) = (-spread, spread);
                }
                let zr = draw_balanced(&mut rng, n, lo, hi, zero_sum);
                let za = draw_balanced(&mut rng, n, -ang, ang, zero_sum);
                let cells = targets
                    .iter()
                    .zip(zr.iter().zip(&za))
                    .map(|(t, (dr, da))| {
                        Cell::new(clamp_i32(i64::from(t.k) + dr), q.sector_add(t.s, *da))
                    })
                    .collect();
                Ok(Initial {
                    kind,
                    cells,
                    positions: None,
                })
            }
            InitialKind::Explicit => {
                if let Some(pos) = &r.positions {
                    if r.z_radial.is_some() || r.z_angular.is_some() {
                        return Err(self.err(
                            "initial.positions",
                            "(set)",
                            "either positions or z_radial/z_angular, not both",
                        ));
                    }
                    if pos.len() != n {
                        return Err(self.err(
                            "initial.positions",
                            format!("a list of {}", pos.len()),
                            &format!("one position per follower (swarm.followers = {n})"),
                        ));
                    }
                    let mut cells = Vec::with_capacity(n);
                    let mut polars = Vec::with_capacity(n);
                    for (i, p) in pos.iter().enumerate() {
                        let (polar, cell) = self.point(&format!("initial.positions[{i}]"), p, q)?;
                        cells.push(cell);
                        polars.push(polar);
                    }
                    return Ok(Initial {
                        kind,
                        cells,
                        positions: Some(polars),
                    });
                }
                let zr = r.z_radial.clone().unwrap_or_else(|| vec![0; n]);
                let za = r.z_angular.clone().unwrap_or_else(|| vec![0; n]);
                if r.z_radial.is_none() && r.z_angular.is_none() {
                    return Err(self.err(
                        "initial",
                        "kind = \"explicit\"",
                        "z_radial and/or z_angular (index errors, one per follower) or positions",
                    ));
                }
                for (key, v) in [("initial.z_radial", &zr), ("initial.z_angular", &za)] {
                    if v.len() != n {
                        return Err(self.err(
                            key,
                            format!("{v:?}"),
                            &format!("one integer per follower (swarm.followers = {n})"),
                        ));
                    }
                }
                let mut cells = Vec::with_capacity(n);
                for (i, t) in targets.iter().enumerate() {
                    let k = i64::from(t.k) + zr[i];
                    if k < i64::from(i32::MIN) || k > i64::from(i32::MAX) {
                        return Err(self.err(
                            &format!("initial.z_radial[{i}]"),
                            zr[i],
                            "an index error within the i32 range of cells",
                        ));
                    }
                    cells.push(Cell::new(k as i32, q.sector_add(t.s, za[i])));
                }
                Ok(Initial {
                    kind,
                    cells,
                    positions: None,
                })
            }
            InitialKind::Perturbed => {
                let sigma = self.num(
                    "initial.sigma_m",
                    r.sigma_m,
                    0.5,
                    |x| x >= 0.0,
                    "a number >= 0 (metres)",
                )?;
                let normal = Normal::new(0.0, sigma)
                    .map_err(|e| self.err("initial.sigma_m", sigma, &e.to_string()))?;
                let mut cells = Vec::with_capacity(n);
                let mut polars = Vec::with_capacity(n);
                for t in &formation.targets {
                    let (x, y) = t.snapped.to_cartesian();
                    let (x, y) = (x + normal.sample(&mut rng), y + normal.sample(&mut rng));
                    let polar = Polar::from_cartesian(x, y);
                    let cell = q.cell(polar).map_err(|e| {
                        self.err(
                            "initial.sigma_m",
                            sigma,
                            &format!("a perturbation that keeps every position quantizable ({e})"),
                        )
                    })?;
                    cells.push(cell);
                    polars.push(polar);
                }
                Ok(Initial {
                    kind,
                    cells,
                    positions: Some(polars),
                })
            }
        }
    }
}

fn present_keys(p: &RawPoint) -> Vec<&'static str> {
    let mut v = Vec::new();
    if p.r.is_some() {
        v.push("r");
    }
    if p.theta_deg.is_some() {
        v.push("theta_deg");
    }
    if p.k.is_some() {
        v.push("k");
    }
    if p.s.is_some() {
        v.push("s");
    }
    v
}

fn clamp_i32(v: i64) -> i32 {
    v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

/// `n` integers uniform in `[lo, hi]`; with `zero_sum` (and `lo <= 0 <= hi`) adjusted one
/// unit at a time on random entries until their sum is 0, staying inside `[lo, hi]`.
fn draw_balanced(
    rng: &mut Xoshiro256PlusPlus,
    n: usize,
    lo: i64,
    hi: i64,
    zero_sum: bool,
) -> Vec<i64> {
    let mut z: Vec<i64> = (0..n).map(|_| rng.random_range(lo..=hi)).collect();
    if zero_sum && lo <= 0 && hi >= 0 && n > 0 {
        let mut sum: i64 = z.iter().sum();
        while sum != 0 {
            let i = rng.random_range(0..n);
            if sum > 0 && z[i] > lo {
                z[i] -= 1;
                sum -= 1;
            } else if sum < 0 && z[i] < hi {
                z[i] += 1;
                sum += 1;
            }
        }
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml_str(text, "x.toml")
    }

    #[test]
    fn the_embedded_default_has_eight_followers_and_contract_perception() {
        let s = Scenario::default_embedded().expect("default scenario is valid");
        assert_eq!(s.swarm.followers, 8);
        assert_eq!(s.perception.model, PerceptionModel::Contract);
        assert_eq!(s.initial.cells.len(), 8);
        assert_eq!(s.z_radial().iter().sum::<i64>(), 0);
    }

    #[test]
    fn camera_frames_are_recorded_every_tenth_round_of_vision_runs_only_by_default() {
        assert_eq!(parse("").expect("valid").run.frames_every, 0);
        let v = "[perception]\nmodel = \"vision\"\n";
        assert_eq!(parse(v).expect("valid").run.frames_every, 10);
        let k = parse(&format!("{v}[run]\nframes_every = 3\n")).expect("valid");
        assert_eq!(k.run.frames_every, 3);
        let e = parse("[run]\nframes_every = 5\n").expect_err("not vision");
        assert!(
            e.to_string()
                .contains("run.frames_every = 5: expected 0 (camera frames are recorded only with perception.model = \"vision\")"),
            "{e}"
        );
        let e = parse(&format!("{v}[run]\nframes_every = -1\n")).expect_err("negative");
        assert!(e.to_string().contains("run.frames_every = -1"), "{e}");
    }

    #[test]
    fn an_empty_file_takes_every_default() {
        let s = parse("").expect("defaults are valid");
        assert_eq!(s.quantizer.sectors(), 16);
        assert_eq!(s.formation.targets.len(), 8);
    }

    #[test]
    fn the_random_initial_state_is_reproducible_from_the_seed() {
        let a = parse("seed = 3").expect("valid");
        let b = parse("seed = 3").expect("valid");
        let c = parse("seed = 4").expect("valid");
        assert_eq!(a.initial.cells, b.initial.cells);
        assert_ne!(a.initial.cells, c.initial.cells);
    }

    #[test]
    fn a_bad_step_radius_names_the_file_the_key_the_value_and_the_expectation() {
        let e = parse("[quantizer]\nstep_radius = 0.9\n").expect_err("invalid");
        assert_eq!(
            e.to_string(),
            "x.toml: key quantizer.step_radius = 0.9: expected a number > 1"
        );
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

    #[test]
    fn polar_targets_are_snapped_and_cells_are_taken_as_given() {
        let s = parse(
            "[swarm]\nfollowers = 2\n[formation]\nshape = \"explicit\"\ntargets = [{ r = 5.0, theta_deg = 0 }, { k = 3, s = 4 }]\n[initial]\nkind = \"explicit\"\nz_radial = [1, -1]\n",
        )
        .expect("valid");
        assert_eq!(s.formation.targets[0].cell, Cell::new(7, 0));
        assert!(s.formation.targets[0].displacement_m > 0.0);
        assert_eq!(s.formation.targets[1].cell, Cell::new(3, 4));
        assert_eq!(s.z_radial(), vec![1, -1]);
        assert_eq!(s.z_angular(), vec![0, 0]);
    }

    #[test]
    fn a_target_with_mixed_forms_is_rejected() {
        let e = parse("[swarm]\nfollowers = 2\n[formation]\ntargets = [{ r = 5.0, k = 1 }, { k = 3, s = 4 }]\n")
            .expect_err("invalid");
        assert!(e.to_string().contains("formation.targets[0]"), "{e}");
    }

    #[test]
    fn negative_angular_errors_wrap_modulo_m() {
        let s = parse("[swarm]\nfollowers = 2\n[quantizer]\nsectors = 8\n[formation]\nshape = \"explicit\"\ntargets = [{ k = 0, s = 0 }, { k = 0, s = 0 }]\n[initial]\nz_angular = [1, -1]\n")
            .expect("valid");
        assert_eq!(s.z_angular(), vec![1, 7]);
    }

    #[test]
    fn every_shape_yields_one_target_per_follower() {
        for shape in ["line", "v", "circle"] {
            let s = parse(&format!(
                "[swarm]\nfollowers = 5\n[formation]\nshape = \"{shape}\"\n"
            ))
            .expect("valid");
            assert_eq!(s.formation.targets.len(), 5);
            for t in &s.formation.targets {
                assert!(
                    (t.given.r - 5.0).abs() < 1e-9 || shape == "v",
                    "{shape}: {:?}",
                    t.given
                );
            }
        }
    }
}
