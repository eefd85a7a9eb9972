//! Reading `rounds.jsonl` as it grows: complete lines only, in order, with errors naming the
//! file and the line.

use super::tail::{LineTail, TailError};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use swarm_runtime::record::{AsyncRecord, MoverRecord, RoundRecord};

/// One line of `rounds.jsonl` as read: the writer's own [`RoundRecord`] and the wall-clock
/// times it adds to each line. Unknown fields are ignored, so the writer may add some.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct RoundLine {
    /// The record as `swarm launch` wrote it (the line's other fields, flattened).
    #[serde(flatten)]
    pub record: RoundRecord,
    /// Wall-clock seconds since the first round started, if the writer recorded it.
    #[serde(default, alias = "wall_time", alias = "wall_s")]
    pub wall_time_s: Option<f64>,
    /// Wall-clock milliseconds of this round (from the end of the previous one), if recorded.
    #[serde(default)]
    pub round_ms: Option<f64>,
}

/// One line of an `async` run's `rounds.jsonl` (an update) and its wall-clock times.
#[derive(Debug, Clone, PartialEq, Deserialize)]
struct AsyncLine {
    #[serde(flatten)]
    record: AsyncRecord,
    #[serde(default)]
    wall_time_s: Option<f64>,
    #[serde(default)]
    round_ms: Option<f64>,
}

impl AsyncLine {
    /// The update as the viewer's `round`-th round: an `async` run writes an update when its
    /// motion ends, so its lines are in the order the motions ended (not of `seq`, the order
    /// they started), and the viewer numbers them in file order. Each mover's `y` changes only
    /// through its own update (the lock protocol), so the chain of the movers' `true_after`
    /// rebuilds the formation at each line's time.
    fn into_round(self, round: u64) -> RoundLine {
        let r = self.record;
        let movers = r
            .movers
            .into_iter()
            .map(|m| MoverRecord {
                agent: m.agent,
                perceived: m.perceived,
                perceived_cell: m.perceived_cell,
                true_before: m.true_before,
                true_cell: m.true_cell,
                contract_ok: m.contract_ok,
                new_cell: m.new_cell,
                displacement: m.displacement,
                true_after: m.true_after,
                miss: m.miss,
            })
            .collect();
        RoundLine {
            record: RoundRecord {
                round,
                pair: r.pair,
                pairs: Vec::new(),
                skipped: r.skipped,
                movers,
                contract_violations: r.contract_violations,
                clearance: r.clearance,
                safe: r.safe,
                z: r.z,
                sim_time_s: r.sim_time_s,
                converged: r.converged,
                flown: None,
            },
            wall_time_s: self.wall_time_s,
            round_ms: self.round_ms,
        }
    }
}

/// A line of either kind: a lock-step round has `round`, an async update has `seq`.
fn parse_line(raw: &[u8], next_round: u64) -> Result<RoundLine, serde_json::Error> {
    #[derive(Deserialize)]
    struct Kind {
        seq: Option<serde_json::Value>,
    }
    if serde_json::from_slice::<Kind>(raw)?.seq.is_some() {
        Ok(serde_json::from_slice::<AsyncLine>(raw)?.into_round(next_round))
    } else {
        serde_json::from_slice(raw)
    }
}

/// Reading `rounds.jsonl` failed.
#[derive(Debug, thiserror::Error)]
pub enum RoundsError {
    /// A complete line is not a round record.
    #[error("{path}:{line}: not a round record: {reason}")]
    Malformed {
        /// The `rounds.jsonl` read.
        path: PathBuf,
        /// The line, from 1.
        line: u64,
        /// The parser's message, or the value a viewer cannot draw.
        reason: String,
    },
    /// Rounds are not consecutive from 1.
    #[error(
        "{path}:{line}: round {found}, expected round {expected} (rounds are consecutive from 1)"
    )]
    OutOfOrder {
        /// The `rounds.jsonl` read.
        path: PathBuf,
        /// The line, from 1.
        line: u64,
        /// The line's `round`.
        found: u64,
        /// One more than the last round read.
        expected: u64,
    },
    /// `rounds.jsonl` could not be opened or read, or it shrank.
    #[error(transparent)]
    Follow(#[from] TailError),
}

/// Follows `rounds.jsonl`: each [`RoundsReader::poll`] returns the complete lines appended since
/// the last call; a partial last line is kept until its newline arrives.
#[derive(Debug)]
pub struct RoundsReader {
    tail: LineTail,
    next_round: u64,
}

impl RoundsReader {
    /// A reader of `dir/rounds.jsonl` (the file may not exist yet).
    pub fn new(dir: &Path) -> Self {
        Self {
            tail: LineTail::new(dir.join("rounds.jsonl")),
            next_round: 1,
        }
    }

    /// The `rounds.jsonl` followed.
    pub fn path(&self) -> &Path {
        self.tail.path()
    }

    /// Rounds returned so far.
    pub fn rounds_read(&self) -> u64 {
        self.next_round - 1
    }

    /// Bytes of an incomplete last line held back.
    pub fn pending_bytes(&self) -> usize {
        self.tail.pending_bytes()
    }

    /// The complete new lines, parsed. Returns no rounds while the file does not exist.
    pub fn poll(&mut self) -> Result<Vec<RoundLine>, RoundsError> {
        let lines = self.tail.poll()?;
        let path = || self.tail.path().to_path_buf();
        let mut out = Vec::new();
        for (line, raw) in lines {
            let rec = parse_line(&raw, self.next_round).map_err(|e| RoundsError::Malformed {
                path: path(),
                line,
                reason: e.to_string(),
            })?;
            if rec.record.round != self.next_round {
                return Err(RoundsError::OutOfOrder {
                    path: path(),
                    line,
                    found: rec.record.round,
                    expected: self.next_round,
                });
            }
            if let Some(reason) = check(&rec.record) {
                return Err(RoundsError::Malformed {
                    path: path(),
                    line,
                    reason,
                });
            }
            self.next_round += 1;
            out.push(rec);
        }
        Ok(out)
    }
}

/// Values a viewer cannot draw: non-finite numbers, a pair that is not `(i, i+1)`.
fn check(r: &RoundRecord) -> Option<String> {
    if r.pair[1] != r.pair[0] + 1 || r.pair[0] == 0 {
        return Some(format!(
            "pair = {:?}: expected (i, i+1) with i >= 1",
            r.pair
        ));
    }
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    for m in &r.movers {
        if !(finite(&m.true_before) && finite(&m.true_after) && finite(&m.displacement)) {
            return Some(format!("mover {}: a position is not finite", m.agent));
        }
    }
    if !r.sim_time_s.is_finite() {
        return Some(format!(
            "sim_time_s = {}: expected a finite number",
            r.sim_time_s
        ));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::File;
    use std::io::Write;

    fn line(round: u64) -> String {
        format!(
            concat!(
                r#"{{"round":{},"pair":[1,2],"skipped":false,"movers":[{{"agent":1,"perceived":[1.0,2.0],"#,
                r#""perceived_cell":{{"k":1,"s":2}},"true_before":[1.0,2.0],"true_cell":{{"k":1,"s":2}},"#,
                r#""contract_ok":true,"new_cell":{{"k":1,"s":2}},"displacement":[0.5,0.0],"true_after":[1.5,2.0],"miss":null}}],"#,
                r#""contract_violations":0,"clearance":{{"min_consecutive":2.0,"max_consecutive":3.0,"min_any":2.0,"#,
                r#""min_any_pair":[0,1]}},"safe":true,"z":[[0,0],[1,0]],"sim_time_s":{},"converged":false}}"#
            ),
            round,
            round as f64 * 0.5
        )
    }

    #[test]
    fn a_partial_line_waits_for_its_newline() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut reader = RoundsReader::new(dir.path());
        assert!(reader.poll().expect("no file yet").is_empty());
        let mut f = File::create(dir.path().join("rounds.jsonl")).expect("create");
        let l1 = line(1);
        let (head, tail) = l1.split_at(40);
        f.write_all(head.as_bytes()).expect("write");
        f.flush().expect("flush");
        assert!(reader.poll().expect("partial").is_empty());
        assert_eq!(reader.pending_bytes(), 40);
        writeln!(f, "{tail}").expect("write");
        writeln!(f, "{}", line(2)).expect("write");
        let got = reader.poll().expect("two lines");
        assert_eq!(
            got.iter().map(|r| r.record.round).collect::<Vec<_>>(),
            vec![1, 2]
        );
        assert_eq!(got[0].record.movers[0].true_after, [1.5, 2.0]);
        assert_eq!(reader.rounds_read(), 2);
    }

    #[test]
    fn a_malformed_line_is_named_by_file_and_line() {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(
            dir.path().join("rounds.jsonl"),
            format!("{}\n{{\"round\": 2}}\n", line(1)),
        )
        .expect("write");
        let e = RoundsReader::new(dir.path()).poll().expect_err("malformed");
        let text = e.to_string();
        assert!(text.contains("rounds.jsonl:2"), "{text}");
    }

    #[test]
    fn a_gap_in_the_rounds_is_an_error() {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(
            dir.path().join("rounds.jsonl"),
            format!("{}\n{}\n", line(1), line(3)),
        )
        .expect("write");
        let e = RoundsReader::new(dir.path()).poll().expect_err("gap");
        assert!(e.to_string().contains("expected round 2"), "{e}");
    }

    #[test]
    fn the_viewer_reads_back_what_the_launch_writes_with_its_wall_clock() {
        let dir = tempfile::tempdir().expect("tempdir");
        let record: RoundRecord = serde_json::from_str(&line(1)).expect("a record");
        let mut log = swarm_runtime::record::RoundLog::create(dir.path()).expect("create");
        log.start_clock();
        // At least 2 ms pass between the start of the clock and the round's end.
        std::thread::sleep(std::time::Duration::from_millis(2));
        log.write(&record).expect("write");
        let got = RoundsReader::new(dir.path()).poll().expect("one line");
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].record, record);
        // The reader gives exactly the values in the file.
        let text = std::fs::read_to_string(dir.path().join("rounds.jsonl")).expect("read");
        let raw: serde_json::Value = serde_json::from_str(text.trim_end()).expect("json");
        assert_eq!(got[0].wall_time_s, raw["wall_time_s"].as_f64());
        assert_eq!(got[0].round_ms, raw["round_ms"].as_f64());
        // The first round lasts from the start of the clock: round_ms is wall_time_s in ms.
        let (t, ms) = (
            got[0].wall_time_s.expect("wall_time_s"),
            got[0].round_ms.expect("round_ms"),
        );
        assert!(ms >= 2.0, "slept 2 ms, round_ms = {ms}");
        assert!(
            (ms - 1e3 * t).abs() < 1e-9,
            "round_ms {ms} vs wall_time_s {t}"
        );
    }

    #[test]
    fn the_wall_clock_of_a_line_is_read_when_present_and_absent_otherwise() {
        let timed = line(1).replacen('{', r#"{"wall_time_s":0.25,"round_ms":250.0,"#, 1);
        let untimed = line(2);
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(
            dir.path().join("rounds.jsonl"),
            format!("{timed}\n{untimed}\n"),
        )
        .expect("write");
        let got = RoundsReader::new(dir.path()).poll().expect("two lines");
        assert_eq!(
            (got[0].wall_time_s, got[0].round_ms),
            (Some(0.25), Some(250.0))
        );
        assert_eq!((got[1].wall_time_s, got[1].round_ms), (None, None));
    }

    fn async_line(seq: u64, pair: [u32; 2], after: [f64; 2]) -> String {
        let mover = |agent: u32| {
            serde_json::json!({
                "agent": agent, "own_capture_s": 0.5, "pred_capture_s": 0.49, "skew_ms": 10.0,
                "skew_in_motion": true, "skew_drift_m": 0.0, "skew_error_m": 0.01,
                "perceived": [1.0, 2.0], "perceived_cell": {"k": 1, "s": 2},
                "true_before": [1.0, 2.0], "true_cell": {"k": 1, "s": 2}, "contract_ok": true,
                "cell_before": {"k": 1, "s": 2}, "new_cell": {"k": 1, "s": 3},
                "displacement": [0.5, 0.0], "true_after": after, "miss": null
            })
        };
        serde_json::json!({
            "seq": seq, "gossip": [pair[0], 4], "pair": pair, "skipped": false,
            "movers": [mover(pair[0]), mover(pair[1])],
            "first_capture_s": 0.49, "start_s": 0.5, "end_s": 0.75,
            "positions_before": [[0.0, 0.0], [1.0, 2.0], [2.0, 4.0]],
            "positions_after": [[0.0, 0.0], [1.5, 2.0], [3.0, 4.0]],
            "contract_violations": 0,
            "clearance": {"min_consecutive": 2.0, "max_consecutive": 3.0, "min_any": 2.0,
                          "min_any_pair": [0, 1]},
            "safe": true, "z": [[0, 1], [0, 1]], "sim_time_s": 0.75, "converged": false,
            "wall_time_s": 0.8, "round_ms": 12.5
        })
        .to_string()
    }

    #[test]
    fn async_updates_are_read_as_rounds_in_file_order_with_their_movers() {
        let dir = tempfile::tempdir().expect("tempdir");
        // Update 2 started later but ended first: the file has it first.
        let text = format!(
            "{}\n{}\n{}\n",
            async_line(2, [3, 4], [7.0, 8.0]),
            async_line(1, [1, 2], [5.0, 6.0]),
            line(3)
        );
        std::fs::write(dir.path().join("rounds.jsonl"), text).expect("write");
        let got = RoundsReader::new(dir.path()).poll().expect("lines");
        assert_eq!(
            got.iter()
                .map(|r| (r.record.round, r.record.pair))
                .collect::<Vec<_>>(),
            vec![(1, [3, 4]), (2, [1, 2]), (3, [1, 2])]
        );
        assert_eq!(got[0].record.movers[1].agent, 4);
        assert_eq!(got[0].record.movers[1].true_after, [7.0, 8.0]);
        assert_eq!(
            got[1].record.movers[0].new_cell,
            controller::Cell { k: 1, s: 3 }
        );
        assert_eq!(
            (got[0].wall_time_s, got[0].round_ms),
            (Some(0.8), Some(12.5))
        );
        // An update line without one of its fields is malformed, named by line.
        let broken = async_line(3, [1, 2], [1.0, 1.0]).replace("\"end_s\":0.75,", "");
        std::fs::write(
            dir.path().join("rounds.jsonl"),
            format!("{}\n{broken}\n", line(1)),
        )
        .expect("write");
        let e = RoundsReader::new(dir.path()).poll().expect_err("malformed");
        assert!(
            e.to_string().contains("rounds.jsonl:2") && e.to_string().contains("end_s"),
            "{e}"
        );
    }
}
