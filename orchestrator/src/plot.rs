//! What every figure of the orchestrator shares: the shipped font and [`PlotError`].

use plotters::style::FontStyle;
use std::path::PathBuf;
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
        /// The figure, as the paper or the README names it (`Fig. 4`, `the bench plot`).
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_font_registers() {
        register_font().expect("font");
    }
}
