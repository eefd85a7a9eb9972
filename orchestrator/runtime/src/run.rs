//! One launched run: write the agents' configuration, start the agents where the placement
//! puts them ([`crate::fleet`]), drive the rounds ([`crate::driver`]), stop the agents, write
//! `summary.json`.

use super::agents::{agent_config, initial_relative_positions};
use super::config::{AgentConfig, ModelSpec};
use super::driver::{LoopEnd, RoundDriver};
use super::fleet::{Fleet, Placement, RunFiles};
use super::motion::Vec2;
use super::options::{LaunchError, LaunchOptions};
use super::record::{RoundLog, write_json_atomic};
use super::stop::{clean_up_run, leftovers};
use super::summary::{Summary, summary_scenario_json};
use super::world::{Flight, World};
use broker_free_ipc::Node;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;
use swarm_protocol::ports::AsyncOrchestratorPorts;
use swarm_protocol::topics;
use swarm_protocol::trace::ChromeTrace;

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> LaunchError + '_ {
    move |source| LaunchError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Launches the run on this machine and returns its summary (also written to `summary.json`).
/// `interrupt` is polled between waits: once set, the run stops in stages and its outcome is
/// `interrupted`.
pub fn launch(opts: &LaunchOptions, interrupt: &AtomicBool) -> Result<Summary, LaunchError> {
    launch_on(opts, Placement::ThisMachine, interrupt)
}

/// [`launch`], with the agents where `placement` puts them (`swarm launch --hosts`: the hosts
/// spawn them, the bridges carry the topics); the rounds are driven the same way.
pub fn launch_on(
    opts: &LaunchOptions,
    placement: Placement<'_>,
    interrupt: &AtomicBool,
) -> Result<Summary, LaunchError> {
    // Refused before anything is written or opened.
    let n = placement.followers(&opts.scenario)?;
    placement.check_limits(u64::from(n) + 1)?;
    let files = run_files(opts)?;
    let config = write_config(opts, n, &files)?;
    let orchestrator_trace = opts.trace.as_ref().map(|_| ChromeTrace::new(0));
    let run = opts.run_id.as_str().to_owned();
    let node = Node::open(&opts.run_id, topics::ORCHESTRATOR_NODE).map_err(|source| {
        LaunchError::Open {
            run: run.clone(),
            source: Box::new(source),
        }
    })?;
    let port_err = |source| LaunchError::Port {
        run: run.clone(),
        source: Box::new(source),
    };
    let mut ports = placement.open_ports(&node, n).map_err(port_err)?;
    // Opened before any agent starts, like the lock-step ports (no query is sent unheard).
    let async_ports = match config.asynchronous {
        Some(_) => Some(AsyncOrchestratorPorts::open(&node, n).map_err(port_err)?),
        None => None,
    };
    let mut world = new_world(opts, &config);
    let mut log = RoundLog::create(&opts.out_dir)?;
    // Every agent is started before any hello is awaited: they start in parallel.
    let spawning = Instant::now();
    let mut fleet = match placement.start(opts, &config, &files, &node, &mut ports) {
        Ok(f) => f,
        Err(e) => {
            // The run's resources must not outlive the error.
            drop(async_ports);
            drop(ports);
            drop(node);
            clean_up_run(&opts.run_id);
            return Err(e);
        }
    };
    let mut driver = RoundDriver {
        opts,
        ports: &ports,
        fleet: fleet.as_mut(),
        world: &mut world,
        log: &mut log,
        interrupt,
        logs: &files.logs,
        async_ports: async_ports.as_ref(),
    };
    let (end, startup_seconds, wall) = drive(&mut driver, spawning, orchestrator_trace.as_ref());
    let agents = fleet.stop(&ports, opts.stop_grace);
    drop(async_ports);
    drop(ports);
    drop(node);
    clean_up_run(&opts.run_id);
    let mut leftover_resources = leftovers(&opts.run_id);
    leftover_resources.extend(fleet.leftovers());
    if let (Some(t), Some(path)) = (&orchestrator_trace, &opts.trace) {
        let own = files.trace.join("orchestrator.json");
        let _ = t.write(&own);
        fleet.merge_trace(own, path).map_err(io_err(path))?;
    }
    let ended = Ended {
        end,
        startup_seconds,
        wall,
        rounds: log.lines(),
        agents,
        leftover_resources,
    };
    let summary = summarize(opts, run, ended, &world, fleet.as_ref());
    write_json_atomic(&opts.out_dir.join("summary.json"), &summary)?;
    Ok(summary)
}

/// Creates the run folder and its `logs/` (and `trace/` with `--trace`).
fn run_files(opts: &LaunchOptions) -> Result<RunFiles, LaunchError> {
    let out = &opts.out_dir;
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let files = RunFiles {
        config: out.join("agent-config.json"),
        logs: out.join("logs"),
        trace: out.join("trace"),
    };
    std::fs::create_dir_all(&files.logs).map_err(io_err(&files.logs))?;
    if opts.trace.is_some() {
        std::fs::create_dir_all(&files.trace).map_err(io_err(&files.trace))?;
    }
    Ok(files)
}

/// The agents' configuration for `n` followers, written to `agent-config.json`.
fn write_config(
    opts: &LaunchOptions,
    n: u32,
    files: &RunFiles,
) -> Result<AgentConfig, LaunchError> {
    let s = &opts.scenario;
    let out = &opts.out_dir;
    let mut config = agent_config(s, &opts.run_id, opts.move_from, n)?;
    // An agent that said hello early waits for the others before its first command: it must not
    // give up on its silence deadline before the launch gives up on the start-up (with 1,025
    // agents over hosts the start-up deadline is minutes, the silence deadline 60 s).
    let startup_ms = u64::try_from(opts.startup_timeout.as_millis()).unwrap_or(u64::MAX);
    config.waits.silence_ms = config
        .waits
        .silence_ms
        .max(startup_ms.saturating_add(10_000));
    if s.run.frames_every > 0 && matches!(config.perception.model, ModelSpec::Vision(_)) {
        config.frames = Some(super::config::FrameRecording {
            dir: std::path::absolute(out).map_err(io_err(out))?,
            every: s.run.frames_every,
        });
    }
    write_json_atomic(&files.config, &config)?;
    Ok(config)
}

/// The world (the truth) at the scenario's initial positions.
fn new_world(opts: &LaunchOptions, config: &AgentConfig) -> World {
    let s = &opts.scenario;
    let y0 = initial_relative_positions(s);
    World::new(
        Vec2::zeros(),
        &y0,
        s.initial_cells(),
        s.target_cells(),
        s.law(),
        Flight {
            d_min: s.safety.d_min,
            d_max: s.safety.d_max,
            path: config.path,
            max_speed: s.swarm.speed_mps,
            geofence_m: s.safety.geofence_m,
        },
    )
    .with_vehicle(s.vehicle.model, s.vehicle.wind_seed)
    .with_derotation(s.perception.use_attitude)
}

/// Waits for every hello, then drives the rounds (inside the orchestrator's trace with
/// `--trace`): the end, the start-up's seconds and the rounds' wall-clock seconds.
fn drive(
    driver: &mut RoundDriver<'_>,
    spawning: Instant,
    trace: Option<&ChromeTrace>,
) -> (LoopEnd, f64, f64) {
    let hellos = driver.wait_for_hellos();
    let startup_seconds = spawning.elapsed().as_secs_f64();
    match hellos {
        Some(fail) => (fail, startup_seconds, 0.0),
        None => {
            let started = Instant::now();
            driver.log.start_clock();
            let end = match trace {
                Some(t) => {
                    use tracing_subscriber::layer::SubscriberExt;
                    let sub = tracing_subscriber::registry().with(t.clone());
                    tracing::subscriber::with_default(sub, || driver.run())
                }
                None => driver.run(),
            };
            (end, startup_seconds, started.elapsed().as_secs_f64())
        }
    }
}

/// What the end of a run gave, for its summary.
struct Ended {
    end: LoopEnd,
    startup_seconds: f64,
    wall: f64,
    rounds: u64,
    agents: Vec<super::summary::AgentEnd>,
    leftover_resources: Vec<String>,
}

/// The run's `summary.json`.
fn summarize(
    opts: &LaunchOptions,
    run: String,
    ended: Ended,
    world: &World,
    fleet: &dyn Fleet,
) -> Summary {
    let s = &opts.scenario;
    let Ended {
        end,
        startup_seconds,
        wall,
        rounds,
        agents,
        leftover_resources,
    } = ended;
    let violations = world.totals().safety_violations;
    Summary {
        run_id: run,
        outcome: end.outcome,
        safe: violations == 0,
        safety_violations: violations,
        exit_code: Summary::exit_code_of(end.outcome, violations),
        message: fleet.annotate(end.message),
        failed_agent: end.failed_agent,
        failed_status: end.failed_status,
        event: end.event,
        rounds,
        converged_at_round: end.converged_at.map(|c| c.0),
        sim_seconds_to_convergence: end.converged_at.map(|c| c.1),
        sim_seconds: world.sim_time_s(),
        wall_seconds: wall,
        startup_seconds,
        rounds_per_second: if wall > 0.0 {
            rounds as f64 / wall
        } else {
            0.0
        },
        monitors: *world.totals(),
        final_z: world.z(),
        agents,
        leftover_resources,
        seed: s.seed,
        scenario: summary_scenario_json(s),
        versions: super::build_info::versions_json(),
        asynchronous: end.async_stats.map(|b| *b),
        hosts: fleet.hosts_json(),
        bridges: fleet.bridges_json(),
    }
}
