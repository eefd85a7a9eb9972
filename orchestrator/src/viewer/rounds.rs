//! Reading `rounds.jsonl` as it grows: complete lines only, in order, with errors naming the
//! file and the line.

use super::tail::{LineTail, TailError};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A cell as recorded: `{k, s}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub struct CellRec {
    /// Radial index.
    pub k: i64,
    /// Angular index.
    pub s: i64,
}

/// One mover of a recorded round (the fields of `launch::record::MoverRecord` a viewer uses).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct MoverRec {
    /// The agent (1..=N).
    pub agent: u32,
    /// Its estimate `ŷ`; `None` when perception failed.
    pub perceived: Option<[f64; 2]>,
    /// Whether `Q(ŷ) == Q(y)`; `None` without an estimate.
    pub contract_ok: Option<bool>,
    /// The true relative position before the move.
    pub true_before: [f64; 2],
    /// The commanded displacement.
    pub displacement: [f64; 2],
    /// The true relative position after the move.
    pub true_after: [f64; 2],
    /// The controller cell after the round.
    pub new_cell: CellRec,
    /// Why there was no estimate.
    pub miss: Option<String>,
}

/// Distances over a round's motion.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct ClearanceRec {
    /// Smallest `|y_i|` over the motion.
    pub min_consecutive: f64,
    /// Largest `|y_i|` over the motion.
    pub max_consecutive: f64,
    /// Smallest distance of any two agents over the motion.
    pub min_any: f64,
    /// The two agents of `min_any`.
    pub min_any_pair: (usize, usize),
}

/// One line of `rounds.jsonl` (unknown fields are ignored, so the runtime may add some).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct RoundRec {
    /// The round, from 1.
    pub round: u64,
    /// The gossip pair `(i, i+1)`.
    pub pair: [u32; 2],
    /// The pair did not move.
    pub skipped: bool,
    /// The two movers.
    pub movers: Vec<MoverRec>,
    /// Contract violations in this round.
    pub contract_violations: u32,
    /// Distances over this round's motion.
    pub clearance: ClearanceRec,
    /// The round stayed in the safe set.
    pub safe: bool,
    /// `z` per follower, radial and angular.
    pub z: Vec<[i64; 2]>,
    /// Simulated time at the end of the round, seconds.
    pub sim_time_s: f64,
    /// Converged after this round.
    pub converged: bool,
    /// Wall-clock seconds since the first round started, if the runtime records it.
    #[serde(default, alias = "wall_time_s", alias = "wall_s")]
    pub wall_time: Option<f64>,
    /// Wall-clock milliseconds of this round (from the end of the previous one), if recorded.
    #[serde(default)]
    pub round_ms: Option<f64>,
}

/// Reading `rounds.jsonl` failed.
#[derive(Debug, thiserror::Error)]
pub enum RoundsError {
    /// A complete line is not a round record.
    #[error("{path}:{line}: not a round record: {reason}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: u64,
        /// What is wrong.
        reason: String,
    },
    /// Rounds are not consecutive from 1.
    #[error(
        "{path}:{line}: round {found}, expected round {expected} (rounds are consecutive from 1)"
    )]
    OutOfOrder {
        /// The file.
        path: PathBuf,
        /// The line.
        line: u64,
        /// The round found.
        found: u64,
        /// The round expected.
        expected: u64,
    },
    /// The file could not be followed.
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

    /// The file followed.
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
    pub fn poll(&mut self) -> Result<Vec<RoundRec>, RoundsError> {
        let lines = self.tail.poll()?;
        let path = || self.tail.path().to_path_buf();
        let mut out = Vec::new();
        for (line, raw) in lines {
            let rec: RoundRec =
                serde_json::from_slice(&raw).map_err(|e| RoundsError::Malformed {
                    path: path(),
                    line,
                    reason: e.to_string(),
                })?;
            if rec.round != self.next_round {
                return Err(RoundsError::OutOfOrder {
                    path: path(),
                    line,
                    found: rec.round,
                    expected: self.next_round,
                });
            }
            if let Some(reason) = check(&rec) {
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
fn check(r: &RoundRec) -> Option<String> {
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
        assert_eq!(got.iter().map(|r| r.round).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!(got[0].movers[0].true_after, [1.5, 2.0]);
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
}
