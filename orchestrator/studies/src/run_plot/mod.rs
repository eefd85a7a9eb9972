//! `swarm plot`: the figure of one launched run, from its folder (`rounds.jsonl`,
//! `summary.json`): formation error, `z` per follower, consecutive distances against
//! `d_min`/`d_max` and the perception contract's verdicts, over rounds or simulated time,
//! written as `run.png` and `run.svg`.
//!
//! `read.rs` reads and validates the folder ([`read_run`], [`ReadError`]); `draw.rs` draws the
//! panels ([`XAxis`], [`PANEL_TITLES`]).

mod draw;
mod read;

pub use draw::{PANEL_TITLES, XAxis};
pub use read::{Kind, Point, ReadError, Run, read_run};

use crate::plot::{PlotError, write_png_svg};
use std::path::{Path, PathBuf};

/// Plotting a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunPlotError {
    /// The run folder could not be read: a missing file, a malformed line, no rounds.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The output folder could not be created.
    #[error("cannot create the output folder {path}")]
    OutDir {
        /// The folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Drawing or writing the figure failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// What [`plot_run`] drew.
#[derive(Debug, Clone, PartialEq)]
pub struct Plotted {
    /// The files written: `run.png`, `run.svg`.
    pub files: Vec<PathBuf>,
    /// Lines of `rounds.jsonl` plotted (rounds, or `async` updates).
    pub points: usize,
    /// What a line is.
    pub kind: Kind,
    /// `summary.json`'s `rounds`.
    pub summary_rounds: u64,
}

/// Reads the run folder `run` and draws its figure into `out` (created if missing).
pub fn plot_run(run: &Path, out: &Path, x: XAxis) -> Result<Plotted, RunPlotError> {
    let data = read_run(run)?;
    std::fs::create_dir_all(out).map_err(|source| RunPlotError::OutDir {
        path: out.to_path_buf(),
        source,
    })?;
    let (png, svg) = (out.join("run.png"), out.join("run.svg"));
    write_png_svg(&png, &svg, draw::SIZE, &draw::RunFigure { run: &data, x })?;
    Ok(Plotted {
        files: vec![png, svg],
        points: data.points.len(),
        kind: data.kind,
        summary_rounds: data.summary_rounds,
    })
}
