//! Flight time to converge under each schedule (`swarm bench --schedule
//! sequential,parallel,async`).
//!
//! Flight time is the simulated time a real swarm spends in the air: each round lasts as long
//! as the longest path any drone flies in it at `swarm.speed_mps`, as the launched runtime's
//! world times it ([`swarm_runtime::world::World`]: a drone behind a mover follows it, so it
//! flies the sum of the displacements of the movers ahead of it; straight paths). A
//! `sequential` round moves one pair; a `parallel` round moves a whole set, and lasts as long
//! as its longest path.
//!
//! `async` has no rounds ([`controller::asynchronous`]): every follower's Poisson clock (rate
//! `run.tick_hz`) starts a gossip of its pair unless one of the two agents is still held; a
//! gossip changes the pair's cells at its start (both perceptions are taken then) and holds both
//! agents for its motion, the longest path of the two movers over `swarm.speed_mps` (the timing
//! of a one-pair sequential round). Its flight time to converge is the time at which the cells
//! equal the targets and no motion is in flight; concurrent gossips of disjoint pairs overlap
//! in time, and so does the waiting for ticks (perception takes no time in the simulation).
//!
//! The trial runs the controller's cells with exact perception (the agents' `move_from =
//! "cell"`: each mover flies `value(new) - value(cell)`), with the launched runtime's scheduler
//! ([`swarm_runtime::scheduler::Scheduler`]) for `sequential` and `parallel` and the
//! controller's clocks for `async`, from the `inside` distribution of [`Instance::draw`]. A unit
//! test checks the rounds against the world of a launched run, round for round.

use super::instance::{Instance, Variant};
use super::stats::{LogLogFit, loglog_fit};
use crate::plot::{Figure, PlotError, write_png_svg};
use controller::asynchronous::{AsyncClocks, AsyncError};
use controller::zsystem::{ZState, at_equilibrium, lift_angular};
use controller::{AngleUpdate, Cell, GossipLaw, Outcome, Schedule};
use plotters::coord::Shift;
use plotters::prelude::*;
use rayon::prelude::*;
use serde::Serialize;
use std::path::Path;
use swarm_runtime::motion::{Vec2, norm};
use swarm_runtime::scheduler::Scheduler;
use swarm_scenario::Scenario;

/// One trial's result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FlightTrial {
    /// Pair updates.
    pub steps: u64,
    /// Rounds (`async`: none, 0).
    pub rounds: u64,
    /// Simulated seconds in the air.
    pub flight_s: f64,
    /// Whether the cells reached the targets within the budget.
    pub converged: bool,
    /// `async`: ticks dropped because the follower or its partner was held (0 otherwise).
    pub contention: u64,
    /// Pair updates that changed a cell (the others find the pair in agreement).
    pub moves: u64,
}

/// The exact-perception gossip of the pair `(i, i+1)` (1-based lower agent `i`) on `cells`
/// (0-based): both cells updated by eq. 4, returns the two movers' displacements and whether
/// a cell changed.
fn gossip(
    law: &GossipLaw,
    cells: &mut [Cell],
    targets: &[Cell],
    off: &mut usize,
    i: usize,
) -> (Vec2, Vec2, bool) {
    let q = law.quantizer;
    let value = |c: Cell| {
        let (x, y) = q.cartesian(c);
        Vec2::new(x, y)
    };
    let (a, b) = law.pair(cells[i - 1], cells[i], targets[i - 1], targets[i]);
    let da = value(a) - value(cells[i - 1]);
    let db = value(b) - value(cells[i]);
    let changed = (a, b) != (cells[i - 1], cells[i]);
    for (k, new) in [(i - 1, a), (i, b)] {
        let was = cells[k] != targets[k];
        let now = new != targets[k];
        *off = *off + usize::from(now) - usize::from(was);
        cells[k] = new;
    }
    (da, db, changed)
}

/// The longest path of a round whose movers, in order from the leader, are displaced by
/// `disp`: the drone right behind the j-th mover flies the sum of the displacements of the
/// movers up to j.
fn longest_path(disp: impl IntoIterator<Item = Vec2>) -> f64 {
    let mut acc = Vec2::zeros();
    let mut longest = 0.0f64;
    for d in disp {
        acc += d;
        longest = longest.max(norm(acc));
    }
    longest
}

/// Runs one trial of `inst` under `schedule` from the `inside` draw of `seed` (the pair
/// choices, or under `async` the clocks, from the same seed), with at most `max_steps` pair
/// updates.
pub fn flight_trial(inst: &Instance, schedule: Schedule, seed: u64, max_steps: u64) -> FlightTrial {
    let s = &inst.scenario;
    let targets = &inst.targets;
    let cells = inst
        .draw(Variant::Inside, seed)
        .to_cells(&s.quantizer, targets);
    if schedule == Schedule::Async {
        // The inside distribution converges: no equilibrium check needed.
        return match async_trial(s, cells, targets, seed, max_steps, false) {
            Ok(t) => FlightTrial {
                steps: t.steps,
                rounds: 0,
                flight_s: t.flight_s,
                converged: t.outcome == Outcome::Target,
                contention: t.contention,
                moves: t.moves,
            },
            // The scenario validated tick_hz and speed_mps; a bad value yields no flight.
            Err(e) => {
                tracing::warn!(error = %e, "async flight trial failed");
                FlightTrial {
                    steps: 0,
                    rounds: 0,
                    flight_s: 0.0,
                    converged: false,
                    contention: 0,
                    moves: 0,
                }
            }
        };
    }
    let mut cells = cells;
    let law = s.law();
    let n = inst.followers;
    let mut sched = Scheduler::new(seed, n as u32);
    let (mut steps, mut rounds, mut flight) = (0u64, 0u64, 0.0f64);
    let speed = s.swarm.speed_mps;
    let mut off = cells.iter().zip(targets).filter(|(c, t)| c != t).count();
    let mut disp: Vec<Vec2> = Vec::new();
    let mut moves = 0u64;
    while off > 0 && steps < max_steps {
        let set = sched.next_set(schedule);
        disp.clear();
        for &lo in &set {
            let (da, db, changed) = gossip(&law, &mut cells, targets, &mut off, lo as usize);
            moves += u64::from(changed);
            disp.push(da);
            disp.push(db);
        }
        flight += longest_path(disp.iter().copied()) / speed;
        steps += set.len() as u64;
        rounds += 1;
    }
    FlightTrial {
        steps,
        rounds,
        flight_s: flight,
        converged: off == 0,
        contention: 0,
        moves,
    }
}

/// One `async` trial on cells.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AsyncTrial {
    /// How it ended: the cells at the targets, in a closed set without them (only looked for
    /// when asked), or the step budget.
    pub outcome: Outcome,
    /// Gossips (pair updates).
    pub steps: u64,
    /// Dropped ticks.
    pub contention: u64,
    /// Gossips that changed a cell.
    pub moves: u64,
    /// Simulated seconds until the end (the target, the equilibrium or the budget) with no
    /// motion in flight.
    pub flight_s: f64,
}

/// Runs the `async` schedule of `s` (clocks of rate `run.tick_hz` seeded by `seed`, gossips
/// timed by the longest path of the two movers over `swarm.speed_mps`, exact perception) from
/// `cells` until they equal `targets` or `max_steps` gossips; with `equilibrium`, also stops in
/// a closed set of states that cannot reach the target (the z-system's ξ or a trapped angular
/// set, looked for after every gossip that changed a cell and only when the initial errors
/// allow one: a non-zero radial sum or an angular state without a sound lift).
pub fn async_trial(
    s: &Scenario,
    mut cells: Vec<Cell>,
    targets: &[Cell],
    seed: u64,
    max_steps: u64,
    equilibrium: bool,
) -> Result<AsyncTrial, AsyncError> {
    let q = s.quantizer;
    let law = s.law();
    let speed = s.swarm.speed_mps;
    let mut clocks = AsyncClocks::new(cells.len(), s.run.tick_hz, seed)?;
    let m = q.sectors();
    let check = equilibrium && {
        let z = ZState::from_cells(&q, &cells, targets);
        let sum: i64 = z.radial.iter().sum();
        let sound = z.angular.iter().all(|&a| a == 0)
            || (s.angle_update == AngleUpdate::ShortestArc
                && lift_angular(&z.angular, m).is_some());
        !(sum == 0 && sound)
    };
    let trapped = |cells: &[Cell]| {
        check && at_equilibrium(s.angle_update, m, &ZState::from_cells(&q, cells, targets))
    };
    let mut off = cells.iter().zip(targets).filter(|(c, t)| c != t).count();
    let mut outcome = Outcome::Budget;
    if off == 0 {
        outcome = Outcome::Target;
    } else if trapped(&cells) {
        outcome = Outcome::Equilibrium;
    }
    let mut moves = 0u64;
    while outcome == Outcome::Budget && clocks.gossips() < max_steps {
        let mut changed = false;
        clocks.next_gossip(|_, pair| {
            let (da, db, c) = gossip(&law, &mut cells, targets, &mut off, pair as usize);
            changed = c;
            longest_path([da, db]) / speed
        })?;
        moves += u64::from(changed);
        if off == 0 {
            outcome = Outcome::Target;
        } else if changed && trapped(&cells) {
            outcome = Outcome::Equilibrium;
        }
    }
    Ok(AsyncTrial {
        outcome,
        steps: clocks.gossips(),
        contention: clocks.contention(),
        moves,
        flight_s: clocks.idle_at(),
    })
}

/// The trials of one `(N, schedule)` row, summarised.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightRow {
    /// `N`.
    pub n: usize,
    /// The schedule.
    pub schedule: Schedule,
    /// Trials run.
    pub trials: usize,
    /// Trials that converged within the budget.
    pub converged: usize,
    /// Mean pair updates.
    pub mean_steps: f64,
    /// Mean rounds (`None` under `async`, which has none).
    pub mean_rounds: Option<f64>,
    /// Mean flight time, simulated seconds.
    pub mean_flight_s: f64,
    /// Mean dropped ticks (`async`; 0 otherwise).
    pub mean_contention: f64,
    /// Mean pair updates that changed a cell.
    pub mean_moves: f64,
}

/// Runs `trials` trials (seeds `controller::trial_seed(seed, t)`, the same for every schedule,
/// so all schedules start from the same initial states).
pub fn flight_row(
    inst: &Instance,
    schedule: Schedule,
    trials: usize,
    seed: u64,
    max_steps: u64,
) -> FlightRow {
    let results: Vec<FlightTrial> = (0..trials)
        .into_par_iter()
        .map(|t| flight_trial(inst, schedule, controller::trial_seed(seed, t), max_steps))
        .collect();
    let k = trials.max(1) as f64;
    let mean = |f: fn(&FlightTrial) -> f64| results.iter().map(f).sum::<f64>() / k;
    FlightRow {
        n: inst.followers,
        schedule,
        trials,
        converged: results.iter().filter(|r| r.converged).count(),
        mean_steps: mean(|r| r.steps as f64),
        mean_rounds: (schedule != Schedule::Async).then(|| mean(|r| r.rounds as f64)),
        mean_flight_s: mean(|r| r.flight_s),
        mean_contention: mean(|r| r.contention as f64),
        mean_moves: mean(|r| r.moves as f64),
    }
}

/// The fitted slopes of one schedule's rows: flight time and steps against `N` (log-log).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightFit {
    /// The schedule.
    pub schedule: Schedule,
    /// `ln flight_s` against `ln N`.
    pub flight: Option<LogLogFit>,
    /// `ln steps` against `ln N`.
    pub steps: Option<LogLogFit>,
}

/// The fits per schedule present in `rows`.
pub fn flight_fits(rows: &[FlightRow]) -> Vec<FlightFit> {
    Schedule::ALL
        .iter()
        .filter(|s| rows.iter().any(|r| r.schedule == **s))
        .map(|&schedule| {
            let of = |f: fn(&FlightRow) -> f64| {
                let pts: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|r| r.schedule == schedule && r.converged == r.trials)
                    .map(|r| (r.n as f64, f(r)))
                    .collect();
                loglog_fit(&pts)
            };
            FlightFit {
                schedule,
                flight: of(|r| r.mean_flight_s),
                steps: of(|r| r.mean_steps),
            }
        })
        .collect()
}

/// `sequential` flight time over `schedule`'s flight time at each `N` with both rows.
pub fn flight_factors_of(rows: &[FlightRow], schedule: Schedule) -> Vec<(usize, f64)> {
    let mut out = Vec::new();
    for r in rows.iter().filter(|r| r.schedule == Schedule::Sequential) {
        if let Some(p) = rows.iter().find(|p| p.n == r.n && p.schedule == schedule)
            && p.mean_flight_s > 0.0
        {
            out.push((r.n, r.mean_flight_s / p.mean_flight_s));
        }
    }
    out
}

/// `sequential` flight time over `parallel` flight time at each `N` with both rows.
pub fn flight_factors(rows: &[FlightRow]) -> Vec<(usize, f64)> {
    flight_factors_of(rows, Schedule::Parallel)
}

/// The factor of row `r`: `sequential` flight time over `r`'s (`None` for `sequential` rows
/// and where there is no sequential row at the same `N`).
fn factor_of(rows: &[FlightRow], r: &FlightRow) -> Option<f64> {
    if r.schedule == Schedule::Sequential {
        return None;
    }
    flight_factors_of(rows, r.schedule)
        .into_iter()
        .find(|f| f.0 == r.n)
        .map(|f| f.1)
}

/// The table `swarm bench --schedule` prints (`factor`: sequential flight time over the row's).
pub fn flight_table(rows: &[FlightRow], fits: &[FlightFit]) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{:>6} {:>11} {:>7} {:>10} {:>14} {:>14} {:>12} {:>12} {:>9}",
        "N",
        "schedule",
        "trials",
        "converged",
        "steps",
        "rounds",
        "contention",
        "flight s",
        "factor"
    );
    for r in rows {
        let factor = match r.schedule {
            Schedule::Sequential => String::new(),
            Schedule::Parallel | Schedule::Async => factor_of(rows, r)
                .map(|f| format!("{f:.2}x"))
                .unwrap_or_else(|| "-".into()),
        };
        let rounds = r
            .mean_rounds
            .map(|x| format!("{x:.1}"))
            .unwrap_or_else(|| "-".into());
        let contention = if r.schedule == Schedule::Async {
            format!("{:.1}", r.mean_contention)
        } else {
            "-".into()
        };
        let _ = writeln!(
            o,
            "{:>6} {:>11} {:>7} {:>10} {:>14.1} {:>14} {:>12} {:>12.1} {:>9}",
            r.n,
            r.schedule.name(),
            r.trials,
            r.converged,
            r.mean_steps,
            rounds,
            contention,
            r.mean_flight_s,
            factor
        );
    }
    for f in fits {
        let slope = |x: &Option<LogLogFit>| {
            x.map(|x| format!("{:.2}", x.slope))
                .unwrap_or_else(|| "-".into())
        };
        let _ = writeln!(
            o,
            "fitted slope ({}): flight time ~ N^{}, steps ~ N^{}",
            f.schedule.name(),
            slope(&f.flight),
            slope(&f.steps)
        );
    }
    o
}

/// `flight.csv` (`factor`: sequential flight time over the row's; `mean_rounds` empty under
/// `async`; `mean_moves`: pair updates that changed a cell).
pub fn flight_csv(rows: &[FlightRow]) -> String {
    let mut o = String::from(
        "n,schedule,trials,converged,mean_steps,mean_rounds,mean_flight_s,factor,mean_contention,mean_moves\n",
    );
    for r in rows {
        let factor = factor_of(rows, r)
            .map(|f| format!("{f:.4}"))
            .unwrap_or_default();
        let rounds = r.mean_rounds.map(|x| format!("{x:.3}")).unwrap_or_default();
        o.push_str(&format!(
            "{},{},{},{},{:.3},{},{:.3},{},{:.3},{:.3}\n",
            r.n,
            r.schedule.name(),
            r.trials,
            r.converged,
            r.mean_steps,
            rounds,
            r.mean_flight_s,
            factor,
            r.mean_contention,
            r.mean_moves
        ));
    }
    o
}

/// Draws `flight.png` and `flight.svg`: flight time (solid) and gossip steps (dashed, right
/// axis scale shared in log space) against `N` per schedule, log-log, with the fitted slopes
/// and the factor at each `N` in the legend.
pub fn flight_plot(
    png: &Path,
    svg: &Path,
    title: &str,
    rows: &[FlightRow],
    fits: &[FlightFit],
) -> Result<(), PlotError> {
    if !rows.iter().any(|r| r.mean_flight_s > 0.0) {
        return Err(PlotError::NoData {
            figure: "the flight-time plot",
            reason: "no row has a positive flight time".into(),
        });
    }
    write_png_svg(png, svg, (1400, 900), &Drawing { title, rows, fits })
}

/// The figure's data, drawn by [`draw`] on either backend.
struct Drawing<'a> {
    title: &'a str,
    rows: &'a [FlightRow],
    fits: &'a [FlightFit],
}

impl Figure for Drawing<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        draw(root, self.title, self.rows, self.fits)
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    rows: &[FlightRow],
    fits: &[FlightFit],
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let n_min = rows.iter().map(|r| r.n).min().unwrap_or(2) as f64;
    let n_max = rows.iter().map(|r| r.n).max().unwrap_or(4) as f64;
    let vals = rows
        .iter()
        .flat_map(|r| [r.mean_flight_s, r.mean_steps])
        .filter(|v| *v > 0.0 && v.is_finite());
    let (y_min, y_max) = vals.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let mut keys: Vec<f64> = rows.iter().map(|r| r.n as f64).collect();
    keys.sort_by(f64::total_cmp);
    keys.dedup();
    let x_range = ((n_min / 1.3)..(n_max * 1.3))
        .log_scale()
        .with_key_points(keys);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 24))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x_range, ((y_min / 3.0)..(y_max * 3.0)).log_scale())
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("followers N")
        .y_desc("flight time to converge, s (solid) / gossip steps (dashed)")
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .draw()
        .map_err(|x| e(&x))?;
    for (schedule, color) in [
        (Schedule::Sequential, RGBColor(31, 119, 180)),
        (Schedule::Parallel, RGBColor(214, 39, 40)),
        (Schedule::Async, RGBColor(44, 160, 44)),
    ] {
        let mut rs: Vec<&FlightRow> = rows.iter().filter(|r| r.schedule == schedule).collect();
        rs.sort_by_key(|r| r.n);
        if rs.is_empty() {
            continue;
        }
        let fit = fits.iter().find(|f| f.schedule == schedule);
        let slope = |x: Option<&LogLogFit>| {
            x.map(|x| format!("{:.2}", x.slope))
                .unwrap_or_else(|| "-".into())
        };
        let flight: Vec<(f64, f64)> = rs.iter().map(|r| (r.n as f64, r.mean_flight_s)).collect();
        let steps: Vec<(f64, f64)> = rs.iter().map(|r| (r.n as f64, r.mean_steps)).collect();
        let factor_text = flight_factors_of(rows, schedule)
            .iter()
            .map(|(n, f)| format!("{n}: {f:.1}x"))
            .collect::<Vec<_>>()
            .join(", ");
        let extra = if schedule != Schedule::Sequential && !factor_text.is_empty() {
            format!("; sequential / {} at N = {factor_text}", schedule.name())
        } else {
            String::new()
        };
        chart
            .draw_series(LineSeries::new(flight.clone(), color.stroke_width(3)))
            .map_err(|x| e(&x))?
            .label(format!(
                "{}: flight time, slope {}{extra}",
                schedule.name(),
                slope(fit.and_then(|f| f.flight.as_ref()))
            ))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 30, y)], color.stroke_width(3))
            });
        chart
            .draw_series(flight.iter().map(|&p| Circle::new(p, 5, color.filled())))
            .map_err(|x| e(&x))?;
        chart
            .draw_series(DashedLineSeries::new(steps, 10, 7, color.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label(format!(
                "{}: gossip steps, slope {}",
                schedule.name(),
                slope(fit.and_then(|f| f.steps.as_ref()))
            ))
            .legend(move |(x, y)| {
                plotters::element::DashedPathElement::new(
                    vec![(x, y), (x + 30, y)],
                    6,
                    4,
                    color.stroke_width(2),
                )
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 17))
        .draw()
        .map_err(|x| e(&x))?;
    Ok(())
}

#[cfg(test)]
mod tests;
