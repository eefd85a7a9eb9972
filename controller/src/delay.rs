//! Capture skew inside the perception contract (docs/model.md, "Delay in the contract").
//!
//! The two frames of an estimate may be captured up to `τ` apart while each drone flies at up
//! to `v`. Each drone then moves by at most `v·τ`, so the relative position `y = p_j − p_i`
//! moves by at most `ε = 2·v·τ` (a vector of length `≤ ε`). At a true distance `r ≥ d_min > ε`:
//!
//! - radially, `r − ε ≤ |y'| ≤ r + ε`, so `|ln |y'| − ln r| ≤ max(ln(1 + ε/r), −ln(1 − ε/r))
//!   = −ln(1 − ε/r)`, largest at `r = d_min`: `δ_r = −ln(1 − ε/d_min)`;
//! - angularly, a displacement of length `≤ ε` turns `y` by at most `asin(ε/r)` (the tangent
//!   from `y` to the disc of radius `ε` around it), largest at `r = d_min`:
//!   `δ_θ = asin(ε/d_min)`.
//!
//! Both bounds are attained (a displacement straight towards the leader, and one along the
//! tangent), so they are the largest changes, not just upper bounds. An estimate whose own error
//! is inside the contract of cells `(a, θ_b)` is then off by up to `½ ln a + δ_r` and
//! `θ_b/2 + δ_θ`: the contract of cells `a' = a·e^(2 δ_r)`, `θ_b' = θ_b + 2 δ_θ`.
//! When `ε ≥ d_min` the relative position may pass through the leader: no bound exists.

use crate::quantizer::LogPolarQuantizer;
use serde::Serialize;
use std::f64::consts::TAU;

/// The largest change of a relative position over a capture skew, at distances `≥ d_min`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SkewBound {
    /// The skew `τ`, seconds.
    pub delay_s: f64,
    /// The drones' largest speed `v`, metres per second.
    pub speed_mps: f64,
    /// `ε = 2·v·τ`: how far the relative position can move, metres.
    pub displacement_m: f64,
    /// The smallest distance the bound holds at, metres.
    pub d_min: f64,
    /// `δ_r = −ln(1 − ε/d_min)`: the largest change of `ln r`.
    pub radial_log: f64,
    /// `δ_θ = asin(ε/d_min)`: the largest change of the bearing, radians.
    pub angular_rad: f64,
}

/// Why no [`SkewBound`] exists.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SkewError {
    /// An input is negative, NaN or infinite (or `d_min <= 0`).
    #[error("{what} = {value}: expected a finite number {expected}")]
    Input {
        /// Which input: `delay`, `speed` or `d_min`.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What it should be.
        expected: &'static str,
    },
    /// `ε = 2·v·τ >= d_min`: the relative position may pass through the leader within the skew,
    /// so neither its distance nor its bearing is bounded.
    #[error(
        "the relative position can move by ε = 2·v·τ = {displacement_m} m within the skew, not less than d_min = {d_min} m: no bound on its distance or bearing"
    )]
    Unbounded {
        /// `ε`, metres.
        displacement_m: f64,
        /// `d_min`, metres.
        d_min: f64,
    },
}

/// The largest change of a relative position at distance `≥ d_min` when its two captures are
/// up to `delay_s` apart and each drone flies at up to `speed_mps`.
pub fn skew_bound(delay_s: f64, speed_mps: f64, d_min: f64) -> Result<SkewBound, SkewError> {
    let check = |what, value: f64, ok: bool, expected| {
        if value.is_finite() && ok {
            Ok(())
        } else {
            Err(SkewError::Input {
                what,
                value,
                expected,
            })
        }
    };
    check("delay", delay_s, delay_s >= 0.0, ">= 0")?;
    check("speed", speed_mps, speed_mps >= 0.0, ">= 0")?;
    check("d_min", d_min, d_min > 0.0, "> 0")?;
    let eps = 2.0 * speed_mps * delay_s;
    if eps >= d_min {
        return Err(SkewError::Unbounded {
            displacement_m: eps,
            d_min,
        });
    }
    let x = eps / d_min;
    Ok(SkewBound {
        delay_s,
        speed_mps,
        displacement_m: eps,
        d_min,
        radial_log: -(-x).ln_1p(),
        angular_rad: x.asin(),
    })
}

/// The contract's cells widened by a [`SkewBound`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct InflatedCells {
    /// The quantizer's step radius `a`.
    pub step_radius: f64,
    /// `a' = a·e^(2 δ_r)`: the radial cell whose half-width covers the contract and the skew.
    pub step_radius_inflated: f64,
    /// The quantizer's step angle `θ_b = 2π/M`, radians.
    pub step_angle_rad: f64,
    /// `θ_b' = θ_b + 2 δ_θ`, radians.
    pub step_angle_inflated_rad: f64,
    /// `M' = floor(2π / θ_b')`, the sector count of the inflated angular cell; `None` when
    /// `θ_b' > π` (a quantizer has at least 2 sectors).
    pub sectors_inflated: Option<u32>,
}

impl InflatedCells {
    /// The quantizer of the inflated cells (`None` when no sector count fits).
    pub fn quantizer(&self) -> Option<LogPolarQuantizer> {
        LogPolarQuantizer::new(self.step_radius_inflated, self.sectors_inflated?).ok()
    }
}

/// The cells of `q` widened by `b`: an estimate inside `q`'s contract and captured with the
/// skew of `b` is inside the contract of the returned cells.
pub fn inflate(q: &LogPolarQuantizer, b: &SkewBound) -> InflatedCells {
    let a = q.step_radius();
    let theta_b = q.step_angle();
    let a2 = a * (2.0 * b.radial_log).exp();
    let t2 = theta_b + 2.0 * b.angular_rad;
    // A whole sector count computed from `2π / (2π/M)` must give back `M`, not `M − 1`.
    let m = (TAU / t2 + 1e-9).floor();
    InflatedCells {
        step_radius: a,
        step_radius_inflated: a2,
        step_angle_rad: theta_b,
        step_angle_inflated_rad: t2,
        sectors_inflated: (m >= 2.0).then_some(m as u32),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quantizer::wrap_pm_pi;
    use proptest::prelude::*;

    proptest! {
        /// Any motion of both drones within `v·τ`, from any distance `r >= d_min`, changes the
        /// relative position by no more than the bound: in `ln r` and in bearing. (That the bound
        /// is also reached is the grid test's part.)
        #[test]
        fn no_motion_within_the_skew_exceeds_the_bound(
            v in 0.0f64..20.0,
            tau in 0.0f64..0.5,
            d_min in 0.5f64..10.0,
            r_over in 1.0f64..5.0,
            theta in -3.2f64..3.2,
            (li, pi, lj, pj) in (0.0f64..=1.0, 0.0f64..TAU, 0.0f64..=1.0, 0.0f64..TAU),
        ) {
            prop_assume!(2.0 * v * tau < 0.99 * d_min);
            let b = skew_bound(tau, v, d_min).expect("bounded");
            let r = d_min * r_over;
            let (ix, iy) = (li * v * tau * pi.cos(), li * v * tau * pi.sin());
            let (jx, jy) = (lj * v * tau * pj.cos(), lj * v * tau * pj.sin());
            let (x, y) = (r * theta.cos() + jx - ix, r * theta.sin() + jy - iy);
            let dr = (x.hypot(y) / r).ln().abs();
            let da = wrap_pm_pi(y.atan2(x) - theta).abs();
            prop_assert!(dr <= b.radial_log + 1e-12, "{} > {}", dr, b.radial_log);
            prop_assert!(da <= b.angular_rad + 1e-12, "{} > {}", da, b.angular_rad);
        }
    }

    /// The largest `|Δ ln r|` and `|Δ θ|` over a grid of motions of both drones: each moves by
    /// up to `v·τ` in any of `dirs` directions at `steps` lengths, the relative position starts
    /// at distance `r` and bearing `theta`. Independent of the formula: plain vector arithmetic.
    fn worst_over_grid(r: f64, theta: f64, vt: f64, dirs: usize, steps: usize) -> (f64, f64) {
        let (y0x, y0y) = (r * theta.cos(), r * theta.sin());
        let moves: Vec<(f64, f64)> = (0..dirs)
            .flat_map(|d| {
                let phi = TAU * d as f64 / dirs as f64;
                (0..=steps).map(move |s| {
                    let len = vt * s as f64 / steps as f64;
                    (len * phi.cos(), len * phi.sin())
                })
            })
            .collect();
        let (mut wr, mut wa) = (0.0f64, 0.0f64);
        for &(ix, iy) in &moves {
            for &(jx, jy) in &moves {
                let (x, y) = (y0x + jx - ix, y0y + jy - iy);
                let r1 = x.hypot(y);
                wr = wr.max((r1 / r).ln().abs());
                wa = wa.max(wrap_pm_pi(y.atan2(x) - theta).abs());
            }
        }
        (wr, wa)
    }

    #[test]
    fn the_bound_is_the_worst_change_over_a_grid_of_motions_of_both_drones() {
        for (delay_s, v, d_min) in [(0.05, 5.0, 2.0), (0.2, 3.0, 2.0), (0.01, 10.0, 1.0)] {
            let b = skew_bound(delay_s, v, d_min).expect("bounded");
            let vt = v * delay_s;
            assert!((b.displacement_m - 2.0 * vt).abs() < 1e-12);
            for theta in [0.0, 1.0, -2.5] {
                let (wr, wa) = worst_over_grid(d_min, theta, vt, 72, 4);
                // Never exceeded ...
                assert!(wr <= b.radial_log + 1e-12, "{wr} > {}", b.radial_log);
                assert!(wa <= b.angular_rad + 1e-12, "{wa} > {}", b.angular_rad);
                // ... and reached by the grid up to its resolution (5° directions).
                assert!(wr >= 0.99 * b.radial_log, "{wr} vs {}", b.radial_log);
                assert!(wa >= 0.98 * b.angular_rad, "{wa} vs {}", b.angular_rad);
                // Further away the change is smaller: the bound at d_min covers every r >= d_min.
                let (fr, fa) = worst_over_grid(1.5 * d_min, theta, vt, 72, 4);
                assert!(fr < b.radial_log && fa < b.angular_rad);
            }
        }
    }

    #[test]
    fn no_skew_changes_nothing_and_the_cells_stay_those_of_the_quantizer() {
        let b = skew_bound(0.0, 5.0, 2.0).expect("bounded");
        assert_eq!(
            (b.displacement_m, b.radial_log, b.angular_rad),
            (0.0, 0.0, 0.0)
        );
        for m in [2, 7, 8, 16, 360] {
            let q = LogPolarQuantizer::new(1.25, m).expect("q");
            let c = inflate(&q, &b);
            assert_eq!(c.step_radius_inflated, 1.25);
            assert_eq!(c.sectors_inflated, Some(m));
        }
        let b = skew_bound(0.3, 0.0, 2.0).expect("hovering drones");
        assert_eq!(b.radial_log, 0.0);
    }

    #[test]
    fn inflated_cells_cover_the_contract_plus_the_skew() {
        let q = LogPolarQuantizer::new(1.25, 16).expect("q");
        let b = skew_bound(0.05, 5.0, 2.0).expect("bounded");
        let c = inflate(&q, &b);
        // Half a cell of the inflated quantizer = half a cell of q plus the skew, per coordinate.
        let half = |a: f64| 0.5 * a.ln();
        assert!((half(c.step_radius_inflated) - (half(1.25) + b.radial_log)).abs() < 1e-12);
        assert!(
            (c.step_angle_inflated_rad / 2.0 - (q.step_angle() / 2.0 + b.angular_rad)).abs()
                < 1e-12
        );
        let m = c.sectors_inflated.expect("fits");
        assert!(TAU / f64::from(m) >= c.step_angle_inflated_rad);
        assert!(TAU / f64::from(m + 1) < c.step_angle_inflated_rad);
        // ε = 0.5 m at d_min = 2 m: δ_r = ln(4/3), δ_θ = asin(1/4).
        assert!((b.radial_log - (4.0f64 / 3.0).ln()).abs() < 1e-12);
        assert!((b.angular_rad - 0.25f64.asin()).abs() < 1e-12);
    }

    #[test]
    fn a_skew_that_can_carry_a_drone_through_the_leader_has_no_bound() {
        let e = skew_bound(0.2, 5.0, 2.0).expect_err("ε = 2 m = d_min");
        assert_eq!(
            e,
            SkewError::Unbounded {
                displacement_m: 2.0,
                d_min: 2.0
            }
        );
        assert!(e.to_string().contains("ε = 2·v·τ = 2 m"), "{e}");
        let e = skew_bound(-0.1, 5.0, 2.0).expect_err("negative");
        assert!(e.to_string().contains("delay = -0.1"), "{e}");
        assert!(skew_bound(f64::NAN, 5.0, 2.0).is_err());
    }

    #[test]
    fn a_wide_angular_skew_leaves_no_sector_count() {
        // Two sectors are half circles: any skew makes the angular cell wider than that.
        let q = LogPolarQuantizer::new(1.25, 2).expect("q");
        let b = skew_bound(0.01, 5.0, 2.0).expect("bounded");
        let c = inflate(&q, &b);
        assert_eq!(c.sectors_inflated, None);
        assert!(c.quantizer().is_none());
    }
}
