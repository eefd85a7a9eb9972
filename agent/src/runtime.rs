//! The agent process: its ports on the run, the round protocol (DESIGN.md §3), injected faults
//! and noticing a dead orchestrator.
//!
//! A round for the pair `(i, i+1)` addresses only agents `i-1`, `i` and `i+1` (each has its own
//! command topic). Each applies the follow displacement carried by its command (what the movers
//! ahead of it did since its last command), then:
//! - `i-1` and `i` capture a frame at their true pose and publish it for their successor;
//! - `i` and `i+1` receive their predecessor's frame and perceive `ŷ`, swap `Q(ŷ)`, apply eq. 4,
//!   move their body by `value(new) - ŷ`, and report to the orchestrator.
//!
//! If either of the pair has no estimate, both skip the move (and say so in the report).

use crate::body::{Body, MoveError};
use crate::camera::{Camera, CameraError, FrameRecord, FrameRecorder, FrameRecorderError};
use crate::config::{AgentConfig, Fault, ModelSpec, MoveFrom};
use crate::motion::{Vec2, sub};
use crate::perception::{Miss, NoiseModel, PerceptionBuildError};
use broker_free_ipc::agent_to_agent::GossipExchange;
use broker_free_ipc::agent_to_orchestrator::{ExitReason, Exiting, Hello, Report, ReportFlags};
use broker_free_ipc::channel::{PortOpenError, ReceiveError, SendError};
use broker_free_ipc::frame::{
    FrameLoanError, FramePublisherOpenError, FrameReceiveError, FrameSendError,
};
use broker_free_ipc::names::{self, NameError, Topic};
use broker_free_ipc::orchestrator_to_agent::{CommandKind, RoundCommand};
use broker_free_ipc::{
    FrameGeometry, FramePublisher, FrameSubscriber, GroundTruthPose, PixelFormat, Publisher, RunId,
    Subscriber, Swarm, SwarmOpenError,
};
use controller::{Cell, GossipLaw, LogPolarQuantizer, Omega, Polar};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use std::time::{Duration, Instant};

/// The command topic of agent `id` (each agent has its own, so a round wakes only the agents
/// that must act).
pub fn command_topic(id: u32) -> Result<Topic, NameError> {
    Topic::custom(&format!("o2a/agent-command/{id}"))
}

/// The seed of agent `id`'s perception generator in the round whose command carries `seed`.
pub fn perception_seed(round_seed: u64, id: u32) -> u64 {
    splitmix64(round_seed ^ splitmix64(u64::from(id).wrapping_add(0x5157_4152_4d21)))
}

/// SplitMix64, a bijective mixer (for deriving independent seeds).
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The agent failed.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The configuration is inconsistent.
    #[error("configuration: {0}")]
    Config(String),
    /// The perception model is invalid.
    #[error("perception model")]
    Perception(#[from] PerceptionBuildError),
    /// The camera could not be set up or render.
    #[error("camera")]
    Camera(#[from] CameraError),
    /// Joining the run failed.
    #[error("cannot join the run")]
    Open(#[from] SwarmOpenError),
    /// A port could not be opened.
    #[error("cannot open a port")]
    Port(#[from] PortOpenError),
    /// A topic name is invalid.
    #[error("topic name")]
    Name(#[from] NameError),
    /// The frame publisher could not be opened.
    #[error("cannot open the frame publisher")]
    FramePort(#[from] FramePublisherOpenError),
    /// Sending a message failed.
    #[error("cannot send")]
    Send(#[from] SendError),
    /// Receiving a message failed.
    #[error("cannot receive")]
    Receive(#[from] ReceiveError),
    /// Loaning a frame buffer failed.
    #[error("cannot loan a frame")]
    FrameLoan(#[from] FrameLoanError),
    /// Sending a frame failed.
    #[error("cannot send a frame")]
    FrameSend(#[from] FrameSendError),
    /// Receiving a frame failed.
    #[error("cannot receive a frame")]
    FrameReceive(#[from] FrameReceiveError),
    /// The body refused a move.
    #[error("body")]
    Move(#[from] MoveError),
    /// Recording frames could not start.
    #[error("frame recording")]
    Frames(#[from] FrameRecorderError),
}

/// How the agent's run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// The orchestrator asked it to stop.
    Stopped,
    /// Its orchestrator (parent process) is gone.
    OrchestratorGone,
    /// No command for longer than the silence deadline.
    Silence,
}

/// How the agent was started (its command line).
#[derive(Debug, Clone)]
pub struct Options {
    /// The run configuration.
    pub config: AgentConfig,
    /// This agent's id (0 = leader).
    pub id: u32,
    /// Its initial true position.
    pub position: Vec2,
    /// A fault to inject.
    pub fault: Option<Fault>,
}

enum Perceiver {
    Noise(NoiseModel),
    Vision,
}

/// One agent on one run.
pub struct Agent {
    id: u32,
    followers: u32,
    config: AgentConfig,
    fault: Option<Fault>,
    body: Body,
    law: GossipLaw,
    perceiver: Perceiver,
    camera: Option<Camera>,
    /// Records the active pair's frames every K rounds (`vision` with `frames` configured).
    frames: Option<FrameRecorder>,
    cell: Option<Cell>,
    last_round: u64,
    swarm: Swarm,
    commands: Subscriber<RoundCommand>,
    frames_out: FramePublisher,
    frames_in: Option<FrameSubscriber>,
    gossip_out: Publisher<GossipExchange>,
    gossip_from_prev: Option<Subscriber<GossipExchange>>,
    gossip_from_next: Option<Subscriber<GossipExchange>>,
    reports: Publisher<Report>,
    exits: Publisher<Exiting>,
    /// Kept open for the whole run: a subscriber loses the samples of a closed publisher.
    hello: Publisher<Hello>,
}

impl std::fmt::Debug for Agent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Agent")
            .field("id", &self.id)
            .field("run", &self.swarm.run_id())
            .finish_non_exhaustive()
    }
}

/// What a perception step produced.
struct Perceived {
    estimate: Result<Vec2, Miss>,
    truth: Vec2,
    flags: ReportFlags,
}

impl Agent {
    /// Validates the configuration, joins the run and opens every port, then says hello.
    pub fn start(opts: Options) -> Result<Self, AgentError> {
        let c = &opts.config;
        let n = c.followers;
        if opts.id > n {
            return Err(AgentError::Config(format!(
                "agent id {} is larger than the number of followers {n}",
                opts.id
            )));
        }
        if c.targets.len() != n as usize {
            return Err(AgentError::Config(format!(
                "{} target cells for {n} followers",
                c.targets.len()
            )));
        }
        if !(opts.position[0].is_finite() && opts.position[1].is_finite()) {
            return Err(AgentError::Config(format!(
                "position {:?} is not finite",
                opts.position
            )));
        }
        if !(c.max_speed_mps.is_finite() && c.max_speed_mps > 0.0) {
            return Err(AgentError::Config(format!(
                "max_speed_mps = {}: expected a number > 0",
                c.max_speed_mps
            )));
        }
        let quantizer = LogPolarQuantizer::new(c.step_radius, c.sectors)
            .map_err(|e| AgentError::Config(e.to_string()))?;
        let omega = Omega::new(c.omega).map_err(|e| AgentError::Config(e.to_string()))?;
        let law = GossipLaw::new(quantizer, omega, c.angle_update);
        let (perceiver, camera) = match &c.perception.model {
            ModelSpec::Vision(v) => (
                Perceiver::Vision,
                Some(Camera::new(v, c.altitude_m, c.perception.dropout)?),
            ),
            _ => (
                Perceiver::Noise(NoiseModel::new(&c.perception, quantizer)?),
                None,
            ),
        };
        let run = RunId::new(&c.run_id).map_err(|e| AgentError::Config(e.to_string()))?;
        let id = opts.id;
        // Only a follower with a predecessor estimates from frames, so only it records them.
        let frames = match (&c.frames, &camera) {
            (Some(spec), Some(_)) if id >= 1 && spec.every > 0 => {
                Some(FrameRecorder::start(spec, id)?)
            }
            _ => None,
        };
        let swarm = Swarm::open(&run, &names::agent_node_name(id))?;
        let commands = swarm.subscriber::<RoundCommand>(&command_topic(id)?)?;
        let frame_bytes = camera.as_ref().map_or(1, Camera::frame_bytes);
        let frames_out = swarm.frame_publisher(id, frame_bytes)?;
        let frames_in = if id >= 1 {
            Some(swarm.frame_subscriber(id - 1)?)
        } else {
            None
        };
        let gossip_out = swarm.gossip_publisher(id)?;
        let gossip_from_prev = if id >= 2 {
            Some(swarm.gossip_subscriber(id - 1)?)
        } else {
            None
        };
        let gossip_from_next = if id >= 1 && id < n {
            Some(swarm.gossip_subscriber(id + 1)?)
        } else {
            None
        };
        let reports = swarm.report_publisher()?;
        let exits = swarm.exiting_publisher()?;
        let hello = swarm.hello_publisher()?;
        hello.send(&Hello {
            agent: id,
            pid: std::process::id(),
            ready: 1,
            ..Default::default()
        })?;
        tracing::info!(agent = id, run = %run, "agent ready");
        Ok(Self {
            id,
            followers: n,
            body: Body::new(opts.position, c.altitude_m, c.max_speed_mps),
            config: opts.config,
            fault: opts.fault,
            law,
            perceiver,
            camera,
            frames,
            cell: None,
            last_round: 0,
            swarm,
            commands,
            frames_out,
            frames_in,
            gossip_out,
            gossip_from_prev,
            gossip_from_next,
            reports,
            exits,
            hello,
        })
    }

    /// Serves commands until stopped, orphaned or silenced.
    pub fn serve(&mut self) -> Result<Exit, AgentError> {
        let parent = std::os::unix::process::parent_id();
        let poll = Duration::from_millis(self.config.waits.liveness_poll_ms.max(1));
        let silence = Duration::from_millis(self.config.waits.silence_ms);
        let mut last_command = Instant::now();
        let mut commanded = false;
        loop {
            let Some(cmd) = self.commands.recv_timeout(poll)? else {
                if !commanded {
                    // Until the first command, say hello again each poll period: a hello lost
                    // in a full buffer (many agents starting at once) must not stall the start.
                    self.hello.send(&Hello {
                        agent: self.id,
                        pid: std::process::id(),
                        ready: 1,
                        ..Default::default()
                    })?;
                }
                if std::os::unix::process::parent_id() != parent {
                    tracing::warn!(agent = self.id, parent, "orchestrator gone: exiting");
                    return Ok(Exit::OrchestratorGone);
                }
                if last_command.elapsed() >= silence {
                    tracing::warn!(agent = self.id, "no command for too long: exiting");
                    return Ok(Exit::Silence);
                }
                continue;
            };
            last_command = Instant::now();
            commanded = true;
            match cmd.kind {
                CommandKind::ROUND => {
                    if self.injected_fault(cmd.round) {
                        continue;
                    }
                    self.round(&cmd)?;
                }
                CommandKind::STOP => {
                    if self.fault == Some(Fault::IgnoreStop) {
                        tracing::warn!(agent = self.id, "fault: ignoring the stop request");
                        continue;
                    }
                    self.body.follow([cmd.follow_dx, cmd.follow_dy])?;
                    let p = self.body.position();
                    self.reports.send(&Report {
                        round: cmd.round,
                        agent: self.id,
                        position_x: p[0],
                        position_y: p[1],
                        new_cell_k: self.cell.map_or(i32::MIN, |c| c.k),
                        new_cell_s: self.cell.map_or(-1, |c| c.s as i32),
                        ..Default::default()
                    })?;
                    self.exits.send(&Exiting {
                        round: self.last_round,
                        agent: self.id,
                        reason: ExitReason::STOP_REQUESTED,
                    })?;
                    // Stay until the orchestrator has read the final report (it sends a second
                    // STOP, `round = 1`), since a subscriber loses the samples of a publisher
                    // that is gone; give up after the peer deadline.
                    let deadline =
                        Instant::now() + Duration::from_millis(self.config.waits.peer_ms);
                    while let Some(c) = self
                        .commands
                        .recv_timeout(deadline.saturating_duration_since(Instant::now()))?
                    {
                        if c.kind == CommandKind::STOP && c.round == 1 {
                            break;
                        }
                    }
                    return Ok(Exit::Stopped);
                }
                other => {
                    tracing::warn!(agent = self.id, code = other.0, "unknown command ignored");
                }
            }
        }
    }

    /// Applies an injected fault; `true` means "do nothing for this command".
    fn injected_fault(&self, round: u64) -> bool {
        match self.fault {
            Some(Fault::CrashAfterRound(k)) if round > k => {
                eprintln!("agent {}: fault: crashing at round {round}", self.id);
                std::process::exit(3);
            }
            Some(Fault::AbortAfterRound(k)) if round > k => {
                eprintln!("agent {}: fault: aborting at round {round}", self.id);
                std::process::abort();
            }
            Some(Fault::SilentAfterRound(k)) if round > k => true,
            _ => false,
        }
    }

    fn round(&mut self, cmd: &RoundCommand) -> Result<(), AgentError> {
        let (id, round) = (self.id, cmd.round);
        self.last_round = round;
        self.body.follow([cmd.follow_dx, cmd.follow_dy])?;
        let (lo, hi) = (cmd.pair_lo, cmd.pair_hi);
        // The lower agent of the pair both publishes its frame and perceives with it: it renders
        // once, into its own buffer, and copies that into the loan.
        let mut own_rendered = None;
        if id == lo
            && let Some(c) = self.camera.as_mut()
        {
            own_rendered = Some(c.render_own(self.body.position()).is_ok());
        }
        if id + 1 == lo || id == lo {
            let _s = tracing::info_span!("capture", agent = id, round).entered();
            self.capture(round, own_rendered == Some(true))?;
        }
        if id != lo && id != hi {
            return Ok(());
        }
        let partner = if id == lo { hi } else { lo };
        let deadline = Instant::now() + Duration::from_millis(self.config.waits.peer_ms);
        let perceived = {
            let _s = tracing::info_span!("perceive", agent = id, round).entered();
            self.perceive(cmd, deadline, own_rendered)?
        };
        let mut flags = perceived.flags;
        let my_cell = match perceived.estimate {
            Ok(e) => self.law.quantizer.cell_of_cartesian(e[0], e[1]).ok(),
            Err(_) => None,
        };
        if my_cell.is_none() {
            flags = flags.with(ReportFlags::ESTIMATE_FAILED);
        }
        let target = self.config.targets[(id - 1) as usize];
        let theirs = {
            let _s = tracing::info_span!("exchange", agent = id, round, partner).entered();
            self.gossip_out.send(&GossipExchange {
                round,
                sender: id,
                cell_k: my_cell.map_or(0, |c| c.k),
                cell_s: my_cell.map_or(0, |c| c.s as i32),
                target_k: target.k,
                target_s: target.s as i32,
                estimate_failed: u32::from(my_cell.is_none()),
            })?;
            self.receive_gossip(partner, round, deadline)?
        };
        let mut report = Report {
            round,
            agent: id,
            true_dx: perceived.truth[0],
            true_dy: perceived.truth[1],
            ..Default::default()
        };
        if let Ok(e) = perceived.estimate {
            let p = Polar::from_cartesian(e[0], e[1]);
            report.perceived_r = p.r;
            report.perceived_theta = p.theta;
        } else {
            report.perceived_r = f64::NAN;
            report.perceived_theta = f64::NAN;
        }
        if let Some(c) = my_cell {
            report.cell_k = c.k;
            report.cell_s = c.s as i32;
        }
        match (my_cell, perceived.estimate, theirs) {
            (Some(mine), Ok(estimate), Some(g)) if g.estimate_failed == 0 => {
                let new = {
                    let _s = tracing::info_span!("update", agent = id, round).entered();
                    let their_cell = Cell::new(g.cell_k, g.cell_s.max(0) as u32);
                    let their_target = Cell::new(g.target_k, g.target_s.max(0) as u32);
                    self.law.one(mine, their_cell, target, their_target)
                };
                let _s = tracing::info_span!("move", agent = id, round).entered();
                let (x, y) = self.law.quantizer.cartesian(new);
                let start = match self.config.move_from {
                    MoveFrom::Cell => {
                        let (cx, cy) = self.law.quantizer.cartesian(mine);
                        [cx, cy]
                    }
                    MoveFrom::Estimate => estimate,
                };
                let before = self.body.position();
                let (length, _secs) = self.body.move_along(self.config.path, start, [x, y])?;
                let moved = sub(self.body.position(), before);
                self.cell = Some(new);
                flags = flags.with(ReportFlags::MOVED);
                report.moved_dx = moved[0];
                report.moved_dy = moved[1];
                report.path_length_m = length;
            }
            (_, _, None) => flags = flags.with(ReportFlags::GOSSIP_TIMEOUT),
            _ => {}
        }
        let cell = self.cell;
        report.new_cell_k = cell.map_or(i32::MIN, |c| c.k);
        report.new_cell_s = cell.map_or(-1, |c| c.s as i32);
        let p = self.body.position();
        report.position_x = p[0];
        report.position_y = p[1];
        report.flags = flags;
        self.reports.send(&report)?;
        Ok(())
    }

    /// Publishes a frame taken at the true pose (a rendered image for `vision`; a 1-pixel frame
    /// otherwise, whose header still carries the evaluation-only ground truth that the
    /// truth-plus-error models are defined by).
    fn capture(&mut self, round: u64, copy_own: bool) -> Result<(), AgentError> {
        let p = self.body.position();
        let altitude = match &self.camera {
            Some(c) => c.altimeter(p),
            None => self.body.altitude_m(),
        };
        let geometry = match &self.camera {
            Some(c) => c.geometry(),
            None => FrameGeometry {
                width: 1,
                height: 1,
                pixel_format: PixelFormat::GRAY8,
            },
        };
        let mut loan = self.frames_out.loan(geometry)?;
        {
            let h = loan.header_mut();
            h.round = round;
            h.altitude_m = altitude;
            h.capture_time_ns = now_ns();
            h.ground_truth = GroundTruthPose {
                x: p[0],
                y: p[1],
                z: altitude,
                heading: 0.0,
            };
        }
        match &mut self.camera {
            Some(c) if copy_own => loan.pixels_mut().copy_from_slice(c.own_frame()),
            Some(c) => {
                let _s = tracing::info_span!("render", agent = self.id, round).entered();
                c.render_into(p, loan.pixels_mut())?;
            }
            None => loan.pixels_mut()[0] = 0,
        }
        let _s = tracing::info_span!("publish", agent = self.id, round).entered();
        loan.send()?;
        Ok(())
    }

    fn perceive(
        &mut self,
        cmd: &RoundCommand,
        deadline: Instant,
        own_rendered: Option<bool>,
    ) -> Result<Perceived, AgentError> {
        let round = cmd.round;
        let me = self.body.position();
        let Some(sub_in) = &self.frames_in else {
            return Err(AgentError::Config("the leader has no predecessor".into()));
        };
        // `Some(ok)`: rendered already at capture (the pair's lower agent).
        let mut own_ok = own_rendered.unwrap_or(true);
        if own_rendered.is_none()
            && let Some(camera) = self.camera.as_mut()
            && let Err(e) = camera.render_own(me)
        {
            tracing::warn!(agent = self.id, round, error = %e, "cannot render the own frame");
            own_ok = false;
        }
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let frame = match sub_in.recv_timeout(left) {
                Ok(Some(f)) => f,
                Ok(None) => {
                    return Ok(Perceived {
                        estimate: Err(Miss::Failed),
                        truth: [f64::NAN, f64::NAN],
                        flags: ReportFlags::FRAME_TIMEOUT,
                    });
                }
                Err(FrameReceiveError::Malformed { .. }) => continue,
                Err(e) => return Err(e.into()),
            };
            if frame.header().round != round {
                continue; // a frame of an earlier round nobody consumed
            }
            // EVALUATION ONLY: the truth, used by the truth-plus-error models and the report.
            let gt = frame.header().ground_truth;
            let truth = [me[0] - gt.x, me[1] - gt.y];
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(perception_seed(cmd.seed, self.id));
            let estimate = match &self.perceiver {
                Perceiver::Noise(model) => model.perceive(truth, &mut rng),
                Perceiver::Vision => {
                    let camera = self
                        .camera
                        .as_mut()
                        .ok_or_else(|| AgentError::Config("vision without a camera".into()))?;
                    let pred_altitude = frame.header().altitude_m;
                    let estimate = if own_ok {
                        camera.estimate(frame.pixels(), pred_altitude, &mut rng)
                    } else {
                        Err(Miss::Failed)
                    };
                    // The pair's follower records what it estimated from (every K rounds).
                    if self.id == cmd.pair_hi
                        && let Some(rec) = self.frames.as_mut()
                        && rec.records(round)
                    {
                        let _s = tracing::info_span!("hand_over_frames", round).entered();
                        let (width, height) = camera.size();
                        let diag = estimate
                            .is_ok()
                            .then(|| camera.last_diagnostics())
                            .flatten();
                        let record = FrameRecord {
                            round,
                            pair: [cmd.pair_lo, cmd.pair_hi],
                            agent: self.id,
                            pred: String::new(),
                            cur: String::new(),
                            width,
                            height,
                            pred_altitude_m: pred_altitude,
                            estimate: estimate.ok(),
                            miss: estimate.err().map(|m| m.to_string()),
                            truth,
                            model: diag.map(|d| d.model.to_string()),
                            matches: diag.map(|d| d.inlier_pairs.clone()).unwrap_or_default(),
                            copy_ms: 0.0,
                            write_ms: 0.0,
                        };
                        rec.submit(record, frame.pixels(), camera.own_frame());
                    }
                    estimate
                }
            };
            return Ok(Perceived {
                estimate,
                truth,
                flags: ReportFlags::NONE,
            });
        }
    }

    fn receive_gossip(
        &self,
        partner: u32,
        round: u64,
        deadline: Instant,
    ) -> Result<Option<GossipExchange>, AgentError> {
        let sub_g = if partner + 1 == self.id {
            &self.gossip_from_prev
        } else {
            &self.gossip_from_next
        };
        let Some(sub_g) = sub_g else {
            return Err(AgentError::Config(format!(
                "agent {} has no gossip port for partner {partner} (followers {})",
                self.id, self.followers
            )));
        };
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match sub_g.recv_timeout(left)? {
                Some(g) if g.round == round => return Ok(Some(g)),
                Some(_) => continue,
                None => return Ok(None),
            }
        }
    }

    /// Leaves the run: closes this agent's ports, then removes the resources of dead processes
    /// of the run (for example an orchestrator that was killed) and, if this was the last
    /// process of the run, the run's leftover files.
    pub fn leave(mut self) {
        let id = self.id;
        let run = self.swarm.run_id().clone();
        // Write the frames still queued before this process ends.
        if let Some(mut f) = self.frames.take() {
            let failed = f.finish();
            if failed > 0 || f.dropped > 0 {
                tracing::warn!(
                    agent = id,
                    failed,
                    dropped = f.dropped,
                    "frames not recorded"
                );
            }
        }
        drop(self);
        match broker_free_ipc::liveness::remove_dead_nodes(&run) {
            Ok(r) if !r.removed.is_empty() => {
                tracing::info!(agent = id, removed = r.removed.len(), "cleaned dead nodes");
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(agent = id, error = %e, "dead-node cleanup failed"),
        }
        // Refused (harmlessly) while other processes of the run are alive.
        let _ = broker_free_ipc::liveness::remove_run_leftovers(&run);
    }
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perception_seeds_differ_between_agents_and_rounds() {
        let a = perception_seed(1, 1);
        assert_ne!(a, perception_seed(1, 2));
        assert_ne!(a, perception_seed(2, 1));
        assert_eq!(a, perception_seed(1, 1));
    }

    #[test]
    fn every_agent_has_a_valid_command_topic() {
        for id in [0, 1, 63, 64] {
            assert!(command_topic(id).is_ok());
        }
    }
}
