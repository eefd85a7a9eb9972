//! What every subcommand shares on its command line: the value parsers of flags with a fixed
//! set of values (their help lists every value), the global `--quiet`, `--verbose` and
//! `--color`, scenario overrides (`--set`), and progress bars.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::OnceLock;

/// A parser for `T` that accepts exactly `names` (listed in `--help` and in the error).
pub fn one_of<T>(names: &'static [&'static str]) -> impl TypedValueParser<Value = T>
where
    T: std::str::FromStr + Clone + Send + Sync + 'static,
    T::Err: Into<Box<dyn std::error::Error + Send + Sync + 'static>>,
{
    PossibleValuesParser::new(names).try_map(|s| s.parse::<T>())
}

/// The schedules (`sequential`, `parallel`, `async`).
pub fn schedule() -> impl TypedValueParser<Value = controller::Schedule> {
    one_of(&["sequential", "parallel", "async"])
}

/// The feature detectors of the vision pipeline.
pub const DETECTORS: &[&str] = &["orb", "sift", "akaze"];

/// The rendered environments (`image` needs its file).
pub const ENVIRONMENTS: &[&str] = &["neighborhood", "mountains", "karst", "image"];

/// When to colour the output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Color {
    /// When stderr is a terminal.
    Auto,
    /// Always.
    Always,
    /// Never.
    Never,
}

/// The global options (`-q`, `-v`, `--color`), set once by `main`.
#[derive(Debug, Clone, Copy)]
pub struct Global {
    /// `-q/--quiet`: no progress, no live line.
    pub quiet: bool,
    /// `-v/--verbose`, counted: 1 info, 2 debug, 3 trace.
    pub verbose: u8,
    /// `--color`.
    pub color: Color,
}

static GLOBAL: OnceLock<Global> = OnceLock::new();

/// Records the global options (the first call wins).
pub fn set_global(g: Global) {
    let _ = GLOBAL.set(g);
}

/// The global options (the defaults before `main` set them).
pub fn global() -> Global {
    GLOBAL.get().copied().unwrap_or(Global {
        quiet: false,
        verbose: 0,
        color: Color::Auto,
    })
}

/// Whether output on stderr may use colour.
pub fn colored() -> bool {
    match global().color {
        Color::Always => true,
        Color::Never => false,
        Color::Auto => std::io::stderr().is_terminal(),
    }
}

/// A progress bar on stderr over `total` steps (with its rate and ETA), or a spinner when the
/// total is not known; hidden with `--quiet` or when stderr is not a terminal.
pub fn progress(total: Option<u64>, what: &str) -> ProgressBar {
    let bar = match total {
        Some(n) => ProgressBar::new(n),
        None => ProgressBar::new_spinner(),
    };
    if global().quiet || !std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
        return bar;
    }
    let template = match total {
        Some(_) => "{spinner} {msg} [{bar:30}] {pos}/{len} {per_sec} ETA {eta}",
        None => "{spinner} {msg} {pos} {per_sec} {elapsed}",
    };
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_owned());
    // Drawn at once, so a short task shows it too; then redrawn five times a second.
    bar.tick();
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}
