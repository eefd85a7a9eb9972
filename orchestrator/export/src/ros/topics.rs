//! Which ROS 2 messages a run is, round by round; the bag ([`super::bag`]) and the live topics
//! (`crate::live`) send the same ones.
//!
//! | topic | type | what |
//! |---|---|---|
//! | `/swarm/agent_K/pose` | `geometry_msgs/msg/PoseStamped` | agent `K`'s true position, frame `world` (the leader starts at the origin), after every round |
//! | `/swarm/agent_K/estimate` | `geometry_msgs/msg/PoseStamped` | follower `K`'s estimate `ŷ` of its position relative to its predecessor, frame `agent_{K-1}`, stamped at the round's start, for each mover with an estimate |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | `world → agent_K` for every agent, after every round |
//! | `/swarm/targets` | `geometry_msgs/msg/PoseArray` | the target formation (agents `0..=N`, leader at the origin), frame `world`, once |
//! | `/swarm/verdicts` | `diagnostic_msgs/msg/DiagnosticArray` | per round: one status per mover (its cells, the perception contract) and one for the swarm (safety, distances, convergence) |
//! | `/swarm/agent_K/image/compressed` | `sensor_msgs/msg/CompressedImage` | the PNG frames a `vision` run kept (`frames.jsonl`), frame `agent_K_camera` |

use super::msg::{
    CompressedImage, DiagnosticArray, DiagnosticStatus, Header, KeyValue, Pose, PoseArray,
    PoseStamped, Quaternion, RosMessage, TfMessage, Time, Transform, TransformStamped, Vector3,
    to_cdr,
};
use controller::Cell;
use std::path::Path;
use swarm_runtime::record::MoverRecord;
use swarm_viewer::frames::FrameRec;
use swarm_viewer::rounds::RoundLine;

/// A message type as a channel needs it: name, definition, hash.
#[derive(Debug, Clone, Copy)]
pub struct MsgType {
    /// `package/msg/Type`.
    pub name: &'static str,
    /// The REP 2011 hash, `RIHS01_...`.
    pub hash: &'static str,
    /// The `ros2msg` definition.
    pub definition: fn() -> String,
}

impl MsgType {
    /// The type of `M`.
    pub fn of<M: RosMessage>() -> Self {
        Self {
            name: M::NAME,
            hash: M::HASH,
            definition: M::definition,
        }
    }
}

/// One message on one topic at one time.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The fully qualified topic (`/swarm/agent_3/pose`).
    pub topic: String,
    /// Its type.
    pub ty: MsgType,
    /// Simulated nanoseconds of the run when it was sent (the bag's log time).
    pub time_ns: u64,
    /// The message in CDR with its encapsulation header.
    pub cdr: Vec<u8>,
}

fn sample<M: RosMessage>(topic: String, time_ns: u64, msg: &M) -> Sample {
    Sample {
        topic,
        ty: MsgType::of::<M>(),
        time_ns,
        cdr: to_cdr(msg),
    }
}

/// The frame of agent `k`'s body.
pub fn agent_frame(k: usize) -> String {
    format!("agent_{k}")
}

/// Agent `k`'s true-pose topic.
pub fn pose_topic(k: usize) -> String {
    format!("/swarm/agent_{k}/pose")
}

/// Follower `k`'s estimate topic.
pub fn estimate_topic(k: usize) -> String {
    format!("/swarm/agent_{k}/estimate")
}

fn header(t: f64, frame: &str) -> Header {
    Header {
        stamp: Time::from_secs(t),
        frame_id: frame.to_owned(),
    }
}

/// The poses and transforms of every agent at absolute `positions` (agents `0..=N`) at time `t`.
pub fn poses(positions: &[[f64; 2]], t: f64) -> Vec<Sample> {
    let ns = Time::nanos(t);
    let mut out: Vec<Sample> = positions
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let msg = PoseStamped {
                header: header(t, "world"),
                pose: Pose::planar(*p),
            };
            sample(pose_topic(k), ns, &msg)
        })
        .collect();
    let transforms = positions
        .iter()
        .enumerate()
        .map(|(k, p)| TransformStamped {
            header: header(t, "world"),
            child_frame_id: agent_frame(k),
            transform: Transform {
                translation: Vector3 {
                    x: p[0],
                    y: p[1],
                    z: 0.0,
                },
                rotation: Quaternion::IDENTITY,
            },
        })
        .collect();
    out.push(sample("/tf".into(), ns, &TfMessage { transforms }));
    out
}

/// What a run starts with: the target formation and every agent's initial pose, at time 0.
pub fn initial(positions: &[[f64; 2]], targets: &[[f64; 2]]) -> Vec<Sample> {
    let msg = PoseArray {
        header: header(0.0, "world"),
        poses: targets.iter().map(|p| Pose::planar(*p)).collect(),
    };
    let mut out = vec![sample("/swarm/targets".into(), 0, &msg)];
    out.extend(poses(positions, 0.0));
    out
}

fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue {
        key: key.to_owned(),
        value: value.to_string(),
    }
}

fn cell_text(c: Option<Cell>) -> String {
    c.map_or_else(|| "none".to_owned(), |c| format!("({}, {})", c.k, c.s))
}

fn mover_status(round: u64, m: &MoverRecord) -> DiagnosticStatus {
    let name = agent_frame(m.agent as usize);
    let (level, message) = match (m.contract_ok, &m.miss) {
        (Some(true), _) => (0, "perception contract holds: Q(ŷ) = Q(y)".to_owned()),
        (Some(false), _) => (
            2,
            format!(
                "perception contract violated: Q(ŷ) = {} but Q(y) = {}",
                cell_text(m.perceived_cell),
                cell_text(m.true_cell)
            ),
        ),
        (None, miss) => (
            1,
            format!("no estimate: {}", miss.as_deref().unwrap_or("none")),
        ),
    };
    let mut values = vec![
        kv("round", round),
        kv("perceived_cell", cell_text(m.perceived_cell)),
        kv("true_cell", cell_text(m.true_cell)),
        kv("new_cell", cell_text(Some(m.new_cell))),
        kv(
            "contract_ok",
            m.contract_ok.map_or("none".to_owned(), |b| b.to_string()),
        ),
    ];
    if let Some(miss) = &m.miss {
        values.push(kv("miss", miss));
    }
    DiagnosticStatus {
        level,
        name: name.clone(),
        message,
        hardware_id: name,
        values,
    }
}

/// The round's pairs: `(i, i+1)`, or under `parallel` every pair, space-separated.
fn pairs_text(r: &swarm_runtime::record::RoundRecord) -> String {
    let pairs = if r.pairs.is_empty() {
        std::slice::from_ref(&r.pair)
    } else {
        r.pairs.as_slice()
    };
    let text: Vec<String> = pairs
        .iter()
        .map(|p| format!("({}, {})", p[0], p[1]))
        .collect();
    text.join(" ")
}

fn swarm_status(line: &RoundLine, run_id: &str) -> DiagnosticStatus {
    let r = &line.record;
    let c = &r.clearance;
    let z: Vec<String> =
        r.z.iter()
            .map(|z| format!("({}, {})", z[0], z[1]))
            .collect();
    DiagnosticStatus {
        level: if r.safe { 0 } else { 2 },
        name: "swarm".into(),
        message: if r.safe {
            "in the safe set throughout the motion".into()
        } else {
            "left the safe set during the motion".into()
        },
        hardware_id: run_id.to_owned(),
        values: vec![
            kv("round", r.round),
            kv("pairs", pairs_text(r)),
            kv("safe", r.safe),
            kv("min_consecutive_m", c.min_consecutive),
            kv("max_consecutive_m", c.max_consecutive),
            kv("min_any_m", c.min_any),
            kv("contract_violations", r.contract_violations),
            kv("converged", r.converged),
            kv("z", z.join(" ")),
        ],
    }
}

/// The messages of one round: every estimate (stamped `start_s`, the round's start, in the
/// predecessor's frame), the verdicts, and every agent's pose and transform after the round
/// (`positions`, at the round's end).
pub fn round(line: &RoundLine, positions: &[[f64; 2]], start_s: f64, run_id: &str) -> Vec<Sample> {
    let r = &line.record;
    let t = r.sim_time_s;
    let ns = Time::nanos(t);
    let mut out = Vec::with_capacity(positions.len() + r.movers.len() + 2);
    for m in &r.movers {
        let k = m.agent as usize;
        if let (Some(p), Some(pred)) = (m.perceived, k.checked_sub(1)) {
            let msg = PoseStamped {
                header: header(start_s, &agent_frame(pred)),
                pose: Pose::planar(p),
            };
            out.push(sample(estimate_topic(k), ns, &msg));
        }
    }
    let mut status: Vec<DiagnosticStatus> =
        r.movers.iter().map(|m| mover_status(r.round, m)).collect();
    status.push(swarm_status(line, run_id));
    let verdicts = DiagnosticArray {
        header: header(t, "world"),
        status,
    };
    out.push(sample("/swarm/verdicts".into(), ns, &verdicts));
    out.extend(poses(positions, t));
    out
}

/// The two PNG frames of one recorded pair (`frames.jsonl`'s line `rec`, files in `dir`), as
/// each camera's image at time `t`: the predecessor's and the follower's own.
pub fn camera(dir: &Path, rec: &FrameRec, t: f64) -> std::io::Result<Vec<Sample>> {
    let ns = Time::nanos(t);
    let mut out = Vec::with_capacity(2);
    for (agent, file) in [(rec.pair[0], &rec.pred), (rec.agent, &rec.cur)] {
        let data = std::fs::read(dir.join(file))?;
        let msg = CompressedImage {
            header: header(t, &format!("agent_{agent}_camera")),
            format: "png".into(),
            data,
        };
        out.push(sample(
            format!("/swarm/agent_{agent}/image/compressed"),
            ns,
            &msg,
        ));
    }
    Ok(out)
}
