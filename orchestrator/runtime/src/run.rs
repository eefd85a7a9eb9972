//! One launched run: write the agents' configuration, spawn them, drive the rounds, stop the
//! agents, write `summary.json`. The rounds are [`super::driver`](crate::driver); the stop [`super::stop`](crate::stop).

use super::agents::{agent_config, followers_u32, initial_relative_positions};
use super::config::ModelSpec;
use super::driver::{LoopEnd, RoundDriver};
use super::motion::Vec2;
use super::options::{LaunchError, LaunchOptions};
use super::record::{RoundLog, write_json_atomic};
use super::stop::{clean_up_run, leftovers, stop_agents};
use super::summary::{Summary, summary_scenario_json};
use super::supervise::Supervisor;
use super::world::{Flight, World};
use broker_free_ipc::Node;
use std::io::IsTerminal;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;
use swarm_protocol::ports::{AsyncOrchestratorPorts, OrchestratorPorts};
use swarm_protocol::topics;
use swarm_protocol::trace::{self, ChromeTrace};

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> LaunchError + '_ {
    move |source| LaunchError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Launches the run and returns its summary (also written to `summary.json`). `interrupt` is
/// polled between waits: once set, the run stops in stages and its outcome is `interrupted`.
pub fn launch(opts: &LaunchOptions, interrupt: &AtomicBool) -> Result<Summary, LaunchError> {
    launch_on(opts, None, interrupt)
}

/// [`launch`], with the agents on the hosts of `hosts` (`swarm launch --hosts`) when given: the
/// hosts spawn them, the bridges carry the topics; the rounds are driven as on one host.
pub fn launch_on(
    opts: &LaunchOptions,
    hosts: Option<&super::hosts::HostsPlan>,
    interrupt: &AtomicBool,
) -> Result<Summary, LaunchError> {
    let s = &opts.scenario;
    let out = &opts.out_dir;
    // Refused before anything is written or opened.
    let n = followers_u32(s, hosts.is_some())?;
    if hosts.is_some() {
        let agents = u64::from(n) + 1;
        let needed = super::limits::open_files_needed_over_hosts(agents);
        // A limit that cannot be read is not checked (iceoryx2 names what fails, if anything).
        match super::limits::raise_open_files(needed) {
            Ok(limit) if limit < needed => {
                return Err(LaunchError::OpenFiles {
                    agents,
                    needed,
                    limit,
                });
            }
            Ok(_) => {}
            Err(e) => eprintln!("swarm launch: warning: cannot read the open-file limit: {e}"),
        }
    }
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).map_err(io_err(&logs))?;
    let mut config = agent_config(s, &opts.run_id, opts.move_from, hosts.is_some())?;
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
    let config_path = out.join("agent-config.json");
    write_json_atomic(&config_path, &config)?;
    let trace_dir = out.join("trace");
    let orchestrator_trace = opts.trace.as_ref().map(|_| ChromeTrace::new(0));
    if opts.trace.is_some() {
        std::fs::create_dir_all(&trace_dir).map_err(io_err(&trace_dir))?;
    }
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
    // Over hosts the commands go out on Zenoh, from the remote run's senders (set below).
    let mut ports = match hosts {
        Some(_) => OrchestratorPorts::open_listening(&node, n),
        None => OrchestratorPorts::open(&node, n),
    }
    .map_err(port_err)?;
    // Opened before any agent starts, like the lock-step ports (no query is sent unheard).
    let async_ports =
        match config.asynchronous {
            Some(_) => Some(AsyncOrchestratorPorts::open(&node, n).map_err(|source| {
                LaunchError::Port {
                    run: run.clone(),
                    source: Box::new(source),
                }
            })?),
            None => None,
        };
    let y0 = initial_relative_positions(s);
    let mut world = World::new(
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
    );
    let mut log = RoundLog::create(out)?;
    let mut sup = Supervisor::new();
    let config_arg = config_path.display().to_string();
    // Every agent is spawned before any hello is awaited: they start in parallel.
    let spawning = Instant::now();
    let mut remote = match hosts {
        Some(plan) => match super::hosts::RemoteRun::start(plan, opts, &config, &node) {
            Ok(mut r) => {
                ports.commands = r.take_commands();
                Some(r)
            }
            Err(e) => {
                drop(async_ports);
                drop(ports);
                drop(node);
                clean_up_run(&opts.run_id);
                return Err(LaunchError::Hosts(Box::new(e)));
            }
        },
        None => None,
    };
    for id in (0..=n).filter(|_| remote.is_none()) {
        let mut args = vec![
            "--config".to_owned(),
            config_arg.clone(),
            "--id".to_owned(),
            id.to_string(),
        ];
        if let Some((_, f)) = opts.faults.iter().find(|(a, _)| *a == id) {
            args.push(format!("--fault={}", f.to_arg()));
        }
        if opts.trace.is_some() {
            args.push(format!(
                "--trace-out={}",
                trace_dir.join(format!("agent-{id}.json")).display()
            ));
        }
        let log_path = logs.join(format!("agent-{id}.log"));
        if let Err(e) = sup.spawn(id, &opts.agent_bin, &args, Some(&log_path)) {
            // The agents started so far, and the run's resources, must not outlive the error.
            let _ = stop_agents(&ports, &mut sup, opts.stop_grace);
            drop(ports);
            drop(node);
            clean_up_run(&opts.run_id);
            return Err(e.into());
        }
    }
    let mut driver = RoundDriver {
        opts,
        ports: &ports,
        sup: &mut sup,
        world: &mut world,
        log: &mut log,
        interrupt,
        logs: &logs,
        async_ports: async_ports.as_ref(),
        remote: remote.as_ref(),
    };
    let hellos = driver.wait_for_hellos();
    let startup_seconds = spawning.elapsed().as_secs_f64();
    let (end, wall): (LoopEnd, f64) = match hellos {
        Some(fail) => (fail, 0.0),
        None => {
            let started = Instant::now();
            driver.log.start_clock();
            let end = match &orchestrator_trace {
                Some(t) => {
                    use tracing_subscriber::layer::SubscriberExt;
                    let sub = tracing_subscriber::registry().with(t.clone());
                    tracing::subscriber::with_default(sub, || driver.run())
                }
                None => driver.run(),
            };
            (end, started.elapsed().as_secs_f64())
        }
    };
    if opts.live && std::io::stderr().is_terminal() {
        eprintln!();
    }
    let agents = match &mut remote {
        Some(r) => r.stop(opts.stop_grace),
        None => stop_agents(&ports, &mut sup, opts.stop_grace),
    };
    drop(async_ports);
    drop(ports);
    drop(node);
    clean_up_run(&opts.run_id);
    let mut leftover_resources = leftovers(&opts.run_id);
    if let Some(r) = &remote {
        leftover_resources.extend(r.leftovers());
    }
    if let (Some(t), Some(path)) = (&orchestrator_trace, &opts.trace) {
        let own = trace_dir.join("orchestrator.json");
        let _ = t.write(&own);
        match &remote {
            Some(r) => {
                // The hosts' agents, each host's events shifted onto this machine's clock.
                let hosts = r.trace_inputs();
                let mut inputs = vec![trace::MergeInput {
                    path: own,
                    pid: 1,
                    shift_us: 0.0,
                }];
                inputs.extend(hosts.inputs);
                let mut processes = vec![(1, "swarm launch (this machine)".to_owned())];
                processes.extend(hosts.processes);
                let mut tracks = vec![(1, 0, "orchestrator".to_owned())];
                tracks.extend(hosts.tracks);
                trace::merge_from(&inputs, &processes, &tracks, path).map_err(io_err(path))?;
            }
            None => {
                let mut inputs = vec![own];
                let mut names = vec![(0, "orchestrator".to_owned())];
                for id in 0..=n {
                    inputs.push(trace_dir.join(format!("agent-{id}.json")));
                    let name = if id == 0 {
                        "agent 0 (leader)".to_owned()
                    } else {
                        format!("agent {id}")
                    };
                    names.push((id + 1, name));
                }
                trace::merge(&inputs, &names, path).map_err(io_err(path))?;
            }
        }
    }
    let rounds = log.lines();
    let violations = world.totals().safety_violations;
    let summary = Summary {
        run_id: run,
        outcome: end.outcome,
        safe: violations == 0,
        safety_violations: violations,
        exit_code: Summary::exit_code_of(end.outcome, violations),
        message: match &remote {
            Some(r) => r.annotate(end.message),
            None => end.message,
        },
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
        versions: serde_json::json!({
            "swarm": env!("CARGO_PKG_VERSION"),
            "iceoryx2": "0.10",
            "rustc_edition": "2024",
        }),
        asynchronous: end.async_stats.map(|b| *b),
        hosts: remote.as_ref().map(|r| r.host_ends_json()),
        bridges: remote.as_ref().map(|r| r.bridges_json()),
    };
    write_json_atomic(&out.join("summary.json"), &summary)?;
    Ok(summary)
}
