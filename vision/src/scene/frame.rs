//! Per-frame constants of the ray casters: the rays, the fog, the sun and the sensor noise, and
//! the shading that writes a pixel. Uses only [`super::weather`].

use nalgebra::Matrix3;

use crate::attitude::Attitude;
use crate::camera::{Camera, Pose};
use crate::noise::mix;

use super::weather::Weather;

/// Per-frame constants.
pub(super) struct FrameCtx {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) px: f64,
    pub(super) py: f64,
    pub(super) alt: f64,
    pub(super) fwd: (f64, f64),
    pub(super) right: (f64, f64),
    pub(super) sun: f32,
    pub(super) beta: f64,
    pub(super) airlight: [f32; 3],
    pub(super) noise_scale: f32,
    pub(super) noise_key: u64,
    /// `s = (u - cx) / focal` per column.
    pub(super) cols: Vec<f64>,
    /// `f = -(v - cy) / focal` per row.
    pub(super) rows: Vec<f64>,
    /// `1 / focal`: the step of `s` from one column to the next.
    pub(super) inv_focal: f64,
    /// The camera's tilt in camera axes ([`Attitude::camera_rotation`]); `None` for a level
    /// camera, whose rays are exactly those of the frames rendered before tilts existed.
    pub(super) tilt: Option<Matrix3<f64>>,
}

impl FrameCtx {
    /// The constants of a level camera's frame.
    #[cfg(test)]
    pub(super) fn new(camera: &Camera, pose: &Pose, weather: &Weather, seed: u64) -> FrameCtx {
        FrameCtx::tilted(camera, pose, &Attitude::LEVEL, weather, seed)
    }

    /// The constants of a frame of a camera tilted by `attitude` (level: `tilt` is `None`).
    pub(super) fn tilted(
        camera: &Camera,
        pose: &Pose,
        attitude: &Attitude,
        weather: &Weather,
        seed: u64,
    ) -> FrameCtx {
        let (fwd, right) = pose.body_axes();
        let (cx, cy) = camera.principal_point();
        let sun = weather.sun as f32;
        let air = 205.0 * (0.35 + 0.65 * sun.min(1.5));
        let key = mix(seed
            ^ mix(pose.x.to_bits()
                ^ mix(
                    pose.y.to_bits() ^ mix(pose.altitude.to_bits() ^ pose.heading_rad.to_bits())
                )));
        let focal = camera.focal_px();
        FrameCtx {
            width: camera.width as usize,
            height: camera.height as usize,
            px: pose.x,
            py: pose.y,
            alt: pose.altitude,
            fwd,
            right,
            sun,
            beta: weather.extinction_per_m(),
            airlight: [air * 0.97, air * 0.99, air],
            noise_scale: (weather.noise / 104.5) as f32,
            noise_key: key,
            cols: (0..camera.width)
                .map(|u| (f64::from(u) - cx) / focal)
                .collect(),
            rows: (0..camera.height)
                .map(|v| -(f64::from(v) - cy) / focal)
                .collect(),
            inv_focal: 1.0 / focal,
            tilt: (!attitude.is_level()).then(|| attitude.camera_rotation()),
        }
    }

    /// The level camera's normalised coordinates `(s, f)` (right, forward per metre of
    /// descent) of the ray through pixel (u, v); `None` for a ray that does not point down
    /// (only a tilted camera has them, and [`Renderer`](super::Renderer) refuses those).
    #[inline]
    pub(super) fn level_sf(&self, u: usize, v: usize) -> (f64, f64) {
        let (s, f) = (self.cols[u], self.rows[v]);
        match &self.tilt {
            None => (s, f),
            // Camera y points down the image: yn = -f.
            Some(rot) => Attitude::level_ray(rot, s, -f).unwrap_or((s, f)),
        }
    }

    /// Whether every corner ray of the frame points down.
    pub(super) fn looks_down(&self) -> bool {
        let Some(rot) = &self.tilt else {
            return true;
        };
        let corners = [
            (0, 0),
            (self.width - 1, 0),
            (0, self.height - 1),
            (self.width - 1, self.height - 1),
        ];
        corners.iter().all(|&(u, v)| {
            Attitude::level_ray(rot, self.cols[u], -self.rows[v]).is_some_and(|(s, f)| {
                // At most ~80° off nadir: the footprint stays finite.
                s * s + f * f < 36.0
            })
        })
    }

    /// Horizontal offset per metre of descent of the ray through pixel (u, v).
    #[inline]
    pub(super) fn ray(&self, u: usize, v: usize) -> (f64, f64) {
        let (s, f) = self.level_sf(u, v);
        (
            f * self.fwd.0 + s * self.right.0,
            f * self.fwd.1 + s * self.right.1,
        )
    }

    /// World bounding box of the surface seen, for heights in [z_lo, z_hi].
    pub(super) fn footprint(&self, z_lo: f64, z_hi: f64) -> (f64, f64, f64, f64) {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (u, v) in [
            (0, 0),
            (self.width - 1, 0),
            (0, self.height - 1),
            (self.width - 1, self.height - 1),
        ] {
            let d = self.ray(u, v);
            for z in [z_lo, z_hi] {
                let s = self.alt - z;
                for p in [(self.px + s * d.0, self.py + s * d.1), (self.px, self.py)] {
                    x0 = x0.min(p.0);
                    y0 = y0.min(p.1);
                    x1 = x1.max(p.0);
                    y1 = y1.max(p.1);
                }
            }
        }
        (x0 - 0.5, y0 - 0.5, x1 + 0.5, y1 + 0.5)
    }

    /// Sun, fog over `path` metres, sensor noise; writes the pixel.
    #[inline]
    pub(super) fn shade(&self, out: &mut [u8], index: usize, rgb: [f32; 3], path: f64) {
        let t = if self.beta > 0.0 {
            (-self.beta * path).exp() as f32
        } else {
            1.0
        };
        self.shade_t(out, index, rgb, t);
    }

    /// Sun, fog of transmission `t`, sensor noise; writes the pixel.
    #[inline]
    fn shade_t(&self, out: &mut [u8], index: usize, rgb: [f32; 3], t: f32) {
        self.shade_px(&mut out[index * 3..index * 3 + 3], index, rgb, t);
    }

    /// Sun, fog of transmission `t`, sensor noise (keyed by the pixel's `index`); writes the
    /// three bytes `px`.
    #[inline(always)]
    pub(super) fn shade_px(&self, px: &mut [u8], index: usize, rgb: [f32; 3], t: f32) {
        let bits = if self.noise_scale > 0.0 {
            mix(self.noise_key ^ index as u64)
        } else {
            0
        };
        let k = self.sun * t;
        for c in 0..3 {
            let mut v = rgb[c] * k + self.airlight[c] * (1.0 - t);
            if self.noise_scale > 0.0 {
                let a = ((bits >> (16 * c)) & 0xFF) as f32;
                let b = ((bits >> (16 * c + 8)) & 0xFF) as f32;
                v += (a - b) * self.noise_scale;
            }
            px[c] = round_u8(v);
        }
    }

    /// The affine map from the pixel's normalised coordinates `(f, s)` (forward, right; see
    /// `ray`) to the grid coordinates `(X·kx + ox, Y·ky + oy)` of the ground point `(X, Y)`
    /// of the plane `z = 0`.
    pub(super) fn ground_affine(&self, kx: f64, ox: f64, ky: f64, oy: f64) -> Affine {
        Affine {
            x0: self.px * kx + ox,
            xf: self.alt * self.fwd.0 * kx,
            xs: self.alt * self.right.0 * kx,
            y0: self.py * ky + oy,
            yf: self.alt * self.fwd.1 * ky,
            ys: self.alt * self.right.1 * ky,
        }
    }
}

/// `v` clamped to 0..=255 and rounded to the nearest level (as `v.round()` except for values
/// within half an ulp below a half level; one instruction instead of a libm call).
#[inline(always)]
fn round_u8(v: f32) -> u8 {
    (v.clamp(0.0, 255.0) + 0.5) as u8
}

/// Grid coordinates as an affine function of a pixel's normalised coordinates:
/// `g = (x0 + f·xf + s·xs, y0 + f·yf + s·ys)`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Affine {
    pub(super) x0: f64,
    pub(super) xf: f64,
    pub(super) xs: f64,
    pub(super) y0: f64,
    pub(super) yf: f64,
    pub(super) ys: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_to_a_level_agrees_with_round_and_clamps() {
        for i in -400..=120_000 {
            let v = i as f32 * 0.002_3 - 0.5;
            let want = v.clamp(0.0, 255.0).round() as u8;
            let got = round_u8(v);
            assert!(got.abs_diff(want) <= 1, "{v}: {got} vs {want}");
            let off_half = (v.fract().abs() - 0.5).abs() > 1e-4;
            if off_half {
                assert_eq!(got, want, "{v}");
            }
        }
        assert_eq!(round_u8(f32::MAX), 255);
        assert_eq!(round_u8(-1e9), 0);
    }
}
