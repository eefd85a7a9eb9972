//! Motion paths of a follower's relative position during one round.
//!
//! A mover believes its relative position is `from` (its perceived `ŷ`) and wants it to become
//! `to` (the value of its new cell). Its body moves by the displacement `point(s) - from`,
//! `s` in `[0, 1]` being the normalised time of the round (every agent uses the same timing).
//! The agent computes its displacement with these functions and the orchestrator's world and
//! safety monitor follow every agent through the motion with them, so both agree on the path.

use crate::wrap_pm_pi;
use serde::{Deserialize, Serialize};

/// A point or vector in the plane, world-aligned axes, metres.
pub type Vec2 = nalgebra::Vector2<f64>;

/// Radii below this are treated as the origin: no log-polar path through them is defined and
/// the straight path is used instead.
const MIN_LOG_POLAR_RADIUS: f64 = 1e-9;

/// How a mover's relative position travels from its belief to its new cell's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PathKind {
    /// A straight segment; every agent's position is then linear in time.
    #[default]
    Straight,
    /// Radius interpolated geometrically (`r0^(1-s) r1^s`), angle along the shorter arc.
    LogPolar,
}

impl PathKind {
    /// Parses the scenario spelling (`"straight"`, `"log-polar"`).
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "straight" => Some(Self::Straight),
            "log-polar" | "logpolar" | "log_polar" => Some(Self::LogPolar),
            _ => None,
        }
    }

    /// The relative position at normalised time `s` in `[0, 1]` on the way from `from` to `to`.
    pub fn point(self, from: Vec2, to: Vec2, s: f64) -> Vec2 {
        match self {
            Self::Straight => lerp(from, to, s),
            Self::LogPolar => {
                let (r0, r1) = (norm(from), norm(to));
                if r0 < MIN_LOG_POLAR_RADIUS || r1 < MIN_LOG_POLAR_RADIUS {
                    return lerp(from, to, s);
                }
                let t0 = from.y.atan2(from.x);
                let dt = wrap_pm_pi(to.y.atan2(to.x) - t0);
                let r = r0.powf(1.0 - s) * r1.powf(s);
                let t = t0 + s * dt;
                if s >= 1.0 {
                    return to;
                }
                Vec2::new(r * t.cos(), r * t.sin())
            }
        }
    }

    /// The displacement of the mover's body at normalised time `s`: `point(s) - from`.
    pub fn displacement(self, from: Vec2, to: Vec2, s: f64) -> Vec2 {
        self.point(from, to, s) - from
    }

    /// Length of the path from `from` to `to` (closed form for both kinds).
    pub fn length(self, from: Vec2, to: Vec2) -> f64 {
        match self {
            Self::Straight => norm(to - from),
            Self::LogPolar => {
                let (r0, r1) = (norm(from), norm(to));
                if r0 < MIN_LOG_POLAR_RADIUS || r1 < MIN_LOG_POLAR_RADIUS {
                    return norm(to - from);
                }
                let l = (r1 / r0).ln();
                let dt = wrap_pm_pi(to.y.atan2(to.x) - from.y.atan2(from.x));
                // |y'(s)| = r(s) sqrt(l² + dt²) and ∫ r(s) ds = (r1 - r0) / l (r0 when l = 0).
                let mean_r = if l.abs() < 1e-12 { r0 } else { (r1 - r0) / l };
                (l * l + dt * dt).sqrt() * mean_r
            }
        }
    }
}

/// Euclidean length (`hypot`, exact for large and small components alike).
pub fn norm(a: Vec2) -> f64 {
    a.x.hypot(a.y)
}

/// `a + s (b - a)`.
pub fn lerp(a: Vec2, b: Vec2, s: f64) -> Vec2 {
    a + (b - a) * s
}

/// Length of the polyline through `f(s)` at `segments + 1` evenly spaced times in `[0, 1]`.
pub fn sampled_length(segments: usize, f: impl Fn(f64) -> Vec2) -> f64 {
    let n = segments.max(1);
    let mut prev = f(0.0);
    let mut total = 0.0;
    for k in 1..=n {
        let p = f(k as f64 / n as f64);
        total += norm(p - prev);
        prev = p;
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: Vec2, b: Vec2) -> bool {
        norm(a - b) < 1e-9 * (1.0 + norm(a) + norm(b))
    }

    fn polar(r: f64, t: f64) -> Vec2 {
        Vec2::new(r * t.cos(), r * t.sin())
    }

    #[test]
    fn log_polar_path_takes_the_shorter_arc() {
        // From angle 170° to -170°: the shorter arc goes through 180°, not through 0°.
        let from = polar(1.0, 170f64.to_radians());
        let to = polar(1.0, (-170f64).to_radians());
        let mid = PathKind::LogPolar.point(from, to, 0.5);
        assert!(mid.x < -0.99, "midpoint {mid:?} is not near angle 180°");
    }

    proptest! {
        #[test]
        fn both_paths_start_at_the_belief_and_end_at_the_target(
            x0 in -20.0..20.0f64, y0 in -20.0..20.0f64, x1 in -20.0..20.0f64, y1 in -20.0..20.0f64,
        ) {
            for kind in [PathKind::Straight, PathKind::LogPolar] {
                let (a, b) = (Vec2::new(x0, y0), Vec2::new(x1, y1));
                prop_assert!(close(kind.point(a, b, 0.0), a));
                prop_assert!(close(kind.point(a, b, 1.0), b));
            }
        }

        #[test]
        fn log_polar_radius_stays_between_the_end_radii(
            r0 in 0.5..30.0f64, r1 in 0.5..30.0f64, t0 in -3.0..3.0f64, t1 in -3.0..3.0f64, s in 0.0..1.0f64,
        ) {
            let p = PathKind::LogPolar.point(polar(r0, t0), polar(r1, t1), s);
            let r = norm(p);
            prop_assert!(r >= r0.min(r1) * (1.0 - 1e-12) && r <= r0.max(r1) * (1.0 + 1e-12));
        }

        #[test]
        fn closed_form_length_matches_a_fine_polyline(
            r0 in 0.5..30.0f64, r1 in 0.5..30.0f64, t0 in -3.0..3.0f64, t1 in -3.0..3.0f64,
        ) {
            let (a, b) = (polar(r0, t0), polar(r1, t1));
            for kind in [PathKind::Straight, PathKind::LogPolar] {
                let exact = kind.length(a, b);
                let sampled = sampled_length(4000, |s| kind.point(a, b, s));
                prop_assert!((exact - sampled).abs() <= 1e-4 * (1.0 + exact), "{kind:?} {exact} vs {sampled}");
            }
        }
    }
}
