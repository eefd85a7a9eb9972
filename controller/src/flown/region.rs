//! The any-pair bound: each follower's region is an annular sector, and the sum of their
//! support functions in a direction bounds the distance of two drones from below.

use super::{COARSE_DIRECTIONS, FINE_DIRECTIONS};
use crate::motion::Vec2;
use std::f64::consts::{PI, TAU};

/// The annular sector a follower's relative position stays in, shifted by its offset.
#[derive(Debug, Clone, Copy)]
pub(super) struct SectorRegion {
    pub(super) r_lo: f64,
    pub(super) r_hi: f64,
    pub(super) t_lo: f64,
    pub(super) t_hi: f64,
    pub(super) e: Vec2,
    /// The region grown by this distance (the vehicles' tracking error: a relative position
    /// may stray this far from its commanded path).
    pub(super) grow: f64,
}

impl SectorRegion {
    /// The point of the sector (offset excluded) where `u · p` is smallest: `(r, θ)`.
    pub(super) fn argmin(&self, u: Vec2) -> (f64, f64) {
        let phi = u.y.atan2(u.x);
        let width = self.t_hi - self.t_lo;
        let x = (phi + PI - self.t_lo).rem_euclid(TAU);
        let (th, c) = if x <= width {
            (self.t_lo + x, -1.0)
        } else {
            let (c1, c2) = ((self.t_lo - phi).cos(), (self.t_hi - phi).cos());
            if c1 <= c2 {
                (self.t_lo, c1)
            } else {
                (self.t_hi, c2)
            }
        };
        (if c >= 0.0 { self.r_lo } else { self.r_hi }, th)
    }

    /// `min u · p` over the sector plus the offset.
    fn support_min(&self, u: Vec2) -> f64 {
        let (r, th) = self.argmin(u);
        r * (u.x * th.cos() + u.y * th.sin()) + u.dot(&self.e) - self.grow
    }
}

/// The worst pair `(a, b)` (`b >= a + 2`) of drones, the lower bound on their distance, and
/// the direction that gives it.
pub(super) fn any_pair_bound(sectors: &[SectorRegion], d_min: f64) -> (usize, usize, f64, f64) {
    let n = sectors.len();
    let prefix = |k: usize| -> Vec<Vec<f64>> {
        let dirs: Vec<Vec2> = (0..k)
            .map(|j| {
                let phi = TAU * j as f64 / k as f64;
                Vec2::new(phi.cos(), phi.sin())
            })
            .collect();
        let mut h = vec![vec![0.0; k]; n + 1];
        for i in 0..n {
            for (j, u) in dirs.iter().enumerate() {
                h[i + 1][j] = h[i][j] + sectors[i].support_min(*u);
            }
        }
        h
    };
    let best = |h: &[Vec<f64>], a: usize, b: usize| -> (f64, usize) {
        let mut m = (f64::NEG_INFINITY, 0);
        for (j, (hb, ha)) in h[b].iter().zip(&h[a]).enumerate() {
            let v = hb - ha;
            if v > m.0 {
                m = (v, j);
            }
        }
        m
    };
    let coarse = prefix(COARSE_DIRECTIONS);
    let mut fine: Option<Vec<Vec<f64>>> = None;
    let mut worst = (0, 2, f64::INFINITY, 0.0);
    for a in 0..n.saturating_sub(1) {
        for b in a + 2..=n {
            let (c, cj) = best(&coarse, a, b);
            let (v, phi) = if c > 3.0 * d_min {
                (c, TAU * cj as f64 / COARSE_DIRECTIONS as f64)
            } else {
                let h = fine.get_or_insert_with(|| prefix(FINE_DIRECTIONS));
                let (f, fj) = best(h, a, b);
                (f, TAU * fj as f64 / FINE_DIRECTIONS as f64)
            };
            if v < worst.2 {
                worst = (a, b, v, phi);
            }
        }
    }
    worst
}
