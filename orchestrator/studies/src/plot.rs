//! What every figure of the orchestrator shares: the shipped font, [`PlotError`], and one
//! drawing written as PNG and SVG ([`Figure`], [`write_png_svg`]).

use plotters::coord::Shift;
use plotters::prelude::{BitMapBackend, DrawingArea, DrawingBackend, IntoDrawingArea, SVGBackend};
use plotters::style::FontStyle;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// DejaVu Sans, embedded once: plotters' `ab_glyph` backend has no system fonts.
const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Drawing a figure failed.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The shipped font could not be registered.
    #[error("the shipped font orchestrator/assets/DejaVuSans.ttf is not a valid font")]
    Font,
    /// Drawing or writing a file failed.
    #[error("cannot draw {path}: {message}")]
    Draw {
        /// The figure's file.
        path: PathBuf,
        /// What plotters said.
        message: String,
    },
    /// There is nothing to draw.
    #[error("cannot draw {figure}: {reason}")]
    NoData {
        /// The figure, as the paper or the guide names it (`Fig. 4`, `the bench plot`).
        figure: &'static str,
        /// What the data lacks.
        reason: String,
    },
}

/// Registers the shipped font as `sans-serif`, once per process.
pub fn register_font() -> Result<(), PlotError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

/// A figure that draws itself on any plotters backend (what plotters said when it fails).
pub trait Figure {
    /// Draws the figure on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Draws `fig` on `root` and writes it to `path`.
fn present<DB: DrawingBackend, F: Figure>(
    root: DrawingArea<DB, Shift>,
    fig: &F,
    path: &Path,
) -> Result<(), PlotError> {
    fig.draw(&root)
        .and_then(|()| root.present().map_err(|e| e.to_string()))
        .map_err(|message| PlotError::Draw {
            path: path.to_path_buf(),
            message,
        })
}

/// Draws `fig` once as `png` and once as `svg`, both `size` pixels, in the shipped font.
pub fn write_png_svg<F: Figure>(
    png: &Path,
    svg: &Path,
    size: (u32, u32),
    fig: &F,
) -> Result<(), PlotError> {
    register_font()?;
    present(BitMapBackend::new(png, size).into_drawing_area(), fig, png)?;
    present(SVGBackend::new(svg, size).into_drawing_area(), fig, svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_font_registers() {
        register_font().expect("font");
    }
}
