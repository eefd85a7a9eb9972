//! The three ray casters: the plane `z = 0` (stepped in fixed point, fog from a table), the
//! mountains' height field, and the karst pillars over the forest. Uses [`super::frame`],
//! [`super::tiles`] and [`super::textures`].

use super::frame::{Affine, FrameCtx};
use super::textures::{Pillar, wall_rgb};
use super::tiles::{TileView, to_fixed};

/// Fog transmission over the plane `z = 0` as a function of `q = s² + f²` (the path length is
/// `alt · √(1 + q)`, independent of the heading): tabulated once per frame and interpolated
/// linearly (error below 1e-6, far under one 8-bit level).
struct PlanarFog {
    t: Vec<f32>,
    inv_step: f64,
}

impl PlanarFog {
    const N: usize = 1024;

    fn new(ctx: &FrameCtx) -> PlanarFog {
        let q_max = ctx.cols.iter().map(|s| s * s).fold(0.0, f64::max)
            + ctx.rows.iter().map(|f| f * f).fold(0.0, f64::max);
        let step = (q_max / Self::N as f64).max(1e-12);
        let t = (0..=Self::N + 1)
            .map(|i| (-ctx.beta * ctx.alt * (1.0 + i as f64 * step).sqrt()).exp() as f32)
            .collect();
        PlanarFog {
            t,
            inv_step: 1.0 / step,
        }
    }

    #[inline]
    fn at(&self, q: f64) -> f32 {
        let x = q * self.inv_step;
        let i = (x as usize).min(Self::N);
        let frac = (x - i as f64) as f32;
        let (a, b) = (self.t[i], self.t[i + 1]);
        a + (b - a) * frac
    }
}

/// The plane `z = 0`: the grid coordinates of the ground point are affine along a row, so they
/// are stepped in fixed point; the fog transmission comes from a per-frame table.
pub(super) fn render_planar(
    ctx: &FrameCtx,
    out: &mut [u8],
    map: Affine,
    sample: impl Fn(i64, i64) -> [f32; 3],
) {
    if ctx.tilt.is_some() {
        render_planar_tilted(ctx, out, map, sample);
        return;
    }
    let fog = (ctx.beta > 0.0).then(|| PlanarFog::new(ctx));
    let (step_x, step_y) = (
        to_fixed(map.xs * ctx.inv_focal),
        to_fixed(map.ys * ctx.inv_focal),
    );
    let s0 = ctx.cols.first().copied().unwrap_or(0.0);
    let rows = out.chunks_exact_mut(3 * ctx.width).zip(&ctx.rows);
    for (v, (line, &f)) in rows.enumerate() {
        let mut gx = to_fixed(map.x0 + f * map.xf + s0 * map.xs);
        let mut gy = to_fixed(map.y0 + f * map.yf + s0 * map.ys);
        let row = v * ctx.width;
        let pixels = line.chunks_exact_mut(3).zip(&ctx.cols);
        for (u, (px, &s)) in pixels.enumerate() {
            let rgb = sample(gx, gy);
            gx = gx.wrapping_add(step_x);
            gy = gy.wrapping_add(step_y);
            let t = fog.as_ref().map_or(1.0, |fog| fog.at(f * f + s * s));
            ctx.shade_px(px, row + u, rgb, t);
        }
    }
}

/// The plane `z = 0` seen by a tilted camera: the ground point of a pixel is a projective (not
/// affine) function of its column, so every pixel maps its ray to the level camera's `(s, f)`
/// and the grid coordinates are computed from those; the fog is Koschmieder's law on the exact
/// path `alt · √(1 + s² + f²)`.
fn render_planar_tilted(
    ctx: &FrameCtx,
    out: &mut [u8],
    map: Affine,
    sample: impl Fn(i64, i64) -> [f32; 3],
) {
    for v in 0..ctx.height {
        for u in 0..ctx.width {
            let (s, f) = ctx.level_sf(u, v);
            let gx = to_fixed(map.x0 + f * map.xf + s * map.xs);
            let gy = to_fixed(map.y0 + f * map.yf + s * map.ys);
            let rgb = sample(gx, gy);
            let path = ctx.alt * (1.0 + s * s + f * f).sqrt();
            ctx.shade(out, v * ctx.width + u, rgb, path);
        }
    }
}

/// The terrain slope is bounded (see `mountain_height`) so that along every ray of a camera
/// with a field of view under ~100° the height above the surface decreases monotonically: the
/// first hit is the only hit, found by a fixed-point iteration started at the neighbour's height.
pub(super) fn render_height_field(
    ctx: &FrameCtx,
    out: &mut [u8],
    view: &TileView,
    z_lo: f64,
    z_hi: f64,
) {
    let mut z = 0.0;
    for v in 0..ctx.height {
        for u in 0..ctx.width {
            let d = ctx.ray(u, v);
            let height_at = |s: f64| view.height(ctx.px + s * d.0, ctx.py + s * d.1);
            let mut s = ctx.alt - z;
            let mut converged = false;
            for _ in 0..12 {
                let s_new = ctx.alt - height_at(s);
                converged = (s_new - s).abs() < 1e-3;
                s = s_new;
                if converged {
                    break;
                }
            }
            if !converged {
                s = first_hit(&height_at, ctx.alt, z_lo, z_hi);
            }
            z = ctx.alt - s;
            let rgb = view.rgb(ctx.px + s * d.0, ctx.py + s * d.1);
            let path = s * (1.0 + d.0 * d.0 + d.1 * d.1).sqrt();
            ctx.shade(out, v * ctx.width + u, rgb, path);
        }
    }
}

/// The first descent `s` at which the ray (height `alt - s`) meets the surface, by marching in
/// 5 cm steps from above the highest terrain and bisecting the step that crosses it.
fn first_hit(height_at: &impl Fn(f64) -> f64, alt: f64, z_lo: f64, z_hi: f64) -> f64 {
    let (s_lo, s_hi) = (alt - z_hi, alt - z_lo);
    let step = 0.05;
    let above = |s: f64| (alt - s) - height_at(s);
    let mut a = s_lo;
    while a < s_hi {
        let b = (a + step).min(s_hi);
        if above(b) <= 0.0 {
            let (mut lo, mut hi) = (a, b);
            for _ in 0..20 {
                let mid = 0.5 * (lo + hi);
                if above(mid) > 0.0 { lo = mid } else { hi = mid }
            }
            return 0.5 * (lo + hi);
        }
        a = b;
    }
    s_hi
}

pub(super) fn render_karst(ctx: &FrameCtx, out: &mut [u8], view: &TileView, pillars: &[Pillar]) {
    // Per pillar, the offset of the camera from its axis.
    let q: Vec<(f64, f64, f64)> = pillars
        .iter()
        .map(|p| (ctx.px - p.x, ctx.py - p.y, p.r * p.r))
        .collect();
    for v in 0..ctx.height {
        for u in 0..ctx.width {
            let d = ctx.ray(u, v);
            let dd = d.0 * d.0 + d.1 * d.1;
            // Hit: (distance of descent s, pillar, is top).
            let mut best: Option<(f64, usize, bool)> = None;
            for (k, p) in pillars.iter().enumerate() {
                let (qx, qy, r2) = q[k];
                let s_top = ctx.alt - p.h;
                let (tx, ty) = (qx + s_top * d.0, qy + s_top * d.1);
                let hit = if tx * tx + ty * ty <= r2 {
                    Some((s_top, true))
                } else {
                    let b = qx * d.0 + qy * d.1;
                    let c = qx * qx + qy * qy - r2;
                    let disc = b * b - dd * c;
                    if disc >= 0.0 && dd > 0.0 {
                        let s1 = (-b - disc.sqrt()) / dd;
                        (s1 >= s_top && s1 <= ctx.alt).then_some((s1, false))
                    } else {
                        None
                    }
                };
                if let Some((s, top)) = hit
                    && best.is_none_or(|(bs, _, _)| s < bs)
                {
                    best = Some((s, k, top));
                }
            }
            let (s, rgb) = match best {
                None => (
                    ctx.alt,
                    view.rgb(ctx.px + ctx.alt * d.0, ctx.py + ctx.alt * d.1),
                ),
                Some((s, _, true)) => (s, view.top(ctx.px + s * d.0, ctx.py + s * d.1)),
                Some((s, k, false)) => {
                    let p = &pillars[k];
                    let (wx, wy) = (ctx.px + s * d.0 - p.x, ctx.py + s * d.1 - p.y);
                    (s, wall_rgb(p, wx, wy, ctx.alt - s))
                }
            };
            let path = s * (1.0 + dd).sqrt();
            ctx.shade(out, v * ctx.width + u, rgb, path);
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::camera::{Camera, Pose};

    use super::super::weather::Weather;
    use super::*;

    #[test]
    fn the_planar_fog_table_follows_koschmieders_law() {
        let cam = Camera::default();
        for (fog, alt) in [(0.01, 12.0), (0.05, 12.0), (0.03, 40.0), (1.0, 5.0)] {
            let ctx = FrameCtx::new(
                &cam,
                &Pose::new(0.0, 0.0, alt, 0.7),
                &Weather::with_fog(fog),
                1,
            );
            let table = PlanarFog::new(&ctx);
            for &f in ctx.rows.iter().step_by(7) {
                for &s in ctx.cols.iter().step_by(11) {
                    let q = f * f + s * s;
                    let exact = (-ctx.beta * alt * (1.0 + q).sqrt()).exp();
                    let t = f64::from(table.at(q));
                    assert!((t - exact).abs() < 1e-5, "fog {fog} q {q}: {t} vs {exact}");
                }
            }
        }
    }
}
