//! The whole study: every (environment, fog) group sampled in parallel into its own CSV, then
//! read back, the contracts inferred, `summary.json` and the figures written.

use super::data::{self, ReadCsvError, Row, RowWriter, WriteCsvError};
use super::infer::{self, GroupSummary, SafetySpec};
use super::matches::{self, MatchTile, TileOutcome};
use super::plots;
use super::sample::{self, Group, GroupSpec, SampleError};
use crate::plot::PlotError;
use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;
use vision::{Camera, Environment, PipelineOptions};

/// What to sample and how.
#[derive(Debug, Clone, Serialize)]
pub struct StudyConfig {
    /// Environments (grid rows of the figures).
    #[serde(serialize_with = "env_names")]
    pub envs: Vec<Environment>,
    /// Fog densities per metre (grid columns of the figures).
    pub fogs: Vec<f64>,
    /// Samples of the first group (first environment, first fog level).
    pub samples: u64,
    /// Samples of every other group.
    pub other_samples: u64,
    /// Inner radius of the annulus, metres.
    pub r_min: f64,
    /// Outer radius, metres.
    pub r_max: f64,
    /// Altitude of both drones above the datum, metres.
    pub altitude: f64,
    /// Seed of positions and scenes.
    pub seed: u64,
    /// Coverages `p` (the first is drawn solid, the second dashed).
    pub coverages: Vec<f64>,
    /// Safe set and target for Remark 1.
    pub safety: SafetySpec,
    /// The downward camera of both drones.
    #[serde(skip)]
    pub camera: Camera,
    /// Detector, matcher and model of the vision pipeline.
    pub options: PipelineOptions,
    /// Folder of the CSVs, the figures and `summary.json`.
    pub out: PathBuf,
}

fn env_names<S: serde::Serializer>(envs: &[Environment], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(envs.iter().map(|e| e.to_string()))
}

impl StudyConfig {
    /// Samples of group `(env index, fog index)`.
    pub fn group_samples(&self, env: usize, fog: usize) -> u64 {
        if env == 0 && fog == 0 {
            self.samples
        } else {
            self.other_samples
        }
    }

    /// Total samples of the study.
    pub fn total_samples(&self) -> u64 {
        (0..self.envs.len())
            .flat_map(|e| (0..self.fogs.len()).map(move |f| (e, f)))
            .map(|(e, f)| self.group_samples(e, f))
            .sum()
    }

    fn spec(&self, fog: f64) -> GroupSpec {
        GroupSpec {
            camera: self.camera,
            fog,
            options: self.options.clone(),
            seed: self.seed,
            altitude: self.altitude,
            r_min: self.r_min,
            r_max: self.r_max,
        }
    }
}

/// The CSV of one group inside `out`.
pub fn csv_path(out: &Path, env: &str, fog: f64) -> PathBuf {
    out.join(format!("samples-{env}-fog{fog}.csv"))
}

/// Why the study stopped: a group could not be sampled, or an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// Sampling failed.
    #[error(transparent)]
    Sample(#[from] SampleError),
    /// Writing a CSV failed.
    #[error(transparent)]
    Write(#[from] WriteCsvError),
    /// Reading a CSV back failed.
    #[error(transparent)]
    Read(#[from] ReadCsvError),
    /// A figure failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Vision could not draw the matches of a Fig. 5 tile.
    #[error("cannot draw the matches of {env} at fog {fog}")]
    Draw {
        /// The tile's environment.
        env: String,
        /// The tile's fog density.
        fog: f64,
        /// What vision could not draw.
        #[source]
        source: vision::DrawError,
    },
    /// A file or folder could not be written.
    #[error("cannot write {path}")]
    Io {
        /// The output folder that could not be created, or `summary.json`.
        path: PathBuf,
        /// Why creating, encoding or writing it failed.
        #[source]
        source: std::io::Error,
    },
    /// A worker panicked while holding the CSV writer.
    #[error("the CSV writer of {path} was poisoned by a panicking worker")]
    Poisoned {
        /// The CSV being written.
        path: PathBuf,
    },
    /// A CSV holds rows of another group or seed.
    #[error("{path}, line {line}: row is for {found}, expected {expected}")]
    ForeignRow {
        /// The group's samples CSV read back.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What the row says.
        found: String,
        /// What the file name and options say.
        expected: String,
    },
}

/// How one group's sampling went.
#[derive(Debug, Clone, Serialize)]
pub struct GroupRun {
    /// The group's environment.
    pub env: String,
    /// The group's fog density.
    pub fog: f64,
    /// Rows written.
    pub rows: u64,
    /// Wall time, seconds.
    pub wall_seconds: f64,
    /// `rows / wall_seconds`.
    pub samples_per_second: f64,
    /// Threads used.
    pub threads: usize,
}

/// Samples every group into its CSV (each row on disk as soon as it is finished).
pub fn sample_all(
    config: &StudyConfig,
    progress: &ProgressBar,
) -> Result<Vec<GroupRun>, StudyError> {
    std::fs::create_dir_all(&config.out).map_err(|source| StudyError::Io {
        path: config.out.clone(),
        source,
    })?;
    let mut runs = Vec::new();
    for (ei, env) in config.envs.iter().enumerate() {
        let renderer = sample::renderer(env, config.seed)?;
        for (fi, &fog) in config.fogs.iter().enumerate() {
            let n = config.group_samples(ei, fi);
            let group = Group::new(&renderer, &config.spec(fog))?;
            let path = csv_path(&config.out, env.name(), fog);
            let writer = Mutex::new(RowWriter::create(&path)?);
            progress.set_message(format!("{} fog {fog}", env.name()));
            let start = Instant::now();
            (0..n)
                .into_par_iter()
                .try_for_each(|i| -> Result<(), StudyError> {
                    let row = group.sample(i)?;
                    writer
                        .lock()
                        .map_err(|_| StudyError::Poisoned { path: path.clone() })?
                        .write(&row)?;
                    progress.inc(1);
                    Ok(())
                })?;
            let wall = start.elapsed().as_secs_f64();
            let rows = writer
                .into_inner()
                .map_err(|_| StudyError::Poisoned { path: path.clone() })?
                .rows();
            tracing::info!(
                env = env.name(),
                fog,
                rows,
                wall_seconds = wall,
                "group sampled"
            );
            runs.push(GroupRun {
                env: env.name().to_string(),
                fog,
                rows,
                wall_seconds: wall,
                samples_per_second: if wall > 0.0 { rows as f64 / wall } else { 0.0 },
                threads: rayon::current_num_threads(),
            });
        }
    }
    Ok(runs)
}

/// The fog levels Fig. 5 shows: all when there are at most four, else four spread over them.
pub fn fig5_fogs(fogs: &[f64]) -> Vec<f64> {
    if fogs.len() <= 4 {
        return fogs.to_vec();
    }
    let last = fogs.len() - 1;
    let mut idx: Vec<usize> = (0..4).map(|k| (k * last).div_ceil(3)).collect();
    idx.dedup();
    idx.into_iter().map(|i| fogs[i]).collect()
}

/// Renders and estimates the fixed Fig. 5 position for every environment and shown fog level.
pub fn match_tiles(config: &StudyConfig) -> Result<Vec<MatchTile>, StudyError> {
    let (r, theta) = (6.0f64, 30f64.to_radians());
    let mut tiles = Vec::new();
    for env in &config.envs {
        let renderer = sample::renderer(env, config.seed)?;
        for fog in fig5_fogs(&config.fogs) {
            let group = Group::new(&renderer, &config.spec(fog))?;
            let (cur, est) = group.estimate_at(0, r * theta.cos(), r * theta.sin())?;
            let pred = group.pred_frame();
            let draw_err = |source| StudyError::Draw {
                env: env.name().to_string(),
                fog,
                source,
            };
            let (composite, outcome) = match est {
                Ok(e) => (
                    vision::draw_matches(pred.view(), cur.view(), &e).map_err(draw_err)?,
                    TileOutcome::Estimated {
                        matches: e.diagnostics.matches,
                        inliers: e.diagnostics.inliers,
                        r_hat: e.r,
                    },
                ),
                Err(e) => (
                    matches::side_by_side(pred, &cur).ok_or(draw_err(
                        vision::DrawError::Heights {
                            pred: pred.height(),
                            cur: cur.height(),
                        },
                    ))?,
                    TileOutcome::Failed {
                        reason: e.to_string(),
                    },
                ),
            };
            tiles.push(MatchTile {
                env: env.name().to_string(),
                fog,
                composite,
                outcome,
            });
        }
    }
    Ok(tiles)
}

/// One group's result in `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct GroupReport {
    /// The group's samples CSV, `samples-{env}-fog{fog}.csv` in the output folder.
    pub csv: PathBuf,
    /// The contracts inferred from them.
    #[serde(flatten)]
    pub summary: GroupSummary,
    /// How its sampling went (absent when only re-plotted).
    pub run: Option<GroupRun>,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct StudyReport {
    /// What was sampled and how.
    pub config: StudyConfig,
    /// One entry per group, environments then fog levels in order.
    pub groups: Vec<GroupReport>,
    /// Figures written.
    pub figures: Vec<PathBuf>,
}

fn read_group(
    config: &StudyConfig,
    env: &str,
    fog: f64,
) -> Result<(PathBuf, Vec<Row>), StudyError> {
    let path = csv_path(&config.out, env, fog);
    let rows = data::read_rows(&path)?;
    for (i, r) in rows.iter().enumerate() {
        if r.env != env || r.fog != fog || r.seed != config.seed {
            return Err(StudyError::ForeignRow {
                path: path.clone(),
                line: i + 2,
                found: format!("{} fog {} seed {}", r.env, r.fog, r.seed),
                expected: format!("{env} fog {fog} seed {}", config.seed),
            });
        }
    }
    Ok((path, rows))
}

/// Reads every group's CSV back, infers the contracts, writes the figures and `summary.json`.
pub fn analyse(
    config: &StudyConfig,
    runs: &[GroupRun],
    tiles: &[MatchTile],
) -> Result<StudyReport, StudyError> {
    let mut groups = Vec::new();
    let mut all_rows = Vec::new();
    for env in &config.envs {
        for &fog in &config.fogs {
            let (csv, rows) = read_group(config, env.name(), fog)?;
            let summary =
                infer::summarize(env.name(), fog, &rows, &config.coverages, &config.safety);
            let run = runs
                .iter()
                .find(|r| r.env == env.name() && r.fog == fog)
                .cloned();
            groups.push(GroupReport { csv, summary, run });
            all_rows.push(rows);
        }
    }
    let mut figures = Vec::new();
    let envs: Vec<String> = config.envs.iter().map(|e| e.name().to_string()).collect();
    let r_range = (config.r_min, config.r_max);
    // Fig. 4: one per environment, at its first fog level.
    for (ei, env) in envs.iter().enumerate() {
        let gi = ei * config.fogs.len();
        let (g, rows) = (&groups[gi], &all_rows[gi]);
        let base = config
            .out
            .join(format!("calib-fig4-{env}-fog{}", config.fogs[0]));
        match plots::fig4(
            &base,
            &plots::Fig4 {
                rows,
                summary: &g.summary,
                r_range,
            },
        ) {
            Ok(f) => figures.extend(f),
            Err(PlotError::NoData { figure, reason }) => {
                tracing::warn!(figure, reason, "figure skipped");
            }
            Err(e) => return Err(e.into()),
        }
    }
    let fig6 = plots::Fig6 {
        groups: groups
            .iter()
            .zip(&all_rows)
            .map(|(g, r)| (r.as_slice(), &g.summary))
            .collect(),
        envs: envs.clone(),
        fogs: config.fogs.clone(),
        r_range,
    };
    figures.extend(plots::fig6(&config.out.join("calib-fig6-fog"), &fig6)?);
    let summaries: Vec<GroupSummary> = groups.iter().map(|g| g.summary.clone()).collect();
    match plots::fig7(
        &config.out.join("calib-fig7-a-vs-fog"),
        &plots::Fig7 {
            groups: &summaries,
            envs: envs.clone(),
        },
    ) {
        Ok(f) => figures.extend(f),
        Err(PlotError::NoData { figure, reason }) => {
            tracing::warn!(figure, reason, "figure skipped");
        }
        Err(e) => return Err(e.into()),
    }
    if !tiles.is_empty() {
        figures.push(matches::fig5(
            &config.out.join("calib-fig5-matches"),
            tiles,
            &envs,
            &fig5_fogs(&config.fogs),
        )?);
    }
    let report = StudyReport {
        config: config.clone(),
        groups,
        figures,
    };
    let path = config.out.join("summary.json");
    let text = serde_json::to_string_pretty(&report).map_err(|e| StudyError::Io {
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    std::fs::write(&path, text).map_err(|source| StudyError::Io { path, source })?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fig5_shows_four_spread_fog_levels_including_both_ends() {
        let f = [0.0, 0.0125, 0.025, 0.0375, 0.05];
        assert_eq!(fig5_fogs(&f), vec![0.0, 0.025, 0.0375, 0.05]);
        assert_eq!(fig5_fogs(&f[..3]), f[..3].to_vec());
    }

    #[test]
    fn csv_names_carry_environment_and_fog() {
        let p = csv_path(Path::new("/o"), "karst", 0.0125);
        assert_eq!(p, PathBuf::from("/o/samples-karst-fog0.0125.csv"));
    }
}
