//! `swarm launch`: a real multi-process swarm, one `agent` process per drone.

use super::CommandResult;
use anyhow::Context;
use broker_free_ipc::RunId;
use clap::builder::TypedValueParser as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use swarm_runtime::config::{Fault, MoveFrom};
use swarm_runtime::options::{default_startup_timeout, default_stop_grace};
use swarm_runtime::{LaunchOptions, RunOutcome, Summary, describe_endings};
use swarm_scenario::Scenario;

/// Arguments of `swarm launch`.
#[derive(Debug, clap::Args)]
pub struct LaunchArgs {
    /// Scenario file (TOML); without one, the embedded default (8 followers, `contract`).
    pub scenario: Option<PathBuf>,
    /// Override a scenario key before validation, e.g. `--set swarm.followers=12` or
    /// `--set run.schedule=parallel` (repeatable; recorded in the output).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Output folder for `rounds.jsonl`, `summary.json` and the agents' logs
    /// [default: ./runs/<run id>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write a Chrome/Perfetto trace (JSON) of every process's spans to FILE.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// The run id: prefix of every shared-memory resource of the run [default: unique].
    #[arg(long)]
    pub run_id: Option<String>,
    /// Run exactly this many rounds, also after convergence (for benchmarks).
    #[arg(long)]
    pub rounds: Option<u64>,
    /// Inject a fault into an agent: `AGENT:crash-after-round=K`, `AGENT:abort-after-round=K`,
    /// `AGENT:silent-after-round=K`, `AGENT:ignore-stop`, `AGENT:exit-before-hello`,
    /// `AGENT:no-hello` or `AGENT:ignore-lock` (repeatable; under `async` a round is a gossip
    /// the agent takes part in).
    #[arg(long = "fault", value_parser = parse_fault)]
    pub faults: Vec<(u32, Fault)>,
    /// What a mover's displacement starts from: `cell` (the value of its perceived cell, the
    /// paper's model) or `estimate` (its raw estimate ŷ: step 4 of docs/model.md §3 read
    /// literally).
    #[arg(long, default_value = "cell", value_parser = clap::builder::PossibleValuesParser::new(["cell", "estimate"]).try_map(|s| MoveFrom::parse(&s)))]
    pub move_from: MoveFrom,
    /// The `agent` binary [default: next to `swarm`].
    #[arg(long)]
    pub agent_bin: Option<PathBuf>,
    /// Grace period of each stage of the staged stop, milliseconds: a stage ends when no agent
    /// has exited for this long [default: 2000, and 250 more per follower beyond 64].
    #[arg(long)]
    pub stop_grace_ms: Option<u64>,
    /// How long the agents may take to start, milliseconds [default: 30000, and 500 more per
    /// follower beyond 64].
    #[arg(long)]
    pub startup_timeout_ms: Option<u64>,
    /// Show the run in Rerun from its start, in a separate `swarm view` process: `--view`
    /// starts a viewer (`--view=spawn:PORT`: listening on PORT), `--view=PORT` serves for
    /// `rerun --connect`, `--view=FILE.rrd` records, `--view=web[:WEB_PORT[:GRPC_PORT]]` serves
    /// Rerun's web viewer (and goes on serving after the run until Ctrl-C).
    #[arg(long, num_args = 0..=1, require_equals = true, default_missing_value = "spawn",
          value_name = "spawn[:PORT]|PORT|FILE.rrd|web", value_parser = swarm_viewer::hook::ViewMode::parse)]
    pub view: Option<swarm_viewer::hook::ViewMode>,
    /// With `--view` (spawn): the viewer program to start instead of `rerun` on PATH (as
    /// `swarm view --viewer-bin`).
    #[arg(long, value_name = "PATH", requires = "view")]
    pub viewer_bin: Option<PathBuf>,
    /// With `vision` perception: record the active pair's two camera frames and inlier matches
    /// every K-th round into the run folder (`frames/`, `frames.jsonl`); 0 = never
    /// [default: the scenario's `run.frames_every`, itself 10 for `vision`].
    #[arg(long, value_name = "K")]
    pub frames_every: Option<u64>,
    /// Which pairs gossip: `sequential` (one pair per round), `parallel` (a seeded random set
    /// of pairs three or more apart per round) or `async` (every follower's own Poisson clock)
    /// [default: the scenario's `run.schedule`].
    #[arg(long, value_name = "SCHEDULE", value_parser = super::cli::schedule())]
    pub schedule: Option<controller::Schedule>,
    /// Run the agents on other machines: a hosts file (TOML: `[auth]` user and password or
    /// password_file, `[[hosts]]` name, endpoint, optional agents), each host running
    /// `swarm host`.
    #[arg(long, value_name = "HOSTS.toml")]
    pub hosts: Option<PathBuf>,
    /// At the end of the run, export it into the run folder as `swarm export` does: `mcap`
    /// (`run.mcap`, a rosbag2 file), `parquet` (`rounds.parquet`) or `csv` (`rounds.csv`);
    /// several separated by commas.
    #[arg(long, value_name = "FORMAT", value_delimiter = ',', value_parser = super::export::format())]
    pub export: Vec<swarm_export::Format>,
    /// Publish the run's ROS 2 topics while it flies (`/swarm/agent_K/pose`, `/tf`, ...), on
    /// Zenoh as rmw_zenoh does, from a thread that follows `rounds.jsonl` (a round never
    /// waits for it).
    #[arg(long)]
    pub ros2: bool,
    /// With `--ros2`: the ROS domain (`ROS_DOMAIN_ID`) [default: 0].
    #[arg(long, value_name = "N", requires = "ros2", default_value_t = 0)]
    pub ros_domain: u32,
    /// With `--ros2`: a Zenoh endpoint to connect to (repeatable) [default: tcp/localhost:7447,
    /// where rmw_zenoh's router listens].
    #[arg(long, value_name = "ENDPOINT", requires = "ros2")]
    pub ros2_connect: Vec<String>,
    /// With `--ros2`: publish at most this many rounds per second (the newest one, when the
    /// swarm is faster; `--export mcap` keeps every round); 0 = every round.
    #[arg(long, value_name = "HZ", requires = "ros2", default_value_t = swarm_export::live::DEFAULT_HZ)]
    pub ros2_hz: f64,
}

fn parse_fault(s: &str) -> Result<(u32, Fault), String> {
    let (agent, fault) = s
        .split_once(':')
        .ok_or_else(|| format!("fault {s:?}: expected AGENT:FAULT, e.g. 3:crash-after-round=5"))?;
    let agent = agent
        .parse::<u32>()
        .map_err(|e| format!("fault {s:?}: agent {agent:?} is not a number ({e})"))?;
    Ok((agent, Fault::parse(fault)?))
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Runs `swarm launch`.
pub fn run(args: &LaunchArgs) -> CommandResult {
    let scenario = scenario_of(args)?;
    anyhow::ensure!(
        args.ros2_hz.is_finite() && args.ros2_hz >= 0.0,
        "--ros2-hz {}: expected a number of rounds per second >= 0 (0 = every round)",
        args.ros2_hz
    );
    let run_id = match &args.run_id {
        Some(r) => RunId::new(r).with_context(|| format!("--run-id {r:?}"))?,
        None => RunId::unique(&scenario.name),
    };
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(run_id.as_str()));
    let agent_bin = agent_binary(args)?;
    check_faults(args, &scenario)?;
    // The hosts file is read before anything is written or started: a refused launch leaves
    // no run folder.
    let plan = match &args.hosts {
        Some(path) => {
            let n = u32::try_from(scenario.swarm.followers).unwrap_or(u32::MAX);
            Some(swarm_scenario::hosts::read_hosts(path, n)?)
        }
        None => None,
    };
    // Ctrl-C and SIGTERM: stop the swarm in stages; the agents are in their own process group.
    if let Err(e) = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst)) {
        tracing::warn!(error = %e, "cannot install the Ctrl-C handler");
    }
    if args.move_from == MoveFrom::Estimate {
        eprintln!(
            "swarm launch: --move-from estimate turns perception error into actuation error: `swarm check` does not cover it (docs/model.md §3), whatever its verdict"
        );
    }
    let opts = launch_options(args, scenario, run_id, out_dir.clone(), agent_bin);
    eprintln!(
        "swarm launch: {} ({} followers, {} perception, seed {}), run {}, recording to {}",
        opts.scenario.name,
        opts.scenario.swarm.followers,
        opts.scenario.perception.model.name(),
        opts.scenario.seed,
        opts.run_id,
        out_dir.display()
    );
    // For viewers (`swarm view`, `--view`): the run's static facts, before any round.
    swarm_viewer::header::RunHeader::from_scenario(
        &opts.scenario,
        opts.run_id.as_str(),
        std::process::id(),
    )
    .write(&out_dir)
    .context("writing the viewer header")?;
    let view = start_view(args, &out_dir)?;
    let ros2 = args.ros2.then(|| {
        let mut cfg = swarm_export::live::LiveConfig {
            domain: args.ros_domain,
            max_hz: args.ros2_hz,
            ..Default::default()
        };
        if !args.ros2_connect.is_empty() {
            cfg.connect = args.ros2_connect.clone();
        }
        swarm_export::live::LiveHandle::start(&out_dir, cfg)
    });
    let placement = plan.as_ref().map_or(
        swarm_runtime::Placement::ThisMachine,
        swarm_runtime::Placement::Hosts,
    );
    let s = swarm_runtime::launch_on(&opts, placement, &INTERRUPTED);
    if let Some(v) = view {
        v.finish(s.is_err(), opts.stop_grace);
    }
    if let Some(live) = ros2 {
        match live.finish() {
            Ok(r) => eprintln!(
                "swarm launch: ROS 2: published {} rounds ({} messages on {} topics, domain {}; {} rounds coalesced at --ros2-hz {})",
                r.rounds, r.messages, r.topics, args.ros_domain, r.coalesced, args.ros2_hz
            ),
            Err(e) => eprintln!("swarm launch: warning: ROS 2 topics: {e:#}"),
        }
    }
    let s = s.with_context(|| format!("swarm launch of {}", opts.scenario.origin))?;
    let o = report_text(args, &opts, &s, &out_dir)?;
    // A closed stdout (`| head`) must not turn a finished run into a panic.
    {
        use std::io::Write as _;
        let _ = std::io::stdout().lock().write_all(o.as_bytes());
    }
    if matches!(
        s.outcome,
        RunOutcome::AgentCrashed | RunOutcome::AgentHung | RunOutcome::StartupFailed
    ) {
        eprintln!("swarm launch: {}", s.message);
    }
    if !s.safe {
        eprintln!(
            "swarm launch: the run broke safety: {} recorded rounds left the safe set (see rounds.jsonl, \"safe\": false)",
            s.safety_violations
        );
    }
    for format in &args.export {
        let report = swarm_export::export(&out_dir, *format, None).with_context(|| {
            format!(
                "--export {}: the run is recorded in {}, but",
                format.name(),
                out_dir.display()
            )
        })?;
        super::export::print_report(&report);
    }
    Ok(ExitCode::from(s.exit_code))
}

/// The scenario file (or the embedded default) with `--schedule` and `--frames-every` applied;
/// frames are recorded only with `vision` perception.
fn scenario_of(args: &LaunchArgs) -> anyhow::Result<Scenario> {
    let mut scenario = Scenario::load_with(args.scenario.as_deref(), &args.set)?;
    if let Some(schedule) = args.schedule {
        scenario.run.schedule = schedule;
    }
    if let Some(k) = args.frames_every {
        anyhow::ensure!(
            k == 0 || scenario.perception.model == swarm_scenario::PerceptionModel::Vision,
            "--frames-every {k}: camera frames are recorded only with perception.model = \"vision\" ({} has {:?})",
            scenario.origin,
            scenario.perception.model.name()
        );
        scenario.run.frames_every = k;
    }
    Ok(scenario)
}

/// `--agent-bin`, or the `agent` next to `swarm`; it must exist.
fn agent_binary(args: &LaunchArgs) -> anyhow::Result<PathBuf> {
    let agent_bin = match &args.agent_bin {
        Some(p) => p.clone(),
        None => std::env::current_exe()
            .context("cannot locate the swarm binary")?
            .with_file_name("agent"),
    };
    anyhow::ensure!(
        agent_bin.exists(),
        "the agent binary {} does not exist (build it: cargo build --bins, or pass --agent-bin)",
        agent_bin.display()
    );
    Ok(agent_bin)
}

/// `--fault`: only in a build with the test aids, and only on agents of the swarm.
fn check_faults(args: &LaunchArgs, scenario: &Scenario) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.faults.is_empty() || swarm_runtime::config::TEST_AIDS,
        "--fault breaks agents on purpose for the supervision tests: a release build refuses it (run a debug build)"
    );
    for (agent, _) in &args.faults {
        anyhow::ensure!(
            (*agent as usize) <= scenario.swarm.followers,
            "--fault {agent}:...: there are only agents 0..={}",
            scenario.swarm.followers
        );
    }
    Ok(())
}

/// The run's options from the arguments, with the default startup timeout and stop grace of
/// the swarm's size.
fn launch_options(
    args: &LaunchArgs,
    scenario: Scenario,
    run_id: RunId,
    out_dir: PathBuf,
    agent_bin: PathBuf,
) -> LaunchOptions {
    let followers = scenario.swarm.followers;
    LaunchOptions {
        scenario,
        run_id,
        out_dir,
        agent_bin,
        trace: args.trace.clone(),
        move_from: args.move_from,
        faults: args.faults.clone(),
        rounds: args.rounds,
        live: !super::cli::global().quiet,
        startup_timeout: args
            .startup_timeout_ms
            .map_or_else(|| default_startup_timeout(followers), Duration::from_millis),
        stop_grace: args
            .stop_grace_ms
            .map_or_else(|| default_stop_grace(followers), Duration::from_millis),
    }
}

/// `--view`: the `swarm view` process watching `out_dir`, if asked for.
fn start_view(
    args: &LaunchArgs,
    out_dir: &std::path::Path,
) -> anyhow::Result<Option<swarm_viewer::hook::ViewChild>> {
    Ok(match &args.view {
        Some(mode) => Some(
            swarm_viewer::hook::spawn_view(
                &std::env::current_exe()?,
                out_dir,
                mode,
                args.viewer_bin.as_deref(),
            )
            .context("cannot start `swarm view`")?,
        ),
        None => None,
    })
}

/// Appends a line to a `String` (writing to a `String` cannot fail).
macro_rules! outln {
    ($o:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($o, $($arg)*);
    }};
}

/// The report printed after the run: outcome, rounds, how it ended, perception and safety
/// monitors, the agents' endings and the files written.
fn report_text(
    args: &LaunchArgs,
    opts: &LaunchOptions,
    s: &Summary,
    out_dir: &std::path::Path,
) -> anyhow::Result<String> {
    let mut o = String::new();
    let m = &s.monitors;
    if !s.safe {
        outln!(
            o,
            "SAFETY VIOLATED:      {} recorded rounds left the safe set (closest consecutive {:.3} m, farthest {:.3} m, closest any two {:.3} m: agents {} and {}, against d_min = {} m, d_max = {} m); exit code {}",
            m.safety_violations,
            m.worst_min_consecutive_m,
            m.worst_max_consecutive_m,
            m.worst_min_any_m,
            m.worst_pair.0,
            m.worst_pair.1,
            opts.scenario.safety.d_min,
            opts.scenario.safety.d_max,
            s.exit_code
        );
    }
    outln!(
        o,
        "outcome:              {} ({})",
        serde_json::to_value(s.outcome)?.as_str().unwrap_or("?"),
        s.message
    );
    outln!(
        o,
        "rounds:               {} ({:.0} rounds/s, {:.2} s wall, {:.1} s simulated)",
        s.rounds,
        s.rounds_per_second,
        s.wall_seconds,
        s.sim_seconds
    );
    if let Some(e) = &s.event {
        let distance = e
            .distance_m
            .map_or(String::new(), |d| format!(", {d:.3} m"));
        outln!(
            o,
            "ended at round:       {} (pair {:?}): {}{distance}",
            e.round,
            e.pair,
            e.bound
        );
    }
    if m.refused_moves > 0 {
        outln!(
            o,
            "refused moves:        {} (longer than safety.geofence_m)",
            m.refused_moves
        );
    }
    if let Some(r) = s.converged_at_round {
        outln!(
            o,
            "converged at round:   {r} ({:.1} simulated s)",
            s.sim_seconds_to_convergence.unwrap_or(0.0)
        );
    }
    outln!(
        o,
        "perception contract:  {} violations in {} estimates ({} skipped rounds)",
        m.contract_violations,
        m.estimates,
        m.skipped_rounds
    );
    outln!(
        o,
        "safety:               {} violating rounds; closest consecutive {:.3} m, farthest {:.3} m, closest any two {:.3} m (agents {} and {})",
        m.safety_violations,
        m.worst_min_consecutive_m,
        m.worst_max_consecutive_m,
        m.worst_min_any_m,
        m.worst_pair.0,
        m.worst_pair.1
    );
    if let Some(a) = &s.asynchronous {
        outln!(
            o,
            "async:                {} updates ({} stays), {} dropped ticks (contention), up to {} motions at once; capture skew median {:.2} ms, max {:.2} ms, {:.0}% of estimates with a drone in motion, skewed truth off by up to {:.4} m",
            a.updates,
            a.stays,
            a.contention,
            a.max_concurrent_motions,
            a.skew_median_ms,
            a.skew_max_ms,
            100.0 * a.skew_in_motion_fraction,
            a.skew_error_max_m
        );
    }
    outln!(o, "agents:               {}", describe_endings(&s.agents));
    if !s.leftover_resources.is_empty() {
        outln!(o, "leftover resources:   {:?}", s.leftover_resources);
    }
    if let Some(line) = frames_line(out_dir) {
        outln!(o, "camera frames:        {line}");
    }
    outln!(o, "recorded:             {}", out_dir.display());
    if let Some(t) = &args.trace {
        outln!(o, "trace:                {}", t.display());
    }
    Ok(o)
}

/// What `frames.jsonl` holds: the pairs recorded and what recording them cost (the round's
/// hand-over, the background writer's encoding), medians.
fn frames_line(out_dir: &std::path::Path) -> Option<String> {
    let text = std::fs::read_to_string(out_dir.join("frames.jsonl")).ok()?;
    let recs: Vec<serde_json::Value> = text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let median = |key: &str| {
        let mut v: Vec<f64> = recs.iter().filter_map(|r| r[key].as_f64()).collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    Some(format!(
        "{} pairs recorded in frames.jsonl (in the round {:.2} ms to hand over, median; {:.1} ms to write both PNGs in the background)",
        recs.len(),
        median("copy_ms"),
        median("write_ms")
    ))
}
