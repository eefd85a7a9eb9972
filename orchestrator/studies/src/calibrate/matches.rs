//! Fig. 5: the inlier feature matches of one fixed relative position, for each environment
//! (grid rows) and fog level (grid columns). Each tile is vision's [`vision::draw_matches`] image
//! (predecessor's frame left, follower's right, a line per inlier) at half size, or the two plain
//! frames when the estimate failed.

use crate::plot::{PlotError, register_font};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use vision::Image;

/// What one tile shows.
#[derive(Debug, Clone)]
pub struct MatchTile {
    /// The environment's name.
    pub env: String,
    /// Fog density per metre.
    pub fog: f64,
    /// Both frames side by side (with the matches drawn when there is an estimate).
    pub composite: Image,
    /// The estimate's outcome.
    pub outcome: TileOutcome,
}

/// The pipeline's outcome on a tile.
#[derive(Debug, Clone)]
pub enum TileOutcome {
    /// An estimate: its matches, inliers and the estimated distance.
    Estimated {
        /// Matches after the ratio test.
        matches: usize,
        /// Matches consistent with the fitted two-view model.
        inliers: usize,
        /// Estimated distance, metres.
        r_hat: f64,
    },
    /// No estimate.
    Failed {
        /// The pipeline's message.
        reason: String,
    },
}

const SCALE: u32 = 2;
const LABEL_H: u32 = 34;
const GAP: u32 = 10;
const HEADER_H: u32 = 56;

fn blit_half(buf: &mut [u8], stride_w: u32, x0: u32, y0: u32, img: &Image) {
    let (w, h) = (img.width() / SCALE, img.height() / SCALE);
    let src = img.data();
    let iw = img.width() as usize;
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0u32; 3];
            for dy in 0..SCALE {
                for dx in 0..SCALE {
                    let sx = (x * SCALE + dx) as usize;
                    let sy = (y * SCALE + dy) as usize;
                    let i = (sy * iw + sx) * 3;
                    for c in 0..3 {
                        acc[c] += u32::from(src[i + c]);
                    }
                }
            }
            let o = (((y0 + y) * stride_w + x0 + x) * 3) as usize;
            for c in 0..3 {
                buf[o + c] = (acc[c] / (SCALE * SCALE)) as u8;
            }
        }
    }
}

fn draw_overlay<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    tiles: &[MatchTile],
    envs: &[String],
    fogs: &[f64],
    tile_w: u32,
    tile_h: u32,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.draw(&Text::new(
        "Fig. 5 — inlier feature matches, one relative position (r = 6 m, θ = 30°)",
        (12, 6),
        ("sans-serif", 20).into_font(),
    ))
    .map_err(e)?;
    root.draw(&Text::new(
        "left: predecessor's frame, right: follower's frame (half size)",
        (12, 30),
        ("sans-serif", 16).into_font(),
    ))
    .map_err(e)?;
    for (ei, env) in envs.iter().enumerate() {
        for (fi, fog) in fogs.iter().enumerate() {
            let Some(t) = tiles.iter().find(|t| &t.env == env && t.fog == *fog) else {
                continue;
            };
            let x0 = GAP + fi as u32 * (tile_w + GAP);
            let y0 = HEADER_H + ei as u32 * (tile_h + LABEL_H + GAP);
            let (label, colour) = match &t.outcome {
                TileOutcome::Estimated {
                    matches,
                    inliers,
                    r_hat,
                    ..
                } => (
                    format!(
                        "{env}, fog {fog}: {inliers} inliers of {matches} matches, estimated r = {r_hat:.2} m"
                    ),
                    BLACK,
                ),
                TileOutcome::Failed { reason } => {
                    let mut r: String = reason.chars().take(48).collect();
                    if r.len() < reason.len() {
                        r.push('…');
                    }
                    (format!("{env}, fog {fog}: FAILED — {r}"), RED)
                }
            };
            let font = ("sans-serif", 17).into_font().color(&colour);
            root.draw(&Text::new(label, (x0 as i32 + 2, y0 as i32 + 8), font))
                .map_err(e)?;
        }
    }
    Ok(())
}

/// Draws Fig. 5 into `<base>.png` (PNG only: the tiles are photographs).
pub fn fig5(
    base: &Path,
    tiles: &[MatchTile],
    envs: &[String],
    fogs: &[f64],
) -> Result<PathBuf, PlotError> {
    register_font()?;
    let Some(first) = tiles.first() else {
        return Err(PlotError::NoData {
            figure: "Fig. 5",
            reason: "no tile".into(),
        });
    };
    let tile_w = first.composite.width() / SCALE;
    let tile_h = first.composite.height() / SCALE;
    let w = GAP + fogs.len() as u32 * (tile_w + GAP);
    let h = HEADER_H + envs.len() as u32 * (tile_h + LABEL_H + GAP);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    for (ei, env) in envs.iter().enumerate() {
        for (fi, fog) in fogs.iter().enumerate() {
            let Some(t) = tiles.iter().find(|t| &t.env == env && t.fog == *fog) else {
                continue;
            };
            if t.composite.width() / SCALE != tile_w || t.composite.height() / SCALE != tile_h {
                return Err(PlotError::NoData {
                    figure: "Fig. 5",
                    reason: "tiles of different sizes".into(),
                });
            }
            let x0 = GAP + fi as u32 * (tile_w + GAP);
            let y0 = HEADER_H + ei as u32 * (tile_h + LABEL_H + GAP) + LABEL_H;
            blit_half(&mut buf, w, x0, y0, &t.composite);
        }
    }
    let path = base.with_extension("png");
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        draw_overlay(&root, tiles, envs, fogs, tile_w, tile_h)
            .and_then(|()| root.present().map_err(|x| x.to_string()))
            .map_err(|message| PlotError::Draw {
                path: path.clone(),
                message,
            })?;
    }
    let img = Image::from_rgb(w, h, buf).map_err(|x| PlotError::Draw {
        path: path.clone(),
        message: x.to_string(),
    })?;
    img.save(&path).map_err(|x| PlotError::Draw {
        path: path.clone(),
        message: x.to_string(),
    })?;
    Ok(path)
}

/// The two frames side by side (`a` left), for a tile without an estimate.
pub fn side_by_side(a: &Image, b: &Image) -> Option<Image> {
    if a.height() != b.height() {
        return None;
    }
    let (wa, wb, h) = (a.width() as usize, b.width() as usize, a.height() as usize);
    let mut data = Vec::with_capacity((wa + wb) * h * 3);
    for y in 0..h {
        data.extend_from_slice(&a.data()[y * wa * 3..(y + 1) * wa * 3]);
        data.extend_from_slice(&b.data()[y * wb * 3..(y + 1) * wb * 3]);
    }
    Image::from_rgb((wa + wb) as u32, h as u32, data).ok()
}
