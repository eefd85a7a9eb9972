//! The procedural surfaces (neighborhood, mountains, karst) as lit colours and heights, and
//! the orthophoto sampler. Uses only [`super::tiles`] (fixed-point coordinates).

use std::f64::consts::PI;

use crate::image::Image;
use crate::noise::{fbm, hash2, mix, unit, value};

use super::tiles::split_fixed;

/// Unit vector towards the sun (west-south-west, 50° elevation).
const SUN: [f64; 3] = [-0.5908, -0.2532, 0.766];

/// Mountains: terrain heights lie in [-MOUNTAIN_AMP, MOUNTAIN_AMP] metres.
pub(super) const MOUNTAIN_AMP: f64 = 3.2;
/// Karst: pillar grid spacing, radii and heights (metres).
pub(super) const KARST_CELL: f64 = 10.0;
pub(super) const KARST_R: (f64, f64) = (2.0, 3.6);
pub(super) const KARST_H: (f64, f64) = (3.0, 6.0);

/// A pillar of the karst environment.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pillar {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) r: f64,
    pub(super) h: f64,
    seed: u64,
}

pub(super) struct PhotoSampler<'a> {
    data: &'a [u8],
    w: i64,
    h: i64,
}

impl<'a> PhotoSampler<'a> {
    pub(super) fn new(image: &'a Image) -> PhotoSampler<'a> {
        PhotoSampler {
            data: image.data(),
            w: i64::from(image.width()),
            h: i64::from(image.height()),
        }
    }

    /// Bilinear sample at fixed-point photo pixel coordinates `(gx, gy)` (pixel centres at
    /// integers); mirrored outside the photo. The world point `(x, y)` lies at
    /// `gx = x / mpp + w / 2 - 0.5`, `gy = h / 2 - y / mpp - 0.5` (centred, north up).
    #[inline(always)]
    pub(super) fn sample(&self, gx: i64, gy: i64) -> [f32; 3] {
        let ((i0, fx), (j0, fy)) = (split_fixed(gx), split_fixed(gy));
        let (w, h) = (self.w, self.h);
        let (ka, kb, kc, kd) = if i0 >= 0 && j0 >= 0 && i0 + 1 < w && j0 + 1 < h {
            let k = (j0 * w + i0) as usize * 3;
            let row = w as usize * 3;
            (k, k + 3, k + row, k + row + 3)
        } else {
            let at = |i: i64, j: i64| (mirror(j, h) * w + mirror(i, w)) as usize * 3;
            (
                at(i0, j0),
                at(i0 + 1, j0),
                at(i0, j0 + 1),
                at(i0 + 1, j0 + 1),
            )
        };
        let d = self.data;
        let mut out = [0.0; 3];
        for ch in 0..3 {
            let (a, b) = (f32::from(d[ka + ch]), f32::from(d[kb + ch]));
            let (c, e) = (f32::from(d[kc + ch]), f32::from(d[kd + ch]));
            let top = a + (b - a) * fx;
            let bottom = c + (e - c) * fx;
            out[ch] = top + (bottom - top) * fy;
        }
        out
    }
}

/// Mirror-repeat index into 0..n.
#[inline]
fn mirror(i: i64, n: i64) -> i64 {
    let period = 2 * n;
    let m = i.rem_euclid(period);
    if m < n { m } else { period - 1 - m }
}

pub(super) fn to_u8(rgb: [f64; 3]) -> [u8; 3] {
    [
        rgb[0].clamp(0.0, 255.0) as u8,
        rgb[1].clamp(0.0, 255.0) as u8,
        rgb[2].clamp(0.0, 255.0) as u8,
    ]
}

fn lerp3(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn scale3(a: [f64; 3], k: f64) -> [f64; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Lambert shading of a surface with normal `n` (unit), relative to flat ground (= 1).
fn lambert(n: [f64; 3]) -> f64 {
    let ndl = (n[0] * SUN[0] + n[1] * SUN[1] + n[2] * SUN[2]).max(0.0);
    (0.35 + 0.65 * ndl) / (0.35 + 0.65 * SUN[2])
}

// ---------------------------------------------------------------------------------------------
// Neighborhood

const BLOCK: f64 = 46.0;
const ROAD_HALF: f64 = 3.5;
const WALK: f64 = 1.6;

/// A ground point of the neighborhood, in world and block coordinates.
#[derive(Clone, Copy)]
struct Spot {
    seed: u64,
    x: f64,
    y: f64,
    /// The block's indices (floored `x / BLOCK`, `y / BLOCK`).
    bx: f64,
    by: f64,
    /// The position inside the block, `0..BLOCK`.
    lx: f64,
    ly: f64,
    /// Distances to the nearest road centre lines (roads run along the block edges).
    dxr: f64,
    dyr: f64,
    /// Fine grain noise at the point.
    grain: f64,
}

pub(super) fn neighborhood_rgb(seed: u64, x: f64, y: f64) -> [f64; 3] {
    let (bx, by) = ((x / BLOCK).floor(), (y / BLOCK).floor());
    let (lx, ly) = (x - bx * BLOCK, y - by * BLOCK);
    // Distance to the nearest road centre line (roads run along the block edges).
    let dxr = lx.min(BLOCK - lx);
    let dyr = ly.min(BLOCK - ly);
    let grain = value(seed ^ 0xA5, x * 9.0, y * 9.0);
    let p = Spot {
        seed,
        x,
        y,
        bx,
        by,
        lx,
        ly,
        dxr,
        dyr,
        grain,
    };
    if dxr < ROAD_HALF || dyr < ROAD_HALF {
        return road_rgb(&p);
    }
    if dxr < ROAD_HALF + WALK || dyr < ROAD_HALF + WALK {
        // Sidewalk with slab joints.
        let joint = (x.rem_euclid(1.5) < 0.05) || (y.rem_euclid(1.5) < 0.05);
        let c = if joint { 120.0 } else { 168.0 + 18.0 * grain };
        return [c, c * 0.98, c * 0.94];
    }
    lot_rgb(&p)
}

/// A road: asphalt, dashed centre lines, crosswalk stripes and manholes.
fn road_rgb(p: &Spot) -> [f64; 3] {
    let Spot {
        seed,
        x,
        y,
        lx,
        ly,
        dxr,
        dyr,
        grain,
        ..
    } = *p;
    let mut c = 78.0 + 22.0 * grain + 10.0 * value(seed ^ 0xA6, x * 0.7, y * 0.7);
    // Dashed centre lines, not inside crossings.
    let on_x_road = dxr < ROAD_HALF && dyr >= ROAD_HALF + WALK;
    let on_y_road = dyr < ROAD_HALF && dxr >= ROAD_HALF + WALK;
    if (on_x_road && dxr < 0.08 && (y.rem_euclid(6.0)) < 3.0)
        || (on_y_road && dyr < 0.08 && (x.rem_euclid(6.0)) < 3.0)
    {
        return [215.0, 190.0, 70.0];
    }
    // Crosswalk stripes at the crossings' edges.
    let near_crossing_x = (ROAD_HALF..ROAD_HALF + 1.2).contains(&dyr) && dxr < ROAD_HALF - 0.3;
    let near_crossing_y = (ROAD_HALF..ROAD_HALF + 1.2).contains(&dxr) && dyr < ROAD_HALF - 0.3;
    if (near_crossing_x && (lx.rem_euclid(0.8)) < 0.4)
        || (near_crossing_y && (ly.rem_euclid(0.8)) < 0.4)
    {
        c = 220.0;
    }
    // Manholes.
    let h = hash2(
        seed ^ 0x3A11,
        (x / 11.0).floor() as i64,
        (y / 11.0).floor() as i64,
    );
    let (mx, my) = (
        (x / 11.0).floor() * 11.0 + 1.0 + 9.0 * unit(h),
        (y / 11.0).floor() * 11.0 + 1.0 + 9.0 * unit(mix(h)),
    );
    let dm = (x - mx).hypot(y - my);
    if dm < 0.35 {
        c = if dm > 0.28 { 45.0 } else { 60.0 + 20.0 * grain };
    }
    [c, c, c * 1.02]
}

/// Inside the block, on one of its 2x2 lots: trees, the house, the driveway and the lawn.
fn lot_rgb(p: &Spot) -> [f64; 3] {
    let Spot {
        seed,
        x,
        y,
        bx,
        by,
        lx,
        ly,
        grain,
        ..
    } = *p;
    // Inside the block: 2x2 lots.
    let inner = BLOCK / 2.0;
    let (lot_x, lot_y) = ((lx / inner).floor(), (ly / inner).floor());
    let lot_id = hash2(
        seed ^ 0x107,
        (bx as i64) * 2 + lot_x as i64,
        (by as i64) * 2 + lot_y as i64,
    );
    let (ox, oy) = (lx - lot_x * inner, ly - lot_y * inner); // 0..inner within the lot
    if let Some(c) = tree_rgb(p, lot_id, lot_x, (ox, oy)) {
        return c;
    }
    // The house.
    let hw = 8.0 + 5.0 * unit(mix(lot_id ^ 1));
    let hd = 7.0 + 4.0 * unit(mix(lot_id ^ 2));
    let hcx = inner / 2.0 + 2.0 * (unit(mix(lot_id ^ 3)) - 0.5);
    let hcy = inner / 2.0 + 2.0 * (unit(mix(lot_id ^ 4)) - 0.5);
    let (rx, ry) = (ox - hcx, oy - hcy);
    if rx.abs() < hw / 2.0 && ry.abs() < hd / 2.0 {
        return roof_rgb(lot_id, grain, (hw, hd), (rx, ry));
    }
    // Driveway from the house to the nearest road side (towards the block edge in y).
    let toward_low_y = lot_y == 0.0;
    let dw_x = hcx + hw / 2.0 - 2.0;
    let in_driveway = (ox - dw_x).abs() < 1.5 && if toward_low_y { oy < hcy } else { oy > hcy };
    if in_driveway {
        let c = 150.0 + 20.0 * grain;
        return [c, c * 0.97, c * 0.93];
    }
    // Lawn: mown grass with patches and stripes.
    let patch = fbm(seed ^ 0x6A55, x, y, 4.0, 3, 0.5);
    let stripe = if ((ox / 1.2).floor() as i64) % 2 == 0 {
        1.06
    } else {
        0.95
    };
    let fine = value(seed ^ 0x6A56, x * 12.0, y * 12.0);
    let k = (0.7 + 0.6 * patch) * stripe * (0.85 + 0.3 * fine);
    let dry = smoothstep(0.6, 0.8, fbm(seed ^ 0xD7, x, y, 9.0, 2, 0.5));
    scale3(lerp3([80.0, 140.0, 55.0], [140.0, 140.0, 70.0], dry), k)
}

/// The lot's trees (drawn over everything on the lot), at `(ox, oy)` within the lot; `None`
/// off every canopy.
fn tree_rgb(p: &Spot, lot_id: u64, lot_x: f64, (ox, oy): (f64, f64)) -> Option<[f64; 3]> {
    let Spot { x, y, .. } = *p;
    let inner = BLOCK / 2.0;
    // Trees (drawn over everything on the lot).
    let tree_count = 2 + (lot_id % 5) as usize;
    for t in 0..tree_count {
        let th = mix(lot_id ^ ((t as u64 + 1) * 0x9E37));
        let margin = ROAD_HALF + WALK + 1.0;
        let tx = margin + (inner - 2.0 * margin) * unit(th);
        let ty = margin + (inner - 2.0 * margin) * unit(mix(th));
        let tr = 1.2 + 1.6 * unit(mix(mix(th)));
        // Trees sit on the lot's outer side only (near sidewalks) or the back yard.
        let (tx, ty) = if lot_x == 0.0 {
            (tx, ty)
        } else {
            (inner - tx, ty)
        };
        let (dx, dy) = (ox - tx, oy - ty);
        let dist = dx.hypot(dy);
        // Lobed canopy outline.
        let ang = dy.atan2(dx);
        let lobes = 1.0 + 0.12 * (5.0 * ang + 6.0 * unit(th >> 7)).sin() + 0.07 * (9.0 * ang).sin();
        if dist < tr * lobes {
            let rel = dist / (tr * lobes);
            let leaf = value(th ^ 0x1EAF, x * 5.0, y * 5.0);
            let lit = 0.75 + 0.45 * ((dx * SUN[0] + dy * SUN[1]) / tr).clamp(-1.0, 1.0);
            let k = (0.55 + 0.45 * (1.0 - rel * rel).sqrt())
                * (0.75 + 0.5 * leaf)
                * lit.clamp(0.5, 1.3);
            let base = if unit(th >> 3) < 0.5 {
                [52.0, 96.0, 40.0]
            } else {
                [70.0, 110.0, 48.0]
            };
            return Some(scale3(base, k));
        }
    }
    None
}

/// The house's pitched roof, with a chimney or skylight, at `(rx, ry)` from the centre of a
/// house `hw` × `hd`.
fn roof_rgb(lot_id: u64, grain: f64, (hw, hd): (f64, f64), (rx, ry): (f64, f64)) -> [f64; 3] {
    let palette = [
        [150.0, 70.0, 50.0],
        [85.0, 85.0, 92.0],
        [120.0, 90.0, 60.0],
        [70.0, 90.0, 110.0],
        [160.0, 150.0, 140.0],
        [95.0, 110.0, 80.0],
    ];
    let roof = palette[(mix(lot_id ^ 5) % palette.len() as u64) as usize];
    // Pitched roof: the ridge runs along the longer side; the two halves are lit differently.
    let (along, across, half) = if hw >= hd {
        (rx, ry, hd / 2.0)
    } else {
        (ry, rx, hw / 2.0)
    };
    let _ = along;
    let side = if across > 0.0 { 1.0 } else { -1.0 };
    let sun_side = if hw >= hd { -SUN[1] } else { -SUN[0] };
    let lit = if side * sun_side > 0.0 { 0.75 } else { 1.15 };
    let shingle = if (across.abs() * 4.0).fract() < 0.12 {
        0.85
    } else {
        1.0
    };
    let edge = if half - across.abs() < 0.25 || across.abs() < 0.08 {
        0.7
    } else {
        1.0
    };
    // A chimney or skylight.
    let (chx, chy) = (
        hw * (unit(mix(lot_id ^ 6)) - 0.5) * 0.6,
        hd * (unit(mix(lot_id ^ 7)) - 0.5) * 0.6,
    );
    if (rx - chx).abs() < 0.45 && (ry - chy).abs() < 0.45 {
        return [60.0, 55.0, 52.0];
    }
    scale3(roof, lit * shingle * edge * (0.9 + 0.2 * grain))
}

// ---------------------------------------------------------------------------------------------
// Mountains

/// Terrain height in metres, within ±MOUNTAIN_AMP. Octave wavelengths 40, 20, 10, 5 m with
/// amplitudes chosen so the slope stays below ~0.6 (value noise's gradient ≤ 1.5 per lattice
/// unit): with |ray offset| ≤ 1.25 (90° × 74° view) the ray-height function is a contraction.
pub(super) fn mountain_height(seed: u64, x: f64, y: f64) -> f64 {
    let mut h = 0.0;
    let amps = [0.5, 0.28, 0.14, 0.08];
    let mut wl = 40.0;
    for (o, a) in amps.iter().enumerate() {
        let n = value(seed ^ (0x4D0 + o as u64), x / wl, y / wl);
        // Ridged for the larger octaves: sharp crests.
        let n = if o < 2 {
            1.0 - (2.0 * n - 1.0).abs()
        } else {
            n
        };
        h += a * (2.0 * n - 1.0);
        wl /= 2.0;
    }
    MOUNTAIN_AMP * h
}

pub(super) fn mountain_rgb(seed: u64, x: f64, y: f64) -> ([f64; 3], f64) {
    let h = mountain_height(seed, x, y);
    let e = 0.05;
    let hx = (mountain_height(seed, x + e, y) - mountain_height(seed, x - e, y)) / (2.0 * e);
    let hy = (mountain_height(seed, x, y + e) - mountain_height(seed, x, y - e)) / (2.0 * e);
    // Shading exaggerates the relief five-fold, as a low sun does.
    let (sx, sy) = (5.0 * hx, 5.0 * hy);
    let snorm = (sx * sx + sy * sy + 1.0).sqrt();
    let n = [-sx / snorm, -sy / snorm, 1.0 / snorm];
    let slope = hx.hypot(hy);
    let detail = fbm(seed ^ 0xDE7A, x, y, 1.6, 3, 0.55);
    let crack = value(seed ^ 0xC4AC, (x + y) * 2.5, (x - y) * 0.4);
    let fine = value(seed ^ 0xF1E, x * 7.0, y * 7.0);
    let meadow = fbm(seed ^ 0x6A, x, y, 5.0, 2, 0.5);
    let grass = lerp3([58.0, 98.0, 40.0], [128.0, 134.0, 62.0], meadow);
    let rock = scale3(
        lerp3([96.0, 90.0, 84.0], [158.0, 150.0, 138.0], detail),
        0.8 + 0.4 * crack,
    );
    let snow = scale3([236.0, 240.0, 248.0], 0.78 + 0.12 * fine);
    // Bands by height (with ragged edges), rock also wherever it is steep.
    let rock_w =
        smoothstep(-0.9, -0.3, h + 1.2 * (detail - 0.5)).max(smoothstep(0.32, 0.45, slope));
    let snow_w =
        smoothstep(1.0, 1.4, h + 1.0 * (detail - 0.5)) * (1.0 - smoothstep(0.5, 0.65, slope));
    let mut c = lerp3(grass, rock, rock_w);
    c = lerp3(c, snow, snow_w);
    // Boulders and scree: dark spots on a jittered 1.3 m grid (not on snow).
    let (gx, gy) = ((x / 1.3).floor(), (y / 1.3).floor());
    let bh = hash2(seed ^ 0xB01D, gx as i64, gy as i64);
    let (bx, by) = (
        (gx + 0.2 + 0.6 * unit(bh)) * 1.3,
        (gy + 0.2 + 0.6 * unit(mix(bh))) * 1.3,
    );
    let br = 0.08 + 0.2 * unit(mix(mix(bh)));
    let boulder = unit(bh >> 5) < 0.18 && (x - bx).hypot(y - by) < br && snow_w < 0.5;
    let texture = (0.72 + 0.56 * detail) * (0.9 + 0.2 * fine);
    let mut k = lambert(n) * texture;
    if boulder {
        k *= 0.62;
    }
    (scale3(c, k), h)
}

// ---------------------------------------------------------------------------------------------
// Karst

pub(super) fn karst_pillar(seed: u64, cx: i64, cy: i64) -> Option<Pillar> {
    let h = hash2(seed ^ 0x4A57, cx, cy);
    if unit(h) > 0.7 {
        return None;
    }
    let r = KARST_R.0 + (KARST_R.1 - KARST_R.0) * unit(mix(h ^ 1));
    let margin = r + 0.3;
    let span = KARST_CELL - 2.0 * margin;
    let x = cx as f64 * KARST_CELL + margin + span * unit(mix(h ^ 2));
    let y = cy as f64 * KARST_CELL + margin + span * unit(mix(h ^ 3));
    let height = KARST_H.0 + (KARST_H.1 - KARST_H.0) * unit(mix(h ^ 4));
    Some(Pillar {
        x,
        y,
        r,
        h: height,
        seed: mix(h ^ 5),
    })
}

/// Forest canopy: crowns on a jittered 2.2 m grid, shaded, with dark gaps.
pub(super) fn forest_rgb(seed: u64, x: f64, y: f64) -> [f64; 3] {
    let cell = 2.2;
    let (gx, gy) = ((x / cell).floor() as i64, (y / cell).floor() as i64);
    let mut best: Option<(f64, f64, f64, u64)> = None; // (rel distance, dx, dy, hash)
    for j in -1..=1 {
        for i in -1..=1 {
            let h = hash2(seed ^ 0xF0E5, gx + i, gy + j);
            let cx = ((gx + i) as f64 + 0.15 + 0.7 * unit(h)) * cell;
            let cy = ((gy + j) as f64 + 0.15 + 0.7 * unit(mix(h))) * cell;
            let r = 0.9 + 0.7 * unit(mix(h ^ 9));
            let (dx, dy) = (x - cx, y - cy);
            let rel = dx.hypot(dy) / r;
            if rel < 1.0 && best.is_none_or(|b| rel < b.0) {
                best = Some((rel, dx / r, dy / r, h));
            }
        }
    }
    let fine = value(seed ^ 0x1EA, x * 6.0, y * 6.0);
    match best {
        Some((rel, dx, dy, h)) => {
            let nz = (1.0 - rel * rel).max(0.0).sqrt();
            let n = [dx, dy, nz.max(0.2)];
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            let shade = lambert([n[0] / len, n[1] / len, n[2] / len]);
            let palette = [
                [40.0, 88.0, 38.0],
                [58.0, 100.0, 40.0],
                [34.0, 74.0, 42.0],
                [76.0, 104.0, 46.0],
            ];
            let base = palette[(h % 4) as usize];
            scale3(base, shade * (0.8 + 0.35 * fine))
        }
        None => scale3([26.0, 40.0, 24.0], 0.8 + 0.4 * fine),
    }
}

/// Pillar tops: shrubs and bare rock.
pub(super) fn pillar_top_rgb(seed: u64, x: f64, y: f64) -> [f64; 3] {
    let shrub = fbm(seed ^ 0x70B, x, y, 1.2, 3, 0.55);
    let fine = value(seed ^ 0x70C, x * 8.0, y * 8.0);
    let rock = smoothstep(0.62, 0.7, shrub);
    let c = lerp3([70.0, 112.0, 52.0], [170.0, 160.0, 140.0], rock);
    scale3(c, (0.7 + 0.5 * shrub) * (0.85 + 0.3 * fine))
}

/// Limestone walls: vertical streaks and strata, lit by the sun.
pub(super) fn wall_rgb(p: &Pillar, wx: f64, wy: f64, z: f64) -> [f32; 3] {
    let ang = wy.atan2(wx);
    let n = [ang.cos(), ang.sin(), 0.0];
    let shade = lambert(n);
    let arc = (ang + PI) * p.r;
    let streak = value(p.seed, arc * 2.5, z * 0.3);
    let strata = value(p.seed ^ 0x57, arc * 0.4, z * 3.0);
    let grain = value(p.seed ^ 0x58, arc * 12.0, z * 12.0);
    let moss = smoothstep(0.6, 0.7, value(p.seed ^ 0x59, arc * 1.2, z * 1.2));
    let k = shade
        * (0.45 + 0.45 * streak + 0.3 * strata)
        * (0.85 + 0.3 * grain)
        * (0.7 + 0.3 * (z / p.h));
    let c = scale3(lerp3([182.0, 170.0, 148.0], [70.0, 96.0, 52.0], moss), k);
    [c[0] as f32, c[1] as f32, c[2] as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mountain_terrain_stays_within_its_bounds_and_slope() {
        for i in 0..4000 {
            let (x, y) = (f64::from(i) * 0.37 - 700.0, f64::from(i % 97) * 1.9 - 90.0);
            let h = mountain_height(3, x, y);
            assert!(h.abs() <= MOUNTAIN_AMP, "h({x}, {y}) = {h}");
            let g = (mountain_height(3, x + 0.01, y) - h)
                .hypot(mountain_height(3, x, y + 0.01) - h)
                / 0.01;
            assert!(
                g * 1.25 < 1.0,
                "slope {g} at ({x}, {y}) breaks the single-hit guarantee"
            );
        }
    }
}
