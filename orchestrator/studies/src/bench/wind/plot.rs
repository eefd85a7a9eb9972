//! The wind study's figure: per gain against the wind, the share of guaranteed launches that
//! stayed safe and converged, the worst distance (against `d_min`), and the largest relative
//! tracking error with each gain's calibrated margin.

use super::{WindCell, WindMargin};
use crate::plot::{Figure, PlotError, write_png_svg};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

const COLORS: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

struct Drawing<'a> {
    title: &'a str,
    cells: &'a [WindCell],
    margins: &'a [WindMargin],
    d_min: f64,
}

impl Figure for Drawing<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        draw(root, self)
    }
}

/// Writes the figure as `png` and `svg`.
pub fn wind_plot(
    png: &Path,
    svg: &Path,
    title: &str,
    cells: &[WindCell],
    margins: &[WindMargin],
    d_min: f64,
) -> Result<(), PlotError> {
    if cells.iter().all(|c| c.guaranteed() == 0) {
        return Err(PlotError::NoData {
            figure: "the wind study's plot",
            reason: "no trial was guaranteed".into(),
        });
    }
    write_png_svg(
        png,
        svg,
        (1800, 600),
        &Drawing {
            title,
            cells,
            margins,
            d_min,
        },
    )
}

type Pick = fn(&WindCell) -> f64;

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &Drawing<'_>) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root
        .titled(d.title, ("sans-serif", 24))
        .map_err(|x| e(&x))?;
    let panels = root.split_evenly((1, 3));
    let mut gains: Vec<f64> = d.cells.iter().map(|c| c.omega_n).collect();
    gains.sort_by(f64::total_cmp);
    gains.dedup();
    let w_max = d
        .cells
        .iter()
        .map(|c| c.wind_mps)
        .fold(0.0, f64::max)
        .max(1.0);
    let specs: [(&str, Pick, Option<f64>); 3] = [
        (
            "safe and converged, % of guaranteed launches",
            |c| 100.0 * c.safe_and_converged(),
            None,
        ),
        (
            "worst distance of any two drones, m",
            |c| c.worst_min_any_m(),
            Some(d.d_min),
        ),
        (
            "largest path error, m",
            |c| c.max_path_error_m(0).max(c.max_path_error_m(1)),
            None,
        ),
    ];
    for (k, (panel, (label, pick, line))) in panels.iter().zip(specs).enumerate() {
        let vals: Vec<f64> = d
            .cells
            .iter()
            .filter(|c| c.guaranteed() > 0)
            .map(pick)
            .filter(|v| v.is_finite())
            .collect();
        let mut hi = vals.iter().copied().fold(line.unwrap_or(0.0), f64::max);
        if k == 2 {
            hi = d
                .margins
                .iter()
                .map(|m| m.tracking_error_m)
                .fold(hi, f64::max);
        }
        let lo = if k == 0 {
            0.0
        } else {
            vals.iter()
                .copied()
                .fold(line.unwrap_or(hi), f64::min)
                .min(0.0)
        };
        let hi = if k == 0 { 105.0 } else { hi * 1.15 + 1e-3 };
        let mut chart = ChartBuilder::on(panel)
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.3..w_max * 1.05 + 0.3, lo..hi)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("mean wind at 6 m, W20 (m/s)")
            .y_desc(label)
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 17))
            .draw()
            .map_err(|x| e(&x))?;
        if let Some(y) = line {
            chart
                .draw_series(LineSeries::new(
                    vec![(-0.3, y), (w_max * 1.05 + 0.3, y)],
                    BLACK.stroke_width(2),
                ))
                .map_err(|x| e(&x))?
                .label(format!("d_min = {y} m"))
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 30, y)], BLACK.stroke_width(2))
                });
        }
        if k == 2 && !d.margins.is_empty() {
            // The legend entry of the margins (drawn per gain below).
            chart
                .draw_series(std::iter::empty::<TriangleMarker<(f64, f64), i32>>())
                .map_err(|x| e(&x))?
                .label("margin: 1.25 × calibration max")
                .legend(|(x, y)| TriangleMarker::new((x + 15, y), 7, BLACK.filled()));
        }
        for (g, color) in gains.iter().zip(COLORS.iter().cycle()) {
            let mut pts: Vec<(f64, f64)> = d
                .cells
                .iter()
                .filter(|c| c.omega_n == *g && c.guaranteed() > 0)
                .map(|c| (c.wind_mps, pick(c)))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            let color = *color;
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(3)))
                .map_err(|x| e(&x))?
                .label(format!("ω_n = {g} rad/s"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 30, y)], color.stroke_width(3))
                });
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 5, color.filled())))
                .map_err(|x| e(&x))?;
            if k == 2
                && let Some(m) = d.margins.iter().find(|m| m.omega_n == *g)
            {
                chart
                    .draw_series(std::iter::once(TriangleMarker::new(
                        (m.wind_mps, m.tracking_error_m),
                        9,
                        color.filled(),
                    )))
                    .map_err(|x| e(&x))?;
            }
        }
        chart
            .configure_series_labels()
            .position(if k == 2 {
                SeriesLabelPosition::UpperLeft
            } else {
                SeriesLabelPosition::LowerLeft
            })
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(|x| e(&x))?;
    }
    Ok(())
}
