//! Driving a sink from a run folder: replay a finished run, or follow a running one (a late
//! viewer first gets every round so far, which is the current state, then each new round). The
//! swarm never waits for a viewer: it only appends to `rounds.jsonl`, and the viewer is a
//! separate process that reads the file.

use super::frames::{FrameRec, FramesError, FramesReader};
use super::header::{HEADER_FILE, HeaderError, RunHeader};
use super::rounds::{RoundsError, RoundsReader};
use super::state::{Event, Frame, Level, WorldState};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime};

/// Where the frames go (the Rerun recording, or a test's list).
pub trait FrameSink {
    /// Called once with the header and the initial state (round 0) before any round.
    fn start(&mut self, state: &WorldState, initial: &Frame) -> Result<(), SinkError>;
    /// Called for each round in order.
    fn round(&mut self, state: &WorldState, frame: &Frame) -> Result<(), SinkError>;
    /// Called once at the end with the final events (outcome, a crash, a vanished swarm).
    fn end(&mut self, round: u64, events: &[Event]) -> Result<(), SinkError>;
    /// Called for each recorded camera frame pair (`frames.jsonl` of a `vision` run; `dir` is
    /// the run folder its files are in), at most once each, as soon as it is read.
    fn camera(&mut self, dir: &Path, frames: &FrameRec) -> Result<(), SinkError> {
        let _ = (dir, frames);
        Ok(())
    }
    /// Called after each batch of rounds read (a sink may buffer what it got until then).
    fn flush(&mut self) -> Result<(), SinkError> {
        Ok(())
    }
}

/// A sink failed (the viewer connection, the output file).
#[derive(Debug, thiserror::Error)]
#[error("{what}")]
pub struct SinkError {
    /// The operation that failed, as the message shows it (`flushing the recording`).
    pub what: String,
    /// The error underneath (Rerun's, serde's), if there is one.
    #[source]
    pub source: Option<Box<dyn std::error::Error + Send + Sync>>,
}

/// Viewing a run failed.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The header is missing or invalid.
    #[error(transparent)]
    Header(#[from] HeaderError),
    /// `rounds.jsonl` is unreadable or malformed.
    #[error(transparent)]
    Rounds(#[from] RoundsError),
    /// `frames.jsonl` is unreadable or malformed.
    #[error(transparent)]
    Frames(#[from] FramesError),
    /// The sink (the Rerun recording, a test's list) refused a frame or a flush.
    #[error(transparent)]
    Sink(#[from] SinkError),
    /// The run folder never got a header.
    #[error("{dir}: no {HEADER_FILE} appeared within {waited:?}: is a swarm being launched there?")]
    NoHeader {
        /// The run folder given to the viewer.
        dir: PathBuf,
        /// How long it waited: the whole timeout, or less when interrupted.
        waited: Duration,
    },
}

/// How to read the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Read what is recorded and stop.
    Replay,
    /// Read what is recorded, then follow new rounds until the run ends.
    Follow,
    /// [`Mode::Follow`] for a viewer that was there before the run wrote its header: it follows
    /// the run to its end however soon that comes, never taking it for a finished run to replay.
    FollowFromStart,
}

/// How a view ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ending {
    /// A replay read everything recorded.
    Replayed,
    /// The run finished (its `summary.json` appeared) with this outcome.
    Finished(String),
    /// The launch process is gone without a summary.
    Vanished,
    /// Stopped by the user.
    Interrupted,
}

/// What a view did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Report {
    /// The run id, from the run's header.
    pub run_id: String,
    /// Rounds recorded when the view attached (the state it started from).
    pub attached_at_round: u64,
    /// Rounds shown in all.
    pub rounds: u64,
    /// Whether the run was still going when the view attached.
    pub attached_live: bool,
    /// Recorded camera frame pairs shown (`frames.jsonl`).
    pub camera_frames: u64,
    /// How it ended.
    pub ending: Ending,
}

fn mtime(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// A `summary.json` written by this run (not one left by an earlier run in the same folder).
fn fresh_summary(dir: &Path, header_time: Option<SystemTime>) -> Option<serde_json::Value> {
    let path = dir.join("summary.json");
    let t = mtime(&path)?;
    if header_time.is_some_and(|h| t < h) {
        return None;
    }
    let text = std::fs::read_to_string(&path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Whether process `pid` exists.
pub fn process_alive(pid: u32) -> bool {
    let Ok(pid) = i32::try_from(pid) else {
        return false;
    };
    match nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid), None) {
        Ok(()) => true,
        Err(nix::errno::Errno::EPERM) => true,
        Err(_) => false,
    }
}

/// The run in `dir` is still going: its header names a live launch process and it has no
/// summary of its own yet.
pub fn is_running(dir: &Path) -> bool {
    let Ok(h) = RunHeader::read(dir) else {
        return false;
    };
    h.pid.is_some_and(process_alive) && fresh_summary(dir, mtime(&dir.join(HEADER_FILE))).is_none()
}

fn end_events(summary: &serde_json::Value) -> (String, Vec<Event>) {
    let outcome = summary["outcome"].as_str().unwrap_or("unknown").to_owned();
    let message = summary["message"].as_str().unwrap_or("").to_owned();
    let level = match outcome.as_str() {
        "converged" | "rounds-done" => Level::Info,
        "not-converged" | "interrupted" | "unsafe" | "held" | "diverged" => Level::Warn,
        _ => Level::Error,
    };
    let mut text = format!("run ended: {outcome}: {message}");
    if let Some(rps) = summary["rounds_per_second"].as_f64() {
        text.push_str(&format!(
            " ({} rounds, {rps:.0} rounds/s)",
            summary["rounds"].as_u64().unwrap_or(0)
        ));
    }
    (outcome, vec![Event { level, text }])
}

/// Shows the run in `dir` on `sink`. `interrupt` ends a follow early.
pub fn drive(
    dir: &Path,
    sink: &mut dyn FrameSink,
    mode: Mode,
    interrupt: &AtomicBool,
    mut on_attach: impl FnMut(&Report),
) -> Result<Report, ViewError> {
    let header_path = dir.join(HEADER_FILE);
    // A viewer that has to wait for the header follows the run from its start, however soon the
    // run ends: it must not take a short run that ended while it set up for a replay.
    let mode = match mode {
        Mode::Follow if !header_path.exists() => Mode::FollowFromStart,
        m => m,
    };
    let header = match mode {
        Mode::Replay => RunHeader::read(dir)?,
        Mode::Follow | Mode::FollowFromStart => {
            wait_for_header(dir, Duration::from_secs(30), interrupt)?
        }
    };
    let header_time = mtime(&header_path);
    let mut reader = RoundsReader::new(dir);
    let mut state = WorldState::new(header);
    let initial = state.initial_frame();
    sink.start(&state, &initial)?;
    let run_id = state.header().run_id.clone();
    let live = match mode {
        Mode::Replay => false,
        Mode::Follow => is_running(dir),
        Mode::FollowFromStart => true,
    };
    // A following viewer may start before the run truncates a `rounds.jsonl` left by an earlier
    // run in the same folder: wait until the file is this run's.
    if live {
        while mtime(reader.path()).is_none_or(|t| header_time.is_some_and(|h| t < h))
            && is_running(dir)
            && !interrupt.load(Ordering::Relaxed)
        {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let mut frames = FramesReader::new(dir);
    let mut camera_frames = 0u64;
    let mut apply = |reader: &mut RoundsReader, state: &mut WorldState| -> Result<u64, ViewError> {
        let recs = reader.poll()?;
        for r in &recs {
            let frame = state.apply(r);
            sink.round(state, &frame)?;
        }
        for f in frames.poll()? {
            sink.camera(dir, &f)?;
            camera_frames += 1;
        }
        sink.flush()?;
        Ok(recs.len() as u64)
    };
    apply(&mut reader, &mut state)?;
    let mut report = Report {
        run_id,
        attached_at_round: state.round(),
        rounds: state.round(),
        attached_live: live,
        camera_frames: 0,
        ending: Ending::Replayed,
    };
    on_attach(&report);
    let ending = if !live {
        Ending::Replayed
    } else {
        loop {
            if apply(&mut reader, &mut state)? > 0 {
                continue;
            }
            if interrupt.load(Ordering::Relaxed) {
                break Ending::Interrupted;
            }
            if let Some(s) = fresh_summary(dir, header_time) {
                // The summary is written after the last round: read what is left.
                apply(&mut reader, &mut state)?;
                let (outcome, _) = end_events(&s);
                break Ending::Finished(outcome);
            }
            if !state.header().pid.is_some_and(process_alive) {
                apply(&mut reader, &mut state)?;
                break Ending::Vanished;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let mut events = Vec::new();
    if reader.pending_bytes() > 0 {
        events.push(Event {
            level: Level::Warn,
            text: format!(
                "{}: the last {} bytes are an incomplete line (the run was cut off); not shown",
                reader.path().display(),
                reader.pending_bytes()
            ),
        });
    }
    match &ending {
        Ending::Vanished => events.push(Event {
            level: Level::Error,
            text: format!(
                "the launch process {} is gone without writing summary.json (killed?) after round {}",
                state.header().pid.unwrap_or(0),
                state.round()
            ),
        }),
        Ending::Interrupted => events.push(Event {
            level: Level::Info,
            text: format!("viewer stopped at round {}", state.round()),
        }),
        Ending::Replayed | Ending::Finished(_) => {
            if let Some(s) = fresh_summary(dir, header_time) {
                events.extend(end_events(&s).1);
            } else if ending == Ending::Replayed {
                events.push(Event {
                    level: Level::Warn,
                    text: format!(
                        "no summary.json: the run was still going or was cut off after round {}",
                        state.round()
                    ),
                });
            }
        }
    }
    report.camera_frames = camera_frames;
    sink.end(state.round(), &events)?;
    report.rounds = state.round();
    report.ending = ending;
    Ok(report)
}

/// The run's header, waiting up to `timeout` for a launch that has not written it yet
/// (`interrupt` gives up early).
pub fn wait_for_header(
    dir: &Path,
    timeout: Duration,
    interrupt: &AtomicBool,
) -> Result<RunHeader, ViewError> {
    let start = Instant::now();
    loop {
        match RunHeader::read(dir) {
            Ok(h) => return Ok(h),
            Err(HeaderError::NotARun { .. }) if start.elapsed() < timeout => {}
            Err(HeaderError::NotARun { .. }) => {
                return Err(ViewError::NoHeader {
                    dir: dir.to_path_buf(),
                    waited: timeout,
                });
            }
            Err(e) => return Err(e.into()),
        }
        if interrupt.load(Ordering::Relaxed) {
            return Err(ViewError::NoHeader {
                dir: dir.to_path_buf(),
                waited: start.elapsed(),
            });
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The running swarms under `runs_dir` (folders whose header names a live launch process and
/// that have no summary yet), newest first.
pub fn running_swarms(runs_dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(runs_dir) else {
        return Vec::new();
    };
    let mut found: Vec<(SystemTime, PathBuf)> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| is_running(p))
        .map(|p| {
            (
                mtime(&p.join(HEADER_FILE)).unwrap_or(SystemTime::UNIX_EPOCH),
                p,
            )
        })
        .collect();
    found.sort_by_key(|f| std::cmp::Reverse(f.0));
    found.into_iter().map(|(_, p)| p).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default)]
    struct Collect {
        rounds: Vec<u64>,
        started: bool,
        end_events: Vec<Event>,
    }

    impl FrameSink for Collect {
        fn start(&mut self, _: &WorldState, initial: &Frame) -> Result<(), SinkError> {
            assert_eq!(initial.round, 0);
            self.started = true;
            Ok(())
        }
        fn round(&mut self, _: &WorldState, frame: &Frame) -> Result<(), SinkError> {
            self.rounds.push(frame.round);
            Ok(())
        }
        fn end(&mut self, _: u64, events: &[Event]) -> Result<(), SinkError> {
            self.end_events = events.to_vec();
            Ok(())
        }
    }

    #[test]
    fn a_replay_of_a_folder_without_rounds_shows_only_the_initial_state() {
        let dir = tempfile::tempdir().expect("tempdir");
        let s = swarm_scenario::Scenario::default_embedded().expect("scenario");
        RunHeader::from_scenario(&s, "r", u32::MAX)
            .write(dir.path())
            .expect("header");
        let mut sink = Collect::default();
        let stop = AtomicBool::new(false);
        let r = drive(dir.path(), &mut sink, Mode::Replay, &stop, |_| {}).expect("drive");
        assert!(sink.started);
        assert!(sink.rounds.is_empty());
        assert_eq!(r.rounds, 0);
        assert!(!r.attached_live);
        assert!(sink.end_events[0].text.contains("no summary.json"));
    }

    #[test]
    fn only_runs_with_a_live_launch_process_and_no_summary_are_running() {
        let runs = tempfile::tempdir().expect("tempdir");
        let s = swarm_scenario::Scenario::default_embedded().expect("scenario");
        let (dead, alive) = (runs.path().join("dead"), runs.path().join("alive"));
        // No process has pid i32::MAX on Linux (pid_max is at most 2^22).
        RunHeader::from_scenario(&s, "dead", i32::MAX as u32)
            .write(&dead)
            .expect("header");
        RunHeader::from_scenario(&s, "alive", std::process::id())
            .write(&alive)
            .expect("header");
        assert!(!is_running(&dead));
        assert!(is_running(&alive));
        assert_eq!(running_swarms(runs.path()), vec![alive.clone()]);
        std::fs::write(alive.join("summary.json"), r#"{"outcome": "converged"}"#).expect("write");
        assert!(!is_running(&alive));
    }
}
