//! The log-log plot (PNG and SVG): measured steps against N with ± 1 standard error bars,
//! Theorem 3's bounds, the exact values, a `c · N³ ln N` reference, with the fitted slopes in
//! the legend.

use super::instance::Variant;
use super::report::{Mode, Row, SeriesFit};
use super::stats::n3_log_n;
use crate::plot::{Figure, PlotError, write_png_svg};
use plotters::coord::Shift;
use plotters::coord::cartesian::Cartesian2d;
use plotters::coord::combinators::{LogCoord, WithKeyPoints};
use plotters::prelude::*;
use std::path::Path;

/// Draws `bench.png` and `bench.svg` (same content) at `png` and `svg`.
pub fn plot(
    png: &Path,
    svg: &Path,
    title: &str,
    rows: &[Row],
    fits: &[SeriesFit],
) -> Result<(), PlotError> {
    if !rows.iter().any(|r| r.stats.mean > 0.0) {
        return Err(PlotError::NoData {
            figure: "the bench plot",
            reason: "no row has a positive mean".into(),
        });
    }
    write_png_svg(png, svg, (1400, 900), &Drawing { title, rows, fits })
}

/// The figure's data, drawn by [`draw`] on either backend.
struct Drawing<'a> {
    title: &'a str,
    rows: &'a [Row],
    fits: &'a [SeriesFit],
}

impl Figure for Drawing<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        draw(root, self.title, self.rows, self.fits)
    }
}

fn series(rows: &[Row], mode: Mode, variant: Variant) -> Vec<&Row> {
    let mut v: Vec<&Row> = rows
        .iter()
        .filter(|r| r.mode == mode && r.variant == variant && r.stats.mean > 0.0)
        .collect();
    v.sort_by_key(|r| r.n);
    v
}

fn slope_text(fits: &[SeriesFit], mode: Mode, variant: Variant) -> String {
    fits.iter()
        .find(|f| f.mode == mode && f.variant == variant)
        .map(|f| match f.mean_upper {
            Some(u) if u.x_min > f.mean.x_min => format!(
                "fitted slope {:.2} (N ≥ {}: {:.2})",
                f.mean.slope, u.x_min, u.slope
            ),
            _ => format!("fitted slope {:.2}", f.mean.slope),
        })
        .unwrap_or_else(|| "one size: no slope".into())
}

/// The chart's axes: N (log scale, a tick at each size) against steps (log scale).
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<WithKeyPoints<LogCoord<f64>>, LogCoord<f64>>>;

const BLUE: RGBColor = RGBColor(31, 119, 180);
const ORANGE: RGBColor = RGBColor(255, 127, 14);
const GREEN: RGBColor = RGBColor(44, 160, 44);
const RED: RGBColor = RGBColor(214, 39, 40);
const GREY: RGBColor = RGBColor(110, 110, 110);

/// A plotters error, as the text [`Figure::draw`] returns.
fn e(x: &dyn std::fmt::Display) -> String {
    x.to_string()
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    rows: &[Row],
    fits: &[SeriesFit],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let plotted: Vec<&Row> = rows.iter().filter(|r| r.stats.mean > 0.0).collect();
    let n_min = plotted.iter().map(|r| r.n).min().unwrap_or(2) as f64;
    let n_max = plotted.iter().map(|r| r.n).max().unwrap_or(4) as f64;
    let mut chart = axes(root, title, &plotted, n_min, n_max)?;
    draw_bounds(&mut chart, &plotted, fits)?;
    draw_measured(&mut chart, rows, fits)?;
    draw_exact(&mut chart, rows)?;
    draw_reference(&mut chart, fits, n_min, n_max)?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 17))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(|x| e(&x))?;
    Ok(())
}

/// The chart with its mesh drawn: N from `n_min / 1.3` to `n_max * 1.3`, steps from a third of
/// the smallest positive plotted value to three times the largest.
fn axes<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    title: &str,
    plotted: &[&Row],
    n_min: f64,
    n_max: f64,
) -> Result<Chart<'a, DB>, String> {
    let mut y_min = f64::INFINITY;
    let mut y_max = 0.0f64;
    for r in plotted {
        for v in [
            r.stats.mean,
            r.stats.p95,
            r.bound,
            r.bound_proven,
            r.exact.unwrap_or(r.stats.mean),
        ] {
            if v > 0.0 && v.is_finite() {
                y_min = y_min.min(v);
                y_max = y_max.max(v);
            }
        }
    }
    let mut keys: Vec<f64> = plotted.iter().map(|r| r.n as f64).collect();
    keys.sort_by(f64::total_cmp);
    keys.dedup();
    let x_range = ((n_min / 1.3)..(n_max * 1.3))
        .log_scale()
        .with_key_points(keys);
    let y_range = (y_min / 3.0)..(y_max * 3.0);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 26))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x_range, y_range.log_scale())
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("followers N")
        .y_desc("gossip steps to convergence")
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .draw()
        .map_err(|x| e(&x))?;
    Ok(chart)
}

/// Theorem 3 (over every N with an inside row): the bound proven for the swarm,
/// B(Δ_r) + B(Δ_θ), solid; the paper's B(max(Δ_r, Δ_θ)), which bounds each coordinate's time
/// but is not proven for both together, dashed.
fn draw_bounds<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    plotted: &[&Row],
    fits: &[SeriesFit],
) -> Result<(), String> {
    let mut inside: Vec<&&Row> = plotted
        .iter()
        .filter(|r| r.variant == Variant::Inside)
        .collect();
    inside.sort_by_key(|r| r.n);
    inside.dedup_by_key(|r| r.n);
    let Some(first) = inside.first() else {
        return Ok(());
    };
    let slope = fits
        .iter()
        .find(|f| f.variant == Variant::Inside)
        .and_then(|f| f.bound)
        .map(|b| format!(", slope {:.2}", b.slope))
        .unwrap_or_default();
    let proven: Vec<(f64, f64)> = inside
        .iter()
        .map(|r| (r.n as f64, r.bound_proven))
        .collect();
    let paper: Vec<(f64, f64)> = inside.iter().map(|r| (r.n as f64, r.bound)).collect();
    chart
        .draw_series(LineSeries::new(proven, RED.stroke_width(3)))
        .map_err(|x| e(&x))?
        .label(format!(
            "Theorem 3, proven for the swarm: E[T] ≤ E[T_r] + E[T_θ] ≤ B(Δ_r) + B(Δ_θ), Δ_r = {}, Δ_θ = {}{slope}",
            first.radial_span, first.angular_span
        ))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], RED.stroke_width(3)));
    chart
        .draw_series(DashedLineSeries::new(paper, 10, 7, RED.stroke_width(2)))
        .map_err(|x| e(&x))?
        .label(format!(
            "paper's B(Δ) = Δ²/8 · N(N²−1)(N−1)/4, Δ = max = {}: per coordinate, not proven for both",
            first.delta
        ))
        .legend(move |(x, y)| {
            plotters::element::DashedPathElement::new(
                vec![(x, y), (x + 30, y)],
                6,
                4,
                RED.stroke_width(2),
            )
        });
    Ok(())
}

/// The measured means of each (mode, variant) series with its fitted slope in the legend:
/// simulated ones as lines with dots and their 95th percentiles as triangles, launched ones as
/// squares.
fn draw_measured<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    rows: &[Row],
    fits: &[SeriesFit],
) -> Result<(), String> {
    let styles = [
        (
            Mode::Simulate,
            Variant::Inside,
            BLUE,
            "simulated mean, inside Theorems 1–2",
        ),
        (
            Mode::Simulate,
            Variant::Outside,
            ORANGE,
            "simulated mean, outside them (steps until settled)",
        ),
        (
            Mode::Launch,
            Variant::Inside,
            GREEN,
            "launched swarms, inside",
        ),
        (
            Mode::Launch,
            Variant::Outside,
            GREY,
            "launched swarms, outside",
        ),
    ];
    for (mode, variant, color, name) in styles {
        let s = series(rows, mode, variant);
        if s.is_empty() {
            continue;
        }
        let pts: Vec<(f64, f64)> = s.iter().map(|r| (r.n as f64, r.stats.mean)).collect();
        let label = format!("{name}: {}", slope_text(fits, mode, variant));
        match mode {
            Mode::Simulate => {
                chart
                    .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                    .map_err(|x| e(&x))?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 30, y)], color.stroke_width(2))
                    });
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 5, color.filled())))
                    .map_err(|x| e(&x))?;
                let p95: Vec<(f64, f64)> = s.iter().map(|r| (r.n as f64, r.stats.p95)).collect();
                chart
                    .draw_series(
                        p95.iter()
                            .map(|&p| TriangleMarker::new(p, 5, color.stroke_width(1))),
                    )
                    .map_err(|x| e(&x))?;
            }
            Mode::Launch => {
                chart
                    .draw_series(pts.iter().map(|&p| {
                        Rectangle::new(
                            [(p.0 / 1.04, p.1 / 1.12), (p.0 * 1.04, p.1 * 1.12)],
                            color.stroke_width(3),
                        )
                    }))
                    .map_err(|x| e(&x))?
                    .label(label)
                    .legend(move |(x, y)| {
                        Rectangle::new([(x + 9, y - 6), (x + 21, y + 6)], color.stroke_width(3))
                    });
            }
        }
        // On top of the markers, in black, so that a bar shorter than a marker still shows its caps.
        draw_error_bars(chart, &s)?;
    }
    // The error bars' legend entry (drawn once, off the data).
    if !rows.iter().all(|r| r.stats.se == 0.0) {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(|x| e(&x))?
            .label(ERROR_BAR_LABEL)
            .legend(move |(x, y)| {
                // An I: top cap, bar, bottom cap, in one path.
                let pts = [(9, -8), (21, -8), (15, -8), (15, 8), (9, 8), (21, 8)];
                PathElement::new(
                    pts.map(|(dx, dy)| (x + dx, y + dy)).to_vec(),
                    BLACK.stroke_width(1),
                )
            });
    }
    // The p95 markers' legend entry (drawn once, off the data).
    if !series(rows, Mode::Simulate, Variant::Inside).is_empty() {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(|x| e(&x))?
            .label("triangles: 95th percentile of the same trials")
            .legend(move |(x, y)| TriangleMarker::new((x + 15, y), 5, BLUE.stroke_width(1)));
    }
    Ok(())
}

/// The legend text of the error bars (the report's `se` column).
pub const ERROR_BAR_LABEL: &str = "error bars: mean ± 1 standard error (std / √trials); where shorter than a marker, only the caps show";

/// Each row's mean ± one standard error, as a black vertical bar with caps 14 px wide, wider
/// than the markers (on the log axis the bar's foot is kept above zero).
fn draw_error_bars<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    rows: &[&Row],
) -> Result<(), String> {
    let style = BLACK.stroke_width(1);
    let bars: Vec<(f64, f64, f64)> = rows
        .iter()
        .filter(|r| r.stats.se > 0.0)
        .map(|r| {
            let (mean, se) = (r.stats.mean, r.stats.se);
            (r.n as f64, (mean - se).max(mean / 100.0), mean + se)
        })
        .collect();
    chart
        .draw_series(
            bars.iter()
                .map(|&(x, lo, hi)| PathElement::new(vec![(x, lo), (x, hi)], style)),
        )
        .map_err(|x| e(&x))?;
    let cap = |y: (f64, f64)| EmptyElement::at(y) + PathElement::new(vec![(-7, 0), (7, 0)], style);
    chart
        .draw_series(
            bars.iter()
                .flat_map(|&(x, lo, hi)| [cap((x, lo)), cap((x, hi))]),
        )
        .map_err(|x| e(&x))?;
    Ok(())
}

/// The verifier's exact values, as crosses.
fn draw_exact<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, rows: &[Row]) -> Result<(), String> {
    let exact: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.mode == Mode::Simulate)
        .filter_map(|r| r.exact.map(|x| (r.n as f64, x)))
        .collect();
    if !exact.is_empty() {
        chart
            .draw_series(
                exact
                    .iter()
                    .map(|&p| Cross::new(p, 9, BLACK.stroke_width(2))),
            )
            .map_err(|x| e(&x))?
            .label("exact E[T] of the inside distribution (verifier)")
            .legend(|(x, y)| Cross::new((x + 15, y), 7, BLACK.stroke_width(2)));
    }
    Ok(())
}

/// c · N³ ln N through the inside simulate means.
fn draw_reference<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    fits: &[SeriesFit],
    n_min: f64,
    n_max: f64,
) -> Result<(), String> {
    if let Some(c) = fits
        .iter()
        .find(|f| f.mode == Mode::Simulate && f.variant == Variant::Inside)
        .and_then(|f| f.n3logn_constant)
    {
        let lo = n_min.max(2.0);
        let pts: Vec<(f64, f64)> = (0..=60)
            .map(|i| lo * (n_max / lo).powf(f64::from(i) / 60.0))
            .map(|n| (n, c * n3_log_n(n)))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, GREY.stroke_width(1)))
            .map_err(|x| e(&x))?
            .label(format!(
                "c · N³ ln N, the shape of Etesami–Başar's O(N³ log N) (c = {c:.3})"
            ))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 30, y)], GREY.stroke_width(1))
            });
    }
    Ok(())
}
