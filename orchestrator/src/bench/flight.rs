//! Flight time to converge under each schedule (`swarm bench --schedule sequential,parallel`).
//!
//! Flight time is the simulated time a real swarm spends in the air: each round lasts as long
//! as the longest path any drone flies in it at `swarm.speed_mps`, as the launched runtime's
//! world times it ([`crate::launch::world::World`]: a drone behind a mover follows it, so it
//! flies the sum of the displacements of the movers ahead of it; straight paths). A
//! `sequential` round moves one pair; a `parallel` round moves a whole set, and lasts as long
//! as its longest path.
//!
//! The trial runs the controller's cells with exact perception (the agents' `move_from =
//! "cell"`: each mover flies `value(new) - value(cell)`), with the launched runtime's scheduler
//! ([`crate::launch::scheduler::Scheduler`]), from the `inside` distribution of
//! [`Instance::draw`]. A unit test checks it against the world of a launched run, round for
//! round.

use super::instance::{Instance, Variant};
use super::stats::{LogLogFit, loglog_fit};
use crate::launch::motion::{Vec2, norm};
use crate::launch::scheduler::Scheduler;
use crate::plot::{Figure, PlotError, write_png_svg};
use controller::{Cell, Schedule};
use plotters::coord::Shift;
use plotters::prelude::*;
use rayon::prelude::*;
use serde::Serialize;
use std::path::Path;

/// One trial's result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FlightTrial {
    /// Pair updates.
    pub steps: u64,
    /// Rounds.
    pub rounds: u64,
    /// Simulated seconds in the air.
    pub flight_s: f64,
    /// Whether the cells reached the targets within the budget.
    pub converged: bool,
}

/// Runs one trial of `inst` under `schedule` from the `inside` draw of `seed` (the pair
/// choices from the same seed), with at most `max_steps` pair updates.
pub fn flight_trial(inst: &Instance, schedule: Schedule, seed: u64, max_steps: u64) -> FlightTrial {
    let s = &inst.scenario;
    let q = s.quantizer;
    let law = s.law();
    let targets = &inst.targets;
    let z = inst.draw(Variant::Inside, seed);
    let mut cells = z.to_cells(&q, targets);
    let value = |c: Cell| {
        let (x, y) = q.cartesian(c);
        Vec2::new(x, y)
    };
    let n = inst.followers;
    let mut sched = Scheduler::new(seed, n as u32);
    let (mut steps, mut rounds, mut flight) = (0u64, 0u64, 0.0f64);
    let speed = s.swarm.speed_mps;
    let mut disp: Vec<Vec2> = Vec::new();
    while cells != *targets && steps < max_steps {
        let set = sched.next_set(schedule);
        disp.clear();
        for &lo in &set {
            let i = lo as usize;
            let (a, b) = law.pair(cells[i - 1], cells[i], targets[i - 1], targets[i]);
            disp.push(value(a) - value(cells[i - 1]));
            disp.push(value(b) - value(cells[i]));
            cells[i - 1] = a;
            cells[i] = b;
        }
        // The longest path: the drone right behind the j-th mover flies the sum of the
        // displacements of the movers up to j.
        let mut acc = Vec2::zeros();
        let mut longest = 0.0f64;
        for d in &disp {
            acc += d;
            longest = longest.max(norm(acc));
        }
        flight += longest / speed;
        steps += set.len() as u64;
        rounds += 1;
    }
    FlightTrial {
        steps,
        rounds,
        flight_s: flight,
        converged: cells == *targets,
    }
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
    /// Mean rounds.
    pub mean_rounds: f64,
    /// Mean flight time, simulated seconds.
    pub mean_flight_s: f64,
}

/// Runs `trials` trials (seeds `controller::trial_seed(seed, t)`, the same for every schedule,
/// so both schedules start from the same initial states).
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
    FlightRow {
        n: inst.followers,
        schedule,
        trials,
        converged: results.iter().filter(|r| r.converged).count(),
        mean_steps: results.iter().map(|r| r.steps as f64).sum::<f64>() / k,
        mean_rounds: results.iter().map(|r| r.rounds as f64).sum::<f64>() / k,
        mean_flight_s: results.iter().map(|r| r.flight_s).sum::<f64>() / k,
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

/// `sequential` flight time over `parallel` flight time at each `N` with both rows.
pub fn flight_factors(rows: &[FlightRow]) -> Vec<(usize, f64)> {
    let mut out = Vec::new();
    for r in rows.iter().filter(|r| r.schedule == Schedule::Sequential) {
        if let Some(p) = rows
            .iter()
            .find(|p| p.n == r.n && p.schedule == Schedule::Parallel)
            && p.mean_flight_s > 0.0
        {
            out.push((r.n, r.mean_flight_s / p.mean_flight_s));
        }
    }
    out
}

/// The table `swarm bench --schedule` prints.
pub fn flight_table(rows: &[FlightRow], fits: &[FlightFit]) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{:>6} {:>11} {:>7} {:>10} {:>14} {:>14} {:>12} {:>9}",
        "N", "schedule", "trials", "converged", "steps", "rounds", "flight s", "factor"
    );
    let factors = flight_factors(rows);
    for r in rows {
        let factor = match r.schedule {
            Schedule::Parallel => factors
                .iter()
                .find(|f| f.0 == r.n)
                .map(|f| format!("{:.2}x", f.1))
                .unwrap_or_else(|| "-".into()),
            Schedule::Sequential | Schedule::Async => String::new(),
        };
        let _ = writeln!(
            o,
            "{:>6} {:>11} {:>7} {:>10} {:>14.1} {:>14.1} {:>12.1} {:>9}",
            r.n,
            r.schedule.name(),
            r.trials,
            r.converged,
            r.mean_steps,
            r.mean_rounds,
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

/// `flight.csv`.
pub fn flight_csv(rows: &[FlightRow]) -> String {
    let factors = flight_factors(rows);
    let mut o =
        String::from("n,schedule,trials,converged,mean_steps,mean_rounds,mean_flight_s,factor\n");
    for r in rows {
        let factor = factors
            .iter()
            .find(|f| f.0 == r.n && r.schedule == Schedule::Parallel)
            .map(|f| format!("{:.4}", f.1))
            .unwrap_or_default();
        o.push_str(&format!(
            "{},{},{},{},{:.3},{:.3},{:.3},{}\n",
            r.n,
            r.schedule.name(),
            r.trials,
            r.converged,
            r.mean_steps,
            r.mean_rounds,
            r.mean_flight_s,
            factor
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
    let factors = flight_factors(rows);
    let factor_text = factors
        .iter()
        .map(|(n, f)| format!("{n}: {f:.1}x"))
        .collect::<Vec<_>>()
        .join(", ");
    for (schedule, color) in [
        (Schedule::Sequential, RGBColor(31, 119, 180)),
        (Schedule::Parallel, RGBColor(214, 39, 40)),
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
        let extra = if schedule == Schedule::Parallel && !factor_text.is_empty() {
            format!("; sequential / parallel flight time at N = {factor_text}")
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
    use crate::launch::motion::PathKind;
    use crate::launch::world::{Flight, World};
    use swarm_protocol::agent_to_orchestrator::{Action, Estimate, RoundReport};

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
        for schedule in Schedule::ALL {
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
}
