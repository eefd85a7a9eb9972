//! Reading `frames.jsonl` as it grows: the camera frames of the active pair and their inlier
//! matches, recorded every `run.frames_every` rounds by the pair's follower (`vision` runs).
//!
//! Each line names two PNG files of the run folder (`frames/round-RRRRRR.{pred,cur}.png`,
//! renamed into place before the line is written) and carries the matches in pixels.

use super::tail::{LineTail, TailError};
use std::path::{Path, PathBuf};

/// The file name of the frame records inside a run folder.
pub const FRAMES_FILE: &str = "frames.jsonl";

/// One recorded round of the active pair: the record the agent writes, read back as it is.
pub use swarm_protocol::records::FrameRecord as FrameRec;

/// Reading `frames.jsonl` failed.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    /// A complete line is not a frame record, or holds values a viewer cannot draw.
    #[error("{path}:{line}: not a frame record: {reason}")]
    Malformed {
        /// The run's `frames.jsonl`.
        path: PathBuf,
        /// The line, from 1.
        line: u64,
        /// What is wrong.
        reason: String,
    },
    /// `frames.jsonl` could not be opened or read, or it shrank.
    #[error(transparent)]
    Follow(#[from] TailError),
}

/// Follows `frames.jsonl` (complete lines only; the file may not exist: a run without frames).
#[derive(Debug)]
pub struct FramesReader {
    tail: LineTail,
}

impl FramesReader {
    /// A reader of `dir/frames.jsonl`.
    pub fn new(dir: &Path) -> Self {
        Self {
            tail: LineTail::new(dir.join(FRAMES_FILE)),
        }
    }

    /// The complete new lines, parsed and checked.
    pub fn poll(&mut self) -> Result<Vec<FrameRec>, FramesError> {
        let lines = self.tail.poll()?;
        let path = || self.tail.path().to_path_buf();
        let mut out = Vec::new();
        for (line, raw) in lines {
            let malformed = |reason: String| FramesError::Malformed {
                path: path(),
                line,
                reason,
            };
            let rec: FrameRec =
                serde_json::from_slice(&raw).map_err(|e| malformed(e.to_string()))?;
            if let Some(reason) = check(&rec) {
                return Err(malformed(reason));
            }
            out.push(rec);
        }
        Ok(out)
    }
}

fn check(r: &FrameRec) -> Option<String> {
    if r.width == 0 || r.height == 0 {
        return Some(format!(
            "width x height = {} x {}: expected a frame of at least one pixel",
            r.width, r.height
        ));
    }
    if r.pair[1] != r.pair[0] + 1 {
        return Some(format!("pair = {:?}: expected (i, i+1)", r.pair));
    }
    for (name, p) in [("pred", Path::new(&r.pred)), ("cur", Path::new(&r.cur))] {
        if p.is_absolute() || p.components().any(|c| c == std::path::Component::ParentDir) {
            return Some(format!(
                "{name} = {}: expected a path inside the run folder",
                p.display()
            ));
        }
    }
    let (w, h) = (r.width as f32, r.height as f32);
    for (k, m) in r.matches.iter().enumerate() {
        let inside = |u: f32, v: f32| {
            u.is_finite() && v.is_finite() && u >= -1.0 && v >= -1.0 && u <= w + 1.0 && v <= h + 1.0
        };
        if !(inside(m[0], m[1]) && inside(m[2], m[3])) {
            return Some(format!(
                "matches[{k}] = {m:?}: expected pixel coordinates inside the {} x {} frames",
                r.width, r.height
            ));
        }
    }
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    if !finite(&r.truth) || r.estimate.is_some_and(|e| !finite(&e)) {
        return Some("estimate or truth is not finite".into());
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::File;
    use std::io::Write;

    fn line(round: u64, matches: &str) -> String {
        format!(
            r#"{{"round":{round},"pair":[1,2],"agent":2,"pred":"frames/round-{round:06}.pred.png","cur":"frames/round-{round:06}.cur.png","width":640,"height":480,"pred_altitude_m":12.0,"estimate":[3.0,4.0],"miss":null,"truth":[3.0,4.5],"model":"homography","matches":{matches},"copy_ms":0.4,"write_ms":20.0}}"#
        )
    }

    #[test]
    fn complete_lines_are_read_as_they_arrive_and_a_missing_file_is_no_frames() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut r = FramesReader::new(dir.path());
        assert!(r.poll().expect("no file").is_empty());
        let mut f = File::create(dir.path().join(FRAMES_FILE)).expect("create");
        let l = line(10, "[[1.0,2.0,3.0,4.0]]");
        let (a, b) = l.split_at(30);
        f.write_all(a.as_bytes()).expect("write");
        assert!(r.poll().expect("partial").is_empty());
        writeln!(f, "{b}").expect("write");
        writeln!(f, "{}", line(20, "[]")).expect("write");
        let got = r.poll().expect("two");
        assert_eq!(
            got.iter().map(|x| x.round).collect::<Vec<_>>(),
            vec![10, 20]
        );
        assert_eq!(got[0].matches, vec![[1.0, 2.0, 3.0, 4.0]]);
        assert!((got[0].error_m().expect("estimate") - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_match_outside_the_frame_is_an_error_naming_the_line_and_the_match() {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(
            dir.path().join(FRAMES_FILE),
            format!(
                "{}\n{}\n",
                line(10, "[]"),
                line(20, "[[1.0,2.0,900.0,4.0]]")
            ),
        )
        .expect("write");
        let e = FramesReader::new(dir.path()).poll().expect_err("outside");
        let t = e.to_string();
        assert!(
            t.contains("frames.jsonl:2") && t.contains("matches[0]"),
            "{t}"
        );
    }
}
