//! Weather and light, and the fog scale (Koschmieder's law). Uses only [`super::error`].

use serde::{Deserialize, Serialize};

use super::error::RenderError;

/// The fog level the scale is anchored at (the top of the paper's range) ...
const DENSE_FOG_LEVEL: f64 = 0.05;
/// ... and its visibility, metres (dense fog: under 50 m).
const DENSE_FOG_VISIBILITY_M: f64 = 25.0;
/// `-ln(0.02)`: Koschmieder's visibility is where 2 % of the contrast is left.
const KOSCHMIEDER_LN: f64 = 3.912_023_005_428_146;

/// Weather and light.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Weather {
    /// Fog level, 0 = clear; the paper's range is 0 to 0.05 (valid: 0..=1).
    pub fog: f64,
    /// Sun brightness factor, 1 = nominal (valid: 0..=4).
    pub sun: f64,
    /// Sensor noise standard deviation in 8-bit levels (valid: 0..=64).
    pub noise: f64,
}

impl Default for Weather {
    /// Clear, nominal sun, sensor noise σ = 1.5 levels.
    fn default() -> Self {
        Weather {
            fog: 0.0,
            sun: 1.0,
            noise: 1.5,
        }
    }
}

impl Weather {
    /// Clear weather with the given fog level.
    pub fn with_fog(fog: f64) -> Weather {
        Weather {
            fog,
            ..Weather::default()
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), RenderError> {
        for (field, value, max) in [
            ("fog", self.fog, 1.0),
            ("sun", self.sun, 4.0),
            ("noise", self.noise, 64.0),
        ] {
            if !(value.is_finite() && (0.0..=max).contains(&value)) {
                return Err(RenderError::Weather {
                    field,
                    value,
                    min: 0.0,
                    max,
                });
            }
        }
        Ok(())
    }

    /// The meteorological visibility in metres (where Koschmieder's law leaves 2 % of the
    /// contrast): `25 m · (0.05 / fog)²`, infinite when clear. Fog 0.05 is dense fog (25 m),
    /// 0.03 thick fog (69 m), 0.02 fog (156 m), 0.01 light fog (625 m).
    pub fn visibility_m(&self) -> f64 {
        if self.fog > 0.0 {
            DENSE_FOG_VISIBILITY_M * (DENSE_FOG_LEVEL / self.fog).powi(2)
        } else {
            f64::INFINITY
        }
    }

    /// The fog extinction coefficient β per metre, `ln(50) / visibility` (Koschmieder):
    /// `β = 0.1565 · (fog / 0.05)²`, i.e. ≈ 62.6 · fog²; 0 when clear.
    pub fn extinction_per_m(&self) -> f64 {
        KOSCHMIEDER_LN / DENSE_FOG_VISIBILITY_M * (self.fog / DENSE_FOG_LEVEL).powi(2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_visibility_and_extinction_follow_the_documented_scale() {
        assert!(Weather::with_fog(0.0).visibility_m().is_infinite());
        assert_eq!(Weather::with_fog(0.0).extinction_per_m(), 0.0);
        for (fog, v) in [(0.01, 625.0), (0.02, 156.25), (0.05, 25.0)] {
            let w = Weather::with_fog(fog);
            assert!((w.visibility_m() - v).abs() < 1e-9, "fog {fog}");
            // Koschmieder: 2 % of the contrast is left at the visibility.
            let t = (-w.extinction_per_m() * w.visibility_m()).exp();
            assert!((t - 0.02).abs() < 1e-12, "fog {fog}: {t}");
        }
    }
}
