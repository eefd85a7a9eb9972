//! One CSV row per calibration sample: the columns, a writer that puts every finished row on
//! disk at once (a killed run keeps what it finished), and a reader that validates a file.

use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The CSV columns, in order. `r`, `theta`, `r_hat`, `theta_hat` are what the runtime's
/// `empirical` perception model reads (an empty `r_hat` is a failed estimate).
pub const COLUMNS: [&str; 22] = [
    "index",
    "env",
    "fog",
    "seed",
    "altitude",
    "r",
    "theta",
    "x",
    "y",
    "r_hat",
    "theta_hat",
    "x_hat",
    "y_hat",
    "failure",
    "failure_detail",
    "keypoints_pred",
    "keypoints_cur",
    "matches",
    "inliers",
    "model",
    "millis",
    "fallback",
];

/// One calibration sample: the true relative position, the estimate or why it failed, and the
/// pipeline's diagnostics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Row {
    /// Sample index inside its (environment, fog) group; with `seed` it fixes the position.
    pub index: u64,
    /// Environment name (`neighborhood`, `mountains`, `karst`, `image`).
    pub env: String,
    /// Fog level.
    pub fog: f64,
    /// The study seed (positions and scene).
    pub seed: u64,
    /// Altitude of both drones above the datum, metres.
    pub altitude: f64,
    /// True distance `r = |y_i|`, metres.
    pub r: f64,
    /// True bearing `θ` in `[0, 2π)`, radians, counter-clockwise from east.
    pub theta: f64,
    /// True east offset of the follower from its predecessor, metres.
    pub x: f64,
    /// True north offset, metres.
    pub y: f64,
    /// Estimated distance `r̂`, metres (empty when the estimate failed).
    pub r_hat: Option<f64>,
    /// Estimated bearing `θ̂` in `[0, 2π)`, radians (empty when the estimate failed).
    pub theta_hat: Option<f64>,
    /// Estimated east offset, metres.
    pub x_hat: Option<f64>,
    /// Estimated north offset, metres.
    pub y_hat: Option<f64>,
    /// Why the estimate failed: `too_few_features`, `too_few_matches`, `too_few_inliers`,
    /// `degenerate`, `opencv`, `invalid_input`, `frame_size`, `features_mismatch` (empty on
    /// success).
    pub failure: Option<String>,
    /// The pipeline's error message (empty on success).
    pub failure_detail: Option<String>,
    /// Features in the predecessor's frame (empty when the pipeline did not get that far).
    pub keypoints_pred: Option<u64>,
    /// Features in the follower's frame.
    pub keypoints_cur: Option<u64>,
    /// Matches after the ratio test.
    pub matches: Option<u64>,
    /// Inliers of the chosen model.
    pub inliers: Option<u64>,
    /// The chosen model (`homography` or `essential`).
    pub model: Option<String>,
    /// Wall time of this sample (render and estimate), milliseconds.
    pub millis: f64,
    /// Whether the model chosen first (`model = auto`) was rejected and the estimate comes from
    /// the other one, `model` (empty when the estimate failed). Appended last so that readers of
    /// the earlier columns keep working; a CSV written before it existed reads as empty.
    #[serde(default)]
    pub fallback: Option<bool>,
}

impl Row {
    /// The sample as the controller's PC inference takes it.
    pub fn sample(&self) -> controller::Sample {
        controller::Sample {
            r: self.r,
            theta: self.theta,
            estimate: match (self.r_hat, self.theta_hat) {
                (Some(r), Some(t)) => Some((r, t)),
                _ => None,
            },
        }
    }
}

/// Writing a CSV failed.
#[derive(Debug, thiserror::Error)]
pub enum WriteCsvError {
    /// The file could not be created.
    #[error("cannot create {path}")]
    Create {
        /// The samples CSV that [`RowWriter::create`] was to create or truncate.
        path: PathBuf,
        /// Why the system refused to create it.
        #[source]
        source: std::io::Error,
    },
    /// A row could not be encoded.
    #[error("cannot encode row {index} for {path}")]
    Encode {
        /// The samples CSV the row was for.
        path: PathBuf,
        /// The row's index.
        index: u64,
        /// Why the CSV encoder rejected the row (nothing of it was written).
        #[source]
        source: csv::Error,
    },
    /// Writing to the file failed.
    #[error("cannot write to {path}")]
    Write {
        /// The samples CSV being written.
        path: PathBuf,
        /// Why writing the header or a row's line failed (the file may end in a partial line).
        #[source]
        source: std::io::Error,
    },
}

/// Writes rows to a CSV file, each one with a single `write` as soon as it is given.
#[derive(Debug)]
pub struct RowWriter {
    path: PathBuf,
    file: File,
    rows: u64,
}

impl RowWriter {
    /// Creates (truncates) `path` and writes the header line.
    pub fn create(path: &Path) -> Result<RowWriter, WriteCsvError> {
        let mut file = File::create(path).map_err(|source| WriteCsvError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let mut header = COLUMNS.join(",");
        header.push('\n');
        file.write_all(header.as_bytes())
            .map_err(|source| WriteCsvError::Write {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(RowWriter {
            path: path.to_path_buf(),
            file,
            rows: 0,
        })
    }

    /// Encodes `row` and writes its line at once (no user-space buffer is left behind).
    pub fn write(&mut self, row: &Row) -> Result<(), WriteCsvError> {
        let line = encode(row).map_err(|source| WriteCsvError::Encode {
            path: self.path.clone(),
            index: row.index,
            source,
        })?;
        self.file
            .write_all(&line)
            .map_err(|source| WriteCsvError::Write {
                path: self.path.clone(),
                source,
            })?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// The path given to [`RowWriter::create`].
    pub fn path(&self) -> &Path {
        &self.path
    }
}

fn encode(row: &Row) -> Result<Vec<u8>, csv::Error> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::with_capacity(256));
    w.serialize(row)?;
    w.into_inner().map_err(|e| csv::Error::from(e.into_error()))
}

/// Reading a CSV failed.
#[derive(Debug, thiserror::Error)]
pub enum ReadCsvError {
    /// The file could not be opened.
    #[error("cannot read {path}")]
    Open {
        /// The calibration CSV that was to be read.
        path: PathBuf,
        /// Why opening it or reading its header line failed.
        #[source]
        source: csv::Error,
    },
    /// The header is not the calibration header.
    #[error("{path}: header {found:?} is not the calibration header {expected:?}")]
    Header {
        /// The calibration CSV whose first line is wrong.
        path: PathBuf,
        /// The column names on its first line, in order.
        found: Vec<String>,
        /// The calibration columns, [`COLUMNS`].
        expected: Vec<&'static str>,
    },
    /// A line could not be decoded.
    #[error("{path}, line {line}")]
    Row {
        /// The calibration CSV being read.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// Why the line does not decode as a [`Row`] (wrong column count, not a number, …).
        #[source]
        source: csv::Error,
    },
    /// A value is outside its domain.
    #[error("{path}, line {line}, column {column} = {value}: expected {expected}")]
    Value {
        /// The calibration CSV being read.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// The column that holds the value (`r`, `theta`, `fog`, `r_hat` or `failure`).
        column: &'static str,
        /// The rejected value as parsed (`NaN` for an empty `r_hat`, empty for `failure`).
        value: String,
        /// What was expected.
        expected: &'static str,
    },
}

/// Reads and validates a calibration CSV written by [`RowWriter`].
pub fn read_rows(path: &Path) -> Result<Vec<Row>, ReadCsvError> {
    let mut rdr = csv::ReaderBuilder::new()
        .from_path(path)
        .map_err(|source| ReadCsvError::Open {
            path: path.to_path_buf(),
            source,
        })?;
    let header = rdr
        .headers()
        .map_err(|source| ReadCsvError::Open {
            path: path.to_path_buf(),
            source,
        })?
        .clone();
    // A CSV written before the `fallback` column existed has every other column, in order.
    let before_fallback = &COLUMNS[..COLUMNS.len() - 1];
    if !header.iter().eq(COLUMNS.iter().copied())
        && !header.iter().eq(before_fallback.iter().copied())
    {
        return Err(ReadCsvError::Header {
            path: path.to_path_buf(),
            found: header.iter().map(str::to_string).collect(),
            expected: COLUMNS.to_vec(),
        });
    }
    let mut rows = Vec::new();
    for (i, rec) in rdr.deserialize::<Row>().enumerate() {
        let line = i as u64 + 2;
        let row = rec.map_err(|source| ReadCsvError::Row {
            path: path.to_path_buf(),
            line,
            source,
        })?;
        let bad = |column: &'static str, value: f64, expected: &'static str| ReadCsvError::Value {
            path: path.to_path_buf(),
            line,
            column,
            value: value.to_string(),
            expected,
        };
        if !(row.r.is_finite() && row.r > 0.0) {
            return Err(bad("r", row.r, "a finite distance > 0"));
        }
        if !row.theta.is_finite() {
            return Err(bad("theta", row.theta, "a finite angle"));
        }
        if !(row.fog.is_finite() && row.fog >= 0.0) {
            return Err(bad("fog", row.fog, "a fog level >= 0"));
        }
        if row.r_hat.is_some() != row.theta_hat.is_some() {
            return Err(bad(
                "r_hat",
                row.r_hat.unwrap_or(f64::NAN),
                "r_hat and theta_hat both present or both empty",
            ));
        }
        if row.r_hat.is_none() && row.failure.is_none() {
            return Err(ReadCsvError::Value {
                path: path.to_path_buf(),
                line,
                column: "failure",
                value: String::new(),
                expected: "a failure reason when the estimate is empty",
            });
        }
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(index: u64, ok: bool) -> Row {
        Row {
            index,
            env: "neighborhood".into(),
            fog: 0.01,
            seed: 7,
            altitude: 12.0,
            r: 5.0,
            theta: 1.0,
            x: 5.0 * 1f64.cos(),
            y: 5.0 * 1f64.sin(),
            r_hat: ok.then_some(5.1),
            theta_hat: ok.then_some(1.01),
            x_hat: ok.then_some(2.7),
            y_hat: ok.then_some(4.3),
            failure: (!ok).then(|| "too_few_matches".to_string()),
            failure_detail: (!ok)
                .then(|| "too few matches: 3 after the ratio test, 8 needed".to_string()),
            keypoints_pred: Some(1800),
            keypoints_cur: Some(1700),
            matches: Some(if ok { 300 } else { 3 }),
            inliers: ok.then_some(250),
            model: ok.then(|| "homography".to_string()),
            millis: 12.5,
            fallback: ok.then_some(index.is_multiple_of(2)),
        }
    }

    #[test]
    fn rows_written_are_read_back_unchanged_with_the_documented_header() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("s.csv");
        let mut w = RowWriter::create(&path).expect("create");
        let rows = vec![row(0, true), row(1, false)];
        for r in &rows {
            w.write(r).expect("write");
        }
        assert_eq!(w.rows(), 2);
        let text = std::fs::read_to_string(&path).expect("read");
        assert_eq!(text.lines().next(), Some(COLUMNS.join(",").as_str()));
        assert_eq!(read_rows(&path).expect("valid"), rows);
    }

    #[test]
    fn a_csv_written_before_the_fallback_column_reads_with_an_empty_fallback() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("s.csv");
        let mut w = RowWriter::create(&path).expect("create");
        let rows = vec![row(0, true), row(1, false)];
        for r in &rows {
            w.write(r).expect("write");
        }
        // Drop the last column (`fallback`) of every line, as the earlier writer wrote them.
        let text = std::fs::read_to_string(&path).expect("read");
        let old: String = text
            .lines()
            .map(|l| format!("{}\n", &l[..l.rfind(',').expect("a comma")]))
            .collect();
        std::fs::write(&path, old).expect("write");
        let read = read_rows(&path).expect("the earlier header is accepted");
        let expected: Vec<Row> = rows
            .into_iter()
            .map(|r| Row {
                fallback: None,
                ..r
            })
            .collect();
        assert_eq!(read, expected);
    }

    #[test]
    fn a_failed_row_has_an_empty_estimate_and_gives_a_failed_sample() {
        let s = row(3, false).sample();
        assert_eq!(s.estimate, None);
        assert_eq!(row(3, true).sample().estimate, Some((5.1, 1.01)));
    }

    #[test]
    fn a_foreign_header_is_rejected_naming_the_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("bad.csv");
        std::fs::write(&path, "r,theta,r_hat,theta_hat\n5,0,5,0\n").expect("write");
        let e = read_rows(&path).expect_err("not a calibration header");
        assert!(e.to_string().contains("bad.csv"), "{e}");
    }

    #[test]
    fn a_non_positive_distance_is_rejected_with_line_and_column() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("neg.csv");
        let mut w = RowWriter::create(&path).expect("create");
        let mut r = row(0, true);
        r.r = -1.0;
        w.write(&r).expect("write");
        let e = read_rows(&path).expect_err("r < 0");
        let msg = e.to_string();
        assert!(msg.contains("line 2") && msg.contains("column r"), "{msg}");
    }
}
