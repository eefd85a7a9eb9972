//! `swarm view`: attach a Rerun viewer to a running swarm, at any time.

use super::CommandResult;
use std::path::{Path, PathBuf};

/// Arguments of `swarm view`.
#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// The run: its folder, or its run id (a folder under --runs-dir) [default: the only
    /// running swarm under --runs-dir].
    pub run: Option<String>,
    /// Where `swarm launch` puts runs by default.
    #[arg(long, default_value = "runs")]
    pub runs_dir: PathBuf,
    /// Serve the recording on 127.0.0.1:PORT for `rerun --connect` (the default, port 9876);
    /// with --spawn, the port the started viewer listens on.
    #[arg(long, visible_alias = "grpc-port", conflicts_with = "save")]
    pub port: Option<u16>,
    /// Also serve Rerun's web viewer (on --web-port) and print the URL to open in a browser;
    /// the browser connects to the recording's gRPC server (--port) itself.
    #[arg(long, conflicts_with_all = ["save", "spawn"])]
    pub web: bool,
    /// With --web: the port of the web viewer [default: 9090].
    #[arg(long, value_name = "PORT", requires = "web")]
    pub web_port: Option<u16>,
    /// When serving: the address to listen on, for the gRPC server and the web viewer (e.g.
    /// 0.0.0.0 for every interface) [default: 127.0.0.1].
    #[arg(long, value_name = "ADDR", conflicts_with_all = ["save", "spawn"])]
    pub bind: Option<String>,
    /// Start a Rerun viewer (`rerun` on PATH, or --viewer-bin) and stream to it.
    #[arg(long, conflicts_with = "save")]
    pub spawn: bool,
    /// With --spawn: the viewer program to start instead of `rerun` on PATH (it gets Rerun's
    /// viewer arguments: `--port=PORT --memory-limit=.. --server-memory-limit=..
    /// --expect-data-soon`).
    #[arg(long, value_name = "PATH", requires = "spawn")]
    pub viewer_bin: Option<PathBuf>,
    /// Write the recording to FILE.rrd instead.
    #[arg(long, value_name = "FILE.rrd")]
    pub save: Option<PathBuf>,
    /// When serving, exit once the run ends (after 3 s more, so that connected viewers
    /// receive its end) instead of serving until Ctrl-C.
    #[arg(long)]
    pub exit_at_end: bool,
    /// Keep the normal CPU priority. By default `swarm view` runs under SCHED_IDLE: it only
    /// gets CPU time that nothing else on the machine wants, so it cannot slow the swarm down
    /// (it lags behind instead, and catches up when the CPU is free).
    #[arg(long)]
    pub normal_priority: bool,
}

/// Moves this process (and the threads it starts later, which inherit it) to SCHED_IDLE.
#[cfg(feature = "rerun")]
fn lower_cpu_priority() {
    let param = nix::libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_setscheduler on the calling thread (pid 0) with a valid, initialised
    // parameter; it reads `param` only during the call.
    let rc = unsafe { nix::libc::sched_setscheduler(0, nix::libc::SCHED_IDLE, &param) };
    if rc != 0 {
        tracing::warn!(
            error = %std::io::Error::last_os_error(),
            "cannot move swarm view to SCHED_IDLE; it keeps its priority"
        );
    }
}

/// How long `swarm view --exit-at-end` (what `swarm launch --view=PORT` starts) goes on serving
/// after the run ended, so that connected viewers receive its last rounds and its end.
#[cfg(feature = "rerun")]
const SERVE_AFTER_END: std::time::Duration = std::time::Duration::from_secs(3);

/// Moves every thread of this process back to the normal scheduler (SCHED_OTHER), once the
/// run is over and the viewer no longer competes with a swarm.
#[cfg(feature = "rerun")]
fn restore_cpu_priority() {
    let param = nix::libc::sched_param { sched_priority: 0 };
    let tasks = match std::fs::read_dir("/proc/self/task") {
        Ok(t) => t,
        Err(e) => {
            tracing::warn!(error = %e, "cannot list this process's threads");
            return;
        }
    };
    for tid in tasks
        .flatten()
        .filter_map(|t| t.file_name().to_str()?.parse::<i32>().ok())
    {
        // SAFETY: sched_setscheduler on a thread of this process with a valid, initialised
        // parameter; it reads `param` only during the call. A thread that ended meanwhile
        // gives ESRCH, which is harmless.
        let _ = unsafe { nix::libc::sched_setscheduler(tid, nix::libc::SCHED_OTHER, &param) };
    }
}

/// The run folder named by `run` (a path or a run id), or the only running swarm.
pub fn resolve_run(run: Option<&str>, runs_dir: &Path) -> anyhow::Result<PathBuf> {
    use swarm_viewer::follow::running_swarms;
    match run {
        Some(r) => {
            let as_path = PathBuf::from(r);
            if as_path.is_dir() {
                return Ok(as_path);
            }
            let under = runs_dir.join(r);
            anyhow::ensure!(
                under.is_dir(),
                "run {r:?}: neither a folder nor a run id under {} (running there: {})",
                runs_dir.display(),
                describe(&running_swarms(runs_dir))
            );
            Ok(under)
        }
        None => {
            let running = running_swarms(runs_dir);
            match running.as_slice() {
                [one] => Ok(one.clone()),
                [] => anyhow::bail!(
                    "no running swarm under {} (start one with `swarm launch`, or name a run folder)",
                    runs_dir.display()
                ),
                many => anyhow::bail!(
                    "{} swarms are running under {}: name one of {}",
                    many.len(),
                    runs_dir.display(),
                    describe(many)
                ),
            }
        }
    }
}

fn describe(runs: &[PathBuf]) -> String {
    if runs.is_empty() {
        return "none".into();
    }
    runs.iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Runs `swarm view`.
#[cfg(not(feature = "rerun"))]
pub fn run(_args: &ViewArgs) -> CommandResult {
    anyhow::bail!("{}", swarm_viewer::NOT_BUILT)
}

/// The web viewer's port by default (Rerun's).
#[cfg(feature = "rerun")]
const DEFAULT_WEB_PORT: u16 = 9090;

/// Runs `swarm view`.
#[cfg(feature = "rerun")]
pub fn run(args: &ViewArgs) -> CommandResult {
    use swarm_viewer::rerun_sink::Target;
    // Before the recording stream starts its threads, so that they inherit it.
    if !args.normal_priority {
        lower_cpu_priority();
    }
    if args.web && !cfg!(feature = "web") {
        anyhow::bail!("{}", swarm_viewer::WEB_NOT_BUILT);
    }
    let dir = resolve_run(args.run.as_deref(), &args.runs_dir)?;
    let target = match (&args.save, args.spawn, args.port) {
        (Some(f), _, _) => Target::Save(f.clone()),
        (None, true, p) => Target::Spawn {
            port: p.unwrap_or(9876),
            viewer: args.viewer_bin.clone(),
        },
        (None, false, p) => Target::Serve {
            bind: args.bind.clone().unwrap_or_else(|| "127.0.0.1".into()),
            port: p.unwrap_or(9876),
            web: args.web.then(|| args.web_port.unwrap_or(DEFAULT_WEB_PORT)),
        },
    };
    show(
        &dir,
        &target,
        swarm_viewer::follow::Mode::Follow,
        args.exit_at_end,
    )
}

/// The web viewer of a [`Target::Serve`] with a web port, started and announced.
#[cfg(feature = "web")]
fn serve_web(
    target: &swarm_viewer::rerun_sink::Target,
    run_id: &str,
) -> anyhow::Result<Option<swarm_viewer::web::WebViewer>> {
    use anyhow::Context;
    let swarm_viewer::rerun_sink::Target::Serve {
        bind,
        port,
        web: Some(web_port),
    } = target
    else {
        return Ok(None);
    };
    let web = swarm_viewer::web::serve(bind, *web_port, *port).with_context(|| {
        format!("cannot serve the web viewer on {bind}:{web_port} (port in use?)")
    })?;
    eprintln!("swarm view: web viewer of run {run_id}: open {}", web.url());
    Ok(Some(web))
}

/// Without the `web` feature there is no web viewer to serve (`--web` is refused before).
#[cfg(all(feature = "rerun", not(feature = "web")))]
fn serve_web(
    target: &swarm_viewer::rerun_sink::Target,
    _run_id: &str,
) -> anyhow::Result<Option<()>> {
    match target {
        swarm_viewer::rerun_sink::Target::Serve { web: Some(_), .. } => {
            anyhow::bail!("{}", swarm_viewer::WEB_NOT_BUILT)
        }
        _ => Ok(None),
    }
}

/// Shows the run in `dir` on `target`; shared by `swarm view` (follow) and `swarm replay`.
#[cfg(feature = "rerun")]
pub(crate) fn show(
    dir: &Path,
    target: &swarm_viewer::rerun_sink::Target,
    mode: swarm_viewer::follow::Mode,
    exit_at_end: bool,
) -> CommandResult {
    use anyhow::Context;
    use std::process::ExitCode;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use swarm_viewer::follow::{Ending, Mode, drive};
    use swarm_viewer::header::RunHeader;
    use swarm_viewer::rerun_sink::{RerunSink, Target, connect_url_on, open};

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // Ignored when a handler is already installed (e.g. by the caller).
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
    }
    // The header names the run (the recording id) and says whether it has camera frames, which
    // the first layout needs: a viewer started before the launch wrote it waits for it.
    let mode = match mode {
        Mode::Follow if !dir.join(swarm_viewer::header::HEADER_FILE).exists() => {
            Mode::FollowFromStart
        }
        m => m,
    };
    if mode == Mode::FollowFromStart {
        // Said before waiting, so that whoever starts the launch next (a person, a script, a
        // test) knows this viewer is there and follows the run from its first round.
        eprintln!(
            "swarm view: waiting for a launch to write {}",
            dir.join(swarm_viewer::header::HEADER_FILE).display()
        );
    }
    let header = match mode {
        Mode::Follow | Mode::FollowFromStart => {
            swarm_viewer::follow::wait_for_header(dir, std::time::Duration::from_secs(30), &stop)
                .map_err(anyhow::Error::from)
        }
        Mode::Replay => RunHeader::read(dir).map_err(anyhow::Error::from),
    }
    .with_context(|| format!("run folder {}", dir.display()))?;
    let (run_id, followers, vision) = (
        header.run_id.clone(),
        header.followers,
        header.perception == "vision",
    );
    let rec = open(target, &run_id, followers, vision).with_context(|| match target {
        Target::Serve { bind, port, .. } => format!("cannot serve on {bind}:{port} (port in use?)"),
        Target::Spawn {
            viewer: Some(v), ..
        } => format!("cannot start the viewer {}", v.display()),
        Target::Spawn { viewer: None, .. } => format!(
            "cannot start the Rerun viewer `rerun`: install it with {}",
            swarm_viewer::INSTALL_VIEWER
        ),
        Target::Save(p) => format!("cannot write {}", p.display()),
    })?;
    let _web = serve_web(target, &run_id)?;
    match target {
        Target::Serve { bind, port, .. } => eprintln!(
            "swarm view: serving run {run_id} on {bind}:{port}; see it with: rerun --connect {}",
            connect_url_on(bind, *port)
        ),
        Target::Spawn { port, .. } => {
            eprintln!("swarm view: streaming run {run_id} to a Rerun viewer on 127.0.0.1:{port}")
        }
        Target::Save(p) => eprintln!("swarm view: recording run {run_id} to {}", p.display()),
    }
    let mut sink = RerunSink::new(rec);
    let report = drive(dir, &mut sink, mode, &stop, |r| {
        if r.attached_live {
            println!(
                "attached to run {} at round {} (the run is still going)",
                r.run_id, r.attached_at_round
            );
        } else {
            println!(
                "read run {}: {} rounds recorded",
                r.run_id, r.attached_at_round
            );
        }
    })
    .with_context(|| format!("viewing {}", dir.display()))?;
    let ending = match &report.ending {
        Ending::Replayed => "replayed".to_owned(),
        Ending::Finished(o) => format!("run finished: {o}"),
        Ending::Vanished => "the launch process is gone without a summary".to_owned(),
        Ending::Interrupted => "interrupted".to_owned(),
    };
    println!(
        "shown: {} rounds of run {} ({ending}); {} recorded camera frame pairs",
        report.rounds, report.run_id, report.camera_frames
    );
    if let Target::Serve { .. } = target
        && exit_at_end
    {
        // The server stops when the sink is dropped, and a connected viewer loses what is still
        // on its way to it: the run is over, so serve a little longer at normal priority.
        restore_cpu_priority();
        eprintln!(
            "swarm view: the run ended; serving {} s more for connected viewers",
            SERVE_AFTER_END.as_secs_f64()
        );
        std::thread::sleep(SERVE_AFTER_END);
    }
    if let Target::Serve { bind, port, .. } = target
        && !exit_at_end
        && report.ending != Ending::Interrupted
    {
        eprintln!(
            "swarm view: still serving on {bind}:{port} ({}); Ctrl-C to stop",
            connect_url_on(bind, *port)
        );
        while !stop.load(Ordering::Relaxed) {
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    }
    drop(sink);
    Ok(ExitCode::SUCCESS)
}
