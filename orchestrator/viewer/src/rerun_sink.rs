//! The Rerun side: a [`FrameSink`](crate::follow::FrameSink) that logs each round at time `round` (and `sim_time`), the
//! blueprint of the first layout, and the opening of a recording stream (serve, spawn, save).
//!
//! Entities (the y axis is flipped so that north is up in Rerun's 2-D view):
//! `world/agents` (labelled points), `world/targets` (static), `world/trails`, `world/pair`,
//! `world/moves`, `world/lattice` (moved each round; `rings`, `rays` static, `cell`), `z/radial/<i>`, `z/angular/<i>`,
//! `contract/{violations,violations_total}`, `distance/{min_any,min_consecutive,max_consecutive,d_min,d_max}`,
//! `time/round_ms` (wall-clock milliseconds per round, from `rounds.jsonl`'s `round_ms`),
//! `sim/dt_s` (simulated seconds per round), `events` (text log) and `run` (a text document).
//! With `vision` perception, every recorded round (`frames.jsonl`): `camera/pred` and
//! `camera/cur` (the active pair's two frames side by side, `cur` moved right by a transform),
//! `camera/pred/matches` and `camera/cur/matches` (the inlier points in each frame's pixels),
//! `camera/matches` (a line per inlier from one frame to the other) and `camera/frames` (boxes
//! labelled with the agents, the estimate, the truth and the error).

use super::follow::{FrameSink, SinkError};
use super::frames::FrameRec;
use super::state::{Event, Frame, Level, MAX_SERIES_FOLLOWERS, WorldState};
use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView,
    TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::{
    Arrows2D, Boxes2D, Color, EncodedImage, LineStrips2D, Points2D, RecordingStream, Scalars,
    SeriesLines, TextDocument, TextLog,
};
use std::path::Path;

/// The application id of every recording of a swarm.
pub const APPLICATION_ID: &str = "swarm";

const LEADER: [u8; 3] = [240, 160, 20];
const FOLLOWER: [u8; 3] = [70, 130, 200];
const ACTIVE: [u8; 3] = [220, 40, 40];
const TARGET: [u8; 3] = [150, 150, 150];
const LATTICE: [u8; 3] = [120, 170, 120];

fn sink_err(what: impl Into<String>) -> impl FnOnce(rerun::RecordingStreamError) -> SinkError {
    let what = what.into();
    move |e| SinkError {
        what,
        source: Some(Box::new(e)),
    }
}

fn rgb(c: [u8; 3]) -> Color {
    Color::from_rgb(c[0], c[1], c[2])
}

fn p(q: [f64; 2]) -> [f32; 2] {
    [q[0] as f32, -q[1] as f32]
}

fn circle(center: [f64; 2], r: f64) -> Vec<[f32; 2]> {
    (0..=96)
        .map(|k| {
            let t = f64::from(k) * std::f64::consts::TAU / 96.0;
            p([center[0] + r * t.cos(), center[1] + r * t.sin()])
        })
        .collect()
}

/// Pixels between the two frames placed side by side.
const FRAME_GAP_PX: f32 = 8.0;

/// Lines drawn between matched points at most (about; every inlier is drawn as points).
const MAX_MATCH_LINES: usize = 150;

/// Match `i` of `n` in the colour `swarm perceive --draw` gives it (the hue circle in `n` steps).
fn hue(i: usize, n: usize) -> Color {
    let c = vision::match_color(i, n).map(|v| v.round() as u8);
    Color::from_rgb(c[0], c[1], c[2])
}

/// The first layout: the world on the left (with `vision`, the active pair's camera frames
/// and matches below it); `z`, distances, violations and time per round, and the events on
/// the right.
pub fn blueprint(followers: usize, vision: bool) -> Blueprint {
    let series = |name: &str, origin: &str| -> ContainerLike {
        TimeSeriesView::new(name).with_origin(origin).into()
    };
    let mut right = vec![
        series("z radial (per follower)", "/z/radial"),
        series("z angular (per follower)", "/z/angular"),
    ];
    if followers > MAX_SERIES_FOLLOWERS {
        right.truncate(0);
        right.push(series("z spread", "/z"));
    }
    right.push(series("distances vs d_min, d_max (m)", "/distance"));
    right.push(series("contract violations", "/contract"));
    right.push(series("time per round (wall ms)", "/time"));
    right.push(TextLogView::new("events").with_origin("/events").into());
    let world: ContainerLike = Spatial2DView::new("world").with_origin("/world").into();
    let left: ContainerLike = if vision {
        Vertical::new([
            world,
            Spatial2DView::new("camera frames of the active pair (predecessor | follower)")
                .with_origin("/camera")
                .into(),
        ])
        .with_row_shares([0.6, 0.4])
        .into()
    } else {
        world
    };
    Blueprint::new(
        Horizontal::new([left, Vertical::new(right).into()]).with_column_shares([0.55, 0.45]),
    )
    .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
    // On the `round` time line, following the newest round (a live run moves on its own).
    .with_time_panel(
        TimePanel::new()
            .with_timeline("round")
            .with_play_state(PlayState::Following)
            .with_state(PanelState::Collapsed),
    )
}

/// Logs a run's frames to a Rerun recording stream.
#[derive(Debug)]
pub struct RerunSink {
    rec: RecordingStream,
    followers: usize,
    lattice_logged: std::cell::Cell<bool>,
    /// Scalar series not sent yet, by entity: sent as columns (one chunk per entity per batch of
    /// rounds, [`FrameSink::flush`]) instead of one row per log call, which costs the viewer
    /// several times less CPU per round.
    series: std::cell::RefCell<std::collections::BTreeMap<String, SeriesBuf>>,
}

/// One scalar series' rows waiting to be sent.
#[derive(Debug, Default)]
struct SeriesBuf {
    rounds: Vec<i64>,
    sim_time_s: Vec<f64>,
    values: Vec<f64>,
}

/// Rows a series buffers at most before it is sent anyway.
const SERIES_BATCH: usize = 4096;

impl RerunSink {
    /// A sink writing to `rec`.
    pub fn new(rec: RecordingStream) -> Self {
        Self {
            rec,
            followers: 0,
            lattice_logged: std::cell::Cell::new(false),
            series: std::cell::RefCell::new(std::collections::BTreeMap::new()),
        }
    }

    /// The stream.
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    fn log_events(&self, events: &[Event]) -> Result<(), SinkError> {
        for e in events {
            let level = match e.level {
                Level::Info => rerun::TextLogLevel::INFO,
                Level::Warn => rerun::TextLogLevel::WARN,
                Level::Error => rerun::TextLogLevel::ERROR,
            };
            self.rec
                .log("events", &TextLog::new(e.text.as_str()).with_level(level))
                .map_err(sink_err("logging an event"))?;
        }
        Ok(())
    }

    fn log_world(&self, state: &WorldState, f: &Frame) -> Result<(), SinkError> {
        let rec = &self.rec;
        let err = |what: &str| sink_err(format!("logging {what} of round {}", f.round));
        let pair = f.pair.unwrap_or([0, 0]);
        let active = |i: usize| f.pair.is_some() && (i as u32 == pair[0] || i as u32 == pair[1]);
        let colors: Vec<Color> = (0..f.positions.len())
            .map(|i| {
                if active(i) {
                    rgb(ACTIVE)
                } else if i == 0 {
                    rgb(LEADER)
                } else {
                    rgb(FOLLOWER)
                }
            })
            .collect();
        let labels: Vec<String> = (0..f.positions.len())
            .map(|i| {
                if i == 0 {
                    "0 leader".to_owned()
                } else {
                    i.to_string()
                }
            })
            .collect();
        let radius = (state.header().d_min * 0.25) as f32;
        rec.log(
            "world/agents",
            &Points2D::new(f.positions.iter().map(|q| p(*q)))
                .with_colors(colors)
                .with_labels(labels)
                .with_radii(vec![radius; f.positions.len()]),
        )
        .map_err(err("the agents"))?;
        rec.log(
            "world/trails",
            &LineStrips2D::new(
                state
                    .trails()
                    .into_iter()
                    .map(|t| t.into_iter().map(p).collect::<Vec<_>>()),
            )
            .with_colors([Color::from_unmultiplied_rgba(70, 130, 200, 120)])
            .with_radii([radius * 0.2]),
        )
        .map_err(err("the trails"))?;
        if let Some([lo, hi]) = f.pair {
            let (a, b) = (lo as usize, hi as usize);
            if b < f.positions.len() {
                rec.log(
                    "world/pair",
                    &LineStrips2D::new([vec![p(f.positions[a]), p(f.positions[b])]])
                        .with_colors([rgb(ACTIVE)])
                        .with_radii([radius * 0.35])
                        .with_labels([format!("pair ({lo}, {hi})")]),
                )
                .map_err(err("the pair"))?;
            }
            rec.log(
                "world/moves",
                &Arrows2D::from_vectors(f.moves.iter().map(|(from, to)| {
                    let (a, b) = (p(*from), p(*to));
                    [b[0] - a[0], b[1] - a[1]]
                }))
                .with_origins(f.moves.iter().map(|(from, _)| p(*from)))
                .with_colors([rgb(ACTIVE)]),
            )
            .map_err(err("the moves"))?;
        }
        if let Some(l) = &f.lattice {
            // The lattice is the same around every agent: drawn once (static, around the
            // origin) and moved each round to the active follower's predecessor.
            if !self.lattice_logged.get() {
                self.lattice_logged.set(true);
                let origin = [0.0, 0.0];
                rec.log_static(
                    "world/lattice/rings",
                    &LineStrips2D::new(l.radii.iter().map(|r| circle(origin, *r)))
                        .with_colors([rgb(LATTICE)])
                        .with_radii([radius * 0.06]),
                )
                .map_err(err("the lattice rings"))?;
                let far = l.radii.last().copied().unwrap_or(1.0);
                let near = l.radii.first().copied().unwrap_or(0.0);
                rec.log_static(
                    "world/lattice/rays",
                    &LineStrips2D::new(l.angles.iter().map(|t| {
                        vec![
                            p([near * t.cos(), near * t.sin()]),
                            p([far * t.cos(), far * t.sin()]),
                        ]
                    }))
                    .with_colors([rgb(LATTICE)])
                    .with_radii([radius * 0.06]),
                )
                .map_err(err("the lattice rays"))?;
            }
            let c = p(l.center);
            rec.log(
                "world/lattice",
                &rerun::Transform3D::from_translation([c[0], c[1], 0.0]),
            )
            .map_err(err("the lattice position"))?;
            match l.cell {
                Some(cell) => rec.log(
                    "world/lattice/cell",
                    &Points2D::new([p([cell[0] - l.center[0], cell[1] - l.center[1]])])
                        .with_colors([rgb(LATTICE)])
                        .with_radii([radius * 0.6])
                        .with_labels([format!("new cell of {}", pair[0])]),
                ),
                None => rec.log("world/lattice/cell", &Points2D::new(Vec::<[f32; 2]>::new())),
            }
            .map_err(err("the active cell"))?;
        }
        Ok(())
    }

    /// Sends every buffered series as columns (`round` and `sim_time` time columns, one
    /// scalar per row).
    fn send_series(&self) -> Result<(), SinkError> {
        let mut series = self.series.borrow_mut();
        for (path, buf) in series.iter_mut() {
            if buf.values.is_empty() {
                continue;
            }
            let err = sink_err(format!("sending the series {path}"));
            let columns = Scalars::new(std::mem::take(&mut buf.values))
                .columns_of_unit_batches()
                .map_err(|e| SinkError {
                    what: format!("serialising the series {path}"),
                    source: Some(Box::new(e)),
                })?;
            self.rec
                .send_columns(
                    path.as_str(),
                    [
                        rerun::TimeColumn::new_sequence("round", std::mem::take(&mut buf.rounds)),
                        rerun::TimeColumn::new_duration_secs(
                            "sim_time",
                            std::mem::take(&mut buf.sim_time_s),
                        ),
                    ],
                    columns,
                )
                .map_err(err)?;
        }
        Ok(())
    }

    fn log_series(&self, state: &WorldState, f: &Frame) -> Result<(), SinkError> {
        let mut full = false;
        let mut scalar = |path: String, v: f64, _what: &str| -> Result<(), SinkError> {
            let mut series = self.series.borrow_mut();
            let buf = series.entry(path).or_default();
            buf.rounds.push(f.round as i64);
            buf.sim_time_s.push(f.sim_time_s);
            buf.values.push(v);
            full |= buf.values.len() >= SERIES_BATCH;
            Ok(())
        };
        if f.z.len() <= MAX_SERIES_FOLLOWERS {
            for (i, z) in f.z.iter().enumerate() {
                scalar(format!("z/radial/{}", i + 1), z[0] as f64, "z")?;
                scalar(format!("z/angular/{}", i + 1), z[1] as f64, "z")?;
            }
        } else if !f.z.is_empty() {
            let spread = |c: usize| {
                let it = f.z.iter().map(|z| z[c]);
                it.clone().max().unwrap_or(0) - it.min().unwrap_or(0)
            };
            scalar("z/radial_spread".into(), spread(0) as f64, "z")?;
            scalar("z/angular_spread".into(), spread(1) as f64, "z")?;
        }
        scalar(
            "contract/violations".into(),
            f64::from(f.violations),
            "violations",
        )?;
        scalar(
            "contract/violations_total".into(),
            f.violations_total as f64,
            "violations",
        )?;
        if f.min_any.is_finite() {
            scalar("distance/min_any".into(), f.min_any, "distances")?;
            scalar(
                "distance/min_consecutive".into(),
                f.min_consecutive,
                "distances",
            )?;
            scalar(
                "distance/max_consecutive".into(),
                f.max_consecutive,
                "distances",
            )?;
        }
        scalar("distance/d_min".into(), state.header().d_min, "d_min")?;
        scalar("distance/d_max".into(), state.header().d_max, "d_max")?;
        if f.round > 0 {
            scalar("sim/dt_s".into(), f.sim_dt_s, "time")?;
            if let Some(w) = f.wall_dt_s {
                scalar("time/round_ms".into(), w * 1e3, "time")?;
            }
        }
        if full {
            self.send_series()?;
        }
        Ok(())
    }

    fn set_time(&self, f: &Frame) {
        self.rec.set_time_sequence("round", f.round as i64);
        self.rec.set_duration_secs("sim_time", f.sim_time_s);
    }
}

impl FrameSink for RerunSink {
    fn start(&mut self, state: &WorldState, initial: &Frame) -> Result<(), SinkError> {
        let h = state.header();
        self.followers = h.followers;
        let rec = &self.rec;
        let err = |what: &str| sink_err(format!("logging {what}"));
        let targets = state.targets();
        let radius = (h.d_min * 0.25) as f32;
        rec.log_static(
            "world/targets",
            &Points2D::new(targets.iter().map(|q| p(*q)))
                .with_colors([rgb(TARGET)])
                .with_radii([radius * 0.7])
                .with_labels((0..targets.len()).map(|i| format!("{i}*"))),
        )
        .map_err(err("the targets"))?;
        rec.log_static(
            "world/targets/chain",
            &LineStrips2D::new([targets.iter().map(|q| p(*q)).collect::<Vec<_>>()])
                .with_colors([Color::from_unmultiplied_rgba(150, 150, 150, 90)])
                .with_radii([radius * 0.1]),
        )
        .map_err(err("the target chain"))?;
        let named = |path: String, name: String, color: Option<Color>| {
            let mut s = SeriesLines::new().with_names([name]);
            if let Some(c) = color {
                s = s.with_colors([c]);
            }
            rec.log_static(path, &s).map_err(err("series styles"))
        };
        if h.followers <= MAX_SERIES_FOLLOWERS {
            for i in 1..=h.followers {
                named(format!("z/radial/{i}"), format!("z_r {i}"), None)?;
                named(format!("z/angular/{i}"), format!("z_θ {i}"), None)?;
            }
        }
        named(
            "distance/min_any".into(),
            "closest two agents".into(),
            Some(rgb(ACTIVE)),
        )?;
        named(
            "distance/min_consecutive".into(),
            "min |y_i|".into(),
            Some(rgb(FOLLOWER)),
        )?;
        named(
            "distance/max_consecutive".into(),
            "max |y_i|".into(),
            Some(rgb(LEADER)),
        )?;
        named(
            "distance/d_min".into(),
            "d_min".into(),
            Some(Color::from_rgb(0, 0, 0)),
        )?;
        named(
            "distance/d_max".into(),
            "d_max".into(),
            Some(Color::from_rgb(90, 90, 90)),
        )?;
        named(
            "contract/violations".into(),
            "in this round".into(),
            Some(rgb(ACTIVE)),
        )?;
        named(
            "contract/violations_total".into(),
            "so far".into(),
            Some(rgb(LEADER)),
        )?;
        named("sim/dt_s".into(), "simulated s per round".into(), None)?;
        named(
            "time/round_ms".into(),
            "wall ms per round".into(),
            Some(rgb(FOLLOWER)),
        )?;
        rec.log_static(
            "run",
            &TextDocument::new(format!(
                "# Run {}\n\nScenario `{}`, seed {}, {} followers, `{}` perception.\n\n\
                 Log-polar quantizer a = {}, M = {}; safe set {} m < |y_i| < {} m.\n\n\
                 Time lines: `round` (one step per gossip round, 0 = the initial state) and \
                 `sim_time` (simulated seconds).",
                h.run_id,
                h.name,
                h.seed,
                h.followers,
                h.perception,
                h.step_radius,
                h.sectors,
                h.d_min,
                h.d_max
            ))
            .with_media_type(rerun::MediaType::markdown()),
        )
        .map_err(err("the run description"))?;
        self.set_time(initial);
        self.log_world(state, initial)?;
        self.log_series(state, initial)?;
        self.log_events(&initial.events)
    }

    fn round(&mut self, state: &WorldState, frame: &Frame) -> Result<(), SinkError> {
        self.set_time(frame);
        self.log_world(state, frame)?;
        self.log_series(state, frame)?;
        self.log_events(&frame.events)
    }

    fn camera(&mut self, dir: &Path, f: &FrameRec) -> Result<(), SinkError> {
        let rec = &self.rec;
        let err = |what: &str| sink_err(format!("logging {what} of round {}", f.round));
        rec.set_time_sequence("round", f.round as i64);
        let [lo, hi] = f.pair;
        let mut images = Vec::with_capacity(2);
        for rel in [&f.pred, &f.cur] {
            let path = dir.join(rel);
            match std::fs::read(&path) {
                Ok(bytes) => images.push(bytes),
                Err(e) => {
                    // A missing frame is shown as such; the rest of the run still is.
                    return rec
                        .log(
                            "events",
                            &TextLog::new(format!(
                                "round {}: cannot read the camera frame {}: {e}",
                                f.round,
                                path.display()
                            ))
                            .with_level(rerun::TextLogLevel::WARN),
                        )
                        .map_err(err("a missing frame"));
                }
            }
        }
        let (w, h) = (f.width as f32, f.height as f32);
        let dx = w + FRAME_GAP_PX;
        let mut images = images.into_iter();
        for (entity, bytes) in ["camera/pred", "camera/cur"].into_iter().zip(&mut images) {
            rec.log(
                entity,
                &EncodedImage::from_file_contents(bytes).with_media_type(rerun::MediaType::png()),
            )
            .map_err(err("a camera frame"))?;
        }
        rec.log(
            "camera/cur",
            &rerun::Transform3D::from_translation([dx, 0.0, 0.0]),
        )
        .map_err(err("the frame placement"))?;
        let n = f.matches.len();
        let colors: Vec<Color> = (0..n).map(|i| hue(i, n)).collect();
        rec.log(
            "camera/pred/matches",
            &Points2D::new(f.matches.iter().map(|m| [m[0], m[1]]))
                .with_colors(colors.clone())
                .with_radii([2.5]),
        )
        .map_err(err("the matched points"))?;
        rec.log(
            "camera/cur/matches",
            &Points2D::new(f.matches.iter().map(|m| [m[2], m[3]]))
                .with_colors(colors.clone())
                .with_radii([2.5]),
        )
        .map_err(err("the matched points"))?;
        // Every inlier is a point; at most ~MAX_MATCH_LINES of them get a line, so the picture
        // stays readable.
        let step = (n / MAX_MATCH_LINES).max(1);
        rec.log(
            "camera/matches",
            &LineStrips2D::new(
                f.matches
                    .iter()
                    .step_by(step)
                    .map(|m| vec![[m[0], m[1]], [m[2] + dx, m[3]]]),
            )
            .with_colors(colors.into_iter().step_by(step).collect::<Vec<_>>())
            .with_radii([0.6]),
        )
        .map_err(err("the match lines"))?;
        let xy = |v: [f64; 2]| format!("({:.2}, {:.2}) m", v[0], v[1]);
        let follower = match (f.estimate, f.error_m()) {
            (Some(e), Some(err_m)) => format!(
                "agent {hi} (follower): {n} inliers ({}), estimate {} vs true {}: error {err_m:.2} m",
                f.model.as_deref().unwrap_or("?"),
                xy(e),
                xy(f.truth)
            ),
            _ => format!(
                "agent {hi} (follower): no estimate ({}), true {}",
                f.miss.as_deref().unwrap_or("failed"),
                xy(f.truth)
            ),
        };
        rec.log(
            "camera/frames",
            &Boxes2D::from_mins_and_sizes([[0.0, 0.0], [dx, 0.0]], [[w, h], [w, h]])
                .with_labels([
                    format!("round {}: agent {lo} (predecessor)", f.round),
                    follower,
                ])
                .with_colors([rgb(LEADER), rgb(ACTIVE)]),
        )
        .map_err(err("the frame captions"))?;
        Ok(())
    }

    fn flush(&mut self) -> Result<(), SinkError> {
        self.send_series()
    }

    fn end(&mut self, _round: u64, events: &[Event]) -> Result<(), SinkError> {
        self.send_series()?;
        // Everything else goes out first: the batcher sends its chunks in no particular order,
        // and the end events are the last thing a viewer (`swarm replay --receive`) gets.
        self.rec.flush_blocking().map_err(|e| SinkError {
            what: "flushing the recording".into(),
            source: Some(Box::new(e)),
        })?;
        self.log_events(events)?;
        self.rec.flush_blocking().map_err(|e| SinkError {
            what: "flushing the recording".into(),
            source: Some(Box::new(e)),
        })
    }
}

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// Serve over gRPC on `bind:port` for `rerun --connect` (and for the web viewer).
    Serve {
        /// The address the server listens on (`swarm view --bind`, 127.0.0.1 by default).
        bind: String,
        /// The TCP port (`swarm view --port`, 9876 by default).
        port: u16,
        /// The port of the web viewer served beside it (`swarm view --web --web-port`), if
        /// any: a browser on another host is then allowed to read the stream (CORS).
        web: Option<u16>,
    },
    /// Start a Rerun viewer listening on `127.0.0.1:port` and stream to it (if something
    /// already listens there, Rerun takes it for a viewer and streams to it instead).
    Spawn {
        /// The port the viewer listens on (9876 by default, as for `rerun`).
        port: u16,
        /// The viewer program: `rerun` on PATH when `None`. It is started as
        /// `VIEWER --port=PORT --memory-limit=.. --server-memory-limit=.. --expect-data-soon`.
        viewer: Option<std::path::PathBuf>,
    },
    /// Write an `.rrd` file.
    Save(std::path::PathBuf),
}

/// The URL a viewer connects to for [`Target::Serve`] on the loopback address.
pub fn connect_url(port: u16) -> String {
    connect_url_on("127.0.0.1", port)
}

/// The URL a viewer connects to for [`Target::Serve`] bound to `bind`: a wildcard or loopback
/// address is reached as `127.0.0.1` (through an SSH tunnel from another machine).
pub fn connect_url_on(bind: &str, port: u16) -> String {
    format!("rerun+http://{}:{port}/proxy", reach_host(bind))
}

/// The host a local client reaches a server bound to `bind` at.
pub fn reach_host(bind: &str) -> &str {
    match bind.parse::<std::net::IpAddr>() {
        Ok(ip) if ip.is_unspecified() || ip.is_loopback() => "127.0.0.1",
        _ => bind,
    }
}

/// The browser origins, besides Rerun's defaults (`localhost`, `127.0.0.1`), allowed to read
/// the stream: with a web viewer on a non-loopback address, pages of that viewer's port on any
/// host name (`*` when the port is picked by the system).
fn cors_origins(bind: &str, web: Option<u16>) -> Vec<String> {
    let loopback = bind
        .parse::<std::net::IpAddr>()
        .is_ok_and(|ip| ip.is_loopback());
    match web {
        Some(_) if loopback => Vec::new(),
        Some(0) => vec!["*".to_owned()],
        Some(p) => vec![format!("*://*:{p}")],
        None => Vec::new(),
    }
}

/// Opens a recording stream of run `run_id` (its recording id, so a replay and a live view of
/// the same run are one recording) with the swarm blueprint (with the camera view when
/// `vision`).
pub fn open(
    target: &Target,
    run_id: &str,
    followers: usize,
    vision: bool,
) -> Result<RecordingStream, rerun::RecordingStreamError> {
    let builder = rerun::RecordingStreamBuilder::new(APPLICATION_ID)
        .recording_id(run_id)
        .recording_name(run_id)
        .with_blueprint(blueprint(followers, vision));
    match target {
        Target::Serve { bind, port, web } => builder.serve_grpc_opts(
            bind,
            *port,
            rerun::ServerOptions {
                // The server keeps everything for viewers that connect late, up to this much;
                // beyond it the oldest data is dropped (static data never is).
                memory_limit: rerun::MemoryLimit::from_fraction_of_total(0.25),
                cors_allowed_origins: cors_origins(bind, *web),
                ..Default::default()
            },
        ),
        Target::Spawn { port, viewer } => builder.spawn_opts(&rerun::SpawnOptions {
            port: *port,
            executable_path: viewer.as_ref().map(|v| v.display().to_string()),
            ..Default::default()
        }),
        Target::Save(path) => builder.save(path),
    }
}
