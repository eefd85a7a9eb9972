//! The `agent` binary: one drone process, started by the orchestrator (`swarm launch`).
//!
//! `agent --config RUN.json --id I [--fault F] [--trace-out FILE]`
use agent::runtime::{Agent, Exit, Options};
use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use swarm_protocol::config::{AgentConfig, Fault};
use swarm_protocol::trace::ChromeTrace;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

/// One drone of a launched swarm.
#[derive(Debug, Parser)]
#[command(name = "agent", version)]
struct Cli {
    /// The run configuration written by `swarm launch` (JSON).
    #[arg(long)]
    config: PathBuf,
    /// This agent's id: 0 is the leader, 1..=N the followers.
    #[arg(long)]
    id: u32,
    /// Fault to inject: crash-after-round=K, abort-after-round=K, silent-after-round=K,
    /// ignore-stop, exit-before-hello, no-hello, ignore-lock (async: grant while moving).
    /// Under `async` a "round" is a gossip the agent takes part in.
    #[arg(long, value_parser = Fault::parse)]
    fault: Option<Fault>,
    /// Write this process's tracing spans (Chrome trace events) to FILE at exit.
    #[arg(long)]
    trace_out: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let trace = cli.trace_out.as_ref().map(|_| ChromeTrace::new(cli.id + 1));
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn")));
    let registry = tracing_subscriber::registry().with(fmt);
    match &trace {
        Some(t) => registry
            .with(t.clone().with_filter(EnvFilter::new("agent=info")))
            .init(),
        None => registry.init(),
    }
    let result = run(&cli);
    if let (Some(t), Some(path)) = (&trace, &cli.trace_out)
        && let Err(e) = t.write(path)
    {
        eprintln!(
            "agent {}: cannot write trace {}: {e}",
            cli.id,
            path.display()
        );
    }
    match result {
        Ok(Exit::Stopped) => ExitCode::SUCCESS,
        Ok(Exit::OrchestratorGone) => {
            eprintln!("agent {}: orchestrator gone, exiting", cli.id);
            ExitCode::from(4)
        }
        Ok(Exit::Silence) => {
            eprintln!("agent {}: no command for too long, exiting", cli.id);
            ExitCode::from(5)
        }
        Err(e) => {
            eprintln!("agent {}: error: {e:#}", cli.id);
            ExitCode::from(2)
        }
    }
}

fn run(cli: &Cli) -> anyhow::Result<Exit> {
    let text = std::fs::read_to_string(&cli.config)
        .with_context(|| format!("cannot read {}", cli.config.display()))?;
    let config: AgentConfig = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a valid agent configuration", cli.config.display()))?;
    anyhow::ensure!(
        cli.fault.is_none() || swarm_protocol::config::TEST_AIDS,
        "--fault breaks the agent on purpose for the supervision tests: a release build refuses it (run a debug build)"
    );
    if cli.fault == Some(Fault::IgnoreStop) {
        // SAFETY: setting SIGTERM to SIG_IGN installs no handler code; done before any thread
        // of ours starts.
        unsafe {
            nix::sys::signal::signal(
                nix::sys::signal::Signal::SIGTERM,
                nix::sys::signal::SigHandler::SigIgn,
            )
        }
        .context("cannot ignore SIGTERM")?;
    }
    let mut agent = Agent::start(Options {
        config,
        id: cli.id,
        fault: cli.fault,
    })
    .with_context(|| format!("agent {} cannot start", cli.id))?;
    let exit = agent.serve().with_context(|| format!("agent {}", cli.id));
    agent.leave(matches!(exit, Ok(Exit::Stopped)));
    exit
}
