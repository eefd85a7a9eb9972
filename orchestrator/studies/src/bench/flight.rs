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
mod tests {
    use super::*;
    use crate::bench::instance::ScenarioSource;
    use swarm_protocol::agent_to_orchestrator::{Action, Estimate, RoundReport};
    use swarm_runtime::motion::PathKind;
    use swarm_runtime::world::{Flight, World};

    /// What an exact-perception agent `m` reports after its move with `partner`
    /// (`move_from = "cell"`).
    fn report(
        w: &World,
        law: &controller::GossipLaw,
        targets: &[Cell],
        m: usize,
        partner: usize,
    ) -> RoundReport {
        let q = law.quantizer;
        let cell = |i: usize| {
            let y = w.y(i);
            q.cell_of_cartesian(y.x, y.y).expect("cell")
        };
        let (mine, theirs) = (cell(m), cell(partner));
        let new = law.one(mine, theirs, targets[m - 1], targets[partner - 1]);
        let v = |c: Cell| {
            let (x, y) = q.cartesian(c);
            Vec2::new(x, y)
        };
        RoundReport {
            round: 1,
            agent: m as u32,
            estimate: Estimate::Seen(w.y(m).into()),
            cell: Some(mine).into(),
            action: Action::Moved {
                to: new.into(),
                by: (v(new) - v(mine)).into(),
            },
        }
    }

    #[test]
    fn the_flight_time_is_the_launched_worlds_round_for_round() -> anyhow::Result<()> {
        let source = ScenarioSource::load(None)?;
        let inst = Instance::new(&source, 10)?;
        // `async` has no rounds (and the launched runtime's stop-gap draws it as sequential).
        for schedule in [Schedule::Sequential, Schedule::Parallel] {
            let seed = controller::trial_seed(3, 0);
            let mine = flight_trial(&inst, schedule, seed, 1_000_000);
            assert!(mine.converged);
            // The same trial in the launched runtime's world, with exact agents' reports.
            let s = &inst.scenario;
            let q = s.quantizer;
            let cells = inst.draw(Variant::Inside, seed).to_cells(&q, &inst.targets);
            let y: Vec<Vec2> = cells
                .iter()
                .map(|c| {
                    let (x, y) = q.cartesian(*c);
                    Vec2::new(x, y)
                })
                .collect();
            let law = s.law();
            let mut w = World::new(
                Vec2::zeros(),
                &y,
                cells,
                inst.targets.clone(),
                law,
                Flight {
                    d_min: s.safety.d_min,
                    d_max: s.safety.d_max,
                    path: PathKind::Straight,
                    max_speed: s.swarm.speed_mps,
                    geofence_m: s.safety.geofence_m,
                },
            );
            let mut sched = Scheduler::new(seed, 10);
            let (mut steps, mut rounds) = (0u64, 0u64);
            while !w.converged() {
                let set = sched.next_set(schedule);
                let reports: Vec<RoundReport> = set
                    .iter()
                    .flat_map(|&lo| {
                        let i = lo as usize;
                        [
                            report(&w, &law, &inst.targets, i, i + 1),
                            report(&w, &law, &inst.targets, i + 1, i),
                        ]
                    })
                    .collect();
                let refs: Vec<&RoundReport> = reports.iter().collect();
                let los: Vec<usize> = set.iter().map(|&l| l as usize).collect();
                w.apply_set(rounds + 1, &los, &refs)?;
                steps += set.len() as u64;
                rounds += 1;
            }
            assert_eq!((steps, rounds), (mine.steps, mine.rounds), "{schedule}");
            assert!(
                (w.sim_time_s() - mine.flight_s).abs() < 1e-9 * mine.flight_s.max(1.0),
                "{schedule}: world {} s, bench {} s",
                w.sim_time_s(),
                mine.flight_s
            );
        }
        Ok(())
    }

    #[test]
    fn parallel_flies_less_than_sequential_and_the_factor_grows_with_n() -> anyhow::Result<()> {
        let source = ScenarioSource::load(None)?;
        let mut rows = Vec::new();
        for n in [8, 32] {
            let inst = Instance::new(&source, n)?;
            for schedule in Schedule::ALL {
                rows.push(flight_row(&inst, schedule, 4, 7, 100_000_000));
            }
        }
        assert!(rows.iter().all(|r| r.converged == r.trials), "{rows:?}");
        let f = flight_factors(&rows);
        assert_eq!(f.len(), 2);
        // At N = 8 (7 pairs, sets of 2 or 3) the two fly about as long (0.99x over these
        // trials); at N = 32 parallel flies several times less.
        assert!(f[1].1 > 2.0 && f[1].1 > f[0].1, "factors {f:?}");
        let table = flight_table(&rows, &flight_fits(&rows));
        assert!(table.contains("fitted slope (parallel)"), "{table}");
        Ok(())
    }

    /// Mean and standard error of `f` over trials `0..k` of `inst` under `schedule`.
    fn mean_se(
        inst: &Instance,
        schedule: Schedule,
        k: usize,
        f: fn(&FlightTrial) -> f64,
    ) -> (f64, f64) {
        let xs: Vec<f64> = (0..k)
            .into_par_iter()
            .map(|t| {
                let r = flight_trial(inst, schedule, controller::trial_seed(11, t), u64::MAX);
                assert!(r.converged);
                f(&r)
            })
            .collect();
        let m = xs.iter().sum::<f64>() / k as f64;
        let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (k as f64 - 1.0);
        (m, (v / k as f64).sqrt())
    }

    /// The default scenario with `[run] tick_hz = tick`, rescaled to `n` followers.
    fn with_tick(tick: f64, n: usize) -> anyhow::Result<Instance> {
        let text = swarm_scenario::DEFAULT_SCENARIO_TOML
            .replace("[run]\n", &format!("[run]\ntick_hz = {tick}\n"));
        let dir = tempfile::tempdir()?;
        let p = dir.path().join("scenario.toml");
        std::fs::write(&p, text)?;
        let inst = Instance::new(&ScenarioSource::load(Some(&p))?, n)?;
        assert_eq!(inst.scenario.run.tick_hz, tick);
        Ok(inst)
    }

    #[test]
    fn async_flies_less_than_sequential_from_n_16_and_contention_adds_idle_gossips()
    -> anyhow::Result<()> {
        // Measured over 256 trials (debug build, seed 11, default tick_hz = 2): at N = 16
        // sequential flies 177 ± 5 s in 1167 ± 35 steps (526 that change a cell), async 123 ±
        // 4 s in 2405 ± 80 steps (721 changing); at N = 32 sequential 986 ± 24 s, 10049 steps
        // (3077 changing), async 436 ± 13 s, 20392 steps (3710 changing). Async flies less (the
        // factor 1.45x and 2.26x, > 1.15 with 64 trials: more than 3 standard errors of the
        // ratio), but it takes about twice as many gossips: a pair next to a moving pair is held
        // and its ticks are dropped, while pairs already in agreement (which hold no one: their
        // gossip moves nothing and lasts 0 s) keep gossiping at the full rate. So the chain of
        // pairs is not the uniform one: the steps ratio is 2.0x (band 1.5-2.6 with 64 trials)
        // and the changing updates 1.2-1.4x (band 1.05-1.6).
        for n in [16, 32] {
            let inst = with_tick(2.0, n)?;
            let k = 64;
            let seq = mean_se(&inst, Schedule::Sequential, k, |r| r.flight_s);
            let asy = mean_se(&inst, Schedule::Async, k, |r| r.flight_s);
            assert!(
                seq.0 / asy.0 > 1.15,
                "N = {n}: sequential {seq:?} s, async {asy:?} s"
            );
            let steps = mean_se(&inst, Schedule::Async, k, |r| r.steps as f64).0
                / mean_se(&inst, Schedule::Sequential, k, |r| r.steps as f64).0;
            assert!((1.5..2.6).contains(&steps), "N = {n}: steps ratio {steps}");
            let moves = mean_se(&inst, Schedule::Async, k, |r| r.moves as f64).0
                / mean_se(&inst, Schedule::Sequential, k, |r| r.moves as f64).0;
            assert!(
                (1.05..1.6).contains(&moves),
                "N = {n}: changing updates ratio {moves}"
            );
        }
        Ok(())
    }

    #[test]
    fn without_contention_async_takes_the_sequential_number_of_steps() -> anyhow::Result<()> {
        // tick_hz = 0.01: a gossip lasts ~0.1 s, so λd ≈ 1e-3 and almost no tick is dropped;
        // then the pairs are the sequential schedule's (controller::asynchronous tests) and so
        // is the distribution of the steps. The two means (independent pair sequences, the same
        // initial states) must agree within 4.5 standard errors of their difference (at N = 8
        // with 2000 trials that is about 8 % of the mean; measured at N = 16 with 256 trials:
        // 1167 ± 34 async against 1167 ± 35 sequential).
        let inst = with_tick(0.01, 8)?;
        let k = 2000;
        let seq = mean_se(&inst, Schedule::Sequential, k, |r| r.steps as f64);
        let asy = mean_se(&inst, Schedule::Async, k, |r| r.steps as f64);
        let tol = 4.5 * (seq.1.powi(2) + asy.1.powi(2)).sqrt();
        assert!(
            (seq.0 - asy.0).abs() < tol,
            "sequential {seq:?}, async {asy:?}, tolerance {tol}"
        );
        assert!(tol < 0.1 * seq.0, "{tol} {seq:?}");
        let dropped = mean_se(&inst, Schedule::Async, 200, |r| r.contention as f64).0
            / mean_se(&inst, Schedule::Async, 200, |r| r.steps as f64).0;
        assert!(dropped < 0.01, "dropped ticks per gossip {dropped}");
        Ok(())
    }

    #[test]
    fn every_schedule_runs_a_swarm_of_1024() -> anyhow::Result<()> {
        let source = ScenarioSource::load(None)?;
        let inst = Instance::new(&source, 1024)?;
        for schedule in Schedule::ALL {
            let row = flight_row(&inst, schedule, 2, 7, 20_000);
            assert_eq!(row.n, 1024);
            // 20 000 steps are far from convergence (~4e8): the budget ends every trial, a
            // parallel round may cross it by its set.
            assert_eq!(row.converged, 0, "{row:?}");
            assert!(
                row.mean_steps >= 20_000.0 && row.mean_steps < 20_400.0,
                "{row:?}"
            );
            assert!(
                row.mean_flight_s > 0.0 && row.mean_flight_s.is_finite(),
                "{row:?}"
            );
            assert_eq!(
                row.mean_contention > 0.0,
                schedule == Schedule::Async,
                "{row:?}"
            );
        }
        Ok(())
    }
}
