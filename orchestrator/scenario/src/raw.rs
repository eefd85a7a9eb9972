//! The scenario file as written: every key optional, unknown keys rejected
//! (`deny_unknown_fields`), numbers as TOML gives them. Only [`super::validate`] reads these.

use serde::Deserialize;
use std::fmt;

/// A number in TOML: integer or float.
#[derive(Debug, Clone, Copy)]
pub(super) struct Num(pub(super) f64);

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
pub(super) struct RawScenario {
    pub(super) name: Option<String>,
    pub(super) seed: Option<u64>,
    #[serde(default)]
    pub(super) swarm: RawSwarm,
    #[serde(default)]
    pub(super) quantizer: RawQuantizer,
    #[serde(default)]
    pub(super) safety: RawSafety,
    #[serde(default)]
    pub(super) formation: RawFormation,
    #[serde(default)]
    pub(super) initial: RawInitial,
    #[serde(default)]
    pub(super) perception: RawPerception,
    #[serde(default)]
    pub(super) environment: RawEnvironment,
    #[serde(default)]
    pub(super) motion: RawMotion,
    #[serde(default)]
    pub(super) run: RawRun,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSwarm {
    pub(super) followers: Option<i64>,
    pub(super) altitude_m: Option<Num>,
    pub(super) speed_mps: Option<Num>,
    pub(super) attitude_sigma_deg: Option<Num>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawQuantizer {
    pub(super) step_radius: Option<Num>,
    pub(super) sectors: Option<i64>,
    pub(super) omega: Option<Num>,
    pub(super) angle_update: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSafety {
    pub(super) d_min: Option<Num>,
    pub(super) d_max: Option<Num>,
    pub(super) geofence_m: Option<Num>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFormation {
    pub(super) shape: Option<String>,
    pub(super) spacing_m: Option<Num>,
    pub(super) heading_deg: Option<Num>,
    pub(super) half_angle_deg: Option<Num>,
    pub(super) targets: Option<Vec<RawPoint>>,
}

/// A point given either as polar `{ r, theta_deg }` or as a cell `{ k, s }`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPoint {
    pub(super) r: Option<Num>,
    pub(super) theta_deg: Option<Num>,
    pub(super) k: Option<i64>,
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

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInitial {
    pub(super) kind: Option<String>,
    pub(super) radial_spread: Option<i64>,
    pub(super) angular_spread: Option<i64>,
    pub(super) zero_sum: Option<bool>,
    pub(super) sigma_m: Option<Num>,
    pub(super) z_radial: Option<Vec<i64>>,
    pub(super) z_angular: Option<Vec<i64>>,
    pub(super) positions: Option<Vec<RawPoint>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPerception {
    pub(super) model: Option<String>,
    pub(super) dropout: Option<Num>,
    pub(super) sigma_r0: Option<Num>,
    pub(super) sigma_r_slope: Option<Num>,
    pub(super) sigma_theta_deg: Option<Num>,
    pub(super) file: Option<String>,
    pub(super) detector: Option<String>,
    pub(super) use_attitude: Option<bool>,
    pub(super) delay_ms: Option<Num>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEnvironment {
    pub(super) kind: Option<String>,
    pub(super) fog: Option<Num>,
    pub(super) image: Option<String>,
    pub(super) metres_per_pixel: Option<Num>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMotion {
    pub(super) path: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRun {
    pub(super) max_rounds: Option<i64>,
    pub(super) round_timeout_ms: Option<i64>,
    pub(super) frames_every: Option<i64>,
    pub(super) on_unsafe: Option<String>,
    pub(super) max_failed_rounds: Option<i64>,
    pub(super) schedule: Option<String>,
    pub(super) tick_hz: Option<Num>,
    pub(super) max_skew_ms: Option<Num>,
}
