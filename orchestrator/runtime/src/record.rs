//! Recording a launched run: `rounds.jsonl` (one JSON object per round, flushed as it is
//! written) and `summary.json` (written at the end, also after an interruption or a failure).

use super::safety::Clearance;
use controller::Cell;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Writing a record failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// A file could not be created or written.
    #[error("cannot write {path}")]
    Io {
        /// The file being written: `rounds.jsonl`, or a JSON file (also when its temp file failed).
        path: PathBuf,
        /// Why creating, writing, flushing or renaming it failed.
        #[source]
        source: std::io::Error,
    },
    /// A record could not be serialised.
    #[error("cannot serialise a record for {path}")]
    Json {
        /// The file the record was for.
        path: PathBuf,
        /// Why the value did not serialise to JSON (nothing was written).
        #[source]
        source: serde_json::Error,
    },
}

/// A point or vector in the plane as the file has it: `[x, y]`, world metres.
pub type Xy = [f64; 2];

/// What one mover of a round perceived, decided and did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoverRecord {
    /// The agent (1..=N).
    pub agent: u32,
    /// Its estimate `ŷ` (cartesian, metres); `None` when its perception failed.
    pub perceived: Option<Xy>,
    /// `Q(ŷ)`; `None` when its perception failed.
    pub perceived_cell: Option<Cell>,
    /// The true relative position `y` before the move.
    pub true_before: Xy,
    /// `Q(y)` before the move (the cell the perception contract compares with).
    pub true_cell: Option<Cell>,
    /// Whether `Q(ŷ) == Q(y)`; `None` when there was no estimate.
    pub contract_ok: Option<bool>,
    /// The cell the controller moved to (its controller cell after the round).
    pub new_cell: Cell,
    /// The commanded displacement `value(new) - ŷ` (zero when the pair skipped).
    pub displacement: Xy,
    /// The true relative position after the move.
    pub true_after: Xy,
    /// Why there was no estimate (`dropout`, `failed`, ...).
    pub miss: Option<String>,
}

/// One line of `rounds.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundRecord {
    /// The round, from 1.
    pub round: u64,
    /// The gossip pair `(i, i+1)` (under `parallel`: the first of the round's pairs).
    pub pair: [u32; 2],
    /// Under the `parallel` schedule with more than one pair: every pair of the round,
    /// ascending (`movers` then holds two records per pair, in this order). Absent otherwise,
    /// so a `sequential` line is what it always was.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pairs: Vec<[u32; 2]>,
    /// True when the pair did not move (a perception failure of either); under `parallel`,
    /// when no pair of the round moved.
    pub skipped: bool,
    /// One record per agent of `pair`, in that order, also when the round skipped.
    pub movers: Vec<MoverRecord>,
    /// Contract violations in this round (estimates with `Q(ŷ) != Q(y)`).
    pub contract_violations: u32,
    /// Distances over this round's motion.
    pub clearance: Clearance,
    /// Whether the round stayed in the safe set (`d_min < |y_i| < d_max`, no two agents closer
    /// than `d_min`) throughout the motion.
    pub safe: bool,
    /// `z_i = I(cell_i) - I(target_i)` per follower, radial and angular (shortest-arc) index.
    pub z: Vec<[i64; 2]>,
    /// Simulated time at the end of the round, seconds.
    pub sim_time_s: f64,
    /// Whether the run has converged after this round.
    pub converged: bool,
    /// What the vehicles' dynamics did in this round (absent for the kinematic model, so a
    /// kinematic line is what it always was).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flown: Option<crate::airframes::FlownRound>,
}

/// One mover of an `async` update: its two captures and the skew between them, what it
/// perceived, decided and did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AsyncMoverRecord {
    /// The agent (1..=N).
    pub agent: u32,
    /// Flight seconds of its own capture (`None`: it had none).
    pub own_capture_s: Option<f64>,
    /// Flight seconds of its predecessor's capture (`None`: none arrived).
    pub pred_capture_s: Option<f64>,
    /// `|own - pred|`, milliseconds (`None` without both captures).
    pub skew_ms: Option<f64>,
    /// Whether the mover or its predecessor (or a drone ahead of them) was in motion between
    /// the two captures.
    pub skew_in_motion: Option<bool>,
    /// How far the true relative position `y` moved between the two capture times, metres
    /// (0 while the lock protocol holds: only the pair's own motion changes a mover's `y`).
    pub skew_drift_m: Option<f64>,
    /// How far the skewed truth `q_m(t_m) - q_{m-1}(t_{m-1})` the two captures show lies from
    /// `y(t_m)`: the predecessor's displacement over the skew, metres.
    pub skew_error_m: Option<f64>,
    /// Its estimate `ŷ`; `None` when its perception failed.
    pub perceived: Option<Xy>,
    /// `Q(ŷ)`.
    pub perceived_cell: Option<Cell>,
    /// The true relative position `y` at the motion's start (the update's time).
    pub true_before: Xy,
    /// `Q(y)` then (what the contract compares with).
    pub true_cell: Option<Cell>,
    /// Whether `Q(ŷ) == Q(y)`; `None` without an estimate.
    pub contract_ok: Option<bool>,
    /// Its controller cell before the update.
    pub cell_before: Cell,
    /// Its controller cell after the update.
    pub new_cell: Cell,
    /// The commanded displacement.
    pub displacement: Xy,
    /// The true `y` at the motion's end.
    pub true_after: Xy,
    /// Why it did not move.
    pub miss: Option<String>,
}

/// One line of `rounds.jsonl` of an `async` run: one update (a gossip's motion, or its stay),
/// written when its motion ends. `seq` numbers the updates in the order they started.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AsyncRecord {
    /// The update's sequence number, from 1, in the order of the motions' starts.
    pub seq: u64,
    /// The gossip: its initiator and the initiator's count.
    pub gossip: [u32; 2],
    /// The pair `(i, i+1)`.
    pub pair: [u32; 2],
    /// True when the pair did not move.
    pub skipped: bool,
    /// The pair's two movers, in order.
    pub movers: Vec<AsyncMoverRecord>,
    /// The earliest of the gossip's captures, flight seconds.
    pub first_capture_s: f64,
    /// The motion's start (the update's time), flight seconds.
    pub start_s: f64,
    /// The motion's end, flight seconds (`start_s` for a stay).
    pub end_s: f64,
    /// Every agent's true position at the start, `[x, y]`, agents `0..=N`.
    pub positions_before: Vec<Xy>,
    /// Every agent's true position at the end.
    pub positions_after: Vec<Xy>,
    /// Contract violations of the update.
    pub contract_violations: u32,
    /// Distances over the motion (the whole swarm's, sampled, other motions included).
    pub clearance: Clearance,
    /// Whether the swarm stayed in the safe set throughout the motion.
    pub safe: bool,
    /// `z` per follower after the update.
    pub z: Vec<[i64; 2]>,
    /// Flight seconds when the line was written (the motion's end).
    pub sim_time_s: f64,
    /// Whether the run has converged after this update.
    pub converged: bool,
}

/// A line of `rounds.jsonl` as written: the round's record and its wall-clock times.
#[derive(Debug, Serialize)]
struct TimedLine<'a, R: Serialize> {
    #[serde(flatten)]
    record: &'a R,
    /// Wall-clock seconds from the start of the first round to the end of this one (when the
    /// line is written).
    wall_time_s: f64,
    /// Wall-clock milliseconds of this round: from the end of the previous round (the start of
    /// the first) to the end of this one, so that the rounds' `round_ms` add up to
    /// `wall_time_s`.
    round_ms: f64,
}

/// Writes `rounds.jsonl`, one flushed line per round, with each round's wall-clock time.
#[derive(Debug)]
pub struct RoundLog {
    path: PathBuf,
    out: BufWriter<File>,
    lines: u64,
    /// When the rounds started ([`RoundLog::start_clock`]) and when the last one ended.
    clock: Option<(Instant, Instant)>,
}

impl RoundLog {
    /// Creates (truncates) `dir/rounds.jsonl`.
    pub fn create(dir: &Path) -> Result<Self, RecordError> {
        let path = dir.join("rounds.jsonl");
        let file = File::create(&path).map_err(|source| RecordError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(Self {
            path,
            out: BufWriter::new(file),
            lines: 0,
            clock: None,
        })
    }

    /// Starts the wall clock of the rounds (call right before the first round); without it the
    /// clock starts at the first [`RoundLog::write`].
    pub fn start_clock(&mut self) {
        let now = Instant::now();
        self.clock = Some((now, now));
    }

    /// Appends one round, with `wall_time_s` and `round_ms`, and flushes it to the file.
    pub fn write(&mut self, record: &RoundRecord) -> Result<(), RecordError> {
        self.write_line(record)
    }

    /// Appends one line of any record (an `async` update), with `wall_time_s` and `round_ms`
    /// (here: since the previous line), and flushes it to the file.
    pub fn write_line<R: Serialize>(&mut self, record: &R) -> Result<(), RecordError> {
        let now = Instant::now();
        let (start, last) = *self.clock.get_or_insert((now, now));
        self.clock = Some((start, now));
        let line = TimedLine {
            record,
            wall_time_s: (now - start).as_secs_f64(),
            round_ms: (now - last).as_secs_f64() * 1e3,
        };
        serde_json::to_writer(&mut self.out, &line).map_err(|source| RecordError::Json {
            path: self.path.clone(),
            source,
        })?;
        self.out
            .write_all(b"\n")
            .and_then(|()| self.out.flush())
            .map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            })?;
        self.lines += 1;
        Ok(())
    }

    /// Lines written so far.
    pub fn lines(&self) -> u64 {
        self.lines
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Writes `value` as pretty JSON to `path` atomically (a temp file renamed over it).
pub fn write_json_atomic(path: &Path, value: &impl Serialize) -> Result<(), RecordError> {
    let tmp = path.with_extension("json.tmp");
    let io = |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut text = serde_json::to_vec_pretty(value).map_err(|source| RecordError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    text.push(b'\n');
    std::fs::write(&tmp, &text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(round: u64) -> RoundRecord {
        RoundRecord {
            round,
            pair: [1, 2],
            pairs: Vec::new(),
            skipped: false,
            movers: vec![],
            contract_violations: 0,
            clearance: Clearance {
                min_consecutive: 5.0,
                max_consecutive: 5.0,
                min_any: 5.0,
                min_any_pair: (0, 1),
            },
            safe: true,
            z: vec![[0, 0], [1, -1]],
            sim_time_s: 0.5,
            converged: false,
            flown: None,
        }
    }

    #[test]
    fn every_round_is_on_disk_as_soon_as_it_is_written() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut log = RoundLog::create(dir.path()).expect("create");
        for k in 1..=3 {
            log.write(&record(k)).expect("write");
            // Read while the writer is still open: the line must already be there.
            let text = std::fs::read_to_string(log.path()).expect("read");
            assert_eq!(text.lines().count() as u64, k);
            let last: serde_json::Value =
                serde_json::from_str(text.lines().last().expect("a line")).expect("json");
            assert_eq!(last["round"], k);
            assert_eq!(last["z"][1][1], -1);
        }
    }

    #[test]
    fn each_round_carries_its_wall_time_and_the_round_times_add_up_to_it() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut log = RoundLog::create(dir.path()).expect("create");
        log.start_clock();
        for k in 1..=4 {
            std::thread::sleep(std::time::Duration::from_millis(3));
            log.write(&record(k)).expect("write");
        }
        let text = std::fs::read_to_string(log.path()).expect("read");
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).expect("json"))
            .collect();
        let mut wall = 0.0;
        let mut sum_ms = 0.0;
        for l in &lines {
            let (t, ms) = (
                l["wall_time_s"].as_f64().expect("wall_time_s"),
                l["round_ms"].as_f64().expect("round_ms"),
            );
            assert!(ms >= 3.0, "slept 3 ms before each round, got {ms}");
            assert!(t > wall, "wall time increases");
            wall = t;
            sum_ms += ms;
            // The record's own fields are still at the top level.
            assert!(l["sim_time_s"].is_f64() && l["round"].is_u64());
        }
        assert!(
            (sum_ms / 1e3 - wall).abs() < 1e-6,
            "{sum_ms} ms vs {wall} s"
        );
    }

    #[test]
    fn atomic_json_replaces_the_file_whole() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("summary.json");
        write_json_atomic(&p, &serde_json::json!({"outcome": "running"})).expect("write");
        write_json_atomic(&p, &serde_json::json!({"outcome": "converged"})).expect("write");
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).expect("read")).expect("json");
        assert_eq!(v["outcome"], "converged");
        assert!(!p.with_extension("json.tmp").exists());
    }
}
