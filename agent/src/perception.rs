//! [`Perception`](crate::perception::Perception): what an agent perceives with, either a truth-plus-error model
//! ([`crate::noise`]) over the truth its round command carries, or the `vision` model, which
//! owns the agent's camera ([`crate::camera`]) and its frame ports and estimates from rendered
//! frames.

use crate::camera::{FrameRecord, FrameRecorder, OnboardCamera};
use crate::error::AgentError;
use crate::noise::{Miss, NoiseModel};
use broker_free_ipc::frame::FrameReceiveError;
use broker_free_ipc::{FramePublisher, FrameSubscriber, Node, Transport};
use controller::LogPolarQuantizer;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use std::time::Instant;
use swarm_protocol::agent_to_agent::{FeatureChunk, FeatureFrameHeader, FeatureReassembly};
use swarm_protocol::config::{AgentConfig, ModelSpec};
use swarm_protocol::motion::Vec2;
use swarm_protocol::orchestrator_to_agent::RoundCommand;
use swarm_protocol::{seeds, topics};

/// What an agent perceives with. The `vision` model owns the camera and the frame ports, so
/// "vision without a camera" cannot be built.
#[derive(Debug)]
pub enum Perception {
    /// A truth-plus-error model over the true relative position each round command carries.
    Noise(NoiseModel),
    /// Rendered frames through the vision pipeline.
    Vision(Box<Vision>),
}

/// The `vision` model of one agent: its camera, the frames it publishes for its successor, its
/// predecessor's frames and, for a follower, the recorder of the frames it estimates from.
/// When its successor is on another host it also sends its frames' feature packets
/// (`features_out`); when its predecessor is, it reads the predecessor's feature packets
/// (`features_in`) instead of frames.
#[derive(Debug)]
pub struct Vision {
    camera: OnboardCamera,
    frames_out: FramePublisher,
    frames_in: Option<FrameSubscriber>,
    features_out: Option<<Node as Transport>::Publisher<FeatureChunk>>,
    features_in: Option<(
        <Node as Transport>::Subscriber<FeatureChunk>,
        FeatureReassembly,
    )>,
    recorder: Option<FrameRecorder>,
}

impl Perception {
    /// The perception of agent `id` of the run configured by `config` (`quantizer` is the run's,
    /// which the `contract` model draws inside); the `vision` model opens its frame ports on
    /// `node`.
    pub fn new(
        config: &AgentConfig,
        quantizer: LogPolarQuantizer,
        id: u32,
        node: &Node,
    ) -> Result<Self, AgentError> {
        let ModelSpec::Vision(spec) = &config.perception.model else {
            return Ok(Self::Noise(NoiseModel::new(&config.perception, quantizer)?));
        };
        let camera = OnboardCamera::new(spec, config.altitude_m, config.perception.dropout)?;
        let frames_out = node.frame_publisher(&topics::frames(id), id, camera.frame_bytes())?;
        let pred_elsewhere = id > 0 && config.elsewhere(id - 1);
        let succ_elsewhere = id < config.followers && config.elsewhere(id + 1);
        let frames_in = match id {
            0 => None,
            _ if pred_elsewhere => None,
            _ => Some(node.frame_subscriber(&topics::frames(id - 1), id - 1)?),
        };
        let features_in = if pred_elsewhere {
            let route = topics::features(id - 1);
            Some((
                node.subscriber::<FeatureChunk>(route.topic(), route.qos())?,
                FeatureReassembly::default(),
            ))
        } else {
            None
        };
        let features_out = if succ_elsewhere {
            let route = topics::features(id);
            Some(node.publisher::<FeatureChunk>(route.topic(), route.qos())?)
        } else {
            None
        };
        // Only a follower estimates from frames, so only it records them.
        let recorder = match &config.frames {
            Some(spec) if id >= 1 && spec.every > 0 => Some(FrameRecorder::start(spec, id)?),
            _ => None,
        };
        Ok(Self::Vision(Box::new(Vision {
            camera,
            frames_out,
            frames_in,
            features_out,
            features_in,
            recorder,
        })))
    }

    /// Agents `i-1` and `i` of the pair `(i, i+1)` capture a frame at their true position and
    /// publish it for their successor (`vision` only). The lower agent `i` also perceives from its
    /// own frame: it renders once into its own buffer and copies that into the loan; the result
    /// says whether its own frame rendered (`None`: not rendered here).
    pub fn capture(&mut self, id: u32, cmd: &RoundCommand) -> Result<Option<bool>, AgentError> {
        let Self::Vision(v) = self else {
            return Ok(None);
        };
        let lo = cmd.pair[0];
        if id + 1 != lo && id != lo {
            return Ok(None);
        }
        let position = Vec2::from(cmd.position);
        let attitude = capture_attitude(&v.camera, cmd, id);
        let own = (id == lo).then(|| v.camera.render_own(position, &attitude).is_ok());
        let _s = tracing::info_span!("capture", agent = id, round = cmd.round).entered();
        v.publish(id, cmd.round, position, &attitude, own == Some(true))?;
        Ok(own)
    }

    /// The estimate `ŷ` of agent `id` of the pair; `own_rendered` is what [`Perception::capture`]
    /// returned. Waits for the predecessor's frame until `deadline` (`vision`).
    pub fn perceive(
        &mut self,
        id: u32,
        cmd: &RoundCommand,
        truth: Vec2,
        deadline: Instant,
        own_rendered: Option<bool>,
    ) -> Result<Result<Vec2, Miss>, AgentError> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seeds::perception_seed(cmd.seed, id));
        match self {
            // What a level-camera estimate sees: the truth shifted by the two cameras' tilts.
            Self::Noise(model) => {
                let shift = cmd.seen_shift.get().map_or(Vec2::zeros(), Vec2::from);
                Ok(model.perceive(truth + shift, &mut rng))
            }
            Self::Vision(v) => v.perceive(id, cmd, truth, deadline, own_rendered, &mut rng),
        }
    }

    /// Writes the frames still queued (call before the process ends).
    pub fn finish(&mut self, id: u32) {
        if let Self::Vision(v) = self
            && let Some(mut f) = v.recorder.take()
        {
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
    }
}

impl Vision {
    /// Publishes the frame at `position` (the copy of its own frame when `copy_own`).
    fn publish(
        &mut self,
        id: u32,
        round: u64,
        position: Vec2,
        attitude: &vision::Attitude,
        copy_own: bool,
    ) -> Result<(), AgentError> {
        let mut loan = self.frames_out.loan(self.camera.geometry())?;
        let altitude_m = self.camera.altimeter(position);
        {
            let h = loan.header_mut();
            h.round = round;
            h.altitude_m = altitude_m;
            h.roll_rad = attitude.roll_rad;
            h.pitch_rad = attitude.pitch_rad;
            h.capture_time_ns = now_ns();
        }
        if copy_own {
            loan.pixels_mut().copy_from_slice(self.camera.own_frame());
        } else {
            let _s = tracing::info_span!("render", agent = id, round).entered();
            self.camera
                .render_into(position, attitude, loan.pixels_mut())?;
        }
        // The successor is on another host: it gets the frame's keypoints and descriptors.
        if let Some(out) = &self.features_out {
            let packet = self.camera.feature_packet(loan.pixels_mut())?;
            let header = FeatureFrameHeader {
                round,
                sender: id,
                altitude_m,
                roll_rad: attitude.roll_rad,
                pitch_rad: attitude.pitch_rad,
            };
            let chunks = FeatureChunk::split(&header, &packet)
                .map_err(|e| AgentError::Config(format!("agent {id}, round {round}: {e}")))?;
            let _s = tracing::info_span!("send_features", agent = id, round).entered();
            for c in &chunks {
                out.send(c)?;
            }
        }
        let _s = tracing::info_span!("publish", agent = id, round).entered();
        loan.send()?;
        Ok(())
    }

    fn perceive(
        &mut self,
        id: u32,
        cmd: &RoundCommand,
        truth: Vec2,
        deadline: Instant,
        own_rendered: Option<bool>,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Result<Result<Vec2, Miss>, AgentError> {
        let round = cmd.round;
        if self.frames_in.is_none() && self.features_in.is_none() {
            return Err(AgentError::Config("the leader has no predecessor".into()));
        }
        let own_ok = match own_rendered {
            Some(ok) => ok,
            None => match self.camera.render_own(
                Vec2::from(cmd.position),
                &capture_attitude(&self.camera, cmd, id),
            ) {
                Ok(()) => true,
                Err(e) => {
                    tracing::warn!(agent = id, round, error = %e, "cannot render the own frame");
                    false
                }
            },
        };
        if self.features_in.is_some() {
            return self.perceive_features(id, round, deadline, own_ok, rng);
        }
        let Some(frames_in) = &self.frames_in else {
            return Err(AgentError::Config("the leader has no predecessor".into()));
        };
        let frame = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match frames_in.recv_timeout(left) {
                Ok(Some(f)) if f.header().round == round => break f,
                // A frame of an earlier round nobody consumed, or a malformed one.
                Ok(Some(_)) | Err(FrameReceiveError::Malformed { .. }) => continue,
                Ok(None) => return Ok(Err(Miss::FrameTimeout)),
                Err(e) => return Err(e.into()),
            }
        };
        let pred_altitude = frame.header().altitude_m;
        let pred_attitude = vision::Attitude {
            roll_rad: frame.header().roll_rad,
            pitch_rad: frame.header().pitch_rad,
        };
        let estimate = if own_ok {
            self.camera
                .estimate(frame.pixels(), pred_altitude, pred_attitude, rng)
        } else {
            Err(Miss::Failed)
        };
        // The pair's follower records what it estimated from (every K rounds).
        if id == cmd.pair[1]
            && let Some(rec) = self.recorder.as_mut()
            && rec.records(round)
        {
            let _s = tracing::info_span!("hand_over_frames", round).entered();
            let (width, height) = self.camera.size();
            let diag = estimate
                .is_ok()
                .then(|| self.camera.last_diagnostics())
                .flatten();
            let record = FrameRecord {
                round,
                pair: cmd.pair,
                agent: id,
                pred: String::new(),
                cur: String::new(),
                width,
                height,
                pred_altitude_m: pred_altitude,
                estimate: estimate.ok().map(Into::into),
                miss: estimate.err().map(|m| m.to_string()),
                truth: truth.into(),
                model: diag.map(|d| d.model.to_string()),
                matches: diag.map(|d| d.inlier_pairs.clone()).unwrap_or_default(),
                pred_attitude_deg: (self.camera.tilts() || cmd.attitude.get().is_some()).then(
                    || {
                        [
                            pred_attitude.roll_rad.to_degrees(),
                            pred_attitude.pitch_rad.to_degrees(),
                        ]
                    },
                ),
                cur_attitude_deg: (self.camera.tilts() || cmd.attitude.get().is_some()).then(
                    || {
                        let a = self.camera.own_attitude();
                        [a.roll_rad.to_degrees(), a.pitch_rad.to_degrees()]
                    },
                ),
                copy_ms: 0.0,
                write_ms: 0.0,
            };
            rec.submit(record, frame.pixels(), self.camera.own_frame());
        }
        Ok(estimate)
    }
}

impl Vision {
    /// The estimate from the predecessor's feature packet of round `round` (the predecessor is
    /// on another host): waits for the packet's chunks until `deadline`.
    fn perceive_features(
        &mut self,
        id: u32,
        round: u64,
        deadline: Instant,
        own_ok: bool,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Result<Result<Vec2, Miss>, AgentError> {
        let Some((sub, reassembly)) = &mut self.features_in else {
            return Err(AgentError::Config("no feature packets to read".into()));
        };
        let (header, packet) = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match sub.recv_timeout(left)? {
                // A chunk of an earlier round nobody consumed.
                Some(c) if c.round != round => continue,
                Some(c) => match reassembly.push(&c) {
                    Ok(Some(done)) => break done,
                    Ok(None) => continue,
                    Err(e) => {
                        tracing::warn!(agent = id, round, error = %e, "feature chunk dropped");
                        continue;
                    }
                },
                None => return Ok(Err(Miss::FrameTimeout)),
            }
        };
        let features = match vision::Features::decode(&packet) {
            Ok(f) => f,
            Err(e) => {
                tracing::warn!(
                    agent = id,
                    round,
                    sender = header.sender,
                    error = %e,
                    "the predecessor's feature packet is malformed"
                );
                return Ok(Err(Miss::Failed));
            }
        };
        if !own_ok {
            return Ok(Err(Miss::Failed));
        }
        let attitude = vision::Attitude {
            roll_rad: header.roll_rad,
            pitch_rad: header.pitch_rad,
        };
        Ok(self
            .camera
            .estimate_from_features(&features, header.altitude_m, attitude, rng))
    }
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

/// The camera attitude of agent `id` at the capture of `cmd`: the vehicle's true attitude when
/// the world sends one (a dynamic vehicle), else level or the seeded `attitude_sigma_deg` draw.
fn capture_attitude(
    camera: &crate::camera::OnboardCamera,
    cmd: &RoundCommand,
    id: u32,
) -> vision::Attitude {
    match cmd.attitude.get() {
        Some([roll, pitch]) => vision::Attitude {
            roll_rad: roll,
            pitch_rad: pitch,
        },
        None => camera.attitude(cmd.seed, id),
    }
}
