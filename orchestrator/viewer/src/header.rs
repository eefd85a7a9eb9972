//! `view-header.json`: what a viewer needs to know about a run before its first round (the
//! lattice, the safe set, the target formation, the initial positions), written by
//! `swarm launch` into the run folder before the agents start.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use swarm_runtime::record::{RecordError, write_json_atomic};
use swarm_scenario::Scenario;

/// The file name of the header inside a run folder.
pub const HEADER_FILE: &str = "view-header.json";

/// A run's static facts for a viewer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunHeader {
    /// The launch's run id (its IPC prefix); the viewer also uses it as the recording id.
    pub run_id: String,
    /// The scenario's name.
    pub name: String,
    /// The scenario's seed.
    pub seed: u64,
    /// The process id of `swarm launch` (to tell a running swarm from a dead one); `None` when
    /// the header was rebuilt from a finished run's `summary.json`.
    pub pid: Option<u32>,
    /// Followers `N` (agents `0..=N`).
    pub followers: usize,
    /// The quantizer's step radius `a`.
    pub step_radius: f64,
    /// The quantizer's sector count `M`.
    pub sectors: u32,
    /// `d_min`, metres.
    pub d_min: f64,
    /// `d_max`, metres.
    pub d_max: f64,
    /// The perception model's name (`exact`, `contract`, `vision`, ...).
    pub perception: String,
    /// Target cells `(k, s)` of followers `1..=N`.
    pub target_cells: Vec<[i64; 2]>,
    /// Target relative positions `y_i*` (cartesian, metres) of followers `1..=N`.
    pub target_relative: Vec<[f64; 2]>,
    /// Initial true relative positions `y_i` of followers `1..=N`; the leader starts at the
    /// origin.
    pub initial_relative: Vec<[f64; 2]>,
}

/// Reading a run's header failed.
#[derive(Debug, thiserror::Error)]
pub enum HeaderError {
    /// Neither the header nor a summary to rebuild it from is there.
    #[error(
        "{dir} has neither {HEADER_FILE} (written by `swarm launch` at its start) nor summary.json: not a run folder"
    )]
    NotARun {
        /// The folder given as the run folder.
        dir: PathBuf,
    },
    /// A file could not be read.
    #[error("cannot read {path}")]
    Read {
        /// The file being read: `view-header.json`, or `summary.json` when there is no header.
        path: PathBuf,
        /// Why reading it failed.
        #[source]
        source: std::io::Error,
    },
    /// A file is not what it should be.
    #[error("{path}: {reason}")]
    Invalid {
        /// The header or summary file whose content is wrong.
        path: PathBuf,
        /// What is wrong, naming the key.
        reason: String,
    },
}

impl RunHeader {
    /// The header of a run of `scenario` launched by process `pid`.
    pub fn from_scenario(scenario: &Scenario, run_id: &str, pid: u32) -> Self {
        let q = scenario.quantizer;
        let cells = scenario.target_cells();
        Self {
            run_id: run_id.to_owned(),
            name: scenario.name.clone(),
            seed: scenario.seed,
            pid: Some(pid),
            followers: scenario.swarm.followers,
            step_radius: q.step_radius(),
            sectors: q.sectors(),
            d_min: scenario.safety.d_min,
            d_max: scenario.safety.d_max,
            perception: scenario.perception.model.name().to_owned(),
            target_cells: cells
                .iter()
                .map(|c| [i64::from(c.k), i64::from(c.s)])
                .collect(),
            target_relative: cells
                .iter()
                .map(|c| {
                    let (x, y) = q.cartesian(*c);
                    [x, y]
                })
                .collect(),
            initial_relative: swarm_runtime::initial_relative_positions(scenario)
                .into_iter()
                .map(Into::into)
                .collect(),
        }
    }

    /// Writes `dir/view-header.json` (atomically), creating `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), RecordError> {
        std::fs::create_dir_all(dir).map_err(|source| RecordError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        write_json_atomic(&dir.join(HEADER_FILE), self)
    }

    /// Reads the header of the run in `dir`: `view-header.json`, or, for a run recorded without
    /// one, the scenario in its `summary.json` (initial positions are then the initial cells'
    /// values; the first report of each mover corrects them).
    pub fn read(dir: &Path) -> Result<Self, HeaderError> {
        let path = dir.join(HEADER_FILE);
        if path.exists() {
            let header: Self = read_json(&path)?;
            header.validate(&path)?;
            return Ok(header);
        }
        let summary = dir.join("summary.json");
        if !summary.exists() {
            return Err(HeaderError::NotARun {
                dir: dir.to_path_buf(),
            });
        }
        let v: serde_json::Value = read_json(&summary)?;
        let header = Self::from_summary(&v, &summary)?;
        header.validate(&summary)?;
        Ok(header)
    }

    fn from_summary(v: &serde_json::Value, path: &Path) -> Result<Self, HeaderError> {
        let bad = |reason: String| HeaderError::Invalid {
            path: path.to_path_buf(),
            reason,
        };
        let get = |key: &str| -> Result<&serde_json::Value, HeaderError> {
            key.split('.')
                .try_fold(v, |v, k| v.get(k))
                .ok_or_else(|| bad(format!("missing key {key}")))
        };
        let num = |key: &str| -> Result<f64, HeaderError> {
            get(key)?
                .as_f64()
                .ok_or_else(|| bad(format!("{key}: expected a number")))
        };
        let cells = |key: &str| -> Result<Vec<[i64; 2]>, HeaderError> {
            get(key)?
                .as_array()
                .ok_or_else(|| bad(format!("{key}: expected a list of cells")))?
                .iter()
                // A target is `{given, cell: {k, s}, snapped, ...}`; an initial cell is `{k, s}`.
                .map(|c| c.get("cell").unwrap_or(c))
                .enumerate()
                .map(|(i, c)| match (c["k"].as_i64(), c["s"].as_i64()) {
                    (Some(k), Some(s)) => Ok([k, s]),
                    _ => Err(bad(format!("{key}[{i}]: expected {{k, s}}, found {c}"))),
                })
                .collect()
        };
        let a = num("scenario.quantizer.step_radius")?;
        let m = num("scenario.quantizer.sectors")? as u32;
        let value = |c: &[i64; 2]| {
            let r = a.powf(c[0] as f64);
            let t = c[1] as f64 * std::f64::consts::TAU / f64::from(m.max(1));
            [r * t.cos(), r * t.sin()]
        };
        let target_cells = cells("scenario.formation.targets")?;
        let initial_cells = cells("scenario.initial.cells")?;
        let text = |key: &str| get(key).map(|v| v.as_str().unwrap_or("").to_owned());
        Ok(Self {
            run_id: text("run_id")?,
            name: text("scenario.name")?,
            seed: get("seed")?.as_u64().unwrap_or(0),
            pid: None,
            followers: target_cells.len(),
            step_radius: a,
            sectors: m,
            d_min: num("scenario.safety.d_min")?,
            d_max: num("scenario.safety.d_max")?,
            perception: text("scenario.perception.model")?,
            target_relative: target_cells.iter().map(value).collect(),
            initial_relative: initial_cells.iter().map(value).collect(),
            target_cells,
        })
    }

    fn validate(&self, path: &Path) -> Result<(), HeaderError> {
        let bad = |reason: String| {
            Err(HeaderError::Invalid {
                path: path.to_path_buf(),
                reason,
            })
        };
        let n = self.followers;
        if n == 0 {
            return bad("followers = 0: expected at least 1".into());
        }
        for (key, len) in [
            ("target_cells", self.target_cells.len()),
            ("target_relative", self.target_relative.len()),
            ("initial_relative", self.initial_relative.len()),
        ] {
            if len != n {
                return bad(format!(
                    "{key} has {len} entries, expected {n} (one per follower)"
                ));
            }
        }
        if !(self.step_radius.is_finite() && self.step_radius > 1.0) {
            return bad(format!(
                "step_radius = {}: expected a number > 1",
                self.step_radius
            ));
        }
        if self.sectors < 2 {
            return bad(format!("sectors = {}: expected >= 2", self.sectors));
        }
        if !(self.d_min.is_finite() && self.d_max.is_finite() && 0.0 < self.d_min)
            || self.d_min >= self.d_max
        {
            return bad(format!(
                "d_min = {}, d_max = {}: expected 0 < d_min < d_max",
                self.d_min, self.d_max
            ));
        }
        let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
        if let Some(i) = self.initial_relative.iter().position(|p| !finite(p)) {
            return bad(format!("initial_relative[{i}] is not finite"));
        }
        if let Some(i) = self.target_relative.iter().position(|p| !finite(p)) {
            return bad(format!("target_relative[{i}] is not finite"));
        }
        Ok(())
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, HeaderError> {
    let text = std::fs::read_to_string(path).map_err(|source| HeaderError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| HeaderError::Invalid {
        path: path.to_path_buf(),
        reason: format!("not valid JSON of the expected shape: {e}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_header_written_for_the_default_scenario_reads_back_equal() {
        let s = Scenario::default_embedded().expect("default scenario");
        let h = RunHeader::from_scenario(&s, "run-x", 42);
        assert_eq!(h.followers, s.swarm.followers);
        assert_eq!(h.initial_relative.len(), h.followers);
        let dir = tempfile::tempdir().expect("tempdir");
        h.write(dir.path()).expect("write");
        let back = RunHeader::read(dir.path()).expect("read");
        // JSON keeps every float to within a unit in the last place.
        let close = |a: &[[f64; 2]], b: &[[f64; 2]]| {
            a.len() == b.len()
                && a.iter().zip(b).all(|(p, q)| {
                    (p[0] - q[0]).abs() <= 1e-12 * p[0].abs().max(1.0)
                        && (p[1] - q[1]).abs() <= 1e-12 * p[1].abs().max(1.0)
                })
        };
        assert!(close(&back.initial_relative, &h.initial_relative));
        assert!(close(&back.target_relative, &h.target_relative));
        assert_eq!(back.target_cells, h.target_cells);
        assert_eq!(
            (back.run_id.as_str(), back.pid, back.sectors),
            ("run-x", Some(42), h.sectors)
        );
    }

    #[test]
    fn a_folder_without_header_or_summary_is_not_a_run() {
        let dir = tempfile::tempdir().expect("tempdir");
        let e = RunHeader::read(dir.path()).expect_err("no run");
        assert!(e.to_string().contains("not a run folder"), "{e}");
    }

    #[test]
    fn a_header_with_the_wrong_number_of_targets_names_the_key() {
        let s = Scenario::default_embedded().expect("default scenario");
        let mut h = RunHeader::from_scenario(&s, "run-x", 42);
        h.target_relative.pop();
        let dir = tempfile::tempdir().expect("tempdir");
        h.write(dir.path()).expect("write");
        let e = RunHeader::read(dir.path()).expect_err("invalid");
        assert!(e.to_string().contains("target_relative"), "{e}");
    }
}
