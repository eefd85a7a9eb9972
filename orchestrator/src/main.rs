//! `swarm`: check, verify, simulate, launch and study vision-based swarm formations.
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use orchestrator::commands;
use std::process::ExitCode;
use std::sync::LazyLock;

/// `swarm -V`: the version, the commit and the build profile.
static VERSION: LazyLock<String> = LazyLock::new(swarm_runtime::build_info::long_version);

/// `swarm --version`: also the versions of the main dependencies.
static LONG_VERSION: LazyLock<String> = LazyLock::new(|| {
    format!(
        "{}\n{}, OpenCV library {}",
        swarm_runtime::build_info::long_version(),
        swarm_runtime::build_info::DEPENDENCIES
            .replace('=', " ")
            .replace(',', ", "),
        vision::opencv_library_version()
    )
});

#[derive(Parser)]
#[command(
    name = "swarm",
    version = VERSION.as_str(),
    long_version = LONG_VERSION.as_str(),
    about = "Vision-based swarm formation: check, verify, simulate, launch, calibrate, bench, plot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// No progress bars and no live line (warnings and errors are still logged).
    #[arg(short, long, global = true)]
    quiet: bool,
    /// More log on stderr: -v info, -vv debug, -vvv trace (`RUST_LOG` overrides it).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// When to colour the output.
    #[arg(long, value_enum, default_value = "auto", global = true)]
    color: commands::cli::Color,
}

#[derive(Subcommand)]
enum Command {
    /// Check a scenario against the paper's theorems and print the verdict.
    Check(commands::check::CheckArgs),
    /// Exactly explore every reachable state of a small swarm.
    Verify(commands::verify::VerifyArgs),
    /// Simulate the quantized formation in-process, many seeded trials.
    Simulate(commands::simulate::SimulateArgs),
    /// Render the frame a drone's downward camera sees.
    Render(commands::render::RenderArgs),
    /// Estimate the relative position from two downward frames with OpenCV.
    Perceive(commands::perceive::PerceiveArgs),
    /// Serve launches on this machine: spawn the agents a `swarm launch --hosts` assigns to it.
    Host(commands::host::HostArgs),
    /// Launch a real multi-process swarm and record its convergence.
    Launch(commands::launch::LaunchArgs),
    /// Infer perception contracts from rendered data; draw the paper's figures.
    Calibrate(commands::calibrate::CalibrateArgs),
    /// Benchmark convergence time against the swarm size.
    Bench(commands::bench::BenchArgs),
    /// Draw a launched run: formation error, z per follower, distances, contract verdicts.
    Plot(commands::plot::PlotArgs),
    /// Export a launched run: a rosbag2 file (MCAP) for ROS 2 and Foxglove, or a flat table
    /// (Parquet, CSV) for pandas and polars.
    Export(commands::export::ExportArgs),
    /// Attach a Rerun viewer to a running swarm.
    View(commands::view::ViewArgs),
    /// Turn a recorded run into a Rerun recording.
    Replay(commands::replay::ReplayArgs),
    /// Print the shell completions of `swarm` (e.g. `swarm completions bash > /etc/bash_completion.d/swarm`).
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the man page of `swarm` (roff), or write one page per subcommand into a folder.
    Man {
        /// Write `swarm.1` and `swarm-<command>.1` into this folder instead.
        #[arg(long, value_name = "DIR")]
        out: Option<std::path::PathBuf>,
    },
}

impl Command {
    /// Whether the command only writes a report to stdout and owns no process or resource (`plot`
    /// prints after its files are written): such
    /// a command ends quietly when its reader goes away (`swarm check --json | head`), as `cat`
    /// does. `launch`, `calibrate`, `bench` and `view` keep SIGPIPE ignored (Rust's default), so
    /// a closed stdout never kills them before they stop their agents and write their files.
    fn only_reports(&self) -> bool {
        matches!(
            self,
            Command::Check(_)
                | Command::Verify(_)
                | Command::Simulate(_)
                | Command::Perceive(_)
                | Command::Plot(_)
                | Command::Export(_)
                | Command::Completions { .. }
                | Command::Man { .. }
        )
    }
}

/// Restores the default action of SIGPIPE (end the process), which the Rust runtime sets to
/// ignore; without it a closed pipe makes `println!` panic.
fn default_sigpipe() {
    use nix::sys::signal::{SigHandler, Signal, signal};
    // SAFETY: SIG_DFL is async-signal-safe and no handler of ours is replaced.
    if let Err(e) = unsafe { signal(Signal::SIGPIPE, SigHandler::SigDfl) } {
        eprintln!("swarm: warning: could not restore SIGPIPE: {e}");
    }
}

/// The color choice given on the command line (read before parsing, so that the parser's own
/// help and errors follow it).
fn color_arg() -> clap::ColorChoice {
    let args: Vec<String> = std::env::args().collect();
    let value = args.iter().enumerate().find_map(|(i, a)| {
        a.strip_prefix("--color=")
            .map(str::to_owned)
            .or_else(|| (a == "--color").then(|| args.get(i + 1).cloned().unwrap_or_default()))
    });
    match value.as_deref() {
        Some("always") => clap::ColorChoice::Always,
        Some("never") => clap::ColorChoice::Never,
        _ => clap::ColorChoice::Auto,
    }
}

/// The log filter: `RUST_LOG` when set, else by `-v` (`-q` hides progress, not warnings).
fn log_filter(verbose: u8) -> tracing_subscriber::EnvFilter {
    tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        let level = match verbose {
            // Zenoh logs every refused handshake retry as an error; the launch reports it once.
            0 => "warn,zenoh_transport::unicast::establishment::open=off",
            1 => "info",
            2 => "debug",
            _ => "trace",
        };
        tracing_subscriber::EnvFilter::new(level)
    })
}

/// Writes the man pages: `swarm.1` and one per subcommand.
fn write_man(out: Option<&std::path::Path>) -> commands::CommandResult {
    use anyhow::Context as _;
    let cmd = Cli::command();
    let Some(dir) = out else {
        let mut stdout = std::io::stdout();
        clap_mangen::Man::new(cmd)
            .render(&mut stdout)
            .context("writing the man page")?;
        return Ok(ExitCode::SUCCESS);
    };
    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    let mut pages = vec![("swarm.1".to_owned(), cmd.clone())];
    for sub in cmd.get_subcommands() {
        let name = format!("swarm-{}", sub.get_name());
        pages.push((format!("{name}.1"), sub.clone().name(name)));
    }
    for (file, page) in pages {
        let path = dir.join(&file);
        let mut buf = Vec::new();
        clap_mangen::Man::new(page)
            .render(&mut buf)
            .with_context(|| format!("rendering {file}"))?;
        std::fs::write(&path, buf).with_context(|| format!("{}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    let color = color_arg();
    let matches = Cli::command().color(color).get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    commands::cli::set_global(commands::cli::Global {
        quiet: cli.quiet,
        verbose: cli.verbose,
        color: cli.color,
    });
    {
        use tracing_subscriber::layer::SubscriberExt as _;
        use tracing_subscriber::util::SubscriberInitExt as _;
        use tracing_subscriber::{Layer as _, fmt};
        let log = fmt::layer()
            .with_ansi(commands::cli::colored())
            .with_writer(std::io::stderr)
            .with_filter(log_filter(cli.verbose));
        // Reads Zenoh's refused handshakes, whatever the log shows (a launch over hosts reports
        // a refused credential or certificate at once).
        let watch = swarm_runtime::fleet::hosts::handshake::HandshakeWatch.with_filter(
            // Warnings and errors only: Zenoh's debug and trace events stay disabled (they sit
            // on its hot paths).
            tracing_subscriber::filter::Targets::new()
                .with_target("zenoh", tracing::Level::WARN)
                .with_target("zenoh_transport", tracing::Level::WARN)
                .with_target("zenoh_link_quic", tracing::Level::WARN)
                // Why a configured peer could not be connected (once per attempt, not per
                // message).
                .with_target("zenoh::net::runtime::orchestrator", tracing::Level::DEBUG),
        );
        tracing_subscriber::registry().with(log).with(watch).init();
    }
    if cli.command.only_reports() {
        default_sigpipe();
    }
    let result: commands::CommandResult = match cli.command {
        Command::Check(a) => commands::check::run(&a),
        Command::Verify(a) => commands::verify::run(&a),
        Command::Simulate(a) => commands::simulate::run(&a),
        Command::Render(a) => commands::render::run(&a),
        Command::Perceive(a) => commands::perceive::run(&a),
        Command::Host(a) => commands::host::run(&a),
        Command::Launch(a) => commands::launch::run(&a),
        Command::Calibrate(a) => commands::calibrate::run(&a),
        Command::Bench(a) => commands::bench::run(&a),
        Command::Plot(a) => commands::plot::run(&a),
        Command::Export(a) => commands::export::run(&a),
        Command::View(a) => commands::view::run(&a),
        Command::Replay(a) => commands::replay::run(&a),
        Command::Completions { shell } => {
            clap_complete::generate(shell, &mut Cli::command(), "swarm", &mut std::io::stdout());
            Ok(ExitCode::SUCCESS)
        }
        Command::Man { out } => write_man(out.as_deref()),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("swarm: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
