//! The paper's §IV figures drawn with plotters from the calibration rows (PNG and SVG):
//! Fig. 4 (perceived vs true distance and angle with the 99 % / 90 % contract bounds), Fig. 7
//! (perceived distances and bounds per fog level) and Fig. 8 (inferred `a` against fog).

use super::data::Row;
use super::infer::GroupSummary;
use crate::plot::{PlotError, register_font};
use controller::wrap_pm_pi;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::element::{Circle, Cross, DashedPathElement, PathElement, TriangleMarker};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::f64::consts::{PI, TAU};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// matplotlib's blue, the paper's sample colour.
pub const BLUE: RGBColor = RGBColor(31, 119, 180);
/// matplotlib's red, the paper's bound colour.
pub const RED: RGBColor = RGBColor(214, 39, 40);
const ENV_COLOURS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

type DrawResult = Result<(), String>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// A figure that draws itself on any plotters backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult;
}

/// `base` with `.ext` appended (`with_extension` would eat a fog level's decimals).
fn with_ext(base: &Path, ext: &str) -> PathBuf {
    let mut name = base.as_os_str().to_owned();
    name.push(".");
    name.push(ext);
    PathBuf::from(name)
}

/// Draws `fig` on `root` and writes it to `path`.
fn present<DB: DrawingBackend, F: Figure>(
    root: DrawingArea<DB, Shift>,
    fig: &F,
    path: &Path,
) -> Result<(), PlotError> {
    fig.draw(&root)
        .and_then(|()| root.present().map_err(err))
        .map_err(|message| PlotError::Draw {
            path: path.to_path_buf(),
            message,
        })
}

/// Writes `fig` to `<base>.png` and `<base>.svg`.
fn png_and_svg<F: Figure>(
    base: &Path,
    size: (u32, u32),
    fig: &F,
) -> Result<Vec<PathBuf>, PlotError> {
    register_font()?;
    let (png, svg) = (with_ext(base, "png"), with_ext(base, "svg"));
    present(
        BitMapBackend::new(&png, size).into_drawing_area(),
        fig,
        &png,
    )?;
    present(SVGBackend::new(&svg, size).into_drawing_area(), fig, &svg)?;
    Ok(vec![png, svg])
}

/// Fills `root` white, writes a one-line header of `size` px and returns the area below it.
fn with_header<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    text: &str,
    size: u32,
) -> Result<DrawingArea<DB, Shift>, String> {
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(50);
    top.draw(&Text::new(
        text.to_string(),
        (20, 14),
        ("sans-serif", size).into_font(),
    ))
    .map_err(err)?;
    Ok(body)
}

/// What every chart of these figures shares: caption, axis titles with units, tick format and
/// one font size from which all the others follow.
struct Axes<'a> {
    caption: &'a str,
    x_desc: &'a str,
    y_desc: &'a str,
    /// Axis-title size; the caption is 2 px larger, ticks and legend 2 px smaller.
    font: u32,
    x_ticks: &'a dyn Fn(&f64) -> String,
    y_ticks: &'a dyn Fn(&f64) -> String,
    /// A log y axis (ticks from [`log_ticks`]) gets no light grid lines.
    log_y: bool,
}

type Chart<'a, DB, X, Y> = ChartContext<'a, DB, Cartesian2d<X, Y>>;

/// Builds a chart on `area` with `axes`' look and draws its mesh.
fn new_chart<'a, DB, X, Y>(
    area: &'a DrawingArea<DB, Shift>,
    axes: &Axes<'_>,
    x: X,
    y: Y,
) -> Result<Chart<'a, DB, X, Y>, String>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let f = axes.font;
    let mut chart = ChartBuilder::on(area)
        .caption(axes.caption, ("sans-serif", f + 2))
        .margin(12)
        .x_label_area_size(f * 5 / 2)
        .y_label_area_size(f * 7 / 2)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(axes.x_desc)
        .y_desc(axes.y_desc)
        .label_style(("sans-serif", f - 2))
        .axis_desc_style(("sans-serif", f))
        .x_label_formatter(axes.x_ticks)
        .y_label_formatter(axes.y_ticks)
        .x_labels(10)
        .y_labels(if axes.log_y { 6 } else { 10 })
        .max_light_lines(if axes.log_y { 0 } else { 2 })
        .light_line_style(RGBColor(238, 238, 238))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// The legend of a chart, upper left.
fn legend<'a, DB, X, Y>(chart: &mut Chart<'a, DB, X, Y>, font: u32) -> DrawResult
where
    DB: DrawingBackend + 'a,
    X: Ranged,
    Y: Ranged,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font(("sans-serif", font - 2))
        .draw()
        .map_err(err)
}

/// How a line is stroked.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stroke {
    colour: RGBColor,
    width: u32,
    dashed: bool,
}

impl Stroke {
    const IDENTITY: Stroke = Stroke {
        colour: BLACK,
        width: 2,
        dashed: false,
    };

    /// The paper's bound style: red, the first coverage solid, the second dashed.
    fn bound(i: usize) -> Stroke {
        Stroke {
            colour: RED,
            width: 2,
            dashed: i > 0,
        }
    }

    /// The 22 px legend sample of this stroke.
    fn legend<DB: DrawingBackend>(self, x: i32, y: i32) -> DynElement<'static, DB, (i32, i32)> {
        let style = self.colour.stroke_width(self.width);
        let pts = vec![(x, y), (x + 22, y)];
        if self.dashed {
            DashedPathElement::new(pts, 6, 4, style).into_dyn()
        } else {
            PathElement::new(pts, style).into_dyn()
        }
    }
}

/// Draws a polyline (with its legend entry when labelled).
fn draw_line<'a, DB, X, Y>(
    chart: &mut Chart<'a, DB, X, Y>,
    points: Vec<(f64, f64)>,
    stroke: Stroke,
    label: Option<&str>,
) -> DrawResult
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let style = stroke.colour.stroke_width(stroke.width);
    let anno = if stroke.dashed {
        chart
            .draw_series(DashedLineSeries::new(points, 8 + stroke.width, 6, style))
            .map_err(err)?
    } else {
        chart
            .draw_series(LineSeries::new(points, style))
            .map_err(err)?
    };
    if let Some(label) = label {
        anno.label(label)
            .legend(move |(x, y)| stroke.legend::<DB>(x, y));
    }
    Ok(())
}

/// Draws markers at `points`: filled circles, or triangles for a dashed series.
fn draw_markers<DB, X, Y>(
    chart: &mut Chart<'_, DB, X, Y>,
    points: &[(f64, f64)],
    stroke: Stroke,
) -> DrawResult
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let fill = stroke.colour.filled();
    if stroke.dashed {
        chart
            .draw_series(points.iter().map(|&p| TriangleMarker::new(p, 6, fill)))
            .map_err(err)?;
    } else {
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 5, fill)))
            .map_err(err)?;
    }
    Ok(())
}

/// A line drawn over a scatter panel.
#[derive(Debug, Clone)]
struct Line {
    points: Vec<(f64, f64)>,
    stroke: Stroke,
    label: Option<String>,
}

/// One scatter panel: samples, the identity line and the contract bounds.
#[derive(Debug, Clone)]
struct Panel {
    title: String,
    x_desc: String,
    y_desc: String,
    x: Range<f64>,
    y: Range<f64>,
    log: bool,
    points: Vec<(f64, f64)>,
    lines: Vec<Line>,
    font: u32,
}

/// A value with about three significant digits.
fn short(v: f64) -> String {
    if v >= 1000.0 {
        format!("{v:.3e}")
    } else if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if a >= 100.0 || (a - a.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// A log axis' tick label: up to three decimals, trailing zeros dropped; `1e4` style from 10⁴.
fn fmt_log_tick(v: f64) -> String {
    if v >= 1e4 {
        format!("{v:.0e}")
    } else if v >= 100.0 {
        format!("{v:.0}")
    } else {
        let t = format!("{v:.3}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Ticks of a log axis over `r`: the finest mantissa set (1; 1-2-5; 1-1.5-2-3-5-7; ...) that
/// puts at most nine ticks in range, or round evenly spaced values when even that gives fewer
/// than three (a range narrower than about a factor of two, e.g. `a` between 0.95 and 1.6).
fn log_ticks(r: &Range<f64>) -> Vec<f64> {
    const SETS: [&[f64]; 4] = [
        &[1.0],
        &[1.0, 2.0, 5.0],
        &[1.0, 1.5, 2.0, 3.0, 5.0, 7.0],
        &[1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0],
    ];
    let (lo, hi) = (r.start, r.end);
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
        return Vec::new();
    }
    let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let in_range = |set: &[f64]| -> Vec<f64> {
        (k0..=k1)
            .flat_map(|k| set.iter().map(move |m| m * 10f64.powi(k)))
            .filter(|v| (lo..=hi).contains(v))
            .collect()
    };
    let mut best = in_range(SETS[0]);
    for set in &SETS[1..] {
        let t = in_range(set);
        if t.len() > 9 {
            break;
        }
        best = t;
    }
    if best.len() >= 3 {
        return best;
    }
    let span = hi - lo;
    let step = (-6..=6)
        .flat_map(|k| [1.0, 2.0, 5.0].map(|m| m * 10f64.powi(k)))
        .filter(|s| span / s <= 8.0)
        .fold(f64::INFINITY, f64::min);
    let (first, last) = ((lo / step).ceil() as i64, (hi / step).floor() as i64);
    (first..=last).map(|i| i as f64 * step).collect()
}

fn panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> DrawResult {
    if p.log {
        draw_panel(
            area,
            p,
            p.x.clone().log_scale().with_key_points(log_ticks(&p.x)),
            p.y.clone().log_scale().with_key_points(log_ticks(&p.y)),
        )
    } else {
        draw_panel(
            area,
            p,
            RangedCoordf64::from(p.x.clone()),
            RangedCoordf64::from(p.y.clone()),
        )
    }
}

fn draw_panel<DB, X, Y>(area: &DrawingArea<DB, Shift>, p: &Panel, x: X, y: Y) -> DrawResult
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let axes = Axes {
        caption: &p.title,
        x_desc: &p.x_desc,
        y_desc: &p.y_desc,
        font: p.font,
        x_ticks: if p.log {
            &|v| fmt_log_tick(*v)
        } else {
            &|v| fmt_tick(*v)
        },
        y_ticks: if p.log {
            &|v| fmt_log_tick(*v)
        } else {
            &|v| fmt_tick(*v)
        },
        log_y: p.log,
    };
    let mut chart = new_chart(area, &axes, x, y)?;
    let (xr, yr) = (p.x.clone(), p.y.clone());
    let shown: Vec<(f64, f64)> = p
        .points
        .iter()
        .copied()
        .filter(|(a, b)| xr.contains(a) && yr.contains(b))
        .collect();
    let mut labelled = p.lines.iter().any(|l| l.label.is_some());
    if p.points.is_empty() {
        // Say so rather than leave an empty panel (e.g. every estimate failed in fog).
        let (w, h) = chart.plotting_area().dim_in_pixel();
        let font = ("sans-serif", p.font + 2).into_font().color(&RED);
        let style = font.pos(Pos::new(HPos::Center, VPos::Center));
        chart
            .plotting_area()
            .strip_coord_spec()
            .draw(&Text::new(
                "no estimate",
                (w as i32 / 2, h as i32 / 3),
                style,
            ))
            .map_err(err)?;
    } else {
        chart
            .draw_series(
                shown
                    .iter()
                    .map(|&pt| Circle::new(pt, 2, BLUE.mix(0.6).filled())),
            )
            .map_err(err)?
            .label("samples")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, BLUE.filled()));
        labelled = true;
    }
    for l in &p.lines {
        // Keep the part inside the panel (plotters would clamp the rest onto the border).
        let pts: Vec<(f64, f64)> = l
            .points
            .iter()
            .copied()
            .filter(|(a, b)| (xr.start..=xr.end).contains(a) && (yr.start..=yr.end).contains(b))
            .collect();
        if pts.len() >= 2 {
            draw_line(&mut chart, pts, l.stroke, l.label.as_deref())?;
        }
    }
    if labelled {
        legend(&mut chart, p.font)?;
    }
    Ok(())
}

/// `(a_99, a_90)` and `(θ_b,99, θ_b,90)` of a group, for its first two coverages.
fn bounds(g: &GroupSummary) -> Vec<(f64, f64, f64)> {
    g.contracts
        .iter()
        .map(|c| (c.p, c.a_p, c.theta_b_p_rad))
        .collect()
}

fn pct(p: f64) -> String {
    let v = p * 100.0;
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0} %")
    } else {
        format!("{v} %")
    }
}

/// Radial bounds `r·a^(±1/2)` over `xs`.
fn radial_lines(g: &GroupSummary, xs: &[f64], labels: bool) -> Vec<Line> {
    let mut lines = vec![Line {
        points: xs.iter().map(|&r| (r, r)).collect(),
        stroke: Stroke::IDENTITY,
        label: labels.then(|| "no error".to_string()),
    }];
    for (i, (p, a, _)) in bounds(g).into_iter().enumerate().take(2) {
        let k = a.sqrt();
        for (j, s) in [k, 1.0 / k].into_iter().enumerate() {
            lines.push(Line {
                points: xs.iter().map(|&r| (r, r * s)).collect(),
                stroke: Stroke::bound(i),
                label: (labels && j == 0).then(|| format!("{} bound (a = {a:.3})", pct(p))),
            });
        }
    }
    lines
}

fn grid(lo: f64, hi: f64, n: usize, log: bool) -> Vec<f64> {
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            if log {
                (lo.ln() + t * (hi.ln() - lo.ln())).exp()
            } else {
                lo + t * (hi - lo)
            }
        })
        .collect()
}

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

/// The data of Fig. 7: for each environment (rows of the grid) and fog level (columns) the
/// rows and contracts.
#[derive(Debug)]
pub struct Fig7<'a> {
    /// `(rows, summary)` per group, environments in order, fog levels in order.
    pub groups: Vec<(&'a [Row], &'a GroupSummary)>,
    /// Environments in order.
    pub envs: Vec<String>,
    /// Fog levels in order.
    pub fogs: Vec<f64>,
    /// Annulus, metres.
    pub r_range: (f64, f64),
}

impl Figure for Fig7<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        draw_fig7(root, self)
    }
}

fn draw_fig7<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &Fig7<'_>) -> DrawResult {
    let body = with_header(
        root,
        "Fig. 7 — perceived against true distance per fog level: 99 % bound solid, 90 % dashed; failed estimates not drawn",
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
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter_map(|r| r.r_hat.map(|h| (r.r, h)))
                .collect();
            let a_text: Vec<String> = g
                .contracts
                .iter()
                .take(2)
                .map(|c| format!("a{:.0} {}", c.p * 100.0, short(c.a_p)))
                .collect();
            panel(
                area,
                &Panel {
                    title: format!(
                        "{env} {fog}: {}{}{:.0} % failed",
                        a_text.join(", "),
                        if a_text.is_empty() { "" } else { ", " },
                        g.failure_rate * 100.0
                    ),
                    x_desc: "true r (m)".into(),
                    y_desc: "perceived r (m)".into(),
                    x: 0.0..r_max * 1.02,
                    y: 0.0..2.0 * r_max,
                    log: false,
                    points: pts,
                    lines: radial_lines(g, &xs, false),
                    font: 15,
                },
            )?;
        }
    }
    Ok(())
}

/// Writes Fig. 7 to `<base>.png` and `<base>.svg`.
pub fn fig7(base: &Path, d: &Fig7<'_>) -> Result<Vec<PathBuf>, PlotError> {
    if d.envs.is_empty() || d.fogs.is_empty() {
        return Err(PlotError::NoData {
            figure: "Fig. 7",
            reason: "no environment or fog level".into(),
        });
    }
    let size = (
        (d.fogs.len() as u32 * 460).max(900),
        d.envs.len() as u32 * 400 + 50,
    );
    png_and_svg(base, size, d)
}

/// The data of Fig. 8: the summaries of every group.
#[derive(Debug)]
pub struct Fig8<'a> {
    /// Every group.
    pub groups: &'a [GroupSummary],
    /// Environments in order.
    pub envs: Vec<String>,
}

impl Figure for Fig8<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        draw_fig8(root, self)
    }
}

impl Fig8<'_> {
    /// The groups of `env`, by increasing fog.
    fn of_env(&self, env: &str) -> Vec<&GroupSummary> {
        let mut gs: Vec<&GroupSummary> = self.groups.iter().filter(|g| g.env == env).collect();
        gs.sort_by(|a, b| a.fog.total_cmp(&b.fog));
        gs
    }
}

fn draw_fig8<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &Fig8<'_>) -> DrawResult {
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
        caption: "Fig. 8 — inferred step radius a against fog",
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

/// Writes Fig. 8 to `<base>.png` and `<base>.svg`.
pub fn fig8(base: &Path, d: &Fig8<'_>) -> Result<Vec<PathBuf>, PlotError> {
    if d.groups.iter().all(|g| g.contracts.is_empty()) {
        return Err(PlotError::NoData {
            figure: "Fig. 8",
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
