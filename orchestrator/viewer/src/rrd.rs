//! Reading a `.rrd` recording back with Rerun's own decoder: which entities it holds, at which
//! `round` time steps, and with which components (`swarm replay --inspect`, and the tests).

use rerun::external::re_log_encoding::Decoder;
use rerun::external::re_log_types::{LogMsg, StoreKind};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// One entity of a recording.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct EntityContents {
    /// Rows logged with a time.
    pub rows: u64,
    /// Rows logged as static.
    pub static_rows: u64,
    /// The distinct `round` time steps with a row.
    pub rounds: BTreeSet<i64>,
    /// Component identifiers (e.g. `Points2D:positions`).
    pub components: BTreeSet<String>,
}

/// What a recording holds.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RrdContents {
    /// Recording ids of the data stores (not blueprints).
    pub recordings: BTreeSet<String>,
    /// Application ids of the data stores (`swarm` for the viewer's recordings).
    pub applications: BTreeSet<String>,
    /// Messages of blueprint stores (the layout sent with the recording).
    pub blueprint_messages: u64,
    /// The entities, by path (without the leading `/`).
    pub entities: BTreeMap<String, EntityContents>,
    /// Every distinct `round` time step of the recording.
    pub rounds: BTreeSet<i64>,
    /// Names of every timeline any chunk has (`round`, `sim_time`, …).
    pub timelines: BTreeSet<String>,
    /// The logged numbers of the entities asked for ([`inspect_values`]), by entity and
    /// component: `Points2D:positions` as `[x, y]` points, `Scalars:scalars` as one-element
    /// points; empty unless asked for.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub values: BTreeMap<String, BTreeMap<String, Vec<LoggedRow>>>,
}

/// One row of numbers of an entity's component, at a `round` time step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoggedRow {
    /// The row's `round` time step.
    pub round: i64,
    /// The row's values: points (`[x, y]` as logged, so with y flipped) or scalars (`[v]`).
    pub values: Vec<Vec<f64>>,
}

/// The components whose numbers [`inspect_values`] reads.
const NUMERIC_COMPONENTS: [&str; 2] = ["Points2D:positions", "Scalars:scalars"];

/// Whether entity `path` is `prefix` or under it (`z` selects `z/radial/1`).
fn selected(path: &str, prefixes: &[String]) -> bool {
    let path = path.trim_start_matches('/');
    prefixes.iter().any(|p| {
        let p = p.trim_matches('/');
        path == p
            || path
                .strip_prefix(p)
                .is_some_and(|rest| rest.starts_with('/'))
    })
}

/// Reading a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    /// The file could not be opened.
    #[error("cannot open {path}")]
    Open {
        /// The `.rrd` file given to [`inspect`].
        path: PathBuf,
        /// Why the system would not open it.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a valid recording.
    #[error("{path}: not a valid Rerun recording (message {message}): {reason}")]
    Decode {
        /// The `.rrd` file given to [`inspect`].
        path: PathBuf,
        /// The message that failed, from 1.
        message: u64,
        /// The decoder's or chunk reader's error.
        reason: String,
    },
}

/// Decodes the whole recording at `path`.
pub fn inspect(path: &Path) -> Result<RrdContents, InspectError> {
    inspect_values(path, &[])
}

/// [`inspect`], also reading the numbers (positions, scalars) logged with a time under each of
/// the entity paths `values_of` (`world/agents`, `z`).
pub fn inspect_values(path: &Path, values_of: &[String]) -> Result<RrdContents, InspectError> {
    let file = std::fs::File::open(path).map_err(|source| InspectError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let mut out = RrdContents::default();
    for (n, msg) in Decoder::<LogMsg>::decode_lazy(std::io::BufReader::new(file)).enumerate() {
        let n = n as u64 + 1;
        let decode_err = |reason: String| InspectError::Decode {
            path: path.to_path_buf(),
            message: n,
            reason,
        };
        let msg = msg.map_err(|e| decode_err(e.to_string()))?;
        out.add(&msg, values_of).map_err(decode_err)?;
    }
    Ok(out)
}

impl RrdContents {
    /// Takes in one message of a recording.
    fn add(&mut self, msg: &LogMsg, values_of: &[String]) -> Result<(), String> {
        let store = msg.store_id();
        if store.kind() == StoreKind::Blueprint {
            self.blueprint_messages += 1;
            return Ok(());
        }
        self.applications.insert(store.application_id().to_string());
        self.recordings.insert(store.recording_id().to_string());
        let LogMsg::ArrowMsg(_, arrow) = msg else {
            return Ok(());
        };
        let chunk = rerun::log::Chunk::from_arrow_msg(arrow).map_err(|e| e.to_string())?;
        let path = chunk.entity_path().to_string();
        let e = self
            .entities
            .entry(path.trim_start_matches('/').to_owned())
            .or_default();
        for c in chunk.components_identifiers() {
            e.components.insert(c.to_string());
        }
        let rows = chunk.num_rows() as u64;
        if chunk.is_static() {
            e.static_rows += rows;
            return Ok(());
        }
        e.rows += rows;
        for (name, col) in chunk.timelines() {
            self.timelines.insert(name.to_string());
            if name.as_str() == "round" {
                for t in col.times_raw() {
                    e.rounds.insert(*t);
                    self.rounds.insert(*t);
                }
            }
        }
        if selected(&path, values_of) {
            read_values(&chunk, &path, &mut self.values);
        }
        Ok(())
    }
}

/// Reading a served recording failed.
#[derive(Debug, thiserror::Error)]
pub enum ServedError {
    /// Not a URL of a Rerun gRPC proxy.
    #[error("{url:?} is not a Rerun proxy URL (expected rerun+http://HOST:PORT/proxy): {reason}")]
    Url {
        /// The URL as given.
        url: String,
        /// What the URL parser said.
        reason: String,
    },
    /// The client's async runtime could not start.
    #[error("cannot start the gRPC client's runtime")]
    Runtime(#[source] std::io::Error),
    /// Nothing could be read from the server (not listening, not a Rerun server).
    #[error("cannot read from {url}: {reason}")]
    Connect {
        /// The URL as given.
        url: String,
        /// The client's error.
        reason: String,
    },
    /// A message could not be decoded.
    #[error("{url}: message {message} is not valid: {reason}")]
    Decode {
        /// The URL as given.
        url: String,
        /// The message that failed, from 1.
        message: u64,
        /// The chunk reader's error.
        reason: String,
    },
}

/// What a Rerun gRPC server (`swarm view --port`, `swarm launch --view=PORT`) sends a viewer
/// that connects to `url` (`rerun+http://127.0.0.1:PORT/proxy`): everything it holds, then
/// every new message, until the server closes the stream (when `swarm view` ends).
/// `on_first` is called once the first message has arrived.
pub fn inspect_served(
    url: &str,
    values_of: &[String],
    on_first: impl FnOnce(),
) -> Result<RrdContents, ServedError> {
    use re_log_channel::{DataSourceMessage, SmartMessagePayload};
    let uri: rerun::external::re_uri::ProxyUri = url.parse().map_err(|e| ServedError::Url {
        url: url.to_owned(),
        reason: format!("{e}"),
    })?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(ServedError::Runtime)?;
    let handle = re_async::AsyncRuntimeHandle::new_native(runtime.handle().clone());
    let rx = rerun::external::re_grpc_client::stream(&handle, uri);
    let mut out = RrdContents::default();
    let mut on_first = Some(on_first);
    let mut n = 0u64;
    while let Ok(msg) = rx.recv() {
        match msg.payload {
            SmartMessagePayload::Msg(DataSourceMessage::LogMsg(m)) => {
                n += 1;
                if let Some(f) = on_first.take() {
                    f();
                }
                out.add(&m, values_of)
                    .map_err(|reason| ServedError::Decode {
                        url: url.to_owned(),
                        message: n,
                        reason,
                    })?;
            }
            SmartMessagePayload::Msg(_) => {}
            SmartMessagePayload::Flush { on_flush_done } => on_flush_done(),
            SmartMessagePayload::Quit(err) => {
                // A server that goes away ends the stream: an error only if it sent nothing.
                if let Some(e) = err
                    && n == 0
                {
                    return Err(ServedError::Connect {
                        url: url.to_owned(),
                        reason: e.to_string(),
                    });
                }
                break;
            }
        }
    }
    Ok(out)
}

/// The texts a swarm recording's last event starts with (the view's end events,
/// [`crate::follow::drive`]): `run ended: OUTCOME`, a vanished launch, a stopped viewer.
const END_EVENTS: [&str; 3] = [
    "run ended: ",
    "the launch process ",
    "viewer stopped at round ",
];

/// Whether `msg` logs one of the [`END_EVENTS`].
fn is_end_event(msg: &LogMsg) -> bool {
    let LogMsg::ArrowMsg(_, arrow) = msg else {
        return false;
    };
    let Ok(chunk) = rerun::log::Chunk::from_arrow_msg(arrow) else {
        return false;
    };
    if chunk.entity_path().to_string().trim_start_matches('/') != "events" {
        return false;
    }
    chunk
        .components_identifiers()
        .filter(|id| id.as_str() == "TextLog:text")
        .any(|id| {
            chunk.iter_slices::<String>(id).any(|texts| {
                texts
                    .iter()
                    .any(|t| END_EVENTS.iter().any(|e| t.as_str().starts_with(e)))
            })
        })
}

/// Listens on `127.0.0.1:port` as a Rerun viewer does (what `swarm view --spawn` and
/// `rerun --connect` stream to), and takes in what it receives until a swarm recording's end
/// event arrives or `stop` is set. `on_listening` is called once the port is bound.
pub fn receive(
    port: u16,
    values_of: &[String],
    stop: &std::sync::atomic::AtomicBool,
    on_listening: impl FnOnce(),
) -> Result<RrdContents, ServedError> {
    use re_log_channel::{DataSourceMessage, SmartMessagePayload};
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(ServedError::Runtime)?;
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    // Bound here first, so that a port in use is an error, not a server that never starts.
    drop(
        std::net::TcpListener::bind(addr).map_err(|e| ServedError::Connect {
            url: url.clone(),
            reason: format!("cannot listen: {e}"),
        })?,
    );
    let _guard = runtime.enter();
    let (rx, _proxy) = rerun::external::re_grpc_server::spawn_with_recv(
        addr,
        rerun::ServerOptions::default(),
        rerun::external::re_grpc_server::shutdown::never(),
    );
    // The server binds in its task: listening once a connection succeeds.
    while std::net::TcpStream::connect(addr).is_err() {
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            return Ok(RrdContents::default());
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    on_listening();
    let mut out = RrdContents::default();
    let mut n = 0u64;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let Ok(msg) = rx.recv_timeout(std::time::Duration::from_millis(100)) else {
            continue;
        };
        match msg.payload {
            SmartMessagePayload::Msg(DataSourceMessage::LogMsg(m)) => {
                n += 1;
                out.add(&m, values_of)
                    .map_err(|reason| ServedError::Decode {
                        url: url.clone(),
                        message: n,
                        reason,
                    })?;
                if is_end_event(&m) {
                    break;
                }
            }
            SmartMessagePayload::Msg(_) => {}
            SmartMessagePayload::Flush { on_flush_done } => on_flush_done(),
            SmartMessagePayload::Quit(_) => break,
        }
    }
    Ok(out)
}

/// Appends the numeric rows of `chunk` (entity `path`) to `values`.
fn read_values(
    chunk: &rerun::log::Chunk,
    path: &str,
    values: &mut BTreeMap<String, BTreeMap<String, Vec<LoggedRow>>>,
) {
    let round = rerun::TimelineName::from_static_str("round");
    for id in chunk.components_identifiers() {
        let name = id.to_string();
        if !NUMERIC_COMPONENTS.contains(&name.as_str()) {
            continue;
        }
        let rounds = chunk
            .iter_component_indices(round, id)
            .map(|(t, _)| t.as_i64());
        let rows: Vec<Vec<Vec<f64>>> = if name == "Scalars:scalars" {
            chunk
                .iter_slices::<f64>(id)
                .map(|s| s.iter().map(|v| vec![*v]).collect())
                .collect()
        } else {
            chunk
                .iter_slices::<[f32; 2]>(id)
                .map(|s| {
                    s.iter()
                        .map(|q| vec![f64::from(q[0]), f64::from(q[1])])
                        .collect()
                })
                .collect()
        };
        let out = values
            .entry(path.trim_start_matches('/').to_owned())
            .or_default()
            .entry(name)
            .or_default();
        out.extend(
            rounds
                .zip(rows)
                .map(|(round, values)| LoggedRow { round, values }),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::follow::{Mode, drive};
    use crate::header::RunHeader;
    use crate::rerun_sink::{RerunSink, Target, open};
    use std::sync::atomic::AtomicBool;

    fn line(round: u64, lo: u32, y: [f64; 2]) -> String {
        serde_json::json!({
            "round": round, "pair": [lo, lo + 1], "skipped": false,
            "movers": [{"agent": lo, "perceived": y, "perceived_cell": {"k": 7, "s": 8},
                        "true_before": y, "true_cell": {"k": 7, "s": 8}, "contract_ok": round != 2,
                        "new_cell": {"k": 7, "s": 8}, "displacement": [0.0, 0.0], "true_after": y,
                        "miss": null}],
            "contract_violations": u32::from(round == 2),
            "clearance": {"min_consecutive": 4.0, "max_consecutive": 6.0, "min_any": 4.0,
                          "min_any_pair": [0, 1]},
            "safe": true, "z": [[0, 0], [0, 0], [1, 0]], "sim_time_s": round as f64 * 0.25,
            "converged": round == 4
        })
        .to_string()
    }

    #[test]
    fn a_recording_written_by_the_sink_reads_back_with_one_step_per_round() {
        let dir = tempfile::tempdir().expect("tempdir");
        let s = swarm_scenario::Scenario::from_toml_str(
            "name = \"t\"\nseed = 1\n[swarm]\nfollowers = 3\n",
            "test",
        )
        .expect("scenario");
        let h = RunHeader::from_scenario(&s, "rrd-test", u32::MAX);
        h.write(dir.path()).expect("header");
        let text: String = (1..=4)
            .map(|k| line(k, 1 + (k as u32 % 2), h.initial_relative[(k as usize) % 2]) + "\n")
            .collect();
        std::fs::write(dir.path().join("rounds.jsonl"), text).expect("rounds");
        let rrd = dir.path().join("t.rrd");
        let rec = open(&Target::Save(rrd.clone()), "rrd-test", 3, false).expect("open");
        let mut sink = RerunSink::new(rec);
        let stop = AtomicBool::new(false);
        let report = drive(dir.path(), &mut sink, Mode::Replay, &stop, |_| {}).expect("drive");
        drop(sink);
        assert_eq!(report.rounds, 4);
        let c = inspect(&rrd).expect("inspect");
        assert_eq!(c.rounds, (0..=4).collect());
        assert_eq!(c.recordings, BTreeSet::from(["rrd-test".to_owned()]));
        assert!(c.blueprint_messages > 0);
        assert_eq!(c.entities["world/agents"].rows, 5);
        assert_eq!(c.entities["world/pair"].rounds, (1..=4).collect());
        assert_eq!(c.entities["z/radial/3"].rounds, (1..=4).collect());
        assert!(c.entities["world/targets"].static_rows > 0);
        // Start, the violation of round 2, convergence at round 4, and the end (no summary).
        assert_eq!(c.entities["events"].rows, 4);
    }

    #[test]
    fn a_file_that_is_not_a_recording_is_an_error_naming_it() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("x.rrd");
        std::fs::write(&p, b"this is not a recording").expect("write");
        let e = inspect(&p).expect_err("invalid");
        assert!(e.to_string().contains("x.rrd"), "{e}");
    }
}
