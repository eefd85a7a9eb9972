//! The tilt study (`swarm calibrate --tilt 0,1,2,5`): how the camera attitude of a drone
//! without a gimbal grows the estimate's error and the inferred contract, and what de-rotating
//! by the IMU's attitude ([`vision::PipelineOptions::use_attitude`]) gains back.
//!
//! Per tilt level `σ` (degrees) every sample places the follower as the fog study does
//! ([`super::sample::position`], same seed, same positions) and draws both drones' roll and
//! pitch independently from `N(0, σ)` ([`vision::Attitude::gaussian`], from a stream of its own:
//! [`attitude_seed`]). Both frames are rendered tilted, the features detected once, and the
//! pipeline estimates twice: `level` (the attitudes ignored, as before) and `imu` (the matched
//! points de-rotated by the true attitudes). Each (tilt, mode) is one CSV of
//! [`Row`]s (`tilt-samples-{env}-fog{fog}-tilt{σ}-{mode}.csv`), the attitudes one CSV per tilt
//! (`tilt-attitudes-…-tilt{σ}.csv`); the contracts are inferred as for the fog groups and
//! written as `tilt-table.csv`, `tilt-table.md` and the figure `calib-fig6-tilt.png`.

use super::data::{Row, RowWriter, WriteCsvError};
use super::infer::{self, GroupSummary, SafetySpec};
use super::plots;
use super::sample::{self, SampleError};
use crate::plot::PlotError;
use controller::trial_seed;
use indicatif::ProgressBar;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vision::{
    Attitude, Attitudes, Camera, Environment, EstimateError, Headings, Pipeline, PipelineOptions,
    Pose, RelativeEstimate, Weather,
};

/// What the tilt study samples.
#[derive(Debug, Clone, Serialize)]
pub struct TiltConfig {
    /// The environment (the fog study's first).
    #[serde(serialize_with = "env_name")]
    pub env: Environment,
    /// The fog level (the fog study's first).
    pub fog: f64,
    /// Tilt levels: the standard deviation of each drone's roll and pitch, degrees.
    pub tilts_deg: Vec<f64>,
    /// Samples per tilt level.
    pub samples: u64,
    /// Inner radius of the annulus, metres.
    pub r_min: f64,
    /// Outer radius, metres.
    pub r_max: f64,
    /// Altitude of both drones, metres.
    pub altitude: f64,
    /// Seed of positions, scene and attitudes.
    pub seed: u64,
    /// Coverages `p`.
    pub coverages: Vec<f64>,
    /// Safe set and target for Remark 1.
    pub safety: SafetySpec,
    /// The downward camera of both drones.
    #[serde(skip)]
    pub camera: Camera,
    /// Detector, matcher, model (`use_attitude` is set per mode).
    pub options: PipelineOptions,
    /// Output folder.
    pub out: PathBuf,
}

fn env_name<S: serde::Serializer>(env: &Environment, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(env.name())
}

/// How the pipeline treats the tilt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The attitudes are ignored: both cameras taken as level (the pipeline before tilts).
    Level,
    /// The matched points are de-rotated by the true attitudes (an exact IMU).
    Imu,
}

impl Mode {
    /// Both, in table order.
    pub const ALL: [Mode; 2] = [Mode::Level, Mode::Imu];

    /// The name in file names and tables.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Level => "level",
            Mode::Imu => "imu",
        }
    }
}

/// The seed of the attitude stream of sample `index`: apart from the position's
/// ([`sample::position`] uses `trial_seed(seed, index)`), so positions do not depend on tilts.
pub fn attitude_seed(seed: u64, index: u64) -> u64 {
    trial_seed(seed ^ 0x7417_A771_7D5E_ED00, index as usize)
}

/// The attitudes of sample `index` at tilt level `sigma_deg`: predecessor's, then follower's.
pub fn attitudes(seed: u64, index: u64, sigma_deg: f64) -> Attitudes {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(attitude_seed(seed, index));
    let pred = Attitude::gaussian(sigma_deg, &mut rng);
    let cur = Attitude::gaussian(sigma_deg, &mut rng);
    Attitudes { pred, cur }
}

/// Why the tilt study stopped.
#[derive(Debug, thiserror::Error)]
pub enum TiltError {
    /// Rendering or the pipeline's set-up failed.
    #[error(transparent)]
    Sample(#[from] SampleError),
    /// A CSV could not be written.
    #[error(transparent)]
    Write(#[from] WriteCsvError),
    /// The figure failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// A table or the attitudes CSV could not be written.
    #[error("cannot write {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// One (tilt, mode) group's inferred contracts.
#[derive(Debug, Clone, Serialize)]
pub struct TiltGroup {
    /// Tilt level, degrees.
    pub tilt_deg: f64,
    /// Level or de-rotated.
    pub mode: Mode,
    /// Its samples CSV.
    pub csv: PathBuf,
    /// Mean distance error `|ŷ - y|` of the estimated samples, metres.
    pub mean_error_m: Option<f64>,
    /// The contracts (as for a fog group; `fog` is the study's fog).
    pub summary: GroupSummary,
}

/// What the tilt study wrote.
#[derive(Debug, Clone, Serialize)]
pub struct TiltReport {
    /// What was sampled.
    pub config: TiltConfig,
    /// Tilt levels in order, `level` then `imu` for each.
    pub groups: Vec<TiltGroup>,
    /// The table as CSV, as Markdown, and the figure (PNG, SVG).
    pub files: Vec<PathBuf>,
    /// Wall time of the sampling, seconds.
    pub wall_seconds: f64,
}

/// The samples CSV of a (tilt, mode) group.
pub fn csv_path(out: &Path, env: &str, fog: f64, tilt: f64, mode: Mode) -> PathBuf {
    out.join(format!(
        "tilt-samples-{env}-fog{fog}-tilt{tilt}-{}.csv",
        mode.name()
    ))
}

fn row(
    config: &TiltConfig,
    index: u64,
    (r, theta): (f64, f64),
    est: &Result<RelativeEstimate, EstimateError>,
    millis: f64,
) -> Row {
    let mut row = sample::estimate_row(
        sample::SampleAt {
            index,
            env: config.env.name(),
            fog: config.fog,
            seed: config.seed,
            altitude: config.altitude,
            r,
            theta,
        },
        est,
    );
    row.millis = millis;
    row
}

/// One sample at tilt `sigma`: both estimates (level, imu) and the attitudes.
fn sample_one(
    config: &TiltConfig,
    renderer: &vision::Renderer,
    pipelines: &mut [Pipeline; 2],
    index: u64,
    sigma: f64,
) -> Result<([Row; 2], Attitudes), SampleError> {
    let start = Instant::now();
    let (r, theta) = sample::position(config.seed, index, config.r_min, config.r_max);
    let (x, y) = (r * theta.cos(), r * theta.sin());
    let att = attitudes(config.seed, index, sigma);
    let weather = Weather::with_fog(config.fog);
    let render = |which, pose: &Pose, a: &Attitude| {
        renderer
            .render_tilted(&config.camera, pose, a, &weather)
            .map_err(|source| SampleError::Render {
                which,
                index,
                env: config.env.name().to_string(),
                fog: config.fog,
                x: pose.x,
                y: pose.y,
                source: Box::new(source),
            })
    };
    let pred_pose = Pose::new(0.0, 0.0, config.altitude, 0.0);
    let pred = render("predecessor", &pred_pose, &att.pred)?;
    let cur = render("follower", &Pose::new(x, y, config.altitude, 0.0), &att.cur)?;
    let altitude = renderer.altitude_above_ground(&config.camera, &pred_pose);
    let features = |p: &mut Pipeline, img: &vision::Image| {
        p.features(img.view())
            .map_err(|e| SampleError::Pipeline(Box::new(e)))
    };
    let fa = features(&mut pipelines[0], &pred)?;
    let fb = features(&mut pipelines[0], &cur)?;
    let shared = start.elapsed().as_secs_f64() * 1e3;
    let mut rows = Vec::with_capacity(2);
    for p in pipelines.iter_mut() {
        let t = Instant::now();
        let est =
            p.estimate_with_attitudes(&fa, &fb, &config.camera, altitude, Headings::same(0.0), att);
        rows.push(row(
            config,
            index,
            (r, theta),
            &est,
            shared + t.elapsed().as_secs_f64() * 1e3,
        ));
    }
    let imu = rows.pop().ok_or(SampleError::Annulus {
        r_min: config.r_min,
        r_max: config.r_max,
    })?;
    let level = rows.pop().ok_or(SampleError::Annulus {
        r_min: config.r_min,
        r_max: config.r_max,
    })?;
    Ok(([level, imu], att))
}

fn write_text(path: &Path, text: &str) -> Result<(), TiltError> {
    std::fs::write(path, text).map_err(|source| TiltError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Samples every tilt level (both modes), infers the contracts, writes the CSVs, the table
/// and the figure.
pub fn run(config: &TiltConfig, progress: &ProgressBar) -> Result<TiltReport, TiltError> {
    std::fs::create_dir_all(&config.out).map_err(|source| TiltError::Io {
        path: config.out.clone(),
        source,
    })?;
    if !(config.r_min.is_finite()
        && config.r_max.is_finite()
        && config.r_min > 0.0
        && config.r_min < config.r_max)
    {
        return Err(SampleError::Annulus {
            r_min: config.r_min,
            r_max: config.r_max,
        }
        .into());
    }
    let renderer = sample::renderer(&config.env, config.seed)?;
    let env = config.env.name();
    let start = Instant::now();
    let mut groups = Vec::new();
    let mut all_rows: Vec<Vec<Row>> = Vec::new();
    for &sigma in &config.tilts_deg {
        progress.set_message(format!("{env} fog {} tilt {sigma}°", config.fog));
        let options = |use_attitude| PipelineOptions {
            use_attitude,
            ..config.options.clone()
        };
        let results: Vec<([Row; 2], Attitudes)> = (0..config.samples)
            .into_par_iter()
            .map_init(
                || None::<[Pipeline; 2]>,
                |slot, i| {
                    let pipelines = match slot {
                        Some(p) => p,
                        None => {
                            let p = |o: PipelineOptions| {
                                Pipeline::new(&o).map_err(|e| SampleError::Pipeline(Box::new(e)))
                            };
                            slot.insert([p(options(false))?, p(options(true))?])
                        }
                    };
                    let out = sample_one(config, &renderer, pipelines, i, sigma);
                    progress.inc(1);
                    out
                },
            )
            .collect::<Result<_, _>>()?;
        let att_path = config.out.join(format!(
            "tilt-attitudes-{env}-fog{}-tilt{sigma}.csv",
            config.fog
        ));
        let mut att_text =
            String::from("index,pred_roll_deg,pred_pitch_deg,cur_roll_deg,cur_pitch_deg\n");
        for (i, (_, a)) in results.iter().enumerate() {
            let _ = writeln!(
                att_text,
                "{i},{},{},{},{}",
                a.pred.roll_rad.to_degrees(),
                a.pred.pitch_rad.to_degrees(),
                a.cur.roll_rad.to_degrees(),
                a.cur.pitch_rad.to_degrees()
            );
        }
        write_text(&att_path, &att_text)?;
        for (m, mode) in Mode::ALL.into_iter().enumerate() {
            let rows: Vec<Row> = results.iter().map(|(r, _)| r[m].clone()).collect();
            let csv = csv_path(&config.out, env, config.fog, sigma, mode);
            let mut w = RowWriter::create(&csv)?;
            for r in &rows {
                w.write(r)?;
            }
            let errors: Vec<f64> = rows
                .iter()
                .filter_map(|r| Some((r.x_hat? - r.x).hypot(r.y_hat? - r.y)))
                .collect();
            let label = format!("{} {sigma}°", mode.name());
            let mut summary =
                infer::summarize(&label, config.fog, &rows, &config.coverages, &config.safety);
            summary.env = label;
            groups.push(TiltGroup {
                tilt_deg: sigma,
                mode,
                csv,
                mean_error_m: (!errors.is_empty())
                    .then(|| errors.iter().sum::<f64>() / errors.len() as f64),
                summary,
            });
            all_rows.push(rows);
        }
    }
    let wall_seconds = start.elapsed().as_secs_f64();
    let mut files = Vec::new();
    let (csv_table, md_table) = tables(&groups);
    for (name, text) in [("tilt-table.csv", csv_table), ("tilt-table.md", md_table)] {
        let path = config.out.join(name);
        write_text(&path, &text)?;
        files.push(path);
    }
    let fig = plots::tilt::FigTilt {
        groups: groups
            .iter()
            .zip(&all_rows)
            .map(|(g, r)| (g.tilt_deg, g.mode.name(), r.as_slice(), &g.summary))
            .collect(),
        tilts: config.tilts_deg.clone(),
        modes: Mode::ALL.iter().map(|m| m.name()).collect(),
        r_range: (config.r_min, config.r_max),
        env: env.to_string(),
        fog: config.fog,
    };
    files.extend(plots::tilt::fig_tilt(
        &config.out.join("calib-fig6-tilt"),
        &fig,
    )?);
    let report = TiltReport {
        config: config.clone(),
        groups,
        files,
        wall_seconds,
    };
    let path = config.out.join("tilt-summary.json");
    let text = serde_json::to_string_pretty(&report).map_err(|e| TiltError::Io {
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    write_text(&path, &text)?;
    Ok(report)
}

/// The contract per (tilt, mode) at the first coverage (and the second's `a_p`), as CSV and as
/// a Markdown table.
pub fn tables(groups: &[TiltGroup]) -> (String, String) {
    let mut csv = String::from(
        "tilt_deg,mode,samples,failed,mean_error_m,median_abs_log_r_error,p,a_p,theta_b_p_deg,m_p,pc_held,s0_nonempty,p2,a_p2\n",
    );
    let mut md = String::from(
        "| tilt σ (°) | pipeline | samples | failed | mean error (m) | median \\|ln r̂/r\\| | a_p | θ_b,p (°) | M_p | PC held | S_0 (Remark 1) | a_p (2nd p) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let opt = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
    for g in groups {
        let s = &g.summary;
        let c = s.contracts.first();
        let c2 = s.contracts.get(1);
        let m = c
            .and_then(|c| c.m_p)
            .map_or("-".to_string(), |m| m.to_string());
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            g.tilt_deg,
            g.mode.name(),
            s.samples,
            s.failed,
            opt(g.mean_error_m, 4),
            opt(s.median_abs_log_error, 5),
            c.map_or("-".into(), |c| c.p.to_string()),
            opt(c.map(|c| c.a_p), 4),
            opt(c.map(|c| c.theta_b_p_deg), 3),
            m,
            opt(c.map(|c| c.pc_holds_all), 4),
            c.map_or("-".into(), |c| c.remark1.s0_nonempty.to_string()),
            c2.map_or("-".into(), |c| c.p.to_string()),
            opt(c2.map(|c| c.a_p), 4),
        );
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            g.tilt_deg,
            match g.mode {
                Mode::Level => "level",
                Mode::Imu => "IMU de-rotated",
            },
            s.samples,
            s.failed,
            opt(g.mean_error_m, 3),
            opt(s.median_abs_log_error, 4),
            opt(c.map(|c| c.a_p), 3),
            opt(c.map(|c| c.theta_b_p_deg), 2),
            m,
            c.map_or("-".into(), |c| format!("{:.1} %", c.pc_holds_all * 100.0)),
            c.map_or("-", |c| if c.remark1.s0_nonempty {
                "non-empty"
            } else {
                "EMPTY"
            }),
            opt(c2.map(|c| c.a_p), 3),
        );
    }
    (csv, md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zero_tilt_level_draws_level_attitudes_and_others_differ_per_sample() {
        assert_eq!(attitudes(7, 3, 0.0), Attitudes::LEVEL);
        let (a, b) = (attitudes(7, 3, 2.0), attitudes(7, 4, 2.0));
        assert_ne!(a, b);
        assert_ne!(a.pred, a.cur);
        assert_eq!(a, attitudes(7, 3, 2.0));
    }
}
