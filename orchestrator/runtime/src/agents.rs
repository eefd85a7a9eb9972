//! What the agents of a launch are given: the run configuration every agent reads
//! (`agent-config.json`), built from the scenario, and the inputs it needs (the initial
//! relative positions, an empirical perception data set).

use super::config::{
    AgentConfig, ErrorSample, ModelSpec, MoveFrom, PerceptionSpec, SigmaSpec, VisionSpec, Waits,
};
use super::motion::Vec2;
use super::options::LaunchError;
use broker_free_ipc::RunId;
use std::path::Path;
use swarm_scenario::{PerceptionModel, Scenario};

/// The initial relative positions: the given positions, else the initial cells' values.
pub fn initial_relative_positions(s: &Scenario) -> Vec<Vec2> {
    match &s.initial.positions {
        Some(p) => p
            .iter()
            .map(|p| {
                let (x, y) = p.to_cartesian();
                Vec2::new(x, y)
            })
            .collect(),
        None => s
            .initial
            .cells
            .iter()
            .map(|c| {
                let (x, y) = s.quantizer.cartesian(*c);
                Vec2::new(x, y)
            })
            .collect(),
    }
}

/// Reads an empirical perception data set: a CSV with a header naming the columns `r`, `theta`,
/// `r_hat`, `theta_hat` (radians; also accepted: `r_true`, `theta_true`, `r_est`, `theta_est`).
/// An empty, `nan` or `none` estimate means the estimate failed.
pub fn read_empirical(path: &Path) -> Result<Vec<ErrorSample>, LaunchError> {
    let err = |reason: String| LaunchError::Empirical {
        path: path.to_path_buf(),
        reason,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| err(format!("cannot read: {e}")))?;
    let headers = rdr
        .headers()
        .map_err(|e| err(format!("no header line: {e}")))?
        .clone();
    let col = |names: &[&str]| headers.iter().position(|h| names.contains(&h));
    let need = |names: &[&str]| {
        col(names).ok_or_else(|| {
            err(format!(
                "missing column {:?} (header: {:?})",
                names[0],
                headers.iter().collect::<Vec<_>>()
            ))
        })
    };
    let (ci, ct) = (need(&["r", "r_true"])?, need(&["theta", "theta_true"])?);
    let (ch, cth) = (
        need(&["r_hat", "r_est", "r_estimated"])?,
        need(&["theta_hat", "theta_est", "theta_estimated"])?,
    );
    let mut out = Vec::new();
    for (line, rec) in rdr.records().enumerate() {
        let row = line + 2;
        let rec = rec.map_err(|e| err(format!("line {row}: {e}")))?;
        let field = |c: usize| rec.get(c).unwrap_or("");
        let num = |c: usize| -> Result<f64, LaunchError> {
            field(c).parse::<f64>().map_err(|_| {
                err(format!(
                    "line {row}, column {:?}: {:?} is not a number",
                    &headers[c],
                    field(c)
                ))
            })
        };
        let opt = |c: usize| -> Result<Option<f64>, LaunchError> {
            let f = field(c);
            if f.is_empty() || f.eq_ignore_ascii_case("nan") || f.eq_ignore_ascii_case("none") {
                Ok(None)
            } else {
                num(c).map(Some)
            }
        };
        let (r, theta) = (num(ci)?, num(ct)?);
        if !(r.is_finite() && r > 0.0 && theta.is_finite()) {
            return Err(err(format!(
                "line {row}: true value r = {r}, theta = {theta}: expected r > 0 and a finite angle"
            )));
        }
        let est = match (opt(ch)?, opt(cth)?) {
            (Some(rh), Some(th)) if rh.is_finite() && rh > 0.0 && th.is_finite() => Some((rh, th)),
            _ => None,
        };
        out.push(ErrorSample::from_estimate(r, theta, est));
    }
    if out.is_empty() {
        return Err(err("no data rows".into()));
    }
    Ok(out)
}

/// The agents' configuration for a scenario.
pub fn agent_config(
    s: &Scenario,
    run_id: &RunId,
    move_from: MoveFrom,
    followers: u32,
) -> Result<AgentConfig, LaunchError> {
    let p = &s.perception;
    let model = match p.model {
        PerceptionModel::Exact => ModelSpec::Exact,
        PerceptionModel::Contract => ModelSpec::Contract,
        PerceptionModel::Lognormal => ModelSpec::Lognormal {
            sigma_r: SigmaSpec {
                base: p.sigma_r0,
                per_metre: p.sigma_r_slope,
            },
            sigma_theta: SigmaSpec {
                base: p.sigma_theta_deg.to_radians(),
                per_metre: 0.0,
            },
        },
        PerceptionModel::Empirical => {
            let file = p.file.as_ref().ok_or_else(|| LaunchError::Scenario {
                origin: s.origin.clone(),
                reason: "perception.file: the empirical model needs a data set".into(),
            })?;
            ModelSpec::Empirical {
                samples: read_empirical(file)?,
            }
        }
        PerceptionModel::Vision => ModelSpec::Vision(VisionSpec {
            environment: s.environment.kind.clone(),
            seed: s.seed,
            weather: vision::Weather {
                fog: s.environment.fog,
                ..vision::Weather::default()
            },
            camera: vision::Camera::default(),
            pipeline: vision::PipelineOptions {
                use_attitude: s.perception.use_attitude,
                ..vision::PipelineOptions::with_detector(s.perception.detector)
            },
            attitude_sigma_deg: s.swarm.attitude_sigma_deg,
        }),
    };
    let round_ms = s.run.round_timeout_ms.max(1);
    Ok(AgentConfig {
        run_id: run_id.as_str().to_owned(),
        followers,
        seed: s.seed,
        step_radius: s.quantizer.step_radius(),
        sectors: s.quantizer.sectors(),
        omega: s.omega.get(),
        angle_update: s.angle_update,
        targets: s.target_cells(),
        perception: PerceptionSpec {
            model,
            dropout: p.dropout,
        },
        path: s.motion,
        move_from,
        altitude_m: s.swarm.altitude_m,
        // Agents give up on a silent peer after half the round deadline, so their own report
        // (naming what they waited for) reaches the orchestrator before it gives up on the round
        // and the hung agent is the one named.
        waits: Waits {
            peer_ms: (round_ms / 2).max(1),
            ..Waits::default()
        },
        // Set by `launch` (it knows the run folder).
        frames: None,
        asynchronous: (s.run.schedule == controller::Schedule::Async).then_some(
            super::config::AsyncSpec {
                tick_hz: s.run.tick_hz,
                capture_delay_ms: s.perception.delay_ms,
                max_skew_ms: s.run.max_skew_ms,
            },
        ),
        hosted: None,
    })
}
