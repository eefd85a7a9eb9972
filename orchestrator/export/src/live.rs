//! Live ROS 2 topics (`swarm launch --ros2`): the messages of the bag ([`crate::ros::topics`]),
//! published while the swarm flies on Zenoh as `rmw_zenoh_cpp` does, so that a ROS 2 machine
//! running rmw_zenoh sees `/swarm/agent_K/pose` in `ros2 topic list`, `ros2 topic echo` and RViz.
//!
//! As rmw_zenoh's design specifies (ros2/rmw_zenoh, `docs/design.md` and
//! `liveliness_utils.cpp`):
//! - data key `<domain>/<topic without its leading slash>/<type as package::msg::dds_::Type_>/<RIHS01 hash>`;
//! - payload: the message in CDR behind its little-endian encapsulation header;
//! - attachment: the zenoh serializer's `i64` sequence number, `i64` source timestamp
//!   (nanoseconds since the Unix epoch) and the 16-byte publisher GID as a sequence (length 16,
//!   then the bytes);
//! - liveliness tokens: the node `@ros2_lv/<domain>/<zid>/0/0/NN/%/%/swarm` and per topic
//!   `@ros2_lv/<domain>/<zid>/0/<id>/MP/%/%/swarm/<topic>/<type>/<hash>/<qos>`, every `/` of a
//!   name written `%`, the QoS as rmw_zenoh encodes it against its defaults.
//!
//! The swarm never waits for it: a thread of the launch follows the run folder's
//! `rounds.jsonl` as a viewer does (the rounds are what was recorded, never a round's own data
//! path), at the lowest CPU priority (nice 19, also Zenoh's threads it starts), publishing at
//! most [`LiveConfig::max_hz`] rounds per second (the newest when the swarm is faster), and
//! after the run it publishes the last round, then undeclares its tokens.

use crate::ros::topics::{self, Sample};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};
use swarm_viewer::frames::FramesReader;
use swarm_viewer::header::{HEADER_FILE, RunHeader};
use swarm_viewer::rounds::RoundsReader;
use swarm_viewer::state::WorldState;
use zenoh::Wait as _;

/// Rounds published per wall-clock second at most, by default.
pub const DEFAULT_HZ: f64 = 50.0;

/// The ROS 2 node the topics belong to.
pub const NODE: &str = "swarm";

/// How the live topics reach ROS 2.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveConfig {
    /// The ROS domain (`ROS_DOMAIN_ID`), the first chunk of every key.
    pub domain: u32,
    /// Zenoh endpoints to connect to (rmw_zenoh's router listens on `tcp/localhost:7447`).
    pub connect: Vec<String>,
    /// At most this many rounds per wall-clock second are published (the latest one when the
    /// swarm is faster: a live view, as a display needs it; the bag has every round); 0 =
    /// every round.
    pub max_hz: f64,
}

impl Default for LiveConfig {
    fn default() -> Self {
        Self {
            domain: 0,
            connect: vec!["tcp/localhost:7447".to_owned()],
            max_hz: DEFAULT_HZ,
        }
    }
}

/// Publishing the live topics failed.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The Zenoh session could not be configured or opened.
    #[error("ROS 2 over Zenoh: cannot open a session connecting to {endpoints:?}: {reason}")]
    Session {
        /// The endpoints.
        endpoints: Vec<String>,
        /// Zenoh's error.
        reason: String,
    },
    /// A publisher or token could not be declared, or a message not sent.
    #[error("ROS 2 over Zenoh: {what} {key}: {reason}")]
    Declare {
        /// What was declared or sent.
        what: &'static str,
        /// The key expression.
        key: String,
        /// Zenoh's error.
        reason: String,
    },
    /// Reading the run folder failed.
    #[error(transparent)]
    Read(#[from] crate::ExportError),
    /// The run folder never got a header.
    #[error("{dir}: no {HEADER_FILE} appeared within 30 s")]
    NoHeader {
        /// The run folder.
        dir: PathBuf,
    },
}

/// What the live topics sent.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct LiveReport {
    /// Rounds published.
    pub rounds: u64,
    /// Rounds read but not published (a newer one was, within the same `1/max_hz`).
    pub coalesced: u64,
    /// Messages published.
    pub messages: u64,
    /// Topics (publishers declared).
    pub topics: usize,
}

/// `/` as rmw_zenoh writes it inside one chunk of a liveliness token.
fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// `geometry_msgs/msg/PoseStamped` as the DDS type name rmw_zenoh puts in keys:
/// `geometry_msgs::msg::dds_::PoseStamped_`.
pub fn dds_type(name: &str) -> String {
    let mut parts: Vec<&str> = name.split('/').collect();
    let ty = parts.pop().unwrap_or_default();
    format!("{}::dds_::{ty}_", parts.join("::"))
}

/// The data key of `topic` of type `ty` (its ROS name and hash) in `domain`.
pub fn data_key(domain: u32, topic: &str, ty: &str, hash: &str) -> String {
    format!(
        "{domain}/{}/{}/{hash}",
        topic.trim_matches('/'),
        dds_type(ty)
    )
}

/// The QoS chunk of a publisher's token: reliable and keep-last (rmw_zenoh's defaults, so
/// empty), depth 10, volatile (`2`: there is no publication cache for late subscribers, so
/// not transient local, rmw_zenoh's default); deadline, lifespan and liveliness at their
/// defaults.
fn qos_chunk() -> String {
    ":2:,10:,:,:,,".to_owned()
}

/// The node's liveliness token.
pub fn node_token(domain: u32, zid: &str) -> String {
    format!("@ros2_lv/{domain}/{zid}/0/0/NN/%/%/{NODE}")
}

/// A publisher's liveliness token.
pub fn publisher_token(domain: u32, zid: &str, id: usize, s: &Sample) -> String {
    format!(
        "@ros2_lv/{domain}/{zid}/0/{id}/MP/%/%/{NODE}/{}/{}/{}/{}",
        mangle(&s.topic),
        dds_type(s.ty.name),
        s.ty.hash,
        qos_chunk()
    )
}

/// The attachment rmw_zenoh sends with each message.
fn attachment(sequence: i64, gid: &[u8; 16]) -> Vec<u8> {
    let now = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
    let mut out = Vec::with_capacity(33);
    out.extend_from_slice(&sequence.to_le_bytes());
    out.extend_from_slice(&now.to_le_bytes());
    // The GID as a sequence: its length (16, one byte of the serializer's variable-length
    // integer), then its bytes.
    out.push(16);
    out.extend_from_slice(gid);
    out
}

struct Topic {
    publisher: zenoh::pubsub::Publisher<'static>,
    _token: zenoh::liveliness::LivelinessToken,
    gid: [u8; 16],
    sequence: i64,
}

/// One Zenoh session publishing the run's topics.
struct Live {
    session: zenoh::Session,
    domain: u32,
    zid: String,
    _node: zenoh::liveliness::LivelinessToken,
    topics: HashMap<String, Topic>,
    report: LiveReport,
}

fn zenoh_config(cfg: &LiveConfig) -> Result<zenoh::Config, String> {
    let mut c = zenoh::Config::default();
    let endpoints = serde_json::to_string(&cfg.connect).map_err(|e| e.to_string())?;
    for (key, value) in [
        ("mode", "\"peer\"".to_owned()),
        ("connect/endpoints", endpoints),
        ("scouting/multicast/enabled", "false".to_owned()),
        ("listen/endpoints", "[]".to_owned()),
    ] {
        c.insert_json5(key, &value)
            .map_err(|e| format!("{key} = {value}: {e}"))?;
    }
    Ok(c)
}

impl Live {
    fn open(cfg: &LiveConfig) -> Result<Self, LiveError> {
        let err = |reason: String| LiveError::Session {
            endpoints: cfg.connect.clone(),
            reason,
        };
        let session = zenoh::open(zenoh_config(cfg).map_err(err)?)
            .wait()
            .map_err(|e| err(e.to_string()))?;
        let zid = session.zid().to_string();
        let key = node_token(cfg.domain, &zid);
        let node = session
            .liveliness()
            .declare_token(key.clone())
            .wait()
            .map_err(|e| LiveError::Declare {
                what: "liveliness token",
                key,
                reason: e.to_string(),
            })?;
        Ok(Self {
            session,
            domain: cfg.domain,
            zid,
            _node: node,
            topics: HashMap::new(),
            report: LiveReport::default(),
        })
    }

    fn topic(&mut self, s: &Sample) -> Result<&mut Topic, LiveError> {
        if !self.topics.contains_key(&s.topic) {
            let id = self.topics.len() + 1;
            let key = data_key(self.domain, &s.topic, s.ty.name, s.ty.hash);
            let declare = |what, key: String, e: zenoh::Error| LiveError::Declare {
                what,
                key,
                reason: e.to_string(),
            };
            let publisher = self
                .session
                .declare_publisher(key.clone())
                .wait()
                .map_err(|e| declare("publisher", key.clone(), e))?;
            let token_key = publisher_token(self.domain, &self.zid, id, s);
            let token = self
                .session
                .liveliness()
                .declare_token(token_key.clone())
                .wait()
                .map_err(|e| declare("liveliness token", token_key, e))?;
            // A GID unique to this publisher: the session's id with the entity's number.
            let mut gid = self.session.zid().to_le_bytes();
            gid[15] ^= u8::try_from(id % 256).unwrap_or(0);
            self.topics.insert(
                s.topic.clone(),
                Topic {
                    publisher,
                    _token: token,
                    gid,
                    sequence: 0,
                },
            );
            self.report.topics = self.topics.len();
        }
        self.topics
            .get_mut(&s.topic)
            .ok_or_else(|| LiveError::Declare {
                what: "publisher",
                key: s.topic.clone(),
                reason: "not declared".into(),
            })
    }

    fn send(&mut self, samples: &[Sample]) -> Result<(), LiveError> {
        for s in samples {
            let t = self.topic(s)?;
            t.sequence += 1;
            let att = attachment(t.sequence, &t.gid);
            t.publisher
                .put(s.cdr.clone())
                .attachment(att)
                .wait()
                .map_err(|e| LiveError::Declare {
                    what: "put on",
                    key: s.topic.clone(),
                    reason: e.to_string(),
                })?;
            self.report.messages += 1;
        }
        Ok(())
    }
}

/// Lowers the calling thread's CPU priority to the lowest (nice 19), so that on a busy machine
/// the swarm's own processes get the CPU first and the publisher catches up when they idle.
/// Threads it starts (Zenoh's runtime, opened after this) inherit it.
fn lower_priority() {
    // SAFETY: gettid and setpriority take and return plain integers; they touch no memory of
    // ours. PRIO_PROCESS with a thread id sets that thread's nice value on Linux.
    let r = unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 19)
    };
    if r != 0 {
        tracing::debug!(error = %std::io::Error::last_os_error(), "cannot lower the ROS 2 publisher's priority");
    }
}

/// Which recorded rounds go out: every one (`max_hz` 0), or at most one per `1/max_hz`, the
/// newest, the one held back going out when its turn comes or at the end.
#[derive(Debug)]
struct Pacer<T> {
    gap: Option<Duration>,
    next_due: Instant,
    pending: Option<T>,
    /// Rounds replaced by a newer one before they went out.
    coalesced: u64,
}

impl<T> Pacer<T> {
    fn new(max_hz: f64, now: Instant) -> Self {
        Self {
            gap: (max_hz > 0.0).then(|| Duration::from_secs_f64(1.0 / max_hz)),
            next_due: now,
            pending: None,
            coalesced: 0,
        }
    }

    /// A new round read at `now`: what to publish now (it, or nothing yet).
    fn offer(&mut self, item: T, now: Instant) -> Option<T> {
        if self.pending.replace(item).is_some() {
            self.coalesced += 1;
        }
        self.take_if(self.gap.is_none() || now >= self.next_due, now)
    }

    /// Nothing new at `now`: the round held back, when its turn has come or the run is over.
    fn idle(&mut self, now: Instant, finished: bool) -> Option<T> {
        self.take_if(finished || now >= self.next_due, now)
    }

    /// Whether a round is held back.
    fn holds(&self) -> bool {
        self.pending.is_some()
    }

    fn take_if(&mut self, due: bool, now: Instant) -> Option<T> {
        if !due {
            return None;
        }
        let out = self.pending.take();
        if out.is_some() {
            self.next_due = now + self.gap.unwrap_or_default();
        }
        out
    }
}

fn mtime(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// Publishes the run in `dir` as it is recorded, until `done` is set (the launch has ended)
/// and every recorded round is sent, or until the run's own `summary.json` appears.
pub fn follow(dir: &Path, cfg: &LiveConfig, done: &AtomicBool) -> Result<LiveReport, LiveError> {
    let started = Instant::now();
    let header = loop {
        match RunHeader::read(dir) {
            Ok(h) if dir.join(HEADER_FILE).exists() => break h,
            _ if started.elapsed() > Duration::from_secs(30) || done.load(Ordering::SeqCst) => {
                return Err(LiveError::NoHeader {
                    dir: dir.to_path_buf(),
                });
            }
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    };
    let header_time = mtime(&dir.join(HEADER_FILE));
    lower_priority();
    let mut live = Live::open(cfg)?;
    let mut state = WorldState::new(header);
    let run_id = state.header().run_id.clone();
    let initial = topics::initial(&state.positions(), &state.targets());
    live.send(&initial)?;
    // The target formation again every second, for subscribers that come late (volatile
    // topics: there is no publication cache).
    let targets: Vec<Sample> = initial
        .into_iter()
        .filter(|s| s.topic == "/swarm/targets")
        .collect();
    let mut targets_sent = Instant::now();
    let mut reader = RoundsReader::new(dir);
    let mut frames = FramesReader::new(dir);
    let mut start_s = 0.0;
    // The launch truncates a `rounds.jsonl` left by an earlier run only after the header.
    while mtime(reader.path()).is_none_or(|t| header_time.is_some_and(|h| t < h))
        && !done.load(Ordering::SeqCst)
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut pacer = Pacer::new(cfg.max_hz, Instant::now());
    loop {
        let finished = done.load(Ordering::SeqCst)
            || mtime(&dir.join("summary.json")).is_some_and(|t| header_time.is_none_or(|h| t >= h));
        let lines = reader.poll().map_err(crate::ExportError::from)?;
        let read = !lines.is_empty();
        for line in lines {
            let frame = state.apply(&line);
            let round_start = start_s;
            start_s = line.record.sim_time_s;
            if let Some((line, positions, s)) =
                pacer.offer((line, frame.positions, round_start), Instant::now())
            {
                live.send(&topics::round(&line, &positions, s, &run_id))?;
                live.report.rounds += 1;
            }
        }
        for f in frames.poll().map_err(crate::ExportError::from)? {
            if let Ok(samples) = topics::camera(dir, &f, start_s) {
                live.send(&samples)?;
            }
        }
        if targets_sent.elapsed() >= Duration::from_secs(1) {
            live.send(&targets)?;
            targets_sent = Instant::now();
        }
        if !read {
            // Idle: the newest round goes out once its turn comes, and at the end at once.
            if let Some((line, positions, s)) = pacer.idle(Instant::now(), finished) {
                live.send(&topics::round(&line, &positions, s, &run_id))?;
                live.report.rounds += 1;
            }
            if finished && !pacer.holds() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    live.report.coalesced = pacer.coalesced;
    let report = live.report.clone();
    drop(live.topics);
    live.session
        .close()
        .wait()
        .map_err(|e| LiveError::Session {
            endpoints: cfg.connect.clone(),
            reason: e.to_string(),
        })?;
    Ok(report)
}

/// The live topics of a launch, published by a thread of their own.
#[derive(Debug)]
pub struct LiveHandle {
    done: Arc<AtomicBool>,
    thread: JoinHandle<Result<LiveReport, LiveError>>,
}

impl LiveHandle {
    /// Starts publishing the run that is being recorded in `dir`.
    pub fn start(dir: &Path, cfg: LiveConfig) -> Self {
        let done = Arc::new(AtomicBool::new(false));
        let (d, dir) = (done.clone(), dir.to_path_buf());
        let thread = std::thread::Builder::new()
            .name("ros2-live".into())
            .spawn(move || follow(&dir, &cfg, &d))
            .unwrap_or_else(|e| {
                // A thread that cannot be spawned: report it as the result.
                let reason = e.to_string();
                std::thread::spawn(move || {
                    Err(LiveError::Session {
                        endpoints: Vec::new(),
                        reason: format!("cannot start the publishing thread: {reason}"),
                    })
                })
            });
        Self { done, thread }
    }

    /// After the run: publishes what is left and ends.
    pub fn finish(self) -> Result<LiveReport, LiveError> {
        self.done.store(true, Ordering::SeqCst);
        self.thread.join().unwrap_or_else(|_| {
            Err(LiveError::Session {
                endpoints: Vec::new(),
                reason: "the publishing thread panicked".into(),
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_rmw_zenoh() {
        assert_eq!(
            dds_type("geometry_msgs/msg/PoseStamped"),
            "geometry_msgs::msg::dds_::PoseStamped_"
        );
        assert_eq!(
            data_key(
                3,
                "/swarm/agent_1/pose",
                "geometry_msgs/msg/PoseStamped",
                "RIHS01_ab"
            ),
            "3/swarm/agent_1/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_ab"
        );
        assert_eq!(node_token(0, "abc"), "@ros2_lv/0/abc/0/0/NN/%/%/swarm");
        assert_eq!(qos_chunk(), ":2:,10:,:,:,,");
    }

    #[test]
    fn the_pacer_sends_the_newest_round_at_most_once_per_gap_and_the_last_at_the_end() {
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        // 10 Hz: one round per 100 ms.
        let mut p = Pacer::new(10.0, t0);
        assert_eq!(p.offer(1, ms(0)), Some(1));
        assert_eq!(p.offer(2, ms(10)), None);
        assert_eq!(p.offer(3, ms(20)), None);
        assert_eq!(p.idle(ms(50), false), None, "not its turn yet");
        assert_eq!(p.idle(ms(101), false), Some(3), "the newest, when due");
        assert_eq!(p.coalesced, 1, "round 2 was replaced by 3");
        assert_eq!(p.offer(4, ms(120)), None);
        assert!(p.holds());
        assert_eq!(p.idle(ms(130), true), Some(4), "at the end at once");
        assert!(!p.holds());
        // 0: every round.
        let mut every = Pacer::new(0.0, t0);
        let sent: Vec<u32> = (1..=5).filter_map(|k| every.offer(k, t0)).collect();
        assert_eq!(sent, vec![1, 2, 3, 4, 5]);
        assert_eq!(every.coalesced, 0);
    }

    #[test]
    fn the_attachment_is_sequence_timestamp_and_gid() {
        let a = attachment(7, &[9; 16]);
        assert_eq!(a.len(), 33);
        assert_eq!(i64::from_le_bytes(a[..8].try_into().expect("8")), 7);
        assert_eq!(a[16], 16);
        assert_eq!(&a[17..], &[9; 16]);
    }
}
