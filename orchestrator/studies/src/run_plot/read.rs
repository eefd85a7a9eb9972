//! Reading a run folder for [`super::plot_run`]: `summary.json` (the safe set, the run's id,
//! outcome and round count) and `rounds.jsonl` (lock-step [`RoundRecord`] or `async`
//! [`AsyncRecord`] lines), validated into a [`Run`]. Every error names the file, the line and
//! what was expected.

use serde::Deserialize;
use serde_json::Value;
use std::path::{Path, PathBuf};
use swarm_runtime::record::{AsyncRecord, RoundRecord};

/// Reading a run folder failed.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The run folder is not a folder.
    #[error("run folder {path} does not exist (expected a folder written by `swarm launch --out`)")]
    NoFolder {
        /// The folder given.
        path: PathBuf,
    },
    /// A file of the run could not be read.
    #[error("cannot read {path} (expected the file `swarm launch --out` writes in a run folder)")]
    Io {
        /// `summary.json` or `rounds.jsonl`.
        path: PathBuf,
        /// Why it could not be read.
        #[source]
        source: std::io::Error,
    },
    /// `summary.json` is not what `swarm launch` writes.
    #[error("{path}: {reason}")]
    Summary {
        /// The `summary.json` read.
        path: PathBuf,
        /// What is wrong and what was expected.
        reason: String,
    },
    /// A line of `rounds.jsonl` is not a record.
    #[error("{path}:{line}: {reason}")]
    Line {
        /// The `rounds.jsonl` read.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// What is wrong and what was expected.
        reason: String,
    },
    /// `rounds.jsonl` holds no line.
    #[error("{path} holds no rounds: nothing to plot (expected one JSON line per round)")]
    NoRounds {
        /// The `rounds.jsonl` read.
        path: PathBuf,
    },
}

/// How the run's lines count: lock-step rounds or `async` updates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `RoundRecord` lines, numbered by `round`.
    LockStep,
    /// `AsyncRecord` lines (one per update, in the order the motions ended).
    Async,
}

impl Kind {
    /// `round` or `update`, what one line of the run is.
    pub fn unit(self) -> &'static str {
        match self {
            Kind::LockStep => "round",
            Kind::Async => "update",
        }
    }
}

/// One line of `rounds.jsonl`, as the figure uses it.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// The round (lock-step) or the line's position in the file (`async`), from 1.
    pub index: u64,
    /// Simulated (flight) seconds at the end of the round.
    pub sim_time_s: f64,
    /// `z` per follower, radial and angular index.
    pub z: Vec<[i64; 2]>,
    /// Smallest consecutive distance over the motion, metres.
    pub min_consecutive: f64,
    /// Largest consecutive distance over the motion, metres.
    pub max_consecutive: f64,
    /// Smallest distance between any two drones over the motion, metres.
    pub min_any: f64,
    /// Estimates with `Q(ŷ) = Q(y)`.
    pub held: u32,
    /// Estimates with `Q(ŷ) ≠ Q(y)`.
    pub violated: u32,
    /// Movers without an estimate.
    pub missing: u32,
    /// Whether the round stayed in the safe set.
    pub safe: bool,
    /// Whether the run counted as converged after it.
    pub converged: bool,
}

/// A run folder, read and validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The folder.
    pub dir: PathBuf,
    /// `summary.json`'s `run_id`.
    pub run_id: String,
    /// `summary.json`'s `outcome` (`running` while the run is still going).
    pub outcome: String,
    /// `summary.json`'s `rounds`.
    pub summary_rounds: u64,
    /// `scenario.safety.d_min`, metres.
    pub d_min: f64,
    /// `scenario.safety.d_max`, metres.
    pub d_max: f64,
    /// Lock-step or `async`.
    pub kind: Kind,
    /// One per line of `rounds.jsonl`, in file order.
    pub points: Vec<Point>,
}

impl Run {
    /// Followers (the length of every line's `z`).
    pub fn followers(&self) -> usize {
        self.points.first().map_or(0, |p| p.z.len())
    }

    /// The first point after which the run counted as converged.
    pub fn converged_at(&self) -> Option<&Point> {
        self.points.iter().find(|p| p.converged)
    }
}

/// Reads `dir/summary.json` and `dir/rounds.jsonl`.
pub fn read_run(dir: &Path) -> Result<Run, ReadError> {
    if !dir.is_dir() {
        return Err(ReadError::NoFolder {
            path: dir.to_path_buf(),
        });
    }
    let summary_path = dir.join("summary.json");
    let summary = read_summary(&summary_path)?;
    let rounds_path = dir.join("rounds.jsonl");
    let text = std::fs::read_to_string(&rounds_path).map_err(|source| ReadError::Io {
        path: rounds_path.clone(),
        source,
    })?;
    let (kind, points) = read_lines(&rounds_path, &text)?;
    Ok(Run {
        dir: dir.to_path_buf(),
        run_id: summary.run_id,
        outcome: summary.outcome,
        summary_rounds: summary.rounds,
        d_min: summary.d_min,
        d_max: summary.d_max,
        kind,
        points,
    })
}

/// What the figure takes from `summary.json`.
struct SummaryPart {
    run_id: String,
    outcome: String,
    rounds: u64,
    d_min: f64,
    d_max: f64,
}

fn read_summary(path: &Path) -> Result<SummaryPart, ReadError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |reason: String| ReadError::Summary {
        path: path.to_path_buf(),
        reason,
    };
    let v: Value = serde_json::from_str(&text).map_err(|e| {
        bad(format!(
            "not JSON ({e}); expected the summary `swarm launch` writes"
        ))
    })?;
    let number = |key: &[&str]| -> Result<f64, ReadError> {
        let mut at = &v;
        for k in key {
            at = &at[k];
        }
        at.as_f64()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(format!("{} = {at}: expected a number", key.join("."))))
    };
    let (d_min, d_max) = (
        number(&["scenario", "safety", "d_min"])?,
        number(&["scenario", "safety", "d_max"])?,
    );
    if !(0.0 <= d_min && d_min < d_max) {
        return Err(bad(format!(
            "scenario.safety: d_min = {d_min}, d_max = {d_max}: expected 0 <= d_min < d_max"
        )));
    }
    let rounds = v["rounds"]
        .as_u64()
        .ok_or_else(|| bad(format!("rounds = {}: expected a count", v["rounds"])))?;
    let text_of = |key: &str| v[key].as_str().unwrap_or("?").to_owned();
    Ok(SummaryPart {
        run_id: text_of("run_id"),
        outcome: text_of("outcome"),
        rounds,
        d_min,
        d_max,
    })
}

/// Which kind a line is: an `async` update has `seq`, a lock-step round `round`.
#[derive(Deserialize)]
struct Probe {
    seq: Option<Value>,
}

fn read_lines(path: &Path, text: &str) -> Result<(Kind, Vec<Point>), ReadError> {
    let mut kind = None;
    let mut points: Vec<Point> = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let bad = |reason: String| ReadError::Line {
            path: path.to_path_buf(),
            line,
            reason,
        };
        if raw.trim().is_empty() {
            return Err(bad(
                "an empty line; expected one JSON object per round".into()
            ));
        }
        let probe: Probe = serde_json::from_str(raw).map_err(|e| {
            bad(format!(
                "not a JSON object ({e}); expected one round record"
            ))
        })?;
        let this = if probe.seq.is_some() {
            Kind::Async
        } else {
            Kind::LockStep
        };
        if *kind.get_or_insert(this) != this {
            return Err(bad(format!(
                "an {} line in a run whose first line is an {}",
                this.unit(),
                kind.map_or("?", Kind::unit)
            )));
        }
        let index = points.len() as u64 + 1;
        let point = match this {
            Kind::LockStep => {
                let r: RoundRecord = serde_json::from_str(raw).map_err(|e| {
                    bad(format!(
                        "not a round record ({e}); expected `swarm launch`'s RoundRecord"
                    ))
                })?;
                if r.round != index {
                    return Err(bad(format!(
                        "round {}, expected round {index} (rounds are consecutive from 1)",
                        r.round
                    )));
                }
                from_round(r)
            }
            Kind::Async => {
                let r: AsyncRecord = serde_json::from_str(raw).map_err(|e| {
                    bad(format!(
                        "not an update record ({e}); expected `swarm launch`'s AsyncRecord"
                    ))
                })?;
                from_update(r, index)
            }
        };
        check(&point, points.first()).map_err(bad)?;
        points.push(point);
    }
    match kind {
        Some(kind) => Ok((kind, points)),
        None => Err(ReadError::NoRounds {
            path: path.to_path_buf(),
        }),
    }
}

fn from_round(r: RoundRecord) -> Point {
    let held = r
        .movers
        .iter()
        .filter(|m| m.contract_ok == Some(true))
        .count();
    let missing = r.movers.iter().filter(|m| m.contract_ok.is_none()).count();
    Point {
        index: r.round,
        sim_time_s: r.sim_time_s,
        z: r.z,
        min_consecutive: r.clearance.min_consecutive,
        max_consecutive: r.clearance.max_consecutive,
        min_any: r.clearance.min_any,
        held: held as u32,
        violated: r.contract_violations,
        missing: missing as u32,
        safe: r.safe,
        converged: r.converged,
    }
}

fn from_update(r: AsyncRecord, index: u64) -> Point {
    let held = r
        .movers
        .iter()
        .filter(|m| m.contract_ok == Some(true))
        .count();
    let missing = r.movers.iter().filter(|m| m.contract_ok.is_none()).count();
    Point {
        index,
        sim_time_s: r.sim_time_s,
        z: r.z,
        min_consecutive: r.clearance.min_consecutive,
        max_consecutive: r.clearance.max_consecutive,
        min_any: r.clearance.min_any,
        held: held as u32,
        violated: r.contract_violations,
        missing: missing as u32,
        safe: r.safe,
        converged: r.converged,
    }
}

/// Values the figure cannot draw: non-finite numbers, a `z` whose length changes.
fn check(p: &Point, first: Option<&Point>) -> Result<(), String> {
    for (name, v) in [
        ("sim_time_s", p.sim_time_s),
        ("clearance.min_consecutive", p.min_consecutive),
        ("clearance.max_consecutive", p.max_consecutive),
        ("clearance.min_any", p.min_any),
    ] {
        if !v.is_finite() {
            return Err(format!("{name} = {v}: expected a finite number"));
        }
    }
    if p.z.is_empty() {
        return Err("z = []: expected one [radial, angular] pair per follower".into());
    }
    if let Some(f) = first
        && f.z.len() != p.z.len()
    {
        return Err(format!(
            "z has {} followers, expected {} as on line 1",
            p.z.len(),
            f.z.len()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROUND: &str = r#"{"round":1,"pair":[1,2],"skipped":false,"movers":[{"agent":1,"perceived":[5.0,0.0],"perceived_cell":null,"true_before":[5.0,0.0],"true_cell":null,"contract_ok":true,"new_cell":{"k":7,"s":0},"displacement":[0.0,0.0],"true_after":[5.0,0.0],"miss":null}],"contract_violations":0,"clearance":{"min_consecutive":4.5,"max_consecutive":5.5,"min_any":4.5,"min_any_pair":[0,1]},"safe":true,"z":[[1,0],[0,-1]],"sim_time_s":0.5,"converged":false,"wall_time_s":0.01,"round_ms":10.0}"#;

    #[test]
    fn a_round_line_reads_with_its_verdicts_and_distances() {
        let (kind, pts) = read_lines(Path::new("r.jsonl"), ROUND).expect("reads");
        assert_eq!(kind, Kind::LockStep);
        assert_eq!(pts.len(), 1);
        assert_eq!((pts[0].held, pts[0].violated, pts[0].missing), (1, 0, 0));
        assert_eq!(pts[0].z, vec![[1, 0], [0, -1]]);
        assert_eq!(pts[0].max_consecutive, 5.5);
    }

    #[test]
    fn a_truncated_line_is_an_error_naming_the_file_and_the_line() {
        let text = format!("{ROUND}\n{}", &ROUND[..40]);
        let e = read_lines(Path::new("run/rounds.jsonl"), &text).expect_err("truncated");
        let msg = e.to_string();
        assert!(msg.starts_with("run/rounds.jsonl:2: "), "{msg}");
        assert!(msg.contains("expected"), "{msg}");
    }

    #[test]
    fn rounds_out_of_order_and_an_empty_file_are_errors() {
        let text = format!("{ROUND}\n{ROUND}");
        let e = read_lines(Path::new("r.jsonl"), &text).expect_err("round 1 twice");
        assert!(
            e.to_string()
                .contains("r.jsonl:2: round 1, expected round 2"),
            "{e}"
        );
        let e = read_lines(Path::new("r.jsonl"), "").expect_err("empty");
        assert!(matches!(e, ReadError::NoRounds { .. }), "{e}");
    }
}
