//! The run as a rosbag2 file in MCAP storage, as `ros2 bag record -s mcap` writes one: profile
//! `ros2`, one `ros2msg` schema per message type (the full definition), one channel per topic
//! with message encoding `cdr` and the metadata rosbag2 keeps (`offered_qos_profiles`,
//! `topic_type_hash`), zstd-compressed chunks with message indexes, and a `swarm` metadata
//! record naming the run. Log and publish times are the run's simulated nanoseconds.

use super::topics::{self, Sample};
use crate::ExportError;
use crate::run::Run;
use mcap::records::{MessageHeader, Metadata};
use std::collections::{BTreeMap, HashMap};
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

/// The QoS rosbag2 records as offered by the publisher: keep last 10, reliable, and volatile
/// (or transient local, for the target formation sent once).
fn qos(transient_local: bool) -> String {
    let infinite = "\n    sec: 2147483647\n    nsec: 4294967295";
    format!(
        "- history: 1\n  depth: 10\n  reliability: 1\n  durability: {}\n  deadline:{infinite}\n  lifespan:{infinite}\n  liveliness: 1\n  liveliness_lease_duration:{infinite}\n  avoid_ros_namespace_conventions: false",
        if transient_local { 1 } else { 2 }
    )
}

/// Writes samples to an MCAP file, adding each type's schema and each topic's channel the
/// first time it is used.
struct BagWriter<W: Write + Seek> {
    out: mcap::Writer<W>,
    schemas: HashMap<&'static str, u16>,
    channels: HashMap<String, (u16, u32)>,
    messages: u64,
}

impl<W: Write + Seek> BagWriter<W> {
    fn new(w: W) -> Result<Self, mcap::McapError> {
        let out = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("swarm-export ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(w)?;
        Ok(Self {
            out,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            messages: 0,
        })
    }

    fn write(&mut self, s: &Sample) -> Result<(), mcap::McapError> {
        let (channel_id, sequence) = match self.channels.get_mut(&s.topic) {
            Some((id, seq)) => {
                *seq += 1;
                (*id, *seq)
            }
            None => {
                let schema = match self.schemas.get(s.ty.name) {
                    Some(id) => *id,
                    None => {
                        let def = (s.ty.definition)();
                        let id = self.out.add_schema(s.ty.name, "ros2msg", def.as_bytes())?;
                        self.schemas.insert(s.ty.name, id);
                        id
                    }
                };
                let metadata = BTreeMap::from([
                    (
                        "offered_qos_profiles".to_owned(),
                        qos(s.topic == "/swarm/targets"),
                    ),
                    ("topic_type_hash".to_owned(), s.ty.hash.to_owned()),
                ]);
                let id = self.out.add_channel(schema, &s.topic, "cdr", &metadata)?;
                self.channels.insert(s.topic.clone(), (id, 1));
                (id, 1)
            }
        };
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time: s.time_ns,
            publish_time: s.time_ns,
        };
        self.out.write_to_known_channel(&header, &s.cdr)?;
        self.messages += 1;
        Ok(())
    }

    fn write_all(&mut self, samples: &[Sample]) -> Result<(), mcap::McapError> {
        samples.iter().try_for_each(|s| self.write(s))
    }
}

/// What [`write_bag`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagReport {
    /// Messages in all.
    pub messages: u64,
    /// Topics (channels).
    pub topics: usize,
    /// Camera frames (images) among the messages.
    pub images: u64,
}

/// Writes `run` to the MCAP file `out` (created or truncated).
pub fn write_bag(run: &Run, out: &Path) -> Result<BagReport, ExportError> {
    let mcap_err = |source| ExportError::Mcap {
        path: out.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(out).map_err(|source| ExportError::Write {
        path: out.to_path_buf(),
        source,
    })?;
    let mut bag = BagWriter::new(BufWriter::new(file)).map_err(mcap_err)?;
    let h = &run.header;
    let metadata = Metadata {
        name: "swarm".into(),
        metadata: BTreeMap::from([
            ("run_id".to_owned(), h.run_id.clone()),
            ("scenario".to_owned(), h.name.clone()),
            ("seed".to_owned(), h.seed.to_string()),
            ("followers".to_owned(), h.followers.to_string()),
            ("perception".to_owned(), h.perception.clone()),
            ("time".to_owned(), "simulated seconds of the run".to_owned()),
        ]),
    };
    bag.out.write_metadata(&metadata).map_err(mcap_err)?;
    bag.write_all(&topics::initial(&run.initial, &run.targets))
        .map_err(mcap_err)?;
    let mut frames = run.frames.iter().peekable();
    let mut images = 0;
    for step in &run.steps {
        let samples = topics::round(&step.line, &step.positions, step.start_s, &h.run_id);
        bag.write_all(&samples).map_err(mcap_err)?;
        let round = step.line.record.round;
        while let Some(f) = frames.next_if(|f| f.round <= round) {
            let t = run.start_of(f.round).unwrap_or(step.start_s);
            let samples = topics::camera(&run.dir, f, t).map_err(|source| ExportError::Frame {
                path: run.dir.join(&f.cur),
                round: f.round,
                source,
            })?;
            images += samples.len() as u64;
            bag.write_all(&samples).map_err(mcap_err)?;
        }
    }
    bag.out.finish().map_err(mcap_err)?;
    let mut w = bag.out.into_inner();
    w.flush().map_err(|source| ExportError::Write {
        path: out.to_path_buf(),
        source,
    })?;
    Ok(BagReport {
        messages: bag.messages,
        topics: bag.channels.len(),
        images,
    })
}
