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
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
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
    let file = std::fs::File::open(path).map_err(|source| InspectError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let mut out = RrdContents::default();
    let decode_err = |message: u64, reason: String| InspectError::Decode {
        path: path.to_path_buf(),
        message,
        reason,
    };
    for (n, msg) in Decoder::<LogMsg>::decode_lazy(std::io::BufReader::new(file)).enumerate() {
        let n = n as u64 + 1;
        let msg = msg.map_err(|e| decode_err(n, e.to_string()))?;
        let store = msg.store_id();
        if store.kind() == StoreKind::Blueprint {
            out.blueprint_messages += 1;
            continue;
        }
        out.applications.insert(store.application_id().to_string());
        out.recordings.insert(store.recording_id().to_string());
        let LogMsg::ArrowMsg(_, arrow) = &msg else {
            continue;
        };
        let chunk =
            rerun::log::Chunk::from_arrow_msg(arrow).map_err(|e| decode_err(n, e.to_string()))?;
        let path = chunk.entity_path().to_string();
        let e = out
            .entities
            .entry(path.trim_start_matches('/').to_owned())
            .or_default();
        for c in chunk.components_identifiers() {
            e.components.insert(c.to_string());
        }
        let rows = chunk.num_rows() as u64;
        if chunk.is_static() {
            e.static_rows += rows;
            continue;
        }
        e.rows += rows;
        for (name, col) in chunk.timelines() {
            out.timelines.insert(name.to_string());
            if name.as_str() == "round" {
                for t in col.times_raw() {
                    e.rounds.insert(*t);
                    out.rounds.insert(*t);
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::viewer::follow::{Mode, drive};
    use crate::viewer::header::RunHeader;
    use crate::viewer::rerun_sink::{RerunSink, Target, open};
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
        let s = crate::scenario::Scenario::from_toml_str(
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
