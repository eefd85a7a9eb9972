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
//!
//! Module layers, each using only those before it: `error`, `weather`, `environment`, `tiles`
//! (the baked texture), `textures` (the surfaces), `frame` (per-frame constants and shading),
//! `cast` (the ray casters), and this module (the [`Renderer`]).

mod cast;
mod environment;
mod error;
mod frame;
mod textures;
mod tiles;
mod weather;

use std::fmt;

use crate::attitude::Attitude;
use crate::camera::{Camera, Pose};
use crate::image::Image;

pub use environment::{Environment, ParseEnvironmentError};
pub use error::RenderError;
pub use weather::Weather;

use cast::{render_height_field, render_karst, render_planar};
use frame::FrameCtx;
use textures::{
    KARST_CELL, KARST_H, KARST_R, MOUNTAIN_AMP, PhotoSampler, Pillar, forest_rgb, karst_pillar,
    mountain_height, mountain_rgb, neighborhood_rgb, pillar_top_rgb, to_u8,
};
use tiles::{MAX_FRAME_TILES, TEXEL, TILE_N, TILE_S, Tile, TileCache, TileView};

/// The surface a renderer draws: its [`Environment`] with the orthophoto loaded.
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
    tiles: TileCache,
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
            tiles: TileCache::default(),
        })
    }

    /// The environment it renders.
    pub fn environment(&self) -> &Environment {
        &self.environment
    }

    /// The seed that fixes the layout and the sensor noise.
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
    /// e.g. straight into a shared-memory sample. The camera is level (looks straight down).
    pub fn render_into(
        &self,
        camera: &Camera,
        pose: &Pose,
        weather: &Weather,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        self.render_tilted_into(camera, pose, &Attitude::LEVEL, weather, out)
    }

    /// Renders the frame of a camera at `pose` tilted by `attitude` (roll and pitch of the body
    /// it is fixed to; see [`Attitude`]) into `out`. A level attitude renders exactly the
    /// pixels of [`Renderer::render_into`].
    pub fn render_tilted_into(
        &self,
        camera: &Camera,
        pose: &Pose,
        attitude: &Attitude,
        weather: &Weather,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        camera.validate().map_err(RenderError::Camera)?;
        pose.validate().map_err(RenderError::Pose)?;
        attitude.validate().map_err(RenderError::Attitude)?;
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
        let ctx = FrameCtx::tilted(camera, pose, attitude, weather, self.seed);
        if !ctx.looks_down() {
            return Err(RenderError::Attitude(crate::attitude::AttitudeError {
                field: if attitude.roll_rad.abs() >= attitude.pitch_rad.abs() {
                    "roll"
                } else {
                    "pitch"
                },
                value_deg: attitude
                    .roll_rad
                    .abs()
                    .max(attitude.pitch_rad.abs())
                    .to_degrees(),
            }));
        }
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
        self.render_tilted(camera, pose, &Attitude::LEVEL, weather)
    }

    /// Renders the frame of a camera at `pose` tilted by `attitude` into a new image.
    pub fn render_tilted(
        &self,
        camera: &Camera,
        pose: &Pose,
        attitude: &Attitude,
        weather: &Weather,
    ) -> Result<Image, RenderError> {
        let mut img = Image::new(camera.width, camera.height);
        self.render_tilted_into(camera, pose, attitude, weather, img.data_mut())?;
        Ok(img)
    }

    /// Tiles covering the world rectangle, baked if missing.
    fn tile_view(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> TileView {
        self.tiles
            .view((x0, y0, x1, y1), |tx, ty| self.bake(tx, ty))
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
#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::tiles::to_fixed;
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
