//! The baked texture: tiles of lit colours (and heights) cached per renderer, the view of the
//! tiles one frame needs, and the fixed-point texel coordinates the samplers step in. Uses no
//! other scene module (the caller bakes a missing tile).

use std::collections::HashMap;
use std::sync::{Arc, RwLock};

/// Texel size of the baked tiles, metres.
pub(super) const TEXEL: f64 = 0.04;
/// Texels per tile side (a tile stores one more sample per side for bilinear lookups).
pub(super) const TILE_N: usize = 256;
pub(super) const TILE_S: usize = TILE_N + 1;
/// Tiles kept before the cache is emptied.
const CACHE_TILES: usize = 160;
/// Tiles one frame may need (about 200 MB of texels; at 640x480 and 90 degrees this allows an
/// altitude of about 150 m). Higher cameras are refused instead of baking gigabytes.
pub(super) const MAX_FRAME_TILES: usize = 1024;

/// One baked tile: lit colours (and heights for the height field, pillar-top colours for karst).
pub(super) struct Tile {
    pub(super) rgb: Vec<[u8; 3]>,
    pub(super) height: Vec<f32>,
    pub(super) top: Vec<[u8; 3]>,
}

/// The tiles baked so far, shared between the threads that render with one renderer; emptied
/// when it holds `CACHE_TILES`.
#[derive(Default)]
pub(super) struct TileCache {
    tiles: RwLock<HashMap<(i64, i64), Arc<Tile>>>,
}

impl TileCache {
    /// Tiles covering the world rectangle, those missing baked by `bake(tx, ty)`.
    pub(super) fn view(
        &self,
        (x0, y0, x1, y1): (f64, f64, f64, f64),
        bake: impl Fn(i64, i64) -> Tile,
    ) -> TileView {
        let side = TILE_N as f64 * TEXEL;
        let (tx0, ty0) = ((x0 / side).floor() as i64, (y0 / side).floor() as i64);
        let (tx1, ty1) = ((x1 / side).floor() as i64, (y1 / side).floor() as i64);
        let (nx, ny) = ((tx1 - tx0 + 1) as usize, (ty1 - ty0 + 1) as usize);
        let mut tiles = Vec::with_capacity(nx * ny);
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                tiles.push(self.tile(tx, ty, &bake));
            }
        }
        TileView {
            tx0,
            ty0,
            nx,
            ny,
            tiles,
        }
    }

    fn tile(&self, tx: i64, ty: i64, bake: &impl Fn(i64, i64) -> Tile) -> Arc<Tile> {
        if let Ok(map) = self.tiles.read()
            && let Some(t) = map.get(&(tx, ty))
        {
            return Arc::clone(t);
        }
        let tile = Arc::new(bake(tx, ty));
        if let Ok(mut map) = self.tiles.write() {
            if map.len() >= CACHE_TILES {
                map.clear();
            }
            map.insert((tx, ty), Arc::clone(&tile));
        }
        tile
    }
}

/// The baked tiles of one frame's footprint.
pub(super) struct TileView {
    pub(super) tx0: i64,
    pub(super) ty0: i64,
    pub(super) nx: usize,
    pub(super) ny: usize,
    pub(super) tiles: Vec<Arc<Tile>>,
}

impl TileView {
    /// Tile and fractional texel coordinates of a world point (clamped to the view).
    #[inline]
    fn locate(&self, x: f64, y: f64) -> (&Tile, usize, usize, f32, f32) {
        let gx = x / TEXEL - (self.tx0 * TILE_N as i64) as f64;
        let gy = y / TEXEL - (self.ty0 * TILE_N as i64) as f64;
        self.locate_fixed(to_fixed(gx), to_fixed(gy))
    }

    /// The same for fixed-point texel coordinates of the view.
    #[inline(always)]
    fn locate_fixed(&self, gx: i64, gy: i64) -> (&Tile, usize, usize, f32, f32) {
        let max_x = ((self.nx * TILE_N) as i64) << 32;
        let max_y = ((self.ny * TILE_N) as i64) << 32;
        let (ix, fx) = split_fixed(gx.clamp(0, max_x - 1));
        let (iy, fy) = split_fixed(gy.clamp(0, max_y - 1));
        let (ix, iy) = (ix as usize, iy as usize);
        let (tx, ty) = (ix / TILE_N, iy / TILE_N);
        let tile = &self.tiles[ty * self.nx + tx];
        (tile, ix % TILE_N, iy % TILE_N, fx, fy)
    }

    #[inline]
    pub(super) fn rgb(&self, x: f64, y: f64) -> [f32; 3] {
        let (t, i, j, fx, fy) = self.locate(x, y);
        bilinear_rgb(&t.rgb, i, j, fx, fy)
    }

    /// Bilinear colour at fixed-point texel coordinates of the view (clamped to it).
    #[inline(always)]
    pub(super) fn rgb_fixed(&self, gx: i64, gy: i64) -> [f32; 3] {
        let (t, i, j, fx, fy) = self.locate_fixed(gx, gy);
        bilinear_rgb(&t.rgb, i, j, fx, fy)
    }

    #[inline]
    pub(super) fn top(&self, x: f64, y: f64) -> [f32; 3] {
        let (t, i, j, fx, fy) = self.locate(x, y);
        bilinear_rgb(&t.top, i, j, fx, fy)
    }

    #[inline]
    pub(super) fn height(&self, x: f64, y: f64) -> f64 {
        let (t, i, j, fx, fy) = self.locate(x, y);
        let k = j * TILE_S + i;
        let h = &t.height;
        let top = h[k] + (h[k + 1] - h[k]) * fx;
        let bottom = h[k + TILE_S] + (h[k + TILE_S + 1] - h[k + TILE_S]) * fx;
        f64::from(top + (bottom - top) * fy)
    }
}

#[inline]
fn bilinear_rgb(data: &[[u8; 3]], i: usize, j: usize, fx: f32, fy: f32) -> [f32; 3] {
    let k = j * TILE_S + i;
    let (a, b, c, d) = (data[k], data[k + 1], data[k + TILE_S], data[k + TILE_S + 1]);
    let mut out = [0.0; 3];
    for ch in 0..3 {
        let top = f32::from(a[ch]) + (f32::from(b[ch]) - f32::from(a[ch])) * fx;
        let bottom = f32::from(c[ch]) + (f32::from(d[ch]) - f32::from(c[ch])) * fx;
        out[ch] = top + (bottom - top) * fy;
    }
    out
}

/// Fixed-point grid coordinates: 32 integer and 32 fraction bits.
const FIX: f64 = 4_294_967_296.0;

/// `g` in fixed point (saturating far outside any grid; the samplers clamp or mirror).
#[inline]
pub(super) fn to_fixed(g: f64) -> i64 {
    (g * FIX) as i64
}

/// The integer part (floor) and the fraction of a fixed-point coordinate.
#[inline(always)]
pub(super) fn split_fixed(g: i64) -> (i64, f32) {
    (g >> 32, (g as u32) as f32 * (1.0 / FIX as f32))
}
