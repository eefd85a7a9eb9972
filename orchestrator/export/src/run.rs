//! Reading a run folder for an export: its header (`view-header.json`, or the scenario in
//! `summary.json`), every round of `rounds.jsonl` (lock-step rounds, or `async` updates in the
//! order their motions ended) with the absolute positions after it, and `frames.jsonl`.

use crate::ExportError;
use std::path::{Path, PathBuf};
use swarm_viewer::frames::{FrameRec, FramesReader};
use swarm_viewer::header::RunHeader;
use swarm_viewer::rounds::{RoundLine, RoundsReader};
use swarm_viewer::state::WorldState;

/// One round as exported: the line, when it started and every agent's position after it.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The line of `rounds.jsonl` (an `async` update numbered in file order).
    pub line: RoundLine,
    /// Simulated seconds at the round's start (the previous round's end; 0 for the first).
    pub start_s: f64,
    /// Absolute true positions of agents `0..=N` after the round (the leader at the origin,
    /// as the launch's world has it).
    pub positions: Vec<[f64; 2]>,
}

/// A run folder, read whole.
#[derive(Debug, Clone)]
pub struct Run {
    /// The folder.
    pub dir: PathBuf,
    /// Its header.
    pub header: RunHeader,
    /// Absolute initial positions, agents `0..=N`.
    pub initial: Vec<[f64; 2]>,
    /// Absolute target positions, agents `0..=N`.
    pub targets: Vec<[f64; 2]>,
    /// Every complete round, in file order.
    pub steps: Vec<Step>,
    /// The recorded camera frame pairs (`vision` runs that kept frames).
    pub frames: Vec<FrameRec>,
    /// Bytes of an incomplete last line of `rounds.jsonl` (a killed run), not exported.
    pub incomplete_bytes: usize,
}

impl Run {
    /// Reads the run in `dir`.
    pub fn read(dir: &Path) -> Result<Self, ExportError> {
        if !dir.is_dir() {
            return Err(ExportError::NoRun {
                dir: dir.to_path_buf(),
            });
        }
        let header = RunHeader::read(dir)?;
        let mut reader = RoundsReader::new(dir);
        if !reader.path().exists() {
            return Err(ExportError::NoRounds {
                path: reader.path().to_path_buf(),
            });
        }
        let lines = reader.poll()?;
        let mut state = WorldState::new(header.clone());
        let initial = state.positions();
        let targets = state.targets();
        let mut start_s = 0.0;
        let steps = lines
            .into_iter()
            .map(|line| {
                let frame = state.apply(&line);
                let step = Step {
                    start_s,
                    positions: frame.positions,
                    line,
                };
                start_s = step.line.record.sim_time_s;
                step
            })
            .collect();
        let frames = FramesReader::new(dir).poll()?;
        Ok(Self {
            dir: dir.to_path_buf(),
            header,
            initial,
            targets,
            steps,
            frames,
            incomplete_bytes: reader.pending_bytes(),
        })
    }

    /// The simulated start of round `round` (for its camera frames), if it was recorded.
    pub fn start_of(&self, round: u64) -> Option<f64> {
        // Rounds are consecutive from 1 (the reader checks it).
        let i = usize::try_from(round.checked_sub(1)?).ok()?;
        self.steps.get(i).map(|s| s.start_s)
    }
}
