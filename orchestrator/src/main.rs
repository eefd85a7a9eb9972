//! `swarm`: check, verify, simulate, launch and study vision-based swarm formations.
use clap::{Parser, Subcommand};
use orchestrator::commands;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "swarm",
    version,
    about = "Vision-based swarm formation: check, verify, simulate, launch, calibrate, bench, plot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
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
    /// Attach a Rerun viewer to a running swarm.
    View(commands::view::ViewArgs),
    /// Turn a recorded run into a Rerun recording.
    Replay(commands::replay::ReplayArgs),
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

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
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
        Command::View(a) => commands::view::run(&a),
        Command::Replay(a) => commands::replay::run(&a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("swarm: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
