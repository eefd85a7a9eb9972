//! Environments, weather and the renderer of downward camera frames.
//!
//! Every environment is a surface over the world plane: a colour (already lit by a sun from the
//! west-south-west at 50° elevation) and a height. The renderer casts one ray per pixel from the
//! camera, finds where it first meets the surface (planar ground, a height field, or pillars with
//! vertical walls), and then applies, in this order, the sun brightness, fog and sensor noise:
//!
//! - **fog**: Koschmieder's law on the optical path length `L` of the ray (metres),
//!   `I = J · t + A · (1 - t)`, `t = exp(-β L)`, with the airlight `A` a light grey scaled by
//!   the sun. The fog level sets the visibility `V = 25 m · (0.05 / fog)²` and
//!   `β = ln(50) / V ≈ 62.6 · fog²` per metre (see [`Weather::visibility_m`]). Straight down
//!   from 12 m (`L` = 12 m at the image centre, ≈ 19 m in the corners) `fog = 0.01`
//!   (V ≈ 625 m) keeps ≈ 93 % of the contrast, `0.02` (156 m) ≈ 74 %, `0.03` (69 m) ≈ 51 %,
//!   `0.05` (25 m, dense fog) ≈ 15 % at the centre and 4 % in the corners: the paper's range
//!   runs from no visible effect to almost no matched features;
//! - **sun**: a brightness factor on the lit colour (1 = nominal daylight);
//! - **noise**: zero-mean sensor noise with the given standard deviation in 8-bit levels,
//!   independent per pixel and channel, deterministic for (seed, pose).
//!
//! The surface colours are baked lazily into tiles of 256×256 texels of 4 cm, cached in the
//! renderer (shared between threads); a frame then costs one bilinear lookup per pixel for planar
//! scenes, a few for the height field.

use std::collections::HashMap;
use std::f64::consts::PI;
use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::{Arc, RwLock};

use serde::{Deserialize, Serialize};

use crate::camera::{Camera, CameraError, Pose};
use crate::image::{Image, ImageError};
use crate::noise::{fbm, hash2, mix, unit, value};

/// Texel size of the baked tiles, metres.
const TEXEL: f64 = 0.04;
/// Texels per tile side (a tile stores one more sample per side for bilinear lookups).
const TILE_N: usize = 256;
const TILE_S: usize = TILE_N + 1;
/// Tiles kept before the cache is emptied.
const CACHE_TILES: usize = 160;
/// Tiles one frame may need (about 200 MB of texels; at 640x480 and 90 degrees this allows an
/// altitude of about 150 m). Higher cameras are refused instead of baking gigabytes.
const MAX_FRAME_TILES: usize = 1024;

/// The fog level the scale is anchored at (the top of the paper's range) ...
const DENSE_FOG_LEVEL: f64 = 0.05;
/// ... and its visibility, metres (dense fog: under 50 m).
const DENSE_FOG_VISIBILITY_M: f64 = 25.0;
/// `-ln(0.02)`: Koschmieder's visibility is where 2 % of the contrast is left.
const KOSCHMIEDER_LN: f64 = 3.912_023_005_428_146;

/// Unit vector towards the sun (west-south-west, 50° elevation).
const SUN: [f64; 3] = [-0.5908, -0.2532, 0.766];

/// Mountains: terrain heights lie in [-MOUNTAIN_AMP, MOUNTAIN_AMP] metres.
const MOUNTAIN_AMP: f64 = 3.2;
/// Karst: pillar grid spacing, radii and heights (metres).
const KARST_CELL: f64 = 10.0;
const KARST_R: (f64, f64) = (2.0, 3.6);
const KARST_H: (f64, f64) = (3.0, 6.0);

/// Which world the camera looks at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Environment {
    /// A planar suburb: streets with markings, sidewalks, houses with pitched roofs, lawns, trees
    /// (after AirSim's `AirSimNH`).
    Neighborhood,
    /// A height field with real relief (±3.2 m around the datum), grass low, rock on steep
    /// slopes, snow high (after `LandscapeMountains`).
    Mountains,
    /// Tall limestone pillars (3–6 m, vertical walls, vegetated tops) over a forest canopy at
    /// the datum (after `ZhangJiajie`).
    Karst,
    /// A ground plane textured from an orthophoto (north up, centred on the world origin,
    /// mirrored beyond its edges).
    Image {
        /// The photo file.
        path: PathBuf,
        /// Ground size of one photo pixel, metres.
        metres_per_pixel: f64,
    },
}

impl Environment {
    /// The name used on the command line and in scenario files.
    pub fn name(&self) -> &'static str {
        match self {
            Environment::Neighborhood => "neighborhood",
            Environment::Mountains => "mountains",
            Environment::Karst => "karst",
            Environment::Image { .. } => "image",
        }
    }

    /// The three procedural environments.
    pub fn procedural() -> [Environment; 3] {
        [
            Environment::Neighborhood,
            Environment::Mountains,
            Environment::Karst,
        ]
    }
}

impl fmt::Display for Environment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Environment::Image {
                path,
                metres_per_pixel,
            } => {
                write!(f, "image({}, {metres_per_pixel} m/px)", path.display())
            }
            other => f.write_str(other.name()),
        }
    }
}

/// A procedural environment name was not recognised.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "unknown environment `{given}`: expected neighborhood, mountains or karst (an image needs a path)"
)]
pub struct ParseEnvironmentError {
    /// What was given.
    pub given: String,
}

impl FromStr for Environment {
    type Err = ParseEnvironmentError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "neighborhood" => Ok(Environment::Neighborhood),
            "mountains" => Ok(Environment::Mountains),
            "karst" => Ok(Environment::Karst),
            _ => Err(ParseEnvironmentError {
                given: s.to_string(),
            }),
        }
    }
}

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

/// Why a frame could not be rendered or a renderer built.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The camera is invalid.
    #[error("invalid camera")]
    Camera(#[source] CameraError),
    /// The pose is invalid.
    #[error("invalid pose")]
    Pose(#[source] CameraError),
    /// A weather field is out of range.
    #[error("weather `{field}` = {value} is out of range: expected {min}..={max}")]
    Weather {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// Smallest valid value.
        min: f64,
        /// Largest valid value.
        max: f64,
    },
    /// The output buffer does not fit the camera.
    #[error("output buffer has {len} bytes, a {width}x{height} RGB frame needs {expected}")]
    BufferSize {
        /// Camera width.
        width: u32,
        /// Camera height.
        height: u32,
        /// Bytes given.
        len: usize,
        /// Bytes needed.
        expected: usize,
    },
    /// The orthophoto of an `image` environment could not be read.
    #[error("cannot load the orthophoto of the image environment")]
    Orthophoto(#[source] ImageError),
    /// `metres_per_pixel` of an `image` environment is not a positive finite number.
    #[error("image environment {}: metres_per_pixel = {value} is invalid: expected a positive number", path.display())]
    MetresPerPixel {
        /// The photo.
        path: PathBuf,
        /// The rejected value.
        value: f64,
    },
    /// The frame sees more ground than the renderer bakes for one frame (the camera is too high
    /// or its field of view too wide for the baked texture's resolution).
    #[error(
        "camera at altitude {altitude} m sees a {width:.0} m x {height:.0} m footprint ({tiles} tiles of {side} m): at most {max} tiles are baked per frame; lower the altitude or the field of view"
    )]
    FootprintTooLarge {
        /// Camera altitude.
        altitude: f64,
        /// Footprint east-west extent, metres.
        width: f64,
        /// Footprint north-south extent, metres.
        height: f64,
        /// Tiles the footprint needs.
        tiles: usize,
        /// Tile side, metres.
        side: f64,
        /// The limit.
        max: usize,
    },
    /// The camera is at or below the surface it should look down at.
    #[error("camera at altitude {altitude} m is not above the surface ({surface} m) at ({x}, {y})")]
    BelowSurface {
        /// East.
        x: f64,
        /// North.
        y: f64,
        /// Camera altitude.
        altitude: f64,
        /// Highest surface under the camera.
        surface: f64,
    },
}

/// One baked tile: lit colours (and heights for the height field, pillar-top colours for karst).
struct Tile {
    rgb: Vec<[u8; 3]>,
    height: Vec<f32>,
    top: Vec<[u8; 3]>,
}

/// A pillar of the karst environment.
#[derive(Debug, Clone, Copy)]
struct Pillar {
    x: f64,
    y: f64,
    r: f64,
    h: f64,
    seed: u64,
}

enum Kind {
    Neighborhood,
    Mountains,
    Karst,
    Photo { image: Image, mpp: f64 },
}

/// Renders frames of one environment, deterministic for its seed. Build it once and reuse it:
/// it caches the baked ground tiles. It is `Send + Sync`; rendering takes `&self`.
pub struct Renderer {
    environment: Environment,
    seed: u64,
    kind: Kind,
    tiles: RwLock<HashMap<(i64, i64), Arc<Tile>>>,
}

impl fmt::Debug for Renderer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Renderer")
            .field("environment", &self.environment)
            .field("seed", &self.seed)
            .finish()
    }
}

impl Renderer {
    /// A renderer of `environment` for `seed` (the seed fixes the layout and the sensor noise).
    pub fn new(environment: &Environment, seed: u64) -> Result<Renderer, RenderError> {
        let kind = match environment {
            Environment::Neighborhood => Kind::Neighborhood,
            Environment::Mountains => Kind::Mountains,
            Environment::Karst => Kind::Karst,
            Environment::Image {
                path,
                metres_per_pixel,
            } => {
                if !(metres_per_pixel.is_finite() && *metres_per_pixel > 0.0) {
                    return Err(RenderError::MetresPerPixel {
                        path: path.clone(),
                        value: *metres_per_pixel,
                    });
                }
                let image = Image::load(path).map_err(RenderError::Orthophoto)?;
                Kind::Photo {
                    image,
                    mpp: *metres_per_pixel,
                }
            }
        };
        Ok(Renderer {
            environment: environment.clone(),
            seed,
            kind,
            tiles: RwLock::new(HashMap::new()),
        })
    }

    /// The environment rendered.
    pub fn environment(&self) -> &Environment {
        &self.environment
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Whether the surface has relief (is not the plane `z = 0`).
    pub fn has_relief(&self) -> bool {
        matches!(self.kind, Kind::Mountains | Kind::Karst)
    }

    /// Height of the surface at `(x, y)`: the terrain, the top of a pillar, or 0.
    pub fn surface_height(&self, x: f64, y: f64) -> f64 {
        match &self.kind {
            Kind::Mountains => mountain_height(self.seed, x, y),
            Kind::Karst => {
                let mut top: f64 = 0.0;
                for p in
                    self.pillars_near(x - KARST_R.1, y - KARST_R.1, x + KARST_R.1, y + KARST_R.1)
                {
                    if (x - p.x).hypot(y - p.y) <= p.r {
                        top = top.max(p.h);
                    }
                }
                top
            }
            _ => 0.0,
        }
    }

    /// The altitude the pipeline should be given for a camera at `pose`: its height above the
    /// ground it sees. For the planar environments and karst (whose forest floor is the datum)
    /// this is `pose.altitude`; for the mountains it is the altitude above the mean terrain
    /// height over the central half of the view (what a downward laser altimeter averaged over
    /// the view, or a barometric altitude minus a terrain map, reports).
    pub fn altitude_above_ground(&self, camera: &Camera, pose: &Pose) -> f64 {
        match self.kind {
            Kind::Mountains => {
                let (w, h) = (f64::from(camera.width), f64::from(camera.height));
                let mut sum = 0.0;
                let n = 9;
                for i in 0..n {
                    for j in 0..n {
                        let u = w * (0.25 + 0.5 * f64::from(i) / f64::from(n - 1));
                        let v = h * (0.25 + 0.5 * f64::from(j) / f64::from(n - 1));
                        let (ox, oy) = camera.ray_offset(pose, u, v);
                        sum += mountain_height(
                            self.seed,
                            pose.x + pose.altitude * ox,
                            pose.y + pose.altitude * oy,
                        );
                    }
                }
                pose.altitude - sum / f64::from(n * n)
            }
            _ => pose.altitude,
        }
    }

    /// Renders the frame seen from `pose` into `out` (RGB8, row-major, `camera.rgb_len()` bytes),
    /// e.g. straight into a shared-memory sample.
    pub fn render_into(
        &self,
        camera: &Camera,
        pose: &Pose,
        weather: &Weather,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        camera.validate().map_err(RenderError::Camera)?;
        pose.validate().map_err(RenderError::Pose)?;
        weather.validate()?;
        let expected = camera.rgb_len();
        if out.len() != expected {
            return Err(RenderError::BufferSize {
                width: camera.width,
                height: camera.height,
                len: out.len(),
                expected,
            });
        }
        let (z_lo, z_hi) = match self.kind {
            Kind::Mountains => (-MOUNTAIN_AMP, MOUNTAIN_AMP),
            Kind::Karst => (0.0, KARST_H.1),
            _ => (0.0, 0.0),
        };
        let surface = self.surface_height(pose.x, pose.y);
        if pose.altitude <= z_hi.max(surface) + 0.5 {
            return Err(RenderError::BelowSurface {
                x: pose.x,
                y: pose.y,
                altitude: pose.altitude,
                surface: z_hi.max(surface),
            });
        }
        let ctx = FrameCtx::new(camera, pose, weather, self.seed);
        match &self.kind {
            Kind::Photo { image, mpp } => {
                let photo = PhotoSampler::new(image);
                let (w, h) = (f64::from(image.width()), f64::from(image.height()));
                let mut map =
                    ctx.ground_affine(1.0 / mpp, w / 2.0 - 0.5, -1.0 / mpp, h / 2.0 - 0.5);
                // The mirrored photo repeats every 2w x 2h pixels: keep the coordinates small.
                map.x0 = map.x0.rem_euclid(2.0 * w);
                map.y0 = map.y0.rem_euclid(2.0 * h);
                render_planar(&ctx, out, map, |gx, gy| photo.sample(gx, gy));
            }
            _ => {
                let (x0, y0, x1, y1) = ctx.footprint(z_lo, z_hi);
                let side = TILE_N as f64 * TEXEL;
                let tiles = (((x1 / side).floor() - (x0 / side).floor() + 1.0)
                    * ((y1 / side).floor() - (y0 / side).floor() + 1.0))
                    as usize;
                if tiles > MAX_FRAME_TILES {
                    return Err(RenderError::FootprintTooLarge {
                        altitude: pose.altitude,
                        width: x1 - x0,
                        height: y1 - y0,
                        tiles,
                        side,
                        max: MAX_FRAME_TILES,
                    });
                }
                let view = self.tile_view(x0, y0, x1, y1);
                match self.kind {
                    Kind::Mountains => render_height_field(&ctx, out, &view, z_lo, z_hi),
                    Kind::Karst => {
                        let pillars = self.pillars_near(
                            x0 - KARST_R.1,
                            y0 - KARST_R.1,
                            x1 + KARST_R.1,
                            y1 + KARST_R.1,
                        );
                        render_karst(&ctx, out, &view, &pillars);
                    }
                    _ => {
                        let map = ctx.ground_affine(
                            1.0 / TEXEL,
                            -((view.tx0 * TILE_N as i64) as f64),
                            1.0 / TEXEL,
                            -((view.ty0 * TILE_N as i64) as f64),
                        );
                        render_planar(&ctx, out, map, |gx, gy| view.rgb_fixed(gx, gy));
                    }
                }
            }
        }
        Ok(())
    }

    /// Renders the frame seen from `pose` into a new image.
    pub fn render(
        &self,
        camera: &Camera,
        pose: &Pose,
        weather: &Weather,
    ) -> Result<Image, RenderError> {
        let mut img = Image::new(camera.width, camera.height);
        self.render_into(camera, pose, weather, img.data_mut())?;
        Ok(img)
    }

    /// Tiles covering the world rectangle, baked if missing.
    fn tile_view(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> TileView {
        let side = TILE_N as f64 * TEXEL;
        let (tx0, ty0) = ((x0 / side).floor() as i64, (y0 / side).floor() as i64);
        let (tx1, ty1) = ((x1 / side).floor() as i64, (y1 / side).floor() as i64);
        let (nx, ny) = ((tx1 - tx0 + 1) as usize, (ty1 - ty0 + 1) as usize);
        let mut tiles = Vec::with_capacity(nx * ny);
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                tiles.push(self.tile(tx, ty));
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

    fn tile(&self, tx: i64, ty: i64) -> Arc<Tile> {
        if let Ok(map) = self.tiles.read()
            && let Some(t) = map.get(&(tx, ty))
        {
            return Arc::clone(t);
        }
        let tile = Arc::new(self.bake(tx, ty));
        if let Ok(mut map) = self.tiles.write() {
            if map.len() >= CACHE_TILES {
                map.clear();
            }
            map.insert((tx, ty), Arc::clone(&tile));
        }
        tile
    }

    fn bake(&self, tx: i64, ty: i64) -> Tile {
        let n = TILE_S * TILE_S;
        let mut tile = Tile {
            rgb: Vec::with_capacity(n),
            height: Vec::new(),
            top: Vec::new(),
        };
        let base_x = tx as f64 * TILE_N as f64 * TEXEL;
        let base_y = ty as f64 * TILE_N as f64 * TEXEL;
        let seed = self.seed;
        match self.kind {
            Kind::Mountains => tile.height.reserve(n),
            Kind::Karst => tile.top.reserve(n),
            _ => {}
        }
        for j in 0..TILE_S {
            let y = base_y + j as f64 * TEXEL;
            for i in 0..TILE_S {
                let x = base_x + i as f64 * TEXEL;
                match self.kind {
                    Kind::Neighborhood => tile.rgb.push(to_u8(neighborhood_rgb(seed, x, y))),
                    Kind::Mountains => {
                        let (rgb, h) = mountain_rgb(seed, x, y);
                        tile.rgb.push(to_u8(rgb));
                        tile.height.push(h as f32);
                    }
                    Kind::Karst => {
                        tile.rgb.push(to_u8(forest_rgb(seed, x, y)));
                        tile.top.push(to_u8(pillar_top_rgb(seed, x, y)));
                    }
                    Kind::Photo { .. } => tile.rgb.push([0, 0, 0]),
                }
            }
        }
        tile
    }

    /// Pillars whose centres lie in cells touching the rectangle.
    fn pillars_near(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<Pillar> {
        let mut out = Vec::new();
        let (cx0, cy0) = (
            (x0 / KARST_CELL).floor() as i64,
            (y0 / KARST_CELL).floor() as i64,
        );
        let (cx1, cy1) = (
            (x1 / KARST_CELL).floor() as i64,
            (y1 / KARST_CELL).floor() as i64,
        );
        for cy in cy0..=cy1 {
            for cx in cx0..=cx1 {
                if let Some(p) = karst_pillar(self.seed, cx, cy) {
                    out.push(p);
                }
            }
        }
        out
    }
}

/// Per-frame constants.
struct FrameCtx {
    width: usize,
    height: usize,
    px: f64,
    py: f64,
    alt: f64,
    fwd: (f64, f64),
    right: (f64, f64),
    sun: f32,
    beta: f64,
    airlight: [f32; 3],
    noise_scale: f32,
    noise_key: u64,
    /// `s = (u - cx) / focal` per column.
    cols: Vec<f64>,
    /// `f = -(v - cy) / focal` per row.
    rows: Vec<f64>,
    /// `1 / focal`: the step of `s` from one column to the next.
    inv_focal: f64,
}

impl FrameCtx {
    fn new(camera: &Camera, pose: &Pose, weather: &Weather, seed: u64) -> FrameCtx {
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
        }
    }

    /// Horizontal offset per metre of descent of the ray through pixel (u, v).
    #[inline]
    fn ray(&self, u: usize, v: usize) -> (f64, f64) {
        let (s, f) = (self.cols[u], self.rows[v]);
        (
            f * self.fwd.0 + s * self.right.0,
            f * self.fwd.1 + s * self.right.1,
        )
    }

    /// World bounding box of the surface seen, for heights in [z_lo, z_hi].
    fn footprint(&self, z_lo: f64, z_hi: f64) -> (f64, f64, f64, f64) {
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
    fn shade(&self, out: &mut [u8], index: usize, rgb: [f32; 3], path: f64) {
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
    fn shade_px(&self, px: &mut [u8], index: usize, rgb: [f32; 3], t: f32) {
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
    fn ground_affine(&self, kx: f64, ox: f64, ky: f64, oy: f64) -> Affine {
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
struct Affine {
    x0: f64,
    xf: f64,
    xs: f64,
    y0: f64,
    yf: f64,
    ys: f64,
}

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

/// The baked tiles of one frame's footprint.
struct TileView {
    tx0: i64,
    ty0: i64,
    nx: usize,
    ny: usize,
    tiles: Vec<Arc<Tile>>,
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
    fn rgb(&self, x: f64, y: f64) -> [f32; 3] {
        let (t, i, j, fx, fy) = self.locate(x, y);
        bilinear_rgb(&t.rgb, i, j, fx, fy)
    }

    /// Bilinear colour at fixed-point texel coordinates of the view (clamped to it).
    #[inline(always)]
    fn rgb_fixed(&self, gx: i64, gy: i64) -> [f32; 3] {
        let (t, i, j, fx, fy) = self.locate_fixed(gx, gy);
        bilinear_rgb(&t.rgb, i, j, fx, fy)
    }

    #[inline]
    fn top(&self, x: f64, y: f64) -> [f32; 3] {
        let (t, i, j, fx, fy) = self.locate(x, y);
        bilinear_rgb(&t.top, i, j, fx, fy)
    }

    #[inline]
    fn height(&self, x: f64, y: f64) -> f64 {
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
fn to_fixed(g: f64) -> i64 {
    (g * FIX) as i64
}

/// The integer part (floor) and the fraction of a fixed-point coordinate.
#[inline(always)]
fn split_fixed(g: i64) -> (i64, f32) {
    (g >> 32, (g as u32) as f32 * (1.0 / FIX as f32))
}

/// The plane `z = 0`: the grid coordinates of the ground point are affine along a row, so they
/// are stepped in fixed point; the fog transmission comes from a per-frame table.
fn render_planar(
    ctx: &FrameCtx,
    out: &mut [u8],
    map: Affine,
    sample: impl Fn(i64, i64) -> [f32; 3],
) {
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

/// The terrain slope is bounded (see `mountain_height`) so that along every ray of a camera
/// with a field of view under ~100° the height above the surface decreases monotonically: the
/// first hit is the only hit, found by a fixed-point iteration started at the neighbour's height.
fn render_height_field(ctx: &FrameCtx, out: &mut [u8], view: &TileView, z_lo: f64, z_hi: f64) {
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

fn render_karst(ctx: &FrameCtx, out: &mut [u8], view: &TileView, pillars: &[Pillar]) {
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

struct PhotoSampler<'a> {
    data: &'a [u8],
    w: i64,
    h: i64,
}

impl<'a> PhotoSampler<'a> {
    fn new(image: &'a Image) -> PhotoSampler<'a> {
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
    fn sample(&self, gx: i64, gy: i64) -> [f32; 3] {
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

fn to_u8(rgb: [f64; 3]) -> [u8; 3] {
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

fn neighborhood_rgb(seed: u64, x: f64, y: f64) -> [f64; 3] {
    let (bx, by) = ((x / BLOCK).floor(), (y / BLOCK).floor());
    let (lx, ly) = (x - bx * BLOCK, y - by * BLOCK);
    // Distance to the nearest road centre line (roads run along the block edges).
    let dxr = lx.min(BLOCK - lx);
    let dyr = ly.min(BLOCK - ly);
    let grain = value(seed ^ 0xA5, x * 9.0, y * 9.0);
    if dxr < ROAD_HALF || dyr < ROAD_HALF {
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
        return [c, c, c * 1.02];
    }
    if dxr < ROAD_HALF + WALK || dyr < ROAD_HALF + WALK {
        // Sidewalk with slab joints.
        let joint = (x.rem_euclid(1.5) < 0.05) || (y.rem_euclid(1.5) < 0.05);
        let c = if joint { 120.0 } else { 168.0 + 18.0 * grain };
        return [c, c * 0.98, c * 0.94];
    }
    // Inside the block: 2x2 lots.
    let inner = BLOCK / 2.0;
    let (lot_x, lot_y) = ((lx / inner).floor(), (ly / inner).floor());
    let lot_id = hash2(
        seed ^ 0x107,
        (bx as i64) * 2 + lot_x as i64,
        (by as i64) * 2 + lot_y as i64,
    );
    let (ox, oy) = (lx - lot_x * inner, ly - lot_y * inner); // 0..inner within the lot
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
            return scale3(base, k);
        }
    }
    // The house.
    let hw = 8.0 + 5.0 * unit(mix(lot_id ^ 1));
    let hd = 7.0 + 4.0 * unit(mix(lot_id ^ 2));
    let hcx = inner / 2.0 + 2.0 * (unit(mix(lot_id ^ 3)) - 0.5);
    let hcy = inner / 2.0 + 2.0 * (unit(mix(lot_id ^ 4)) - 0.5);
    let (rx, ry) = (ox - hcx, oy - hcy);
    if rx.abs() < hw / 2.0 && ry.abs() < hd / 2.0 {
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
        return scale3(roof, lit * shingle * edge * (0.9 + 0.2 * grain));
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

// ---------------------------------------------------------------------------------------------
// Mountains

/// Terrain height in metres, within ±MOUNTAIN_AMP. Octave wavelengths 40, 20, 10, 5 m with
/// amplitudes chosen so the slope stays below ~0.6 (value noise's gradient ≤ 1.5 per lattice
/// unit): with |ray offset| ≤ 1.25 (90° × 74° view) the ray-height function is a contraction.
pub(crate) fn mountain_height(seed: u64, x: f64, y: f64) -> f64 {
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

fn mountain_rgb(seed: u64, x: f64, y: f64) -> ([f64; 3], f64) {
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

fn karst_pillar(seed: u64, cx: i64, cy: i64) -> Option<Pillar> {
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
fn forest_rgb(seed: u64, x: f64, y: f64) -> [f64; 3] {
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
fn pillar_top_rgb(seed: u64, x: f64, y: f64) -> [f64; 3] {
    let shrub = fbm(seed ^ 0x70B, x, y, 1.2, 3, 0.55);
    let fine = value(seed ^ 0x70C, x * 8.0, y * 8.0);
    let rock = smoothstep(0.62, 0.7, shrub);
    let c = lerp3([70.0, 112.0, 52.0], [170.0, 160.0, 140.0], rock);
    scale3(c, (0.7 + 0.5 * shrub) * (0.85 + 0.3 * fine))
}

/// Limestone walls: vertical streaks and strata, lit by the sun.
fn wall_rgb(p: &Pillar, wx: f64, wy: f64, z: f64) -> [f32; 3] {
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

    fn std_dev(img: &Image) -> f64 {
        let g = img.view().to_gray();
        let mean = g.iter().map(|&v| f64::from(v)).sum::<f64>() / g.len() as f64;
        (g.iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / g.len() as f64)
            .sqrt()
    }

    #[test]
    fn rendering_is_deterministic_for_a_seed_and_differs_between_seeds() {
        let cam = Camera::new(160, 120, 90.0).expect("camera");
        let pose = Pose::new(3.0, 4.0, 12.0, 0.3);
        for env in Environment::procedural() {
            let a = Renderer::new(&env, 7)
                .expect("renderer")
                .render(&cam, &pose, &Weather::default())
                .expect("render");
            let b = Renderer::new(&env, 7)
                .expect("renderer")
                .render(&cam, &pose, &Weather::default())
                .expect("render");
            let c = Renderer::new(&env, 8)
                .expect("renderer")
                .render(&cam, &pose, &Weather::default())
                .expect("render");
            assert_eq!(a, b, "{env}");
            assert_ne!(a, c, "{env}");
        }
    }

    #[test]
    fn a_camera_too_high_for_the_baked_texture_is_an_error_not_a_huge_bake() {
        let camera = Camera::new(160, 120, 90.0).expect("camera");
        for env in Environment::procedural() {
            let renderer = Renderer::new(&env, 7).expect("renderer");
            let high = Pose::new(0.0, 0.0, 2000.0, 0.0);
            match renderer.render(&camera, &high, &Weather::default()) {
                Err(RenderError::FootprintTooLarge { tiles, max, .. }) => assert!(tiles > max),
                other => panic!("{env}: expected FootprintTooLarge, got {:?}", other.err()),
            }
            let usual = Pose::new(0.0, 0.0, 15.0, 0.0);
            assert!(
                renderer
                    .render(&camera, &usual, &Weather::default())
                    .is_ok()
            );
        }
    }

    #[test]
    fn fog_reduces_contrast_monotonically() {
        let cam = Camera::new(160, 120, 90.0).expect("camera");
        let pose = Pose::new(0.0, 0.0, 12.0, 0.0);
        for env in Environment::procedural() {
            let r = Renderer::new(&env, 1).expect("renderer");
            let mut last = f64::MAX;
            for fog in [0.0, 0.01, 0.02, 0.05] {
                let w = Weather {
                    fog,
                    sun: 1.0,
                    noise: 0.0,
                };
                let s = std_dev(&r.render(&cam, &pose, &w).expect("render"));
                assert!(
                    s < last,
                    "{env}: contrast {s} at fog {fog} is not below {last}"
                );
                last = s;
            }
        }
    }

    #[test]
    fn a_wrong_buffer_or_weather_or_a_camera_inside_a_pillar_is_an_error() {
        let cam = Camera::new(64, 48, 90.0).expect("camera");
        let r = Renderer::new(&Environment::Neighborhood, 1).expect("renderer");
        let mut small = vec![0u8; 10];
        let err = r.render_into(
            &cam,
            &Pose::new(0.0, 0.0, 10.0, 0.0),
            &Weather::default(),
            &mut small,
        );
        assert!(matches!(err, Err(RenderError::BufferSize { .. })));
        let err = r.render(
            &cam,
            &Pose::new(0.0, 0.0, 10.0, 0.0),
            &Weather::with_fog(-0.1),
        );
        assert!(matches!(
            err,
            Err(RenderError::Weather { field: "fog", .. })
        ));
        let karst = Renderer::new(&Environment::Karst, 1).expect("renderer");
        let err = karst.render(&cam, &Pose::new(0.0, 0.0, 4.0, 0.0), &Weather::default());
        assert!(matches!(err, Err(RenderError::BelowSurface { .. })));
    }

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

    /// The planar frame computed the direct way: one ray per pixel, world coordinates, the
    /// exact fog transmission `exp(-β L)`.
    fn planar_reference(r: &Renderer, cam: &Camera, pose: &Pose, weather: &Weather) -> Vec<u8> {
        let ctx = FrameCtx::new(cam, pose, weather, r.seed);
        let mut out = vec![0u8; cam.rgb_len()];
        let (x0, y0, x1, y1) = ctx.footprint(0.0, 0.0);
        let view = r.tile_view(x0, y0, x1, y1);
        for v in 0..ctx.height {
            for u in 0..ctx.width {
                let d = ctx.ray(u, v);
                let (x, y) = (ctx.px + ctx.alt * d.0, ctx.py + ctx.alt * d.1);
                let rgb = match &r.kind {
                    Kind::Photo { image, mpp } => {
                        let (w, h) = (f64::from(image.width()), f64::from(image.height()));
                        let (gx, gy) = (x / mpp + w / 2.0 - 0.5, h / 2.0 - y / mpp - 0.5);
                        PhotoSampler::new(image).sample(to_fixed(gx), to_fixed(gy))
                    }
                    _ => view.rgb(x, y),
                };
                let path = ctx.alt * (1.0 + d.0 * d.0 + d.1 * d.1).sqrt();
                ctx.shade(&mut out, v * ctx.width + u, rgb, path);
            }
        }
        out
    }

    #[test]
    fn the_fast_planar_renderer_matches_one_ray_per_pixel_within_one_level() {
        let cam = Camera::new(160, 120, 90.0).expect("camera");
        let photo = Environment::Image {
            path: PathBuf::from("/usr/share/doc/opencv-doc/examples/data/aero1.jpg"),
            metres_per_pixel: 0.08,
        };
        for env in [Environment::Neighborhood, photo] {
            let r = Renderer::new(&env, 3).expect("renderer (aero1.jpg from opencv-doc)");
            for (pose, fog) in [
                (Pose::new(3.0, -4.0, 12.0, 0.3), 0.0),
                (Pose::new(-70.0, 25.0, 9.0, -2.4), 0.02),
                (Pose::new(140.0, 90.0, 30.0, 1.0), 0.05),
            ] {
                let weather = Weather::with_fog(fog);
                let fast = r.render(&cam, &pose, &weather).expect("render");
                let slow = planar_reference(&r, &cam, &pose, &weather);
                let diff: Vec<u8> = fast
                    .data()
                    .iter()
                    .zip(&slow)
                    .map(|(a, b)| a.abs_diff(*b))
                    .collect();
                let max = diff.iter().copied().max().unwrap_or(0);
                let off = diff.iter().filter(|&&d| d > 0).count();
                assert!(
                    max <= 1,
                    "{env} {pose:?} fog {fog}: a value differs by {max}"
                );
                assert!(
                    off * 1000 <= diff.len(),
                    "{env} {pose:?} fog {fog}: {off} of {} values differ",
                    diff.len()
                );
            }
        }
    }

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

    #[test]
    fn a_missing_orthophoto_is_an_error_naming_the_file() {
        let env = Environment::Image {
            path: PathBuf::from("/nonexistent/photo.jpg"),
            metres_per_pixel: 0.1,
        };
        let err = Renderer::new(&env, 0).expect_err("missing file");
        let text = format!(
            "{err}: {}",
            std::error::Error::source(&err)
                .map(|s| s.to_string())
                .unwrap_or_default()
        );
        assert!(text.contains("/nonexistent/photo.jpg"), "{text}");
    }
}
