//! The paper's §IV figures drawn with plotters from the calibration rows (PNG and SVG):
//! Fig. 4 (perceived vs true distance and angle with the 99 % / 90 % contract bounds), Fig. 6
//! (perceived distances and bounds per fog level) and Fig. 7 (inferred `a` against fog).

mod chart;
/// The contract-vs-tilt figure.
pub mod tilt;

use super::data::Row;
use super::infer::GroupSummary;
use crate::plot::PlotError;
use chart::DrawResult;
use chart::*;
use controller::wrap_pm_pi;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::Cross;
use plotters::prelude::*;
use std::f64::consts::{PI, TAU};
use std::path::{Path, PathBuf};

/// The data of Fig. 4 for one group.
#[derive(Debug)]
pub struct Fig4<'a> {
    /// The group's rows.
    pub rows: &'a [Row],
    /// Its inferred contracts.
    pub summary: &'a GroupSummary,
    /// Annulus of the study, metres.
    pub r_range: (f64, f64),
}

impl Figure for Fig4<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        draw_fig4(root, self)
    }
}

fn draw_fig4<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &Fig4<'_>) -> DrawResult {
    let g = d.summary;
    let (r_min, r_max) = d.r_range;
    let est: Vec<&Row> = d.rows.iter().filter(|r| r.r_hat.is_some()).collect();
    let pts_r: Vec<(f64, f64)> = est
        .iter()
        .filter_map(|r| r.r_hat.map(|h| (r.r, h)))
        .collect();
    let pts_t: Vec<(f64, f64)> = est
        .iter()
        .filter_map(|r| r.theta_hat.map(|h| (r.theta, h)))
        .collect();
    let pts_e: Vec<(f64, f64)> = est
        .iter()
        .filter_map(|r| r.theta_hat.map(|h| (r.theta, wrap_pm_pi(h - r.theta))))
        .collect();
    let y_cap = 2.0 * r_max;
    let above = pts_r.iter().filter(|(_, h)| *h > y_cap).count();
    let header = format!(
        "Fig. 4 — {}, fog {}: {} samples, {} failed estimates (not shown){}",
        g.env,
        g.fog,
        g.samples,
        g.failed,
        if above > 0 {
            format!(", {above} estimates above {y_cap} m off the linear panel")
        } else {
            String::new()
        }
    );
    let body = with_header(root, &header, 24)?;
    let areas = body.split_evenly((2, 2));
    let xs_lin = grid(0.0, r_max * 1.02, 400, false);
    let xs_log = grid(r_min * 0.98, r_max * 1.02, 400, true);
    let f = 20;
    panel(
        &areas[0],
        &Panel {
            title: "(a) distance, linear scale".into(),
            x_desc: "true distance r (m)".into(),
            y_desc: "perceived distance (m)".into(),
            x: 0.0..r_max * 1.02,
            y: 0.0..y_cap,
            log: false,
            points: pts_r.clone(),
            lines: radial_lines(g, &xs_lin, true),
            font: f,
        },
    )?;
    let (ylo, yhi) = (r_min / 3.0, r_max * 3.0);
    panel(
        &areas[1],
        &Panel {
            title: "(b) distance, log scale".into(),
            x_desc: "true distance r (m, log)".into(),
            y_desc: "perceived distance (m, log)".into(),
            x: r_min * 0.98..r_max * 1.02,
            y: ylo..yhi,
            log: true,
            points: pts_r,
            lines: radial_lines(g, &xs_log, true),
            font: f,
        },
    )?;
    let ts = grid(0.0, TAU, 400, false);
    let mut tl = vec![Line {
        points: ts.iter().map(|&t| (t, t)).collect(),
        stroke: Stroke::IDENTITY,
        label: Some("no error".into()),
    }];
    let mut el = vec![Line {
        points: vec![(0.0, 0.0), (TAU, 0.0)],
        stroke: Stroke::IDENTITY,
        label: Some("no error".into()),
    }];
    for (i, (p, _, tb)) in bounds(g).into_iter().enumerate().take(2) {
        for (j, s) in [0.5 * tb, -0.5 * tb].into_iter().enumerate() {
            let label =
                (j == 0).then(|| format!("{} bound (θ_b = {:.2}°)", pct(p), tb.to_degrees()));
            tl.push(Line {
                points: ts.iter().map(|&t| (t, t + s)).collect(),
                stroke: Stroke::bound(i),
                label: label.clone(),
            });
            el.push(Line {
                points: vec![(0.0, s), (TAU, s)],
                stroke: Stroke::bound(i),
                label,
            });
        }
    }
    panel(
        &areas[2],
        &Panel {
            title: "(c) angle in [0, 2π)".into(),
            x_desc: "true angle θ (rad)".into(),
            y_desc: "perceived angle (rad)".into(),
            x: 0.0..TAU,
            y: 0.0..TAU,
            log: false,
            points: pts_t,
            lines: tl,
            font: f,
        },
    )?;
    // The angular errors are small next to π: show ±4 × the widest bound (at least ±0.05 rad)
    // and say how many fall outside.
    let widest = bounds(g).iter().map(|b| b.2).fold(0.0f64, f64::max);
    let half = (2.0 * widest).clamp(0.05, PI);
    let outside = pts_e.iter().filter(|(_, e)| e.abs() > half).count();
    panel(
        &areas[3],
        &Panel {
            title: format!(
                "(d) angle error wrapped to [-π, π){}",
                if outside > 0 {
                    format!(": {outside} beyond ±{half:.2} rad not shown")
                } else {
                    String::new()
                }
            ),
            x_desc: "true angle θ (rad)".into(),
            y_desc: "perceived − true angle (rad)".into(),
            x: 0.0..TAU,
            y: -half..half,
            log: false,
            points: pts_e,
            lines: el,
            font: f,
        },
    )?;
    Ok(())
}

/// Writes Fig. 4 of one group to `<base>.png` and `<base>.svg`.
pub fn fig4(base: &Path, d: &Fig4<'_>) -> Result<Vec<PathBuf>, PlotError> {
    if d.summary.contracts.is_empty() {
        return Err(PlotError::NoData {
            figure: "Fig. 4",
            reason: format!(
                "{} at fog {} has no contract: {}",
                d.summary.env,
                d.summary.fog,
                d.summary.no_contract.clone().unwrap_or_default()
            ),
        });
    }
    png_and_svg(base, (1600, 1250), d)
}

/// The data of Fig. 6: for each environment (rows of the grid) and fog level (columns) the
/// rows and contracts.
#[derive(Debug)]
pub struct Fig6<'a> {
    /// `(rows, summary)` per group, environments in order, fog levels in order.
    pub groups: Vec<(&'a [Row], &'a GroupSummary)>,
    /// Environments in order.
    pub envs: Vec<String>,
    /// Fog levels in order.
    pub fogs: Vec<f64>,
    /// Annulus, metres.
    pub r_range: (f64, f64),
}

impl Figure for Fig6<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        draw_fig6(root, self)
    }
}

fn draw_fig6<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &Fig6<'_>) -> DrawResult {
    let body = with_header(
        root,
        "Fig. 6 — perceived against true distance per fog level: 99 % bound solid, 90 % dashed; failed estimates not drawn",
        22,
    )?;
    let areas = body.split_evenly((d.envs.len(), d.fogs.len()));
    let (_, r_max) = d.r_range;
    let xs = grid(0.0, r_max * 1.02, 300, false);
    for (ei, env) in d.envs.iter().enumerate() {
        for (fi, fog) in d.fogs.iter().enumerate() {
            let area = &areas[ei * d.fogs.len() + fi];
            let Some((rows, g)) = d
                .groups
                .iter()
                .find(|(_, g)| &g.env == env && g.fog == *fog)
            else {
                continue;
            };
            radial_panel(area, &format!("{env} {fog}"), rows, g, r_max, &xs)?;
        }
    }
    Ok(())
}

/// Writes Fig. 6 to `<base>.png` and `<base>.svg`.
pub fn fig6(base: &Path, d: &Fig6<'_>) -> Result<Vec<PathBuf>, PlotError> {
    if d.envs.is_empty() || d.fogs.is_empty() {
        return Err(PlotError::NoData {
            figure: "Fig. 6",
            reason: "no environment or fog level".into(),
        });
    }
    let size = (
        (d.fogs.len() as u32 * 460).max(900),
        d.envs.len() as u32 * 400 + 50,
    );
    png_and_svg(base, size, d)
}

/// The data of Fig. 7: the summaries of every group.
#[derive(Debug)]
pub struct Fig7<'a> {
    /// Every group.
    pub groups: &'a [GroupSummary],
    /// Environments in order.
    pub envs: Vec<String>,
}

impl Figure for Fig7<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        draw_fig7(root, self)
    }
}

impl Fig7<'_> {
    /// The groups of `env`, by increasing fog.
    fn of_env(&self, env: &str) -> Vec<&GroupSummary> {
        let mut gs: Vec<&GroupSummary> = self.groups.iter().filter(|g| g.env == env).collect();
        gs.sort_by(|a, b| a.fog.total_cmp(&b.fog));
        gs
    }
}

fn draw_fig7<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &Fig7<'_>) -> DrawResult {
    const SIZE: u32 = 20;
    root.fill(&WHITE).map_err(err)?;
    let (left, right) = root.split_horizontally(root.dim_in_pixel().0 * 3 / 5);
    let fog_max = d.groups.iter().map(|g| g.fog).fold(0.0f64, f64::max);
    let x_hi = if fog_max > 0.0 { fog_max * 1.05 } else { 1e-3 };
    let fog_ticks = |v: &f64| format!("{v:.3}");
    let a_all: Vec<f64> = d
        .groups
        .iter()
        .flat_map(|g| g.contracts.iter().take(2).map(|c| c.a_p))
        .filter(|a| a.is_finite() && *a > 0.0)
        .collect();
    let a_lo = a_all.iter().copied().fold(f64::INFINITY, f64::min);
    let a_hi = a_all.iter().copied().fold(0.0f64, f64::max);
    let (a_lo, a_hi) = if a_all.is_empty() {
        (1.0, 10.0)
    } else {
        ((a_lo / 1.05).min(1.0), (a_hi * 1.5).max(a_lo * 1.2))
    };
    let axes = Axes {
        caption: "Fig. 7 — inferred step radius a against fog",
        x_desc: "fog level (vision Weather::fog)",
        y_desc: "step radius a (log scale, dimensionless)",
        font: SIZE,
        x_ticks: &fog_ticks,
        y_ticks: &|v| fmt_log_tick(*v),
        log_y: true,
    };
    let mut chart = new_chart(
        &left,
        &axes,
        RangedCoordf64::from(0.0..x_hi),
        (a_lo..a_hi)
            .log_scale()
            .with_key_points(log_ticks(&(a_lo..a_hi))),
    )?;
    for (ei, env) in d.envs.iter().enumerate() {
        let colour = ENV_COLOURS[ei % ENV_COLOURS.len()];
        let gs = d.of_env(env);
        for ci in 0..2 {
            let pts: Vec<(f64, f64)> = gs
                .iter()
                .filter_map(|g| g.contracts.get(ci).map(|c| (g.fog, c.a_p)))
                .collect();
            let Some(p) = gs.iter().find_map(|g| g.contracts.get(ci).map(|c| c.p)) else {
                continue;
            };
            let stroke = Stroke {
                colour,
                width: if ci == 0 { 3 } else { 2 },
                dashed: ci > 0,
            };
            draw_line(
                &mut chart,
                pts.clone(),
                stroke,
                Some(&format!("{env}, {}", pct(p))),
            )?;
            draw_markers(&mut chart, &pts, stroke)?;
        }
    }
    // Groups without any estimate have no `a`: a cross just above the axis says so (one
    // height per environment, so coinciding groups stay visible).
    let mut none_labelled = false;
    for (ei, env) in d.envs.iter().enumerate() {
        let colour = ENV_COLOURS[ei % ENV_COLOURS.len()];
        let y_none = a_lo * (a_hi / a_lo).powf(0.03 + 0.05 * ei as f64);
        let none: Vec<(f64, f64)> = d
            .of_env(env)
            .iter()
            .filter(|g| g.contracts.is_empty())
            .map(|g| (g.fog, y_none))
            .collect();
        if none.is_empty() {
            continue;
        }
        let anno = chart
            .draw_series(
                none.iter()
                    .map(|&p| Cross::new(p, 7, colour.stroke_width(3))),
            )
            .map_err(err)?;
        if !none_labelled {
            anno.label("no estimate at all (no a)")
                .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(2)));
            none_labelled = true;
        }
    }
    legend(&mut chart, SIZE)?;

    let axes = Axes {
        caption: "failed estimates (not in a)",
        x_desc: "fog level (vision Weather::fog)",
        y_desc: "failed estimates (%)",
        font: SIZE,
        x_ticks: &fog_ticks,
        y_ticks: &|v| format!("{v:.0}"),
        log_y: false,
    };
    let mut chart = new_chart(
        &right,
        &axes,
        RangedCoordf64::from(0.0..x_hi),
        RangedCoordf64::from(0.0..100.0),
    )?;
    for (ei, env) in d.envs.iter().enumerate() {
        let stroke = Stroke {
            colour: ENV_COLOURS[ei % ENV_COLOURS.len()],
            width: 3,
            dashed: false,
        };
        let pts: Vec<(f64, f64)> = d
            .of_env(env)
            .iter()
            .map(|g| (g.fog, g.failure_rate * 100.0))
            .collect();
        draw_line(&mut chart, pts.clone(), stroke, Some(env))?;
        draw_markers(&mut chart, &pts, stroke)?;
    }
    legend(&mut chart, SIZE)
}

/// Writes Fig. 7 to `<base>.png` and `<base>.svg`.
pub fn fig7(base: &Path, d: &Fig7<'_>) -> Result<Vec<PathBuf>, PlotError> {
    if d.groups.iter().all(|g| g.contracts.is_empty()) {
        return Err(PlotError::NoData {
            figure: "Fig. 7",
            reason: "no group has an inferred contract".into(),
        });
    }
    png_and_svg(base, (1500, 650), d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_short_and_readable() {
        assert_eq!(fmt_tick(0.0), "0");
        assert_eq!(fmt_tick(20.0), "20");
        assert_eq!(fmt_tick(2.5), "2.5");
        assert_eq!(fmt_tick(0.126), "0.13");
        assert_eq!(fmt_log_tick(1.05), "1.05");
        assert_eq!(fmt_log_tick(2.0), "2");
        assert_eq!(fmt_log_tick(1e5), "1e5");
    }

    #[test]
    fn log_axes_get_three_to_nine_round_ticks_whatever_their_span() {
        for (lo, hi) in [
            (0.67, 60.0),
            (1.96, 20.4),
            (0.95, 7.6),
            (0.95, 1.6),
            (0.9, 1.4e5),
        ] {
            let t = log_ticks(&(lo..hi));
            assert!((3..=9).contains(&t.len()), "{lo}..{hi}: {t:?}");
            assert!(t.iter().all(|v| (lo..=hi).contains(v)), "{lo}..{hi}: {t:?}");
            assert!(t.windows(2).all(|w| w[0] < w[1]), "{lo}..{hi}: {t:?}");
        }
        assert!(log_ticks(&(0.0..1.0)).is_empty());
    }

    #[test]
    fn figure_files_keep_a_fog_level_with_decimals_in_their_name() {
        assert_eq!(
            with_ext(Path::new("/o/calib-fig4-karst-fog0.0125"), "png"),
            PathBuf::from("/o/calib-fig4-karst-fog0.0125.png")
        );
    }
}
