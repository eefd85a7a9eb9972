//! The agent's camera for the `vision` perception model: it renders the downward frame seen at
//! the body's true pose (straight into the shared-memory loan when the frame is only
//! published), and estimates the relative position to the predecessor from the predecessor's
//! frame and its own with the `vision` pipeline (feature matching and relative pose).
//!
//! The predecessor's frame header carries its altimeter reading (its height above the ground
//! it sees); the estimate uses that and the IMU headings (all 0: world-aligned), never the
//! predecessor's true position.

use crate::noise::Miss;
use broker_free_ipc::{FrameGeometry, PixelFormat};
use rand::Rng;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use swarm_protocol::config::{FrameRecording, VisionSpec};
use swarm_protocol::motion::Vec2;
pub use swarm_protocol::records::FrameRecord;
use swarm_protocol::seeds;
use vision::{Attitude, Attitudes, Headings, ImageView, Pipeline, Pose, Renderer};

/// The `vision` camera could not be built from the run's [`VisionSpec`], or could not render.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// The renderer could not be built (e.g. an unreadable ground image).
    #[error("cannot build the renderer")]
    Renderer(#[source] vision::RenderError),
    /// The pipeline's options are invalid.
    #[error("invalid pipeline options")]
    Pipeline(#[source] vision::EstimateError),
    /// Rendering a frame failed (e.g. the camera is below the terrain).
    #[error("cannot render the frame at ({x}, {y})")]
    Render {
        /// World x of the camera position that could not be rendered, metres.
        x: f64,
        /// World y of the camera position that could not be rendered, metres.
        y: f64,
        /// Why the renderer failed there.
        #[source]
        source: vision::RenderError,
    },
    /// The features of a frame to send to another host could not be detected.
    #[error("cannot detect the features of the frame to send: {reason}")]
    Features {
        /// Why.
        reason: String,
    },
    /// The dropout probability is not in `[0, 1]`.
    #[error("perception.dropout = {0}: expected a probability in [0, 1]")]
    Dropout(f64),
}

/// An agent's simulated downward camera for the `vision` model: it renders the agent's frame at
/// its true position and the run's altitude, and estimates the relative pose from the
/// predecessor's frame.
pub struct OnboardCamera {
    spec: VisionSpec,
    altitude_m: f64,
    dropout: f64,
    renderer: Renderer,
    pipeline: Pipeline,
    own: Vec<u8>,
    /// The camera attitude of the frame in `own`.
    own_attitude: Attitude,
    /// The diagnostics (inlier matches included) of the last successful estimate.
    last: Option<vision::Diagnostics>,
}

impl std::fmt::Debug for OnboardCamera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnboardCamera")
            .field("camera", &self.spec.camera)
            .field("environment", &self.spec.environment)
            .finish_non_exhaustive()
    }
}

impl OnboardCamera {
    /// A camera for `spec` flying at `altitude_m`, with a `dropout` probability.
    pub fn new(spec: &VisionSpec, altitude_m: f64, dropout: f64) -> Result<Self, CameraError> {
        if !(dropout.is_finite() && (0.0..=1.0).contains(&dropout)) {
            return Err(CameraError::Dropout(dropout));
        }
        let renderer =
            Renderer::new(&spec.environment, spec.seed).map_err(CameraError::Renderer)?;
        let pipeline = Pipeline::new(&spec.pipeline).map_err(CameraError::Pipeline)?;
        Ok(Self {
            spec: spec.clone(),
            altitude_m,
            dropout,
            renderer,
            pipeline,
            own: vec![0; spec.camera.rgb_len()],
            own_attitude: Attitude::LEVEL,
            last: None,
        })
    }

    /// Bytes of one frame.
    pub fn frame_bytes(&self) -> usize {
        self.spec.camera.rgb_len()
    }

    /// The frame geometry (RGB8, row-major).
    pub fn geometry(&self) -> FrameGeometry {
        FrameGeometry {
            width: self.spec.camera.width,
            height: self.spec.camera.height,
            pixel_format: PixelFormat::RGB8,
        }
    }

    fn pose(&self, position: Vec2) -> Pose {
        Pose {
            x: position[0],
            y: position[1],
            altitude: self.altitude_m,
            heading_rad: 0.0,
        }
    }

    /// The altimeter reading at `position`: height above the ground in view.
    pub fn altimeter(&self, position: Vec2) -> f64 {
        self.renderer
            .altitude_above_ground(&self.spec.camera, &self.pose(position))
    }

    /// Agent `agent`'s camera attitude in the round whose commands carry `round_seed`: roll and
    /// pitch ~ N(0, `attitude_sigma_deg`) from the attitude stream
    /// ([`seeds::attitude_seed`]), which no other draw of the run uses; level (nothing drawn)
    /// when the run's cameras are level.
    pub fn attitude(&self, round_seed: u64, agent: u32) -> Attitude {
        if self.spec.attitude_sigma_deg == 0.0 {
            return Attitude::LEVEL;
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seeds::attitude_seed(round_seed, agent));
        Attitude::gaussian(self.spec.attitude_sigma_deg, &mut rng)
    }

    /// Whether the run's cameras tilt (`attitude_sigma_deg > 0`).
    pub fn tilts(&self) -> bool {
        self.spec.attitude_sigma_deg > 0.0
    }

    /// Renders the frame seen at `position` with the camera tilted by `attitude` into `pixels`
    /// (e.g. a shared-memory loan).
    pub fn render_into(
        &mut self,
        position: Vec2,
        attitude: &Attitude,
        pixels: &mut [u8],
    ) -> Result<(), CameraError> {
        let pose = self.pose(position);
        self.renderer
            .render_tilted_into(
                &self.spec.camera,
                &pose,
                attitude,
                &self.spec.weather,
                pixels,
            )
            .map_err(|source| CameraError::Render {
                x: position[0],
                y: position[1],
                source,
            })
    }

    /// This agent's own frame as last rendered by [`OnboardCamera::render_own`].
    pub fn own_frame(&self) -> &[u8] {
        &self.own
    }

    /// The camera attitude of the frame in [`OnboardCamera::own_frame`].
    pub fn own_attitude(&self) -> Attitude {
        self.own_attitude
    }

    /// Renders this agent's own frame at `position` with the camera tilted by `attitude`
    /// (before the predecessor's frame arrives, so the two renderings overlap in time).
    pub fn render_own(&mut self, position: Vec2, attitude: &Attitude) -> Result<(), CameraError> {
        let pose = self.pose(position);
        let _s = tracing::info_span!("render_own").entered();
        self.own_attitude = *attitude;
        self.renderer
            .render_tilted_into(
                &self.spec.camera,
                &pose,
                attitude,
                &self.spec.weather,
                &mut self.own,
            )
            .map_err(|source| CameraError::Render {
                x: position[0],
                y: position[1],
                source,
            })
    }

    /// Estimates `ŷ = q_self - q_pred` from the predecessor's frame (taken with altimeter
    /// reading `pred_altitude` and IMU attitude `pred_attitude`) and this agent's own frame
    /// (see [`OnboardCamera::render_own`]); the pipeline de-rotates by the attitudes when its
    /// options say `use_attitude`.
    pub fn estimate(
        &mut self,
        predecessor: &[u8],
        pred_altitude: f64,
        pred_attitude: Attitude,
        rng: &mut impl Rng,
    ) -> Result<Vec2, Miss> {
        self.last = None;
        if self.dropout > 0.0 && rng.random::<f64>() < self.dropout {
            return Err(Miss::Dropout);
        }
        let (w, h) = (self.spec.camera.width, self.spec.camera.height);
        match (
            ImageView::new(w, h, predecessor),
            ImageView::new(w, h, &self.own),
        ) {
            (Ok(pred), Ok(cur)) => {
                let _s = tracing::info_span!("match").entered();
                self.pipeline
                    .estimate_tilted(
                        pred,
                        cur,
                        &self.spec.camera,
                        pred_altitude,
                        Headings::same(0.0),
                        Attitudes {
                            pred: pred_attitude,
                            cur: self.own_attitude,
                        },
                    )
                    .map(|e| {
                        let xy = Vec2::new(e.dx, e.dy);
                        self.last = Some(e.diagnostics);
                        xy
                    })
                    .map_err(|e| {
                        tracing::debug!(error = %e, "vision estimate failed");
                        Miss::Failed
                    })
            }
            _ => Err(Miss::Failed),
        }
    }

    /// The feature packet of the frame `pixels` (`vision::pipeline::wire`): what this agent
    /// sends instead of the frame when its successor is on another host. `Err` when the frame
    /// is not the camera's size or the detector fails.
    pub fn feature_packet(&mut self, pixels: &[u8]) -> Result<Vec<u8>, CameraError> {
        let (w, h) = (self.spec.camera.width, self.spec.camera.height);
        let view = ImageView::new(w, h, pixels).map_err(|e| CameraError::Features {
            reason: format!(
                "the frame of {} bytes is not {w}x{h} RGB: {e}",
                pixels.len()
            ),
        })?;
        let _s = tracing::info_span!("features").entered();
        let features = self
            .pipeline
            .features(view)
            .map_err(|e| CameraError::Features {
                reason: e.to_string(),
            })?;
        Ok(features.encode())
    }

    /// [`OnboardCamera::estimate`] from the predecessor's decoded feature packet instead of its
    /// frame: the same dropout draw, then this agent's own frame's features and the same
    /// geometry, so the estimate is the one the frame gives.
    pub fn estimate_from_features(
        &mut self,
        predecessor: &vision::Features,
        pred_altitude: f64,
        pred_attitude: Attitude,
        rng: &mut impl Rng,
    ) -> Result<Vec2, Miss> {
        self.last = None;
        if self.dropout > 0.0 && rng.random::<f64>() < self.dropout {
            return Err(Miss::Dropout);
        }
        let (w, h) = (self.spec.camera.width, self.spec.camera.height);
        let Ok(cur) = ImageView::new(w, h, &self.own) else {
            return Err(Miss::Failed);
        };
        let _s = tracing::info_span!("match").entered();
        let cur = self.pipeline.features(cur).map_err(|e| {
            tracing::debug!(error = %e, "vision estimate failed");
            Miss::Failed
        })?;
        self.pipeline
            .estimate_with_attitudes(
                predecessor,
                &cur,
                &self.spec.camera,
                pred_altitude,
                Headings::same(0.0),
                Attitudes {
                    pred: pred_attitude,
                    cur: self.own_attitude,
                },
            )
            .map(|e| {
                let xy = Vec2::new(e.dx, e.dy);
                self.last = Some(e.diagnostics);
                xy
            })
            .map_err(|e| {
                tracing::debug!(error = %e, "vision estimate failed");
                Miss::Failed
            })
    }

    /// The diagnostics of the last call to [`OnboardCamera::estimate`] if it succeeded (the inlier
    /// correspondences, the model chosen).
    pub fn last_diagnostics(&self) -> Option<&vision::Diagnostics> {
        self.last.as_ref()
    }

    /// Frame width and height in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.spec.camera.width, self.spec.camera.height)
    }
}

/// What the round hands to the writer: the record and the two frames' pixels.
#[derive(Debug)]
struct FrameJob {
    record: FrameRecord,
    pred: Vec<u8>,
    cur: Vec<u8>,
}

/// Recording frames failed to start.
#[derive(Debug, thiserror::Error)]
pub enum FrameRecorderError {
    /// `dir/frames` could not be created.
    #[error("cannot create the frame folder {path}")]
    Folder {
        /// `dir/frames` of the run's [`FrameRecording`].
        path: std::path::PathBuf,
        /// Why the OS could not create it.
        #[source]
        source: std::io::Error,
    },
    /// The OS refused to spawn the background PNG writer thread.
    #[error("cannot start the frame writer thread")]
    Thread(#[source] std::io::Error),
}

/// Records the active pair's frames and matches without holding up the round: the round only
/// copies the two frames into a bounded queue (a full queue drops the record, counted); a
/// background thread encodes the PNGs (written to a temporary name and renamed, so a reader
/// never sees half a file) and then appends the record to `frames.jsonl` with one write of a
/// whole line, flushed (several agents append to the same file, each record by one write).
#[derive(Debug)]
pub struct FrameRecorder {
    spec: FrameRecording,
    queue: Option<std::sync::mpsc::SyncSender<FrameJob>>,
    writer: Option<std::thread::JoinHandle<u64>>,
    /// Records dropped because the writer was still busy with earlier ones.
    pub dropped: u64,
}

/// Records queued at most (each holds two frames).
const FRAME_QUEUE: usize = 4;

impl FrameRecorder {
    /// Creates `spec.dir/frames` and starts the writer thread of agent `agent`.
    pub fn start(spec: &FrameRecording, agent: u32) -> Result<Self, FrameRecorderError> {
        let folder = spec.dir.join("frames");
        std::fs::create_dir_all(&folder).map_err(|source| FrameRecorderError::Folder {
            path: folder.clone(),
            source,
        })?;
        let (tx, rx) = std::sync::mpsc::sync_channel::<FrameJob>(FRAME_QUEUE);
        let dir = spec.dir.clone();
        let writer = std::thread::Builder::new()
            .name(format!("frames-{agent}"))
            .spawn(move || {
                let mut failed = 0u64;
                for job in rx {
                    if let Err(e) = write_job(&dir, job) {
                        failed += 1;
                        tracing::warn!(agent, error = %e, "cannot record a frame pair");
                    }
                }
                failed
            })
            .map_err(FrameRecorderError::Thread)?;
        Ok(Self {
            spec: spec.clone(),
            queue: Some(tx),
            writer: Some(writer),
            dropped: 0,
        })
    }

    /// Whether round `round` is recorded.
    pub fn records(&self, round: u64) -> bool {
        self.spec.records(round)
    }

    /// Hands a round's frames to the writer (copies them; never waits for the writer).
    /// `record.pred`, `record.cur`, `record.copy_ms` and `record.write_ms` are filled in here
    /// and by the writer.
    pub fn submit(&mut self, mut record: FrameRecord, pred: &[u8], cur: &[u8]) {
        let started = std::time::Instant::now();
        let stem = format!("frames/round-{:06}", record.round);
        record.pred = format!("{stem}.pred.png");
        record.cur = format!("{stem}.cur.png");
        let Some(queue) = &self.queue else {
            return;
        };
        let (pred, cur) = (pred.to_vec(), cur.to_vec());
        record.copy_ms = started.elapsed().as_secs_f64() * 1e3;
        let job = FrameJob { record, pred, cur };
        match queue.try_send(job) {
            Ok(()) => {}
            Err(std::sync::mpsc::TrySendError::Full(j)) => {
                self.dropped += 1;
                tracing::warn!(
                    round = j.record.round,
                    dropped = self.dropped,
                    "frame writer busy: this round's frames are not recorded"
                );
            }
            Err(std::sync::mpsc::TrySendError::Disconnected(j)) => {
                self.dropped += 1;
                tracing::warn!(round = j.record.round, "frame writer gone");
            }
        }
    }

    /// Waits for the writer to write everything queued; returns the records it failed to
    /// write.
    pub fn finish(&mut self) -> u64 {
        self.queue = None;
        match self.writer.take().map(std::thread::JoinHandle::join) {
            Some(Ok(failed)) => failed,
            Some(Err(_)) => {
                tracing::warn!("the frame writer thread panicked");
                1
            }
            None => 0,
        }
    }
}

impl Drop for FrameRecorder {
    fn drop(&mut self) {
        let failed = self.finish();
        if failed > 0 || self.dropped > 0 {
            tracing::warn!(failed, dropped = self.dropped, "frame recording incomplete");
        }
    }
}

/// Why a frame pair could not be written.
#[derive(Debug, thiserror::Error)]
enum WriteError {
    #[error("cannot encode {path}")]
    Image {
        path: std::path::PathBuf,
        #[source]
        source: vision::ImageError,
    },
    #[error("frame of {len} bytes is not {width}x{height} RGB")]
    Size { len: usize, width: u32, height: u32 },
    #[error("cannot write {path}")]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot serialise the record of round {round}")]
    Json {
        round: u64,
        #[source]
        source: serde_json::Error,
    },
}

fn write_png(
    dir: &std::path::Path,
    rel: &str,
    w: u32,
    h: u32,
    px: &[u8],
) -> Result<(), WriteError> {
    let path = dir.join(rel);
    // The extension stays `.png` (OpenCV picks the encoder by it): `x.png` -> `x.tmp.png`.
    let tmp = path.with_extension("tmp.png");
    let view = ImageView::new(w, h, px).map_err(|_| WriteError::Size {
        len: px.len(),
        width: w,
        height: h,
    })?;
    view.save(&tmp).map_err(|source| WriteError::Image {
        path: tmp.clone(),
        source,
    })?;
    std::fs::rename(&tmp, &path).map_err(|source| WriteError::Io { path, source })
}

fn write_job(dir: &std::path::Path, job: FrameJob) -> Result<(), WriteError> {
    use std::io::Write;
    let started = std::time::Instant::now();
    let FrameJob {
        mut record,
        pred,
        cur,
    } = job;
    let _s = tracing::info_span!("record_frames", round = record.round).entered();
    let (w, h) = (record.width, record.height);
    write_png(dir, &record.pred, w, h, &pred)?;
    write_png(dir, &record.cur, w, h, &cur)?;
    record.write_ms = started.elapsed().as_secs_f64() * 1e3;
    let mut line = serde_json::to_vec(&record).map_err(|source| WriteError::Json {
        round: record.round,
        source,
    })?;
    line.push(b'\n');
    let path = dir.join("frames.jsonl");
    let io = |source| WriteError::Io {
        path: path.clone(),
        source,
    };
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(io)?;
    // One write of the whole line (O_APPEND): records of different agents never interleave.
    f.write_all(&line).map_err(io)?;
    f.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(attitude_sigma_deg: f64, detector: vision::Detector) -> OnboardCamera {
        let spec = VisionSpec {
            environment: vision::Environment::Neighborhood,
            seed: 7,
            weather: vision::Weather::default(),
            camera: vision::Camera::default(),
            pipeline: vision::PipelineOptions {
                use_attitude: attitude_sigma_deg > 0.0,
                ..vision::PipelineOptions::with_detector(detector)
            },
            attitude_sigma_deg,
        };
        OnboardCamera::new(&spec, 12.0, 0.0).expect("camera")
    }

    /// What a follower whose predecessor is on another host estimates from the predecessor's
    /// sent (encoded, then decoded) feature packet equals, bit for bit, what it estimates from
    /// the predecessor's frame: real rendered pixels, real OpenCV, the agent's own code paths.
    #[test]
    fn the_estimate_from_a_sent_feature_packet_equals_the_one_from_the_frame() {
        let cases = [
            (0.0, vision::Detector::Orb, [0.0, 0.0], [1.6, -0.9]),
            (0.0, vision::Detector::Orb, [10.0, 4.0], [8.9, 5.2]),
            (2.0, vision::Detector::Orb, [-3.0, 2.0], [-1.5, 2.4]),
            (0.0, vision::Detector::Akaze, [5.0, -5.0], [6.2, -4.1]),
        ];
        let mut estimated = 0;
        for (round, (sigma, detector, pred_at, cur_at)) in cases.into_iter().enumerate() {
            let mut pred_cam = camera(sigma, detector);
            let mut cur_cam = camera(sigma, detector);
            let (pred_at, cur_at) = (
                Vec2::new(pred_at[0], pred_at[1]),
                Vec2::new(cur_at[0], cur_at[1]),
            );
            let pred_att = pred_cam.attitude(round as u64 + 1, 1);
            let cur_att = cur_cam.attitude(round as u64 + 1, 2);
            let mut frame = vec![0u8; pred_cam.frame_bytes()];
            pred_cam
                .render_into(pred_at, &pred_att, &mut frame)
                .expect("render pred");
            let altitude = pred_cam.altimeter(pred_at);
            let packet = pred_cam.feature_packet(&frame).expect("features");
            assert!(packet.len() < frame.len() / 4, "{} bytes", packet.len());
            cur_cam.render_own(cur_at, &cur_att).expect("render own");
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
            let from_frame = cur_cam.estimate(&frame, altitude, pred_att, &mut rng);
            let diag_frame = cur_cam.last_diagnostics().cloned();
            let decoded = vision::Features::decode(&packet).expect("decode");
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
            let from_packet =
                cur_cam.estimate_from_features(&decoded, altitude, pred_att, &mut rng);
            let diag_packet = cur_cam.last_diagnostics().cloned();
            match (from_frame, from_packet) {
                (Ok(a), Ok(b)) => {
                    assert_eq!(a[0].to_bits(), b[0].to_bits(), "case {round}: dx");
                    assert_eq!(a[1].to_bits(), b[1].to_bits(), "case {round}: dy");
                    assert!(
                        diag_frame == diag_packet,
                        "case {round}: diagnostics differ"
                    );
                    let truth = cur_at - pred_at;
                    assert!(
                        (a - truth).norm() < 0.5,
                        "case {round}: {a:?} vs truth {truth:?}"
                    );
                    estimated += 1;
                }
                (a, b) => assert_eq!(a, b, "case {round}"),
            }
        }
        assert!(
            estimated >= 3,
            "only {estimated} of the cases gave an estimate"
        );
    }

    fn record(round: u64) -> FrameRecord {
        FrameRecord {
            round,
            pair: [1, 2],
            agent: 2,
            pred: String::new(),
            cur: String::new(),
            width: 4,
            height: 3,
            pred_altitude_m: 12.0,
            estimate: Some([1.0, -2.0]),
            miss: None,
            truth: [1.1, -2.1],
            model: Some("homography".into()),
            matches: vec![[0.5, 1.0, 1.5, 2.0]],
            pred_attitude_deg: None,
            cur_attitude_deg: None,
            copy_ms: 0.0,
            write_ms: 0.0,
        }
    }

    #[test]
    fn recorded_rounds_are_the_multiples_of_every() {
        let spec = FrameRecording {
            dir: "x".into(),
            every: 10,
        };
        let got: Vec<u64> = (0..=35).filter(|r| spec.records(*r)).collect();
        assert_eq!(got, vec![10, 20, 30]);
    }

    #[test]
    fn a_submitted_round_is_on_disk_as_two_pngs_and_one_line_after_finish() {
        let dir = std::env::temp_dir().join(format!("agent-frames-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let spec = FrameRecording {
            dir: dir.clone(),
            every: 5,
        };
        let mut rec = FrameRecorder::start(&spec, 2).expect("start");
        let pred: Vec<u8> = (0..36).map(|i| (i * 7) as u8).collect();
        let cur = vec![200u8; 36];
        rec.submit(record(5), &pred, &cur);
        rec.submit(record(10), &cur, &pred);
        assert_eq!(rec.finish(), 0);
        let text = std::fs::read_to_string(dir.join("frames.jsonl")).expect("frames.jsonl");
        let lines: Vec<FrameRecord> = text
            .lines()
            .map(|l| serde_json::from_str(l).expect("a record"))
            .collect();
        assert_eq!(
            lines.iter().map(|r| r.round).collect::<Vec<_>>(),
            vec![5, 10]
        );
        assert_eq!(lines[0].pred, "frames/round-000005.pred.png");
        assert_eq!(lines[0].matches, vec![[0.5, 1.0, 1.5, 2.0]]);
        assert!(lines[0].write_ms > 0.0);
        let back = vision::Image::load(&dir.join(&lines[0].pred)).expect("decode the png");
        assert_eq!((back.width(), back.height()), (4, 3));
        assert_eq!(back.data(), &pred[..], "PNG is lossless");
        assert!(!dir.join("frames/round-000005.pred.tmp.png").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
