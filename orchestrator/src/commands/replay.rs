//! `swarm replay`: turn a recorded run (its `rounds.jsonl`) into a Rerun recording.

use super::CommandResult;
use std::path::PathBuf;

/// Arguments of `swarm replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The run folder (with `rounds.jsonl` and `view-header.json` or `summary.json`).
    #[arg(required_unless_present_any = ["inspect", "receive"])]
    pub run_dir: Option<PathBuf>,
    /// Write the recording to FILE.rrd [default: RUN_DIR/recording.rrd].
    #[arg(long, value_name = "FILE.rrd", conflicts_with_all = ["spawn", "port"])]
    pub save: Option<PathBuf>,
    /// Start a Rerun viewer (`rerun` on PATH) and stream to it.
    #[arg(long, conflicts_with = "port")]
    pub spawn: bool,
    /// Serve the recording on 127.0.0.1:PORT for `rerun --connect` until Ctrl-C.
    #[arg(long, visible_alias = "grpc-port")]
    pub port: Option<u16>,
    /// Serve it with Rerun's web viewer (on --web-port) until Ctrl-C, and print the URL to
    /// open in a browser (the gRPC server on --port, 9876 by default).
    #[arg(long, conflicts_with_all = ["save", "spawn"])]
    pub web: bool,
    /// With --web: the port of the web viewer [default: 9090].
    #[arg(long, value_name = "PORT", requires = "web")]
    pub web_port: Option<u16>,
    /// When serving: the address to listen on [default: 127.0.0.1].
    #[arg(long, value_name = "ADDR", conflicts_with_all = ["save", "spawn"])]
    pub bind: Option<String>,
    /// Instead: read FILE.rrd back and print, as JSON, its entities, their `round` time steps
    /// and components. A URL `rerun+http://HOST:PORT/proxy` reads what a serving `swarm view`
    /// (`--port`, or `swarm launch --view=PORT`) sends a viewer instead, until it stops serving.
    #[arg(long, value_name = "FILE.rrd", conflicts_with_all = ["run_dir", "save", "spawn", "port"])]
    pub inspect: Option<PathBuf>,
    /// Instead: listen on 127.0.0.1:PORT as a headless Rerun viewer (what `swarm view --spawn`
    /// and `rerun --connect` stream to) and, once a swarm recording's end event has arrived (or
    /// on Ctrl-C), print what it received as --inspect does.
    #[arg(long, value_name = "PORT", conflicts_with_all = ["run_dir", "save", "spawn", "port", "inspect"])]
    pub receive: Option<u16>,
    /// With --inspect or --receive: also print the numbers logged under ENTITY (e.g. `world/agents`, `z`):
    /// the points' positions (as logged, y up) and the scalars, per `round` (repeatable).
    #[arg(long = "values", value_name = "ENTITY")]
    pub values: Vec<String>,
}

/// Runs `swarm replay`.
#[cfg(not(feature = "rerun"))]
pub fn run(_args: &ReplayArgs) -> CommandResult {
    anyhow::bail!("{}", swarm_viewer::NOT_BUILT)
}

/// Runs `swarm replay`.
#[cfg(feature = "rerun")]
pub fn run(args: &ReplayArgs) -> CommandResult {
    use anyhow::Context;
    use swarm_viewer::follow::Mode;
    use swarm_viewer::rerun_sink::Target;
    anyhow::ensure!(
        args.values.is_empty() || args.inspect.is_some() || args.receive.is_some(),
        "--values is for --inspect and --receive"
    );
    if let Some(port) = args.receive {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        {
            let stop = stop.clone();
            let _ =
                ctrlc::set_handler(move || stop.store(true, std::sync::atomic::Ordering::SeqCst));
        }
        let contents = swarm_viewer::rrd::receive(port, &args.values, &stop, || {
            eprintln!("swarm replay: listening on 127.0.0.1:{port}");
        })?;
        println!(
            "{}",
            serde_json::to_string_pretty(&contents).context("serialising the contents")?
        );
        return Ok(std::process::ExitCode::SUCCESS);
    }
    if let Some(file) = &args.inspect {
        let contents = match file.to_str().filter(|f| f.starts_with("rerun")) {
            Some(url) => swarm_viewer::rrd::inspect_served(url, &args.values, || {
                eprintln!("swarm replay: receiving from {url}");
            })?,
            None => swarm_viewer::rrd::inspect_values(file, &args.values)?,
        };
        println!(
            "{}",
            serde_json::to_string_pretty(&contents).context("serialising the contents")?
        );
        return Ok(std::process::ExitCode::SUCCESS);
    }
    let dir = args
        .run_dir
        .as_ref()
        .context("a run folder is required (or --inspect FILE.rrd)")?;
    anyhow::ensure!(dir.is_dir(), "run folder {} does not exist", dir.display());
    let target = match (&args.save, args.spawn, args.port) {
        (Some(f), _, _) => Target::Save(f.clone()),
        (None, true, _) => Target::Spawn {
            port: 9876,
            viewer: None,
        },
        (None, false, port) if port.is_some() || args.web => Target::Serve {
            bind: args.bind.clone().unwrap_or_else(|| "127.0.0.1".into()),
            port: port.unwrap_or(9876),
            web: args.web.then(|| args.web_port.unwrap_or(9090)),
        },
        (None, false, _) => Target::Save(dir.join("recording.rrd")),
    };
    super::view::show(dir, &target, Mode::Replay, false)
}
