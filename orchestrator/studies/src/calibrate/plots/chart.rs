//! The chart helpers every calibration figure is drawn with: one font size, captions, axes,
//! legends, strokes, markers, panels and tick labels, PNG and SVG from one drawing.

use crate::calibrate::data::Row;
use crate::calibrate::infer::GroupSummary;
use crate::plot::{PlotError, write_png_svg};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::element::{Circle, DashedPathElement, PathElement, TriangleMarker};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// matplotlib's blue, the paper's sample colour.
pub(super) const BLUE: RGBColor = RGBColor(31, 119, 180);
/// matplotlib's red, the paper's bound colour.
pub(super) const RED: RGBColor = RGBColor(214, 39, 40);
pub(super) const ENV_COLOURS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

pub(super) type DrawResult = Result<(), String>;

pub(super) fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

pub(super) use crate::plot::Figure;

/// `base` with `.ext` appended (`with_extension` would eat a fog level's decimals).
pub(super) fn with_ext(base: &Path, ext: &str) -> PathBuf {
    let mut name = base.as_os_str().to_owned();
    name.push(".");
    name.push(ext);
    PathBuf::from(name)
}

/// Writes `fig` to `<base>.png` and `<base>.svg`.
pub(super) fn png_and_svg<F: Figure>(
    base: &Path,
    size: (u32, u32),
    fig: &F,
) -> Result<Vec<PathBuf>, PlotError> {
    let (png, svg) = (with_ext(base, "png"), with_ext(base, "svg"));
    write_png_svg(&png, &svg, size, fig)?;
    Ok(vec![png, svg])
}

/// Fills `root` white, writes a one-line header of `size` px and returns the area below it.
pub(super) fn with_header<DB: DrawingBackend>(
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
pub(super) struct Axes<'a> {
    pub(super) caption: &'a str,
    pub(super) x_desc: &'a str,
    pub(super) y_desc: &'a str,
    /// Axis-title size; the caption is 2 px larger, ticks and legend 2 px smaller.
    pub(super) font: u32,
    pub(super) x_ticks: &'a dyn Fn(&f64) -> String,
    pub(super) y_ticks: &'a dyn Fn(&f64) -> String,
    /// A log y axis (ticks from [`log_ticks`]) gets no light grid lines.
    pub(super) log_y: bool,
}

pub(super) type Chart<'a, DB, X, Y> = ChartContext<'a, DB, Cartesian2d<X, Y>>;

/// Builds a chart on `area` with `axes`' look and draws its mesh.
pub(super) fn new_chart<'a, DB, X, Y>(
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
pub(super) fn legend<'a, DB, X, Y>(chart: &mut Chart<'a, DB, X, Y>, font: u32) -> DrawResult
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
pub(super) struct Stroke {
    pub(super) colour: RGBColor,
    pub(super) width: u32,
    pub(super) dashed: bool,
}

impl Stroke {
    pub(super) const IDENTITY: Stroke = Stroke {
        colour: BLACK,
        width: 2,
        dashed: false,
    };

    /// The paper's bound style: red, the first coverage solid, the second dashed.
    pub(super) fn bound(i: usize) -> Stroke {
        Stroke {
            colour: RED,
            width: 2,
            dashed: i > 0,
        }
    }

    /// The 22 px legend sample of this stroke.
    pub(super) fn legend<DB: DrawingBackend>(
        self,
        x: i32,
        y: i32,
    ) -> DynElement<'static, DB, (i32, i32)> {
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
pub(super) fn draw_line<'a, DB, X, Y>(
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
pub(super) fn draw_markers<DB, X, Y>(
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
pub(super) struct Line {
    pub(super) points: Vec<(f64, f64)>,
    pub(super) stroke: Stroke,
    pub(super) label: Option<String>,
}

/// One scatter panel: samples, the identity line and the contract bounds.
#[derive(Debug, Clone)]
pub(super) struct Panel {
    pub(super) title: String,
    pub(super) x_desc: String,
    pub(super) y_desc: String,
    pub(super) x: Range<f64>,
    pub(super) y: Range<f64>,
    pub(super) log: bool,
    pub(super) points: Vec<(f64, f64)>,
    pub(super) lines: Vec<Line>,
    pub(super) font: u32,
}

/// A value with about three significant digits.
pub(super) fn short(v: f64) -> String {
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

pub(super) fn fmt_tick(v: f64) -> String {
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
pub(super) fn fmt_log_tick(v: f64) -> String {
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
pub(super) fn log_ticks(r: &Range<f64>) -> Vec<f64> {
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

pub(super) fn panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> DrawResult {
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

pub(super) fn draw_panel<DB, X, Y>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    x: X,
    y: Y,
) -> DrawResult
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
pub(super) fn bounds(g: &GroupSummary) -> Vec<(f64, f64, f64)> {
    g.contracts
        .iter()
        .map(|c| (c.p, c.a_p, c.theta_b_p_rad))
        .collect()
}

pub(super) fn pct(p: f64) -> String {
    let v = p * 100.0;
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0} %")
    } else {
        format!("{v} %")
    }
}

/// Radial bounds `r·a^(±1/2)` over `xs`.
pub(super) fn radial_lines(g: &GroupSummary, xs: &[f64], labels: bool) -> Vec<Line> {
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

pub(super) fn grid(lo: f64, hi: f64, n: usize, log: bool) -> Vec<f64> {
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

/// One panel of Fig. 6 and of the tilt figure: perceived against true `r` of one group's
/// estimates, with its contracts' radial bounds, titled `label: a90 .., a99 .., F % failed`.
pub(super) fn radial_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    label: &str,
    rows: &[Row],
    g: &GroupSummary,
    r_max: f64,
    xs: &[f64],
) -> DrawResult {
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
                "{label}: {}{}{:.0} % failed",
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
            lines: radial_lines(g, xs, false),
            font: 15,
        },
    )
}
