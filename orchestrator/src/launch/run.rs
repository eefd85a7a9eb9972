//! One launched run: spawn the agents, drive lock-step rounds, monitor, record, stop.

use super::chrome_trace::{self, ChromeTrace};
use super::config::{
    AgentConfig, ErrorSample, Fault, ModelSpec, MoveFrom, PerceptionSpec, SigmaSpec, VisionSpec,
    Waits,
};
use super::motion::Vec2;
use super::record::{RecordError, RoundLog, write_json_atomic};
use super::scheduler::Scheduler;
use super::supervise::{SpawnError, Supervisor, describe_status};
use super::world::{Totals, World, WorldError};
use crate::scenario::{PerceptionModel, Scenario};
use broker_free_ipc::agent_to_orchestrator::{Exiting, Hello, Report};
use broker_free_ipc::channel::{PortOpenError, ReceiveError, SendError};
use broker_free_ipc::names::{NameError, Topic};
use broker_free_ipc::orchestrator_to_agent::{CommandKind, RoundCommand};
use broker_free_ipc::{Publisher, RunId, Subscriber, Swarm, SwarmOpenError};
use serde::Serialize;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How to launch a run.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// The validated scenario.
    pub scenario: Scenario,
    /// The run id (IPC prefix).
    pub run_id: RunId,
    /// Folder for `rounds.jsonl`, `summary.json`, the agents' configuration and logs.
    pub out_dir: PathBuf,
    /// The `agent` binary.
    pub agent_bin: PathBuf,
    /// Write a merged Chrome trace of all processes here.
    pub trace: Option<PathBuf>,
    /// What the movers' displacements start from.
    pub move_from: MoveFrom,
    /// Faults to inject, by agent.
    pub faults: Vec<(u32, Fault)>,
    /// Run exactly this many rounds, even after convergence (benchmarks); `None`: stop at
    /// convergence or at `run.max_rounds`.
    pub rounds: Option<u64>,
    /// Print the live line (when stderr is a terminal).
    pub live: bool,
    /// Waiting for all agents to say hello.
    pub startup_timeout: Duration,
    /// Each stage of the staged stop.
    pub stop_grace: Duration,
}

/// Launching failed before any round could run, or the recording failed.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The output folder could not be created or written.
    #[error("cannot write {path}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// The scenario cannot be launched as it is.
    #[error("scenario {origin}: {reason}")]
    Scenario {
        /// Where it came from.
        origin: String,
        /// What is wrong.
        reason: String,
    },
    /// The empirical data set could not be read.
    #[error("{path}: {reason}")]
    Empirical {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Joining the run failed.
    #[error("cannot open run {run}")]
    Open {
        /// The run.
        run: String,
        /// The error.
        #[source]
        source: Box<SwarmOpenError>,
    },
    /// A port could not be opened.
    #[error("cannot open a port of run {run}")]
    Port {
        /// The run.
        run: String,
        /// The error.
        #[source]
        source: Box<PortOpenError>,
    },
    /// A topic name is invalid.
    #[error("topic name")]
    Name(#[from] NameError),
    /// An agent could not be started.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// Recording failed.
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// Reached the target: controller cells equal the target and every true `y_i` is in its
    /// target cell.
    Converged,
    /// Ran the requested number of rounds (`--rounds`).
    RoundsDone,
    /// `run.max_rounds` rounds without converging.
    NotConverged,
    /// Interrupted (Ctrl-C / SIGTERM).
    Interrupted,
    /// An agent exited during the run.
    AgentCrashed,
    /// An agent did not report within the round deadline.
    AgentHung,
    /// The agents did not all start.
    StartupFailed,
    /// A monitor found the agents inconsistent with the world, or IPC failed.
    Error,
}

impl Outcome {
    /// The exit code of `swarm launch` for this outcome.
    pub fn exit_code(self) -> u8 {
        match self {
            Outcome::Converged | Outcome::RoundsDone => 0,
            Outcome::NotConverged => 1,
            Outcome::Error => 2,
            Outcome::AgentCrashed | Outcome::AgentHung | Outcome::StartupFailed => 3,
            Outcome::Interrupted => 130,
        }
    }
}

/// The end of one agent process.
#[derive(Debug, Clone, Serialize)]
pub struct AgentEnd {
    /// The agent.
    pub agent: u32,
    /// Its process id.
    pub pid: u32,
    /// `exited`, `terminated` (SIGTERM) or `killed` (SIGKILL).
    pub stage: String,
    /// `exit status 0`, `killed by signal 9 (SIGKILL)`, ...
    pub status: String,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The run id.
    pub run_id: String,
    /// The outcome.
    pub outcome: Outcome,
    /// What happened, in words (names the agent and its exit status on a failure).
    pub message: String,
    /// The agent that failed, if any.
    pub failed_agent: Option<u32>,
    /// Its exit status, if it exited.
    pub failed_status: Option<String>,
    /// Rounds completed and recorded.
    pub rounds: u64,
    /// The first round after which the run had converged.
    pub converged_at_round: Option<u64>,
    /// Simulated seconds at convergence.
    pub sim_seconds_to_convergence: Option<f64>,
    /// Simulated seconds at the end.
    pub sim_seconds: f64,
    /// Wall-clock seconds of the rounds (start-up and stop excluded).
    pub wall_seconds: f64,
    /// Rounds per wall-clock second.
    pub rounds_per_second: f64,
    /// Monitor totals: estimates, contract violations, skipped rounds, safety.
    pub monitors: Totals,
    /// `z` at the end.
    pub final_z: Vec<[i64; 2]>,
    /// Agents whose final position (reported at stop) differs from the world's.
    pub final_position_mismatches: Vec<u32>,
    /// Every agent process and how it ended.
    pub agents: Vec<AgentEnd>,
    /// Shared-memory files of the run still present after the stop.
    pub leftover_resources: Vec<String>,
    /// The scheduler's seed (the scenario's seed).
    pub seed: u64,
    /// The scenario as run.
    pub scenario: serde_json::Value,
    /// Versions.
    pub versions: serde_json::Value,
}

/// The follower count as `u32` (the wire's agent ids).
fn followers_u32(s: &Scenario) -> Result<u32, LaunchError> {
    let n = u32::try_from(s.swarm.followers).unwrap_or(u32::MAX);
    if n as usize + 1 > broker_free_ipc::MAX_AGENTS + 1 || n < 2 {
        return Err(LaunchError::Scenario {
            origin: s.origin.clone(),
            reason: format!(
                "swarm.followers = {}: a launched swarm needs 2..={} followers",
                s.swarm.followers,
                broker_free_ipc::MAX_AGENTS
            ),
        });
    }
    Ok(n)
}

/// The initial relative positions: the given positions, else the initial cells' values.
pub fn initial_relative_positions(s: &Scenario) -> Vec<Vec2> {
    match &s.initial.positions {
        Some(p) => p
            .iter()
            .map(|p| {
                let (x, y) = p.to_cartesian();
                [x, y]
            })
            .collect(),
        None => s
            .initial
            .cells
            .iter()
            .map(|c| {
                let (x, y) = s.quantizer.cartesian(*c);
                [x, y]
            })
            .collect(),
    }
}

/// Reads an empirical perception data set: a CSV with a header naming the columns `r`, `theta`,
/// `r_hat`, `theta_hat` (radians; also accepted: `r_true`, `theta_true`, `r_est`, `theta_est`).
/// An empty, `nan` or `none` estimate means the estimate failed.
pub fn read_empirical(path: &Path) -> Result<Vec<ErrorSample>, LaunchError> {
    let err = |reason: String| LaunchError::Empirical {
        path: path.to_path_buf(),
        reason,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| err(format!("cannot read: {e}")))?;
    let headers = rdr
        .headers()
        .map_err(|e| err(format!("no header line: {e}")))?
        .clone();
    let col = |names: &[&str]| headers.iter().position(|h| names.contains(&h));
    let need = |names: &[&str]| {
        col(names).ok_or_else(|| {
            err(format!(
                "missing column {:?} (header: {:?})",
                names[0],
                headers.iter().collect::<Vec<_>>()
            ))
        })
    };
    let (ci, ct) = (need(&["r", "r_true"])?, need(&["theta", "theta_true"])?);
    let (ch, cth) = (
        need(&["r_hat", "r_est", "r_estimated"])?,
        need(&["theta_hat", "theta_est", "theta_estimated"])?,
    );
    let mut out = Vec::new();
    for (line, rec) in rdr.records().enumerate() {
        let row = line + 2;
        let rec = rec.map_err(|e| err(format!("line {row}: {e}")))?;
        let field = |c: usize| rec.get(c).unwrap_or("");
        let num = |c: usize| -> Result<f64, LaunchError> {
            field(c).parse::<f64>().map_err(|_| {
                err(format!(
                    "line {row}, column {:?}: {:?} is not a number",
                    &headers[c],
                    field(c)
                ))
            })
        };
        let opt = |c: usize| -> Result<Option<f64>, LaunchError> {
            let f = field(c);
            if f.is_empty() || f.eq_ignore_ascii_case("nan") || f.eq_ignore_ascii_case("none") {
                Ok(None)
            } else {
                num(c).map(Some)
            }
        };
        let (r, theta) = (num(ci)?, num(ct)?);
        if !(r.is_finite() && r > 0.0 && theta.is_finite()) {
            return Err(err(format!(
                "line {row}: true value r = {r}, theta = {theta}: expected r > 0 and a finite angle"
            )));
        }
        let est = match (opt(ch)?, opt(cth)?) {
            (Some(rh), Some(th)) if rh.is_finite() && rh > 0.0 && th.is_finite() => Some((rh, th)),
            _ => None,
        };
        out.push(agent_error_sample(r, theta, est));
    }
    if out.is_empty() {
        return Err(err("no data rows".into()));
    }
    Ok(out)
}

fn agent_error_sample(r: f64, theta: f64, est: Option<(f64, f64)>) -> ErrorSample {
    match est {
        Some((rh, th)) => ErrorSample {
            r,
            ln_ratio: Some((rh / r).ln()),
            dtheta: Some(super::motion::wrap_angle(th - theta)),
        },
        None => ErrorSample {
            r,
            ln_ratio: None,
            dtheta: None,
        },
    }
}

/// The agents' configuration for a scenario.
pub fn agent_config(
    s: &Scenario,
    run_id: &RunId,
    move_from: MoveFrom,
) -> Result<AgentConfig, LaunchError> {
    let followers = followers_u32(s)?;
    let p = &s.perception;
    let model = match p.model {
        PerceptionModel::Exact => ModelSpec::Exact,
        PerceptionModel::Contract => ModelSpec::Contract,
        PerceptionModel::Lognormal => ModelSpec::Lognormal {
            sigma_r: SigmaSpec {
                base: p.sigma_r0,
                per_metre: p.sigma_r_slope,
            },
            sigma_theta: SigmaSpec {
                base: p.sigma_theta_deg.to_radians(),
                per_metre: 0.0,
            },
        },
        PerceptionModel::Empirical => {
            let file = p.file.as_ref().ok_or_else(|| LaunchError::Scenario {
                origin: s.origin.clone(),
                reason: "perception.file: the empirical model needs a data set".into(),
            })?;
            ModelSpec::Empirical {
                samples: read_empirical(file)?,
            }
        }
        PerceptionModel::Vision => ModelSpec::Vision(VisionSpec {
            environment: s.environment.kind.clone(),
            seed: s.seed,
            weather: vision::Weather {
                fog: s.environment.fog,
                ..vision::Weather::default()
            },
            camera: vision::Camera::default(),
            pipeline: vision::PipelineOptions::with_detector(s.perception.detector),
        }),
    };
    let round_ms = s.run.round_timeout_ms.max(1);
    Ok(AgentConfig {
        run_id: run_id.as_str().to_owned(),
        followers,
        seed: s.seed,
        step_radius: s.quantizer.step_radius(),
        sectors: s.quantizer.sectors(),
        omega: s.omega.get(),
        angle_update: s.angle_update,
        targets: s.target_cells(),
        perception: PerceptionSpec {
            model,
            dropout: p.dropout,
        },
        path: s.motion,
        move_from,
        max_speed_mps: s.swarm.speed_mps,
        altitude_m: s.swarm.altitude_m,
        // Agents give up on a silent peer after half the round deadline, so their own report
        // (naming what they waited for) reaches the orchestrator before it gives up on the round
        // and the hung agent is the one named.
        waits: Waits {
            peer_ms: (round_ms / 2).max(1),
            ..Waits::default()
        },
        // Set by `launch` (it knows the run folder).
        frames: None,
    })
}

/// The scenario as run, nested by section, for `summary.json` and the bench report (the flat
/// keys of `swarm check --json` are `commands::check::check_scenario_json`).
pub fn summary_scenario_json(s: &Scenario) -> serde_json::Value {
    serde_json::json!({
        "name": s.name,
        "origin": s.origin,
        "seed": s.seed,
        "swarm": {"followers": s.swarm.followers, "altitude_m": s.swarm.altitude_m, "speed_mps": s.swarm.speed_mps},
        "quantizer": {"step_radius": s.quantizer.step_radius(), "sectors": s.quantizer.sectors(),
                      "omega": s.omega.get(), "angle_update": s.angle_update.name()},
        "safety": {"d_min": s.safety.d_min, "d_max": s.safety.d_max},
        "formation": {"shape": s.formation.shape.name(), "spacing_m": s.formation.spacing_m,
                      "heading_deg": s.formation.heading_deg, "target_cells": s.target_cells()},
        "initial": {"kind": s.initial.kind.name(), "cells": s.initial.cells},
        "perception": {"model": s.perception.model.name(), "dropout": s.perception.dropout,
                       "sigma_r0": s.perception.sigma_r0, "sigma_r_slope": s.perception.sigma_r_slope,
                       "sigma_theta_deg": s.perception.sigma_theta_deg,
                       "file": s.perception.file, "detector": s.perception.detector.name()},
        "environment": {"kind": s.environment.kind.name(), "fog": s.environment.fog},
        "motion": {"path": s.motion},
        "run": {"max_rounds": s.run.max_rounds, "round_timeout_ms": s.run.round_timeout_ms,
                "frames_every": s.run.frames_every},
    })
}

/// The command topic of agent `id` (must match the agent's `agent::runtime::command_topic`).
fn command_topic(id: u32) -> Result<Topic, NameError> {
    Topic::custom(&format!("o2a/agent-command/{id}"))
}

/// The seed carried by the command of `round` (each agent mixes in its id).
fn round_seed(seed: u64, round: u64) -> u64 {
    let mut z = seed ^ round.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

struct Ports {
    commands: Vec<Publisher<RoundCommand>>,
    reports: Subscriber<Report>,
    hellos: Subscriber<Hello>,
    exits: Subscriber<Exiting>,
    /// The orchestrator's node; declared last so it is dropped after every port.
    _swarm: Swarm,
}

/// How the round loop ended.
struct LoopEnd {
    outcome: Outcome,
    message: String,
    failed_agent: Option<u32>,
    failed_status: Option<String>,
    /// Round and simulated seconds at the first convergence.
    converged_at: Option<(u64, f64)>,
}

impl LoopEnd {
    fn new(outcome: Outcome, message: impl Into<String>) -> Self {
        Self {
            outcome,
            message: message.into(),
            failed_agent: None,
            failed_status: None,
            converged_at: None,
        }
    }

    fn at(mut self, converged_at: Option<(u64, f64)>) -> Self {
        self.converged_at = self.converged_at.or(converged_at);
        self
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> LaunchError + '_ {
    move |source| LaunchError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Launches the run and returns its summary (also written to `summary.json`). `interrupt` is
/// polled between waits: once set, the run stops in stages and its outcome is `interrupted`.
pub fn launch(opts: &LaunchOptions, interrupt: &AtomicBool) -> Result<Summary, LaunchError> {
    let s = &opts.scenario;
    let out = &opts.out_dir;
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).map_err(io_err(&logs))?;
    let n = followers_u32(s)?;
    let mut config = agent_config(s, &opts.run_id, opts.move_from)?;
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
    let port = |source| LaunchError::Port {
        run: run.clone(),
        source: Box::new(source),
    };
    let swarm = Swarm::open(&opts.run_id, "orchestrator").map_err(|source| LaunchError::Open {
        run: run.clone(),
        source: Box::new(source),
    })?;
    // Subscribers first, so no hello or report is sent before anyone listens.
    let reports = swarm.report_subscriber().map_err(port)?;
    let hellos = swarm.hello_subscriber().map_err(port)?;
    let exits = swarm.exiting_subscriber().map_err(port)?;
    let mut commands = Vec::with_capacity(n as usize + 1);
    for id in 0..=n {
        commands.push(
            swarm
                .publisher::<RoundCommand>(&command_topic(id)?)
                .map_err(port)?,
        );
    }
    let ports = Ports {
        commands,
        reports,
        hellos,
        exits,
        _swarm: swarm,
    };
    let y0 = initial_relative_positions(s);
    let mut world = World::new(
        [0.0, 0.0],
        &y0,
        s.initial_cells(),
        s.target_cells(),
        s.law(),
        (s.safety.d_min, s.safety.d_max),
        config.path,
        s.swarm.speed_mps,
    );
    let mut log = RoundLog::create(out)?;
    let mut sup = Supervisor::new();
    let mut pids = Vec::new();
    let config_arg = config_path.display().to_string();
    for id in 0..=n {
        let p = world.position(id as usize);
        let mut args = vec![
            "--config".to_owned(),
            config_arg.clone(),
            "--id".to_owned(),
            id.to_string(),
            format!("--position={},{}", p[0], p[1]),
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
        pids.push((id, sup.spawn(id, &opts.agent_bin, &args, Some(&log_path))?));
    }
    let (end, wall) =
        match wait_for_hellos(&ports, &mut sup, n, opts.startup_timeout, interrupt, &logs) {
            Some(fail) => (fail, 0.0),
            None => {
                let started = Instant::now();
                log.start_clock();
                let mut body = || {
                    round_loop(
                        opts, &ports, &mut sup, &mut world, &mut log, interrupt, &logs,
                    )
                };
                let end = match &orchestrator_trace {
                    Some(t) => {
                        use tracing_subscriber::layer::SubscriberExt;
                        let sub = tracing_subscriber::registry().with(t.clone());
                        tracing::subscriber::with_default(sub, body)
                    }
                    None => body(),
                };
                (end, started.elapsed().as_secs_f64())
            }
        };
    if opts.live && std::io::stderr().is_terminal() {
        eprintln!();
    }
    // Staged stop: ask (STOP with the last follow displacement; each agent answers with its
    // final position, then waits for a second STOP before it exits), wait, SIGTERM, wait, SIGKILL.
    let mut mismatches = Vec::new();
    let endings = {
        let ports = &ports;
        let world = &mut world;
        let mismatches = &mut mismatches;
        let grace = opts.stop_grace;
        sup.stop(
            || {
                for id in 0..=n {
                    let f = world.take_follow(id as usize);
                    let cmd = RoundCommand {
                        kind: CommandKind::STOP,
                        round: 0,
                        follow_dx: f[0],
                        follow_dy: f[1],
                        ..Default::default()
                    };
                    let _ = ports.commands[id as usize].send(&cmd);
                }
                let deadline = Instant::now() + grace / 2;
                let mut reported = vec![false; n as usize + 1];
                while reported.iter().any(|r| !r) {
                    let left = deadline.saturating_duration_since(Instant::now());
                    let Ok(Some(r)) = ports.reports.recv_timeout(left) else {
                        break;
                    };
                    let k = r.agent as usize;
                    if r.round != 0 || k >= reported.len() {
                        continue;
                    }
                    reported[k] = true;
                    let w = world.position(k);
                    if !super::world::same_position(w, [r.position_x, r.position_y]) {
                        mismatches.push(r.agent);
                    }
                }
                for (k, ok) in reported.iter().enumerate() {
                    if !ok {
                        tracing::debug!(agent = k, "no final report at stop");
                    }
                }
                let bye = RoundCommand {
                    kind: CommandKind::STOP,
                    round: 1,
                    ..Default::default()
                };
                for c in &ports.commands {
                    let _ = c.send(&bye);
                }
            },
            grace,
        )
    };
    while let Ok(Some(_)) = ports.exits.try_recv() {}
    let agents: Vec<AgentEnd> = endings
        .iter()
        .map(|(id, e)| AgentEnd {
            agent: *id,
            pid: pids.iter().find(|(a, _)| a == id).map_or(0, |(_, p)| *p),
            stage: e.stage().to_owned(),
            status: describe_status(e.status()),
        })
        .collect();
    drop(ports);
    clean_up_run(&opts.run_id);
    let leftover_resources = leftovers(&opts.run_id);
    if let (Some(t), Some(path)) = (&orchestrator_trace, &opts.trace) {
        let own = trace_dir.join("orchestrator.json");
        let _ = t.write(&own);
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
        chrome_trace::merge(&inputs, &names, path).map_err(io_err(path))?;
    }
    let rounds = log.lines();
    let totals = *world.totals();
    let summary = Summary {
        run_id: run.clone(),
        outcome: end.outcome,
        message: end.message,
        failed_agent: end.failed_agent,
        failed_status: end.failed_status,
        rounds,
        converged_at_round: end.converged_at.map(|c| c.0),
        sim_seconds_to_convergence: end.converged_at.map(|c| c.1),
        sim_seconds: world.sim_time_s(),
        wall_seconds: wall,
        rounds_per_second: if wall > 0.0 {
            rounds as f64 / wall
        } else {
            0.0
        },
        monitors: totals,
        final_z: world.z(),
        final_position_mismatches: mismatches,
        agents,
        leftover_resources,
        seed: s.seed,
        scenario: summary_scenario_json(s),
        versions: serde_json::json!({
            "swarm": env!("CARGO_PKG_VERSION"),
            "iceoryx2": "0.10",
            "rustc_edition": "2024",
        }),
    };
    write_json_atomic(&out.join("summary.json"), &summary)?;
    Ok(summary)
}

/// Once every process of the run has exited: removes the resources of dead nodes (agents that
/// were killed cannot clean up after themselves) and the run's leftover files. Agents that exit
/// at the same moment clean up too, so this retries for a moment while nodes are still listed.
fn clean_up_run(run: &RunId) {
    use broker_free_ipc::liveness::{LeftoverError, remove_dead_nodes, remove_run_leftovers};
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        if let Err(e) = remove_dead_nodes(run) {
            tracing::debug!(error = %e, "dead-node cleanup");
        }
        match remove_run_leftovers(run) {
            Ok(_) => return,
            Err(LeftoverError::StillInUse { .. }) if Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => {
                tracing::warn!(run = %run, error = %e, "run leftovers not removed");
                return;
            }
        }
    }
}

/// Files under /dev/shm and the iceoryx2 folders that carry the run's prefix.
pub fn leftovers(run: &RunId) -> Vec<String> {
    let prefix = run.iceoryx_prefix();
    let mut out = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        collect_matching(Path::new(dir), &prefix, &mut out, 0);
    }
    out
}

fn collect_matching(dir: &Path, needle: &str, out: &mut Vec<String>, depth: u32) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        if e.file_name().to_string_lossy().contains(needle) {
            out.push(path.display().to_string());
        } else if depth < 4 && e.file_type().is_ok_and(|t| t.is_dir()) {
            collect_matching(&path, needle, out, depth + 1);
        }
    }
}

/// The last lines of an agent's log, for error messages.
fn log_tail(logs: &Path, id: u32) -> String {
    let text = std::fs::read_to_string(logs.join(format!("agent-{id}.log"))).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let tail = lines[lines.len().saturating_sub(3)..].join(" | ");
    if tail.is_empty() {
        String::new()
    } else {
        format!(" (its log: {tail})")
    }
}

fn crashed(id: u32, status: std::process::ExitStatus, round: u64, logs: &Path) -> LoopEnd {
    let st = describe_status(status);
    LoopEnd {
        outcome: Outcome::AgentCrashed,
        message: format!(
            "agent {id} exited during round {round} with {st}{}",
            log_tail(logs, id)
        ),
        failed_agent: Some(id),
        failed_status: Some(st),
        converged_at: None,
    }
}

fn wait_for_hellos(
    ports: &Ports,
    sup: &mut Supervisor,
    n: u32,
    timeout: Duration,
    interrupt: &AtomicBool,
    logs: &Path,
) -> Option<LoopEnd> {
    let deadline = Instant::now() + timeout;
    let mut ready = vec![false; n as usize + 1];
    while ready.iter().any(|r| !r) {
        if interrupt.load(Ordering::Relaxed) {
            return Some(LoopEnd::new(
                Outcome::Interrupted,
                "interrupted during start-up",
            ));
        }
        if let Some((id, status)) = sup.poll_exits().first() {
            let mut e = crashed(*id, *status, 0, logs);
            e.outcome = Outcome::StartupFailed;
            e.message = format!(
                "agent {id} exited during start-up with {}{}",
                describe_status(*status),
                log_tail(logs, *id)
            );
            return Some(e);
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            let missing: Vec<usize> = (0..ready.len()).filter(|i| !ready[*i]).collect();
            return Some(LoopEnd::new(
                Outcome::StartupFailed,
                format!("agents {missing:?} did not start within {timeout:?}"),
            ));
        }
        match ports
            .hellos
            .recv_timeout(left.min(Duration::from_millis(50)))
        {
            Ok(Some(h)) if (h.agent as usize) < ready.len() && h.ready != 0 => {
                ready[h.agent as usize] = true;
            }
            Ok(_) => {}
            Err(_) if interrupt.load(Ordering::Relaxed) => {
                return Some(LoopEnd::new(
                    Outcome::Interrupted,
                    "interrupted during start-up",
                ));
            }
            Err(e) => {
                return Some(LoopEnd::new(
                    Outcome::Error,
                    format!("receiving hellos failed: {e}"),
                ));
            }
        }
    }
    None
}

enum Wait {
    Got([Report; 2]),
    End(LoopEnd),
}

/// Waits for the reports of `lo` and `lo + 1` for `round`, watching for exits and Ctrl-C.
#[allow(clippy::too_many_arguments)]
fn wait_reports(
    ports: &Ports,
    sup: &mut Supervisor,
    round: u64,
    lo: u32,
    timeout: Duration,
    interrupt: &AtomicBool,
    logs: &Path,
) -> Result<Wait, ReceiveError> {
    let deadline = Instant::now() + timeout;
    let mut got: [Option<Report>; 2] = [None, None];
    // Slices short enough to notice a crashed agent or Ctrl-C promptly; a report ends the wait
    // at once, so the slices cost nothing when all is well.
    let slice = Duration::from_millis(100);
    loop {
        if let [Some(a), Some(b)] = got {
            return Ok(Wait::Got([a, b]));
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            let missing: Vec<u32> = (0..2)
                .filter(|k| got[*k].is_none())
                .map(|k| lo + k as u32)
                .collect();
            let mut e = LoopEnd::new(
                Outcome::AgentHung,
                format!(
                    "agent {} did not report round {round} within {} ms (still running: hung)",
                    missing[0],
                    timeout.as_millis()
                ),
            );
            e.failed_agent = missing.first().copied();
            return Ok(Wait::End(e));
        }
        match ports.reports.recv_timeout(left.min(slice))? {
            Some(r) if r.round == round && (r.agent == lo || r.agent == lo + 1) => {
                got[(r.agent - lo) as usize] = Some(r);
                continue;
            }
            Some(_) => continue,
            None => {}
        }
        if let Some((id, status)) = sup.poll_exits().first() {
            return Ok(Wait::End(crashed(*id, *status, round, logs)));
        }
        if interrupt.load(Ordering::Relaxed) {
            return Ok(Wait::End(LoopEnd::new(
                Outcome::Interrupted,
                format!("interrupted in round {round}"),
            )));
        }
    }
}

fn send_round(
    ports: &Ports,
    world: &mut World,
    round: u64,
    seed: u64,
    lo: u32,
) -> Result<(), SendError> {
    for id in [lo - 1, lo, lo + 1] {
        let f = world.take_follow(id as usize);
        let cmd = RoundCommand {
            round,
            seed,
            pair_lo: lo,
            pair_hi: lo + 1,
            kind: CommandKind::ROUND,
            follow_dx: f[0],
            follow_dy: f[1],
            ..Default::default()
        };
        ports.commands[id as usize].send(&cmd)?;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn round_loop(
    opts: &LaunchOptions,
    ports: &Ports,
    sup: &mut Supervisor,
    world: &mut World,
    log: &mut RoundLog,
    interrupt: &AtomicBool,
    logs: &Path,
) -> LoopEnd {
    let mut converged_at = None;
    let end = rounds(
        opts,
        ports,
        sup,
        world,
        log,
        interrupt,
        logs,
        &mut converged_at,
    );
    end.at(converged_at)
}

/// The rounds loop. A failure that coincides with a Ctrl-C (an iceoryx2 send or wait cut short
/// by the signal) is an interruption, not an error.
#[allow(clippy::too_many_arguments)]
fn rounds(
    opts: &LaunchOptions,
    ports: &Ports,
    sup: &mut Supervisor,
    world: &mut World,
    log: &mut RoundLog,
    interrupt: &AtomicBool,
    logs: &Path,
    converged_at: &mut Option<(u64, f64)>,
) -> LoopEnd {
    let end = rounds_loop(opts, ports, sup, world, log, interrupt, logs, converged_at);
    if !matches!(end.outcome, Outcome::Error) {
        return end;
    }
    // The signal cuts the wait short (iceoryx2 reports `InterruptSignal`) before the Ctrl-C
    // handler's thread has set the flag: give it a moment.
    let deadline = Instant::now() + Duration::from_millis(250);
    while !interrupt.load(Ordering::SeqCst) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    if interrupt.load(Ordering::SeqCst) {
        return LoopEnd::new(
            Outcome::Interrupted,
            format!("interrupted ({})", end.message),
        );
    }
    end
}

#[allow(clippy::too_many_arguments)]
fn rounds_loop(
    opts: &LaunchOptions,
    ports: &Ports,
    sup: &mut Supervisor,
    world: &mut World,
    log: &mut RoundLog,
    interrupt: &AtomicBool,
    logs: &Path,
    converged_at: &mut Option<(u64, f64)>,
) -> LoopEnd {
    let s = &opts.scenario;
    let n = world.followers() as u32;
    let mut scheduler = Scheduler::new(s.seed, n);
    let timeout = Duration::from_millis(s.run.round_timeout_ms.max(1));
    let budget = opts.rounds.unwrap_or(s.run.max_rounds);
    let live = opts.live && std::io::stderr().is_terminal();
    let mut last_live = Instant::now();
    if world.converged() && opts.rounds.is_none() {
        *converged_at = Some((0, 0.0));
        return LoopEnd::new(
            Outcome::Converged,
            "converged: the initial state is the target",
        );
    }
    for round in 1..=budget {
        if interrupt.load(Ordering::Relaxed) {
            return LoopEnd::new(
                Outcome::Interrupted,
                format!("interrupted before round {round}"),
            );
        }
        let lo = scheduler.next_pair();
        let span = tracing::info_span!("round", round, lo).entered();
        if let Err(e) = send_round(ports, world, round, round_seed(s.seed, round), lo) {
            if let Some((id, status)) = sup.poll_exits().first() {
                return crashed(*id, *status, round, logs);
            }
            return LoopEnd::new(
                Outcome::Error,
                format!("round {round}: sending failed: {e}"),
            );
        }
        let reports = match wait_reports(ports, sup, round, lo, timeout, interrupt, logs) {
            Ok(Wait::Got(r)) => r,
            Ok(Wait::End(e)) => return e,
            Err(e) => {
                return LoopEnd::new(
                    Outcome::Error,
                    format!("round {round}: receiving failed: {e}"),
                );
            }
        };
        let record = {
            let _m = tracing::info_span!("monitor", round).entered();
            match world.apply(round, lo as usize, [&reports[0], &reports[1]]) {
                Ok(r) => r,
                Err(e @ WorldError::Law { .. })
                | Err(e @ WorldError::Position { .. })
                | Err(e @ WorldError::UnexpectedReport { .. }) => {
                    return LoopEnd::new(Outcome::Error, format!("monitor: {e}"));
                }
            }
        };
        drop(span);
        if let Err(e) = log.write(&record) {
            return LoopEnd::new(Outcome::Error, format!("recording failed: {e}"));
        }
        if live && last_live.elapsed() >= Duration::from_millis(100) {
            last_live = Instant::now();
            live_line(round, world);
        }
        if record.converged && converged_at.is_none() {
            *converged_at = Some((round, world.sim_time_s()));
            if opts.rounds.is_none() {
                if live {
                    live_line(round, world);
                }
                return LoopEnd::new(
                    Outcome::Converged,
                    format!("converged after {round} rounds"),
                );
            }
        }
    }
    if live {
        live_line(budget, world);
    }
    match opts.rounds {
        Some(r) => LoopEnd::new(Outcome::RoundsDone, format!("ran {r} rounds")),
        None => LoopEnd::new(
            Outcome::NotConverged,
            format!("did not converge within {budget} rounds (run.max_rounds)"),
        ),
    }
}

fn live_line(round: u64, world: &World) {
    let t = world.totals();
    eprint!(
        "\r\x1b[2Kround {round:>8}  z-spread {:>3}  contract violations {:>5}  safety violations {:>4}  skipped {:>5}  sim {:>8.1} s",
        world.z_spread(),
        t.contract_violations,
        t.safety_violations,
        t.skipped_rounds,
        world.sim_time_s()
    );
}

/// What the supervisor did to each agent, as text (for the final report).
pub fn describe_endings(agents: &[AgentEnd]) -> String {
    let abnormal: Vec<String> = agents
        .iter()
        .filter(|a| a.stage != "exited" || a.status != "exit status 0")
        .map(|a| format!("agent {} {} ({})", a.agent, a.stage, a.status))
        .collect();
    if abnormal.is_empty() {
        format!("all {} agents exited cleanly", agents.len())
    } else {
        abnormal.join(", ")
    }
}
