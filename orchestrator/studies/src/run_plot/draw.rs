//! The run figure's five panels, stacked over one x axis (rounds or simulated seconds):
//! formation error, radial and angular `z` per follower, consecutive distances against the
//! safe set, the perception contract's verdicts.

use super::read::{Kind, Point, Run};
use crate::plot::Figure;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::ops::Range;

/// What the x axis counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XAxis {
    /// Rounds (`async`: updates, in file order).
    Rounds,
    /// Simulated seconds (`async`: flight seconds).
    Time,
}

/// The figure: the run and its x axis.
pub(super) struct RunFigure<'a> {
    pub(super) run: &'a Run,
    pub(super) x: XAxis,
}

/// The panels' titles, in order (the SVG carries them as text).
pub const PANEL_TITLES: [&str; 5] = [
    "formation error: Σ|z| over the followers",
    "radial index error z_r per follower",
    "angular index error z_θ per follower",
    "consecutive distances over each motion against the safe set",
    "perception contract, estimates with Q(ŷ) = Q(y), per",
];

/// Pixel size of the figure.
pub(super) const SIZE: (u32, u32) = (1700, 2100);

const BLUE: RGBColor = RGBColor(31, 119, 180);
const ORANGE: RGBColor = RGBColor(255, 127, 14);
const GREEN: RGBColor = RGBColor(44, 160, 44);
const RED: RGBColor = RGBColor(214, 39, 40);
const GREY: RGBColor = RGBColor(150, 150, 150);
const PURPLE: RGBColor = RGBColor(148, 103, 189);
/// Followers' colours (matplotlib's tab10).
const TAB10: [RGBColor; 10] = [
    BLUE,
    ORANGE,
    GREEN,
    RED,
    PURPLE,
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
/// Followers with a legend entry each; more get their colours and no entries.
const LEGEND_FOLLOWERS: usize = 10;

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type DrawResult = Result<(), String>;
/// One number of a point (a line of a panel).
type Value = fn(&Point) -> f64;
/// The bottom and top of a point's bar in one layer of the contract panel.
type Layer = fn(&Point) -> (u32, u32);

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

impl Figure for RunFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        root.fill(&WHITE).map_err(err)?;
        let run = self.run;
        let (top, body) = root.split_vertically(56);
        let header = format!(
            "run {}: {} {}s, {} followers, outcome {}",
            run.run_id,
            run.points.len(),
            run.kind.unit(),
            run.followers(),
            run.outcome
        );
        top.draw(&Text::new(header, (24, 16), ("sans-serif", 28).into_font()))
            .map_err(err)?;
        let panels = body.split_evenly((5, 1));
        let ctx = Ctx::new(run, self.x);
        formation_error(&panels[0], &ctx)?;
        z_per_follower(&panels[1], &ctx, 0)?;
        z_per_follower(&panels[2], &ctx, 1)?;
        distances(&panels[3], &ctx)?;
        contract(&panels[4], &ctx)
    }
}

/// What every panel shares: the points with their x values and the x range.
struct Ctx<'a> {
    run: &'a Run,
    xs: Vec<f64>,
    /// Each point's span on the x axis (its bar in the contract panel).
    spans: Vec<(f64, f64)>,
    x_range: Range<f64>,
    x_desc: String,
}

impl<'a> Ctx<'a> {
    fn new(run: &'a Run, x: XAxis) -> Self {
        let (xs, spans, x_desc): (Vec<f64>, Vec<(f64, f64)>, String) = match x {
            XAxis::Rounds => (
                run.points.iter().map(|p| p.index as f64).collect(),
                run.points
                    .iter()
                    .map(|p| (p.index as f64 - 0.5, p.index as f64 + 0.5))
                    .collect(),
                match run.kind {
                    Kind::LockStep => "round".into(),
                    Kind::Async => "update (in the order the motions ended)".into(),
                },
            ),
            XAxis::Time => {
                let xs: Vec<f64> = run.points.iter().map(|p| p.sim_time_s).collect();
                let spans = xs
                    .iter()
                    .enumerate()
                    .map(|(k, &t)| (if k == 0 { 0.0 } else { xs[k - 1] }, t))
                    .collect();
                let what = match run.kind {
                    Kind::LockStep => "simulated seconds (end of each round)",
                    Kind::Async => "flight seconds (end of each update's motion)",
                };
                (xs, spans, what.into())
            }
        };
        let lo = spans.first().map_or(0.0, |s: &(f64, f64)| s.0.min(0.0));
        let hi = spans.last().map_or(1.0, |s| s.1);
        let x_range = match x {
            XAxis::Rounds => lo..hi,
            XAxis::Time => lo..(if hi > lo { hi * 1.01 } else { lo + 1.0 }),
        };
        Self {
            run,
            xs,
            spans,
            x_range,
            x_desc,
        }
    }

    fn points(&self) -> impl Iterator<Item = (f64, &Point)> + '_ {
        self.xs.iter().copied().zip(&self.run.points)
    }

    /// A chart on `area` with the caption, the y axis and the shared x axis.
    fn chart<'b, DB: DrawingBackend>(
        &self,
        area: &'b DrawingArea<DB, Shift>,
        caption: &str,
        y_range: Range<f64>,
        y_desc: &str,
        integer_y: bool,
    ) -> Result<Chart<'b, DB>, String> {
        let mut chart = self.build(area, caption, y_range, false)?;
        self.mesh(&mut chart, y_desc, integer_y)?;
        Ok(chart)
    }

    /// The chart without its mesh, with room on the right for a secondary axis in every panel
    /// (so that the panels' x axes line up; `right_axis`: a label area for one); with a
    /// secondary axis, draw the mesh with [`Ctx::mesh`] after setting it, or the primary
    /// labels take both sides.
    fn build<'b, DB: DrawingBackend>(
        &self,
        area: &'b DrawingArea<DB, Shift>,
        caption: &str,
        y_range: Range<f64>,
        right_axis: bool,
    ) -> Result<Chart<'b, DB>, String> {
        let mut builder = ChartBuilder::on(area);
        builder
            .caption(caption, ("sans-serif", 24))
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(80);
        if right_axis {
            builder.right_y_label_area_size(RIGHT_AXIS_W);
        } else {
            // The same width as a margin, so that the panels' x axes line up.
            builder.margin_right(14 + RIGHT_AXIS_W);
        }
        builder
            .build_cartesian_2d(self.x_range.clone(), y_range)
            .map_err(err)
    }

    /// Draws the mesh, the shared x axis and the y axis of `chart`.
    fn mesh<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
        y_desc: &str,
        integer_y: bool,
    ) -> DrawResult {
        let int_fmt = |y: &f64| integer_tick(*y);
        let real_fmt = |y: &f64| format!("{y}");
        let x_fmt = |x: &f64| {
            if (x - x.round()).abs() < 1e-9 {
                format!("{x:.0}")
            } else {
                format!("{x:.1}")
            }
        };
        let y_fmt: &dyn Fn(&f64) -> String = if integer_y { &int_fmt } else { &real_fmt };
        chart
            .configure_mesh()
            .x_desc(self.x_desc.as_str())
            .y_desc(y_desc)
            .label_style(("sans-serif", 17))
            .axis_desc_style(("sans-serif", 19))
            .x_label_formatter(&x_fmt)
            .y_label_formatter(y_fmt)
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(err)
    }
}

/// A tick label on an axis of counts: integers only.
fn integer_tick(y: f64) -> String {
    if (y - y.round()).abs() < 1e-9 {
        format!("{y:.0}")
    } else {
        String::new()
    }
}

/// How a key entry is drawn.
#[derive(Clone, Copy)]
enum Mark {
    Line(RGBColor, u32),
    Dashed(RGBColor),
    Boxed(RGBColor),
    Cross(RGBColor),
}

/// Width of the secondary axis right of the contract chart (a margin in the others).
const RIGHT_AXIS_W: u32 = 90;

/// Width of the key column right of every chart.
const KEY_W: u32 = 340;

/// Splits a panel into its chart area and its key column.
fn split<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
) -> (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>) {
    let w = area.dim_in_pixel().0;
    area.split_horizontally(w.saturating_sub(KEY_W))
}

/// Draws the panel's key in its own column, so it never hides a line.
fn key<DB: DrawingBackend>(
    side: &DrawingArea<DB, Shift>,
    entries: &[(String, Mark)],
) -> DrawResult {
    let font = ("sans-serif", 17).into_font();
    for (k, (label, mark)) in entries.iter().enumerate() {
        let y = 58 + 26 * k as i32;
        let (x0, x1) = (4, 34);
        match *mark {
            Mark::Line(c, w) => side
                .draw(&PathElement::new(vec![(x0, y), (x1, y)], c.stroke_width(w)))
                .map_err(err)?,
            Mark::Dashed(c) => side
                .draw(&DashedPathElement::new(
                    vec![(x0, y), (x1, y)],
                    6,
                    4,
                    c.stroke_width(2),
                ))
                .map_err(err)?,
            Mark::Boxed(c) => side
                .draw(&Rectangle::new(
                    [(x0 + 6, y - 7), (x1 - 6, y + 7)],
                    c.filled(),
                ))
                .map_err(err)?,
            Mark::Cross(c) => side
                .draw(&Cross::new((x0 + 15, y), 6, c.stroke_width(2)))
                .map_err(err)?,
        }
        side.draw(&Text::new(label.clone(), (x1 + 8, y - 9), font.clone()))
            .map_err(err)?;
    }
    Ok(())
}

/// The points of a step function through `(x_k, v_k)`: flat after each point until the next,
/// only where the value changes (a run of 10⁵ rounds with few changes stays small).
fn steps(xs: &[f64], vs: &[f64]) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (&x, &v) in xs.iter().zip(vs) {
        match out.last() {
            None => out.push((x, v)),
            Some(&(_, last)) if last != v => {
                out.push((x, last));
                out.push((x, v));
            }
            Some(_) => {}
        }
    }
    if let (Some(&x), Some(&v)) = (xs.last(), vs.last())
        && out.last() != Some(&(x, v))
    {
        out.push((x, v));
    }
    out
}

fn formation_error<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, ctx: &Ctx) -> DrawResult {
    let (plot, side) = split(area);
    let sum = |p: &Point, c: usize| p.z.iter().map(|z| z[c].unsigned_abs()).sum::<u64>() as f64;
    let radial: Vec<f64> = ctx.run.points.iter().map(|p| sum(p, 0)).collect();
    let angular: Vec<f64> = ctx.run.points.iter().map(|p| sum(p, 1)).collect();
    let total: Vec<f64> = radial.iter().zip(&angular).map(|(a, b)| a + b).collect();
    let top = total.iter().copied().fold(1.0, f64::max) * 1.1 + 0.5;
    let mut chart = ctx.chart(&plot, PANEL_TITLES[0], 0.0..top, "Σ|z| (index steps)", true)?;
    let mut entries = Vec::new();
    for (vals, color, width, name) in [
        (&total, BLACK, 3, "Σ(|z_r| + |z_θ|)"),
        (&radial, BLUE, 2, "Σ|z_r| (radial)"),
        (&angular, ORANGE, 2, "Σ|z_θ| (angular)"),
    ] {
        chart
            .draw_series(LineSeries::new(
                steps(&ctx.xs, vals),
                color.stroke_width(width),
            ))
            .map_err(err)?;
        entries.push((name.to_owned(), Mark::Line(color, width)));
    }
    if let Some((x, p)) = ctx.points().find(|(_, p)| p.converged) {
        chart
            .draw_series(std::iter::once(DashedPathElement::new(
                vec![(x, 0.0), (x, top)],
                8,
                6,
                GREEN.stroke_width(2),
            )))
            .map_err(err)?;
        entries.push((
            format!("converged after {} {}", ctx.run.kind.unit(), p.index),
            Mark::Dashed(GREEN),
        ));
    }
    key(&side, &entries)
}

fn z_per_follower<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    ctx: &Ctx,
    coord: usize,
) -> DrawResult {
    let (plot, side) = split(area);
    let n = ctx.run.followers();
    let all = ctx
        .run
        .points
        .iter()
        .flat_map(|p| p.z.iter().map(|z| z[coord]));
    let (lo, hi) = all.fold((0i64, 0i64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let (lo, hi) = (lo.min(-1) as f64 - 0.4, hi.max(1) as f64 + 0.4);
    let y_desc = if coord == 0 {
        "z_r (radial index)"
    } else {
        "z_θ (angular index)"
    };
    let mut chart = ctx.chart(&plot, PANEL_TITLES[1 + coord], lo..hi, y_desc, true)?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(ctx.x_range.start, 0.0), (ctx.x_range.end, 0.0)],
            BLACK.stroke_width(1),
        )))
        .map_err(err)?;
    let mut entries = Vec::new();
    for i in 0..n {
        let vals: Vec<f64> = ctx
            .run
            .points
            .iter()
            .map(|p| p.z[i][coord] as f64)
            .collect();
        let color = TAB10[i % TAB10.len()];
        // Offset each follower a little so equal values stay visible side by side.
        let offset = (i as f64 - (n as f64 - 1.0) / 2.0) * (0.25 / n.max(1) as f64);
        let pts: Vec<(f64, f64)> = steps(&ctx.xs, &vals)
            .into_iter()
            .map(|(x, v)| (x, v + offset))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(err)?;
        if i < LEGEND_FOLLOWERS {
            entries.push((format!("follower {}", i + 1), Mark::Line(color, 2)));
        }
    }
    if n > LEGEND_FOLLOWERS {
        entries.push((
            format!("… {} more (colours repeat)", n - LEGEND_FOLLOWERS),
            Mark::Line(GREY, 1),
        ));
    }
    entries.push((
        "(lines offset a little apart)".to_owned(),
        Mark::Line(WHITE, 1),
    ));
    key(&side, &entries)
}

fn distances<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, ctx: &Ctx) -> DrawResult {
    let (plot, side) = split(area);
    let run = ctx.run;
    let top = run
        .points
        .iter()
        .map(|p| p.max_consecutive)
        .fold(run.d_max, f64::max);
    let caption = format!(
        "{} (d_min = {} m, d_max = {} m)",
        PANEL_TITLES[3], run.d_min, run.d_max
    );
    let mut chart = ctx.chart(&plot, &caption, 0.0..top * 1.1, "distance (m)", false)?;
    let (x0, x1) = (ctx.x_range.start, ctx.x_range.end);
    let mut entries = Vec::new();
    for (d, name) in [(run.d_max, "d_max"), (run.d_min, "d_min")] {
        chart
            .draw_series(std::iter::once(DashedPathElement::new(
                vec![(x0, d), (x1, d)],
                10,
                6,
                RED.stroke_width(2),
            )))
            .map_err(err)?;
        entries.push((format!("{name} = {d} m"), Mark::Dashed(RED)));
    }
    let series: [(Value, RGBColor, u32, &str); 3] = [
        (|p| p.max_consecutive, BLUE, 2, "farthest consecutive pair"),
        (|p| p.min_consecutive, ORANGE, 2, "closest consecutive pair"),
        (|p| p.min_any, PURPLE, 1, "closest of any two drones"),
    ];
    for (value, color, width, name) in series {
        chart
            .draw_series(LineSeries::new(
                ctx.points().map(|(x, p)| (x, value(p))),
                color.stroke_width(width),
            ))
            .map_err(err)?;
        entries.push((name.to_owned(), Mark::Line(color, width)));
    }
    let unsafe_rounds: Vec<(f64, f64)> = ctx
        .points()
        .filter(|(_, p)| !p.safe)
        .map(|(x, p)| (x, p.min_any.min(p.min_consecutive)))
        .collect();
    if !unsafe_rounds.is_empty() {
        chart
            .draw_series(
                unsafe_rounds
                    .iter()
                    .map(|&p| Cross::new(p, 6, RED.stroke_width(2))),
            )
            .map_err(err)?;
        entries.push((
            format!(
                "outside the safe set: {} {}s",
                unsafe_rounds.len(),
                run.kind.unit()
            ),
            Mark::Cross(RED),
        ));
    }
    key(&side, &entries)
}

fn contract<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, ctx: &Ctx) -> DrawResult {
    let (plot, side) = split(area);
    let run = ctx.run;
    let per_round = run
        .points
        .iter()
        .map(|p| p.held + p.violated + p.missing)
        .max()
        .unwrap_or(2)
        .max(1) as f64;
    let violations: u64 = run.points.iter().map(|p| u64::from(p.violated)).sum();
    let caption = format!(
        "{} {}: {violations} violation{} in {} {}s",
        PANEL_TITLES[4],
        run.kind.unit(),
        if violations == 1 { "" } else { "s" },
        run.points.len(),
        run.kind.unit()
    );
    let y_desc = format!("estimates in the {}", run.kind.unit());
    let mut chart = ctx
        .build(&plot, &caption, 0.0..per_round * 1.1, true)?
        .set_secondary_coord(ctx.x_range.clone(), 0.0..(violations.max(1) as f64 * 1.1));
    ctx.mesh(&mut chart, &y_desc, true)?;
    chart
        .configure_secondary_axes()
        .y_desc("violations so far")
        .label_style(("sans-serif", 17))
        .axis_desc_style(("sans-serif", 19))
        .y_label_formatter(&|y| integer_tick(*y))
        .draw()
        .map_err(err)?;
    // Stacked bars, bottom up: held, violated, no estimate.
    let layers: [(Layer, RGBColor, &str); 3] = [
        (|p| (0, p.held), GREEN, "held: Q(ŷ) = Q(y)"),
        (
            |p| (p.held, p.held + p.violated),
            RED,
            "violated: Q(ŷ) ≠ Q(y)",
        ),
        (
            |p| (p.held + p.violated, p.held + p.violated + p.missing),
            GREY,
            "no estimate (dropout, failure)",
        ),
    ];
    let mut entries = Vec::new();
    for (range, color, name) in layers {
        chart
            .draw_series(
                ctx.spans
                    .iter()
                    .zip(&run.points)
                    .map(|(s, p)| (s, range(p)))
                    .filter(|(_, (a, b))| b > a)
                    .map(|(&(x0, x1), (a, b))| {
                        Rectangle::new([(x0, f64::from(a)), (x1, f64::from(b))], color.filled())
                    }),
            )
            .map_err(err)?;
        entries.push((name.to_owned(), Mark::Boxed(color)));
    }
    let mut cumulative = 0u64;
    let so_far: Vec<f64> = run
        .points
        .iter()
        .map(|p| {
            cumulative += u64::from(p.violated);
            cumulative as f64
        })
        .collect();
    chart
        .draw_secondary_series(LineSeries::new(
            steps(&ctx.xs, &so_far),
            BLACK.stroke_width(3),
        ))
        .map_err(err)?;
    entries.push((
        "violations so far (right axis)".to_owned(),
        Mark::Line(BLACK, 3),
    ));
    key(&side, &entries)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_line_keeps_only_the_changes_and_the_last_point() {
        let xs = [1.0, 2.0, 3.0, 4.0, 5.0];
        let vs = [3.0, 3.0, 1.0, 1.0, 1.0];
        assert_eq!(
            steps(&xs, &vs),
            vec![(1.0, 3.0), (3.0, 3.0), (3.0, 1.0), (5.0, 1.0)]
        );
    }
}
