//! The tilt figure (`calib-fig6-tilt`), drawn as Fig. 6 is: perceived against true distance
//! with the 99 % and 90 % contract bounds, one column per tilt level and one row per pipeline
//! (level, IMU de-rotated).

use super::chart::DrawResult;
use super::chart::*;
use crate::calibrate::data::Row;
use crate::calibrate::infer::GroupSummary;
use crate::plot::PlotError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// The data of the tilt figure.
#[derive(Debug)]
pub struct FigTilt<'a> {
    /// `(tilt, mode, rows, summary)` per group.
    pub groups: Vec<(f64, &'a str, &'a [Row], &'a GroupSummary)>,
    /// Tilt levels (columns), degrees.
    pub tilts: Vec<f64>,
    /// Pipeline modes (rows): `level`, `imu`.
    pub modes: Vec<&'a str>,
    /// Annulus, metres.
    pub r_range: (f64, f64),
    /// The environment sampled.
    pub env: String,
    /// Its fog level.
    pub fog: f64,
}

impl Figure for FigTilt<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let body = with_header(
            root,
            &format!(
                "Contract vs tilt σ ({}, fog {}): top level pipeline, bottom IMU de-rotated; 99 % solid, 90 % dashed",
                self.env, self.fog
            ),
            20,
        )?;
        let areas = body.split_evenly((self.modes.len(), self.tilts.len()));
        let (_, r_max) = self.r_range;
        let xs = grid(0.0, r_max * 1.02, 300, false);
        for (mi, mode) in self.modes.iter().enumerate() {
            for (ti, tilt) in self.tilts.iter().enumerate() {
                let area = &areas[mi * self.tilts.len() + ti];
                let Some((_, _, rows, g)) = self
                    .groups
                    .iter()
                    .find(|(t, m, _, _)| t == tilt && m == mode)
                else {
                    continue;
                };
                let mode = if *mode == "imu" { "IMU" } else { "level" };
                radial_panel(area, &format!("{mode} σ {tilt}°"), rows, g, r_max, &xs)?;
            }
        }
        Ok(())
    }
}

/// Writes the tilt figure to `<base>.png` and `<base>.svg`.
pub fn fig_tilt(base: &Path, d: &FigTilt<'_>) -> Result<Vec<PathBuf>, PlotError> {
    if d.tilts.is_empty() || d.modes.is_empty() {
        return Err(PlotError::NoData {
            figure: "contract vs tilt",
            reason: "no tilt level".into(),
        });
    }
    let size = (
        (d.tilts.len() as u32 * 460).max(900),
        d.modes.len() as u32 * 400 + 50,
    );
    png_and_svg(base, size, d)
}
