//! The scenario file as written: every key optional, unknown keys rejected
//! (`deny_unknown_fields`), numbers as TOML gives them. Only [`super::validate`] reads these.

use schemars::JsonSchema;
use serde::Deserialize;
use std::fmt;

/// A number in TOML: integer or float.
#[derive(Debug, Clone, Copy)]
pub(super) struct Num(pub(super) f64);

impl JsonSchema for Num {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Number".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({ "type": "number" })
    }
}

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

/// A scenario file of `swarm` (TOML): every key optional.
#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "swarm scenario")]
pub(super) struct RawScenario {
    /// Scenario name. (valid: non-empty string; default: file stem)
    pub(super) name: Option<String>,
    /// The one seed every random choice derives from (initial state, runs). (valid: integer ≥ 0;
    /// default: 0)
    pub(super) seed: Option<u64>,
    /// `[swarm]`: the drones.
    #[serde(default)]
    pub(super) swarm: RawSwarm,
    /// `[quantizer]`: the log-polar lattice and the gossip law.
    #[serde(default)]
    pub(super) quantizer: RawQuantizer,
    /// `[safety]`: the safe set `d_min < |y_i| < d_max`.
    #[serde(default)]
    pub(super) safety: RawSafety,
    /// `[formation]`: the target formation.
    #[serde(default)]
    pub(super) formation: RawFormation,
    /// `[initial]`: the initial state.
    #[serde(default)]
    pub(super) initial: RawInitial,
    /// `[perception]`: how a follower perceives its predecessor.
    #[serde(default)]
    pub(super) perception: RawPerception,
    /// `[environment]`: what the cameras of a `vision` run look at.
    #[serde(default)]
    pub(super) environment: RawEnvironment,
    /// `[motion]`: how a drone travels between cells.
    #[serde(default)]
    pub(super) motion: RawMotion,
    /// `[run]`: the budget, the schedule and the guards of a run.
    #[serde(default)]
    pub(super) run: RawRun,
    /// `[vehicle]`: how a drone moves (kinematic or a quadrotor with wind).
    #[serde(default)]
    pub(super) vehicle: RawVehicle,
}

#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSwarm {
    /// Followers `N` (agents 1..N; agent 0 is the leader); `launch` takes at most 256 on one host.
    /// (valid: 2..=10000; default: 8)
    pub(super) followers: Option<i64>,
    /// Flight altitude. (unit: m; valid: > 0; default: 12.0)
    pub(super) altitude_m: Option<Num>,
    /// Speed limit of a drone. (unit: m/s; valid: > 0; default: 5.0)
    pub(super) speed_mps: Option<Num>,
    /// Vision: a camera without a gimbal tilts with its drone: each frame's roll and pitch ~ N(0,
    /// σ), seeded per frame and drone on a stream of its own (0: level cameras, nothing drawn);
    /// carried in the frame header, recorded in `frames.jsonl` (`pred_attitude_deg`,
    /// `cur_attitude_deg`). (unit: degrees; valid: [0, 10]; default: 0.0)
    pub(super) attitude_sigma_deg: Option<Num>,
}

#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawQuantizer {
    /// `a`: radii `a^k`. (valid: > 1; default: 1.25)
    pub(super) step_radius: Option<Num>,
    /// `M`: angles `s · 2π/M`. (valid: 2..=65536; default: 16)
    pub(super) sectors: Option<i64>,
    /// `ω` of the gossip law. (valid: (0.5, 0.75) open; default: 0.6)
    pub(super) omega: Option<Num>,
    /// Angular difference normalised to `[−π, π)` or, as the paper writes, to `[0, 2π)`. (valid:
    /// `"shortest-arc"`, `"paper"`; default: `"shortest-arc"`)
    pub(super) angle_update: Option<String>,
}

#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSafety {
    /// Minimum safe distance between consecutive drones. (unit: m; valid: > 0; default: 2.0)
    pub(super) d_min: Option<Num>,
    /// Maximum distance. (unit: m; valid: > `d_min`; default: 20.0)
    pub(super) d_max: Option<Num>,
    /// A launched run ends as `diverged` when two consecutive agents are farther apart; a commanded
    /// move longer than this is refused (counted, not flown). (unit: m; valid: > `d_max`; default:
    /// 10 · `d_max`)
    pub(super) geofence_m: Option<Num>,
}

#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFormation {
    /// Target shape. (valid: `"line"`, `"v"`, `"circle"`, `"explicit"`; default: `"line"`
    /// (`"explicit"` if `targets` is given))
    pub(super) shape: Option<String>,
    /// Distance between consecutive drones (line: every `y_i*`; v: along each arm; circle: chord).
    /// (unit: m; valid: > 0; default: 5.0)
    pub(super) spacing_m: Option<Num>,
    /// Direction of the formation in the world frame (0 = +x, 90 = +y); a line's `y_i*` points this
    /// way. (unit: degrees; valid: finite; default: 0.0)
    pub(super) heading_deg: Option<Num>,
    /// V: arms at `heading ± half_angle`; odd followers on the + arm. (unit: degrees; valid: (0,
    /// 90); default: 30.0)
    pub(super) half_angle_deg: Option<Num>,
    /// `explicit`: `[{ r = 5.0, theta_deg = 180 }, { k = 7, s = 8 }, ...]`: polar values (m,
    /// degrees) are snapped to the nearest cell, cells are taken as given (`s` in `0..M`). (valid:
    /// one per follower; default: —)
    pub(super) targets: Option<Vec<RawPoint>>,
}

/// A point given either as polar `{ r, theta_deg }` or as a cell `{ k, s }`.
#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPoint {
    /// Polar: the radius, metres.
    pub(super) r: Option<Num>,
    /// Polar: the bearing, degrees.
    pub(super) theta_deg: Option<Num>,
    /// Cell: the radial index `k` (radius `a^k`).
    pub(super) k: Option<i64>,
    /// Cell: the sector `s` (angle `s · 2π/M`).
    pub(super) s: Option<i64>,
}

impl RawPoint {
    /// The keys written, for a message about a point that mixes or lacks forms.
    pub(super) fn present_keys(&self) -> Vec<&'static str> {
        [
            ("r", self.r.is_some()),
            ("theta_deg", self.theta_deg.is_some()),
            ("k", self.k.is_some()),
            ("s", self.s.is_some()),
        ]
        .into_iter()
        .filter_map(|(key, present)| present.then_some(key))
        .collect()
    }
}

#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInitial {
    /// How the initial state is given. (valid: `"random"`, `"explicit"`, `"perturbed"`; default:
    /// `"random"` (`"explicit"` if errors/positions are given))
    pub(super) kind: Option<String>,
    /// Random: radial errors uniform in `±spread` ∩ `S_0` (all of `±spread` if that is empty).
    /// (unit: cells; valid: 0..=10⁶; default: 2)
    pub(super) radial_spread: Option<i64>,
    /// Random: angular errors uniform in `±spread` (the default keeps the window narrower than
    /// `M/2`). (unit: sectors; valid: 0..=M; default: `⌈M/4⌉ − 1`)
    pub(super) angular_spread: Option<i64>,
    /// Random: adjust the errors one unit at a time until both sums are 0 (inside the guarantees).
    /// (valid: bool; default: true)
    pub(super) zero_sum: Option<bool>,
    /// Perturbed: each target value plus Gaussian noise of this σ per axis, then quantized. (unit:
    /// m; valid: ≥ 0; default: 0.5)
    pub(super) sigma_m: Option<Num>,
    /// Explicit: radial index errors `k_i − k_i*`. (unit: cells; valid: integers, one per follower;
    /// default: zeros)
    pub(super) z_radial: Option<Vec<i64>>,
    /// Explicit: angular index errors `s_i − s_i*`. (unit: sectors; valid: integers, one per
    /// follower (taken mod M); default: zeros)
    pub(super) z_angular: Option<Vec<i64>>,
    /// Explicit, instead of the errors: `[{ r, theta_deg } | { k, s }, ...]` quantized to cells.
    /// (unit: m, degrees; valid: one per follower; default: —)
    pub(super) positions: Option<Vec<RawPoint>>,
}

#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPerception {
    /// What an agent perceives (used by `launch`). (valid: `"exact"`, `"contract"`, `"lognormal"`,
    /// `"empirical"`, `"vision"`; default: `"contract"`)
    pub(super) model: Option<String>,
    /// Chance that a perception fails in a round. (unit: probability; valid: [0, 1]; default: 0.0)
    pub(super) dropout: Option<Num>,
    /// Lognormal: σ of `ln r̂ − ln r` is `sigma_r0 + sigma_r_slope · r`. (unit: — (σ of ln r);
    /// valid: ≥ 0; default: 0.02)
    pub(super) sigma_r0: Option<Num>,
    /// Lognormal: growth of that σ per metre. (unit: 1/m; valid: ≥ 0; default: 0.005)
    pub(super) sigma_r_slope: Option<Num>,
    /// Lognormal: σ of the bearing error. (unit: degrees; valid: ≥ 0; default: 1.0)
    pub(super) sigma_theta_deg: Option<Num>,
    /// Empirical: calibration CSV (required for `empirical`). (unit: path; valid: existing file;
    /// default: —)
    pub(super) file: Option<String>,
    /// Vision: feature detector. (valid: `"orb"`, `"sift"`, `"akaze"`; default: `"orb"`)
    pub(super) detector: Option<String>,
    /// Vision: de-rotate each frame's matched points by its camera attitude from the IMU (the frame
    /// header's roll and pitch) before estimating; with a quadrotor (`vehicle.model`) the noise
    /// models then get no tilt shift either. (valid: bool; default: false)
    pub(super) use_attitude: Option<bool>,
    /// Every `async` capture is delayed by a seeded uniform draw in `[0, delay_ms]`, which adds to
    /// the capture skew; lock-step rounds capture at rest, so there it moves nothing (see [What
    /// `check` decides](commands/check.md#what-check-decides)). (unit: ms; valid: [0, 60000];
    /// default: 0)
    pub(super) delay_ms: Option<Num>,
}

#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEnvironment {
    /// Rendered ground. (valid: `"neighborhood"`, `"mountains"`, `"karst"`, `"image"`; default:
    /// `"neighborhood"`)
    pub(super) kind: Option<String>,
    /// Fog density. (unit: 1/m; valid: ≥ 0 (0..0.05 typical); default: 0.0)
    pub(super) fog: Option<Num>,
    /// Image: the ground image (required for `image`). (unit: path; valid: existing file; default:
    /// —)
    pub(super) image: Option<String>,
    /// Ground resolution of the environment texture. (unit: m/pixel; valid: > 0; default: 0.1)
    pub(super) metres_per_pixel: Option<Num>,
}

#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMotion {
    /// Path of a drone between cells. (valid: `"straight"`, `"log-polar"`; default: `"straight"`)
    pub(super) path: Option<String>,
}

#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRun {
    /// Budget of a launched run; `simulate`'s default `--max-steps`. (unit: gossip rounds; valid: ≥
    /// 1; default: 100000)
    pub(super) max_rounds: Option<i64>,
    /// Time limit of one round of a launched swarm. (unit: ms; valid: ≥ 1; default: 5000)
    pub(super) round_timeout_ms: Option<i64>,
    /// `vision`: record the active pair's two camera frames and inlier matches every K-th round
    /// (`frames/`, `frames.jsonl`; [Recording](recording.md)); 0 = never; `swarm launch
    /// --frames-every K` overrides it. (unit: rounds; valid: ≥ 0; only 0 unless `perception.model =
    /// "vision"`; default: 10 with `vision`, else 0)
    pub(super) frames_every: Option<i64>,
    /// A launched run at its first round outside the safe set: go on (studies of unsafe settings),
    /// end as `unsafe`, or hold every drone in place and end as `held`. (valid: `"continue"`,
    /// `"stop"`, `"hold"`; default: `"continue"`)
    pub(super) on_unsafe: Option<String>,
    /// A launched run ends as `diverged` after this many rounds in a row without a successful
    /// estimate. (unit: rounds; valid: ≥ 1; default: 1000)
    pub(super) max_failed_rounds: Option<i64>,
    /// Which pairs gossip in one round: one uniformly random pair (the paper's chain), or a seeded
    /// random maximal set of pairs three or more apart, all at once, or no rounds: every follower's
    /// Poisson clock starts its pair's gossip unless one of the two is busy (docs/model.md §5);
    /// `launch`, `simulate` and `verify` take it (and `--schedule`; `bench --schedule` compares
    /// them). (valid: `"sequential"`, `"parallel"`, `"async"`; default: `"sequential"`)
    pub(super) schedule: Option<String>,
    /// `async`: the rate of every follower's Poisson clock. (unit: 1/s of flight time; valid: > 0,
    /// finite; default: 2.0)
    pub(super) tick_hz: Option<Num>,
    /// An estimate whose two captures are further apart is discarded (the pair stays, `miss:
    /// "skew-too-large"`); without it `check` cannot guarantee an `async` swarm of four or more
    /// followers. (unit: ms; valid: (0, 60000], `async` only; default: none)
    pub(super) max_skew_ms: Option<Num>,
}

#[derive(Debug, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RawVehicle {
    /// How the drones move when told to go somewhere: exactly along the commanded path at
    /// `swarm.speed_mps` (perfect tracking, level), or a quadrotor with inertia, limits and wind
    /// that tracks that path (lock-step schedules only; [Vehicles and wind](vehicles.md)). (valid:
    /// `"kinematic"`, `"quadrotor"`; default: `"kinematic"`)
    pub(super) model: Option<String>,
    /// Quadrotor: mass. (unit: kg; valid: > 0; default: 1.5)
    pub(super) mass_kg: Option<Num>,
    /// Quadrotor: linear drag on the airspeed (ground velocity minus wind). (unit: N·s/m; valid: ≥
    /// 0; default: 0.3)
    pub(super) drag_ns_per_m: Option<Num>,
    /// Quadrotor: largest total thrust. (unit: N; valid: > mass_kg · 9.80665; default: twice the
    /// weight)
    pub(super) max_thrust_n: Option<Num>,
    /// Quadrotor: largest tilt of the thrust axis (and the camera) from vertical; with
    /// `perception.model = "vision"` at most 30, the tilts the camera renders. (unit: degrees;
    /// valid: (0, 90], 90 = no limit, ≤ 30 with vision; default: 35, 30 with vision)
    pub(super) max_tilt_deg: Option<Num>,
    /// Quadrotor: the position loop's gain `k_p`: `ω_n = √k_p`. (unit: 1/s²; valid: > 0; default:
    /// 4.0)
    pub(super) position_gain: Option<Num>,
    /// Quadrotor: the position loop's velocity gain `k_d`: `ζ = k_d / (2 √k_p)`. (unit: 1/s;
    /// valid: > 0; default: 2.8)
    pub(super) velocity_gain: Option<Num>,
    /// Quadrotor: time constant of the attitude loop (the tilt follows its command as a first-order
    /// lag). (unit: s; valid: [0, 10], 0 = at once; default: 0.05)
    pub(super) attitude_time_constant_s: Option<Num>,
    /// Quadrotor: the fixed RK4 integration step, also the safety monitor's sampling interval.
    /// (unit: s; valid: (0, 0.1] and ≤ attitude_time_constant_s; default: 0.005)
    pub(super) step_s: Option<Num>,
    /// Quadrotor: mean wind 6.096 m (20 ft) above ground, `W20`; the Dryden turbulence intensity is
    /// `0.1 W20` (MIL-F-8785C low altitude). (unit: m/s; valid: [0, 60]; default: 0)
    pub(super) wind_mps: Option<Num>,
    /// Quadrotor: the direction the mean wind blows towards, counter-clockwise from world x. (unit:
    /// degrees; valid: finite; default: 0)
    pub(super) wind_direction_deg: Option<Num>,
    /// Quadrotor: add the Dryden gusts to the mean wind. (valid: bool; default: true)
    pub(super) turbulence: Option<bool>,
    /// Quadrotor: the seed of the gusts (each drone mixes in its index); recorded in `summary.json`.
    /// (valid: integer ≥ 0; default: derived from `seed`)
    pub(super) wind_seed: Option<u64>,
    /// How far a drone may be from its commanded position (a bound on the tracking error):
    /// `check` widens the safe set by it on both sides, as it does for the delay. (unit: m; valid:
    /// [0, (safety.d_max − safety.d_min) / 2); default: 0)
    pub(super) tracking_error_m: Option<Num>,
}
