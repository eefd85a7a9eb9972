//! The checks of [`super::check_flight`] on the reachable box: the initial offsets, the chords
//! of consecutive drones and the lower bound on the distance of any two drones.

use super::region::{SectorRegion, any_pair_bound};
use super::{
    FINE_DIRECTIONS, FlightSpec, FlownCheck, FlownReport, Lattice, MAX_EXACT_TRANSITIONS, vec_of,
};
use crate::clearance::min_distance_linear;
use crate::motion::{PathKind, Vec2, norm};
use crate::quantizer::Cell;
use std::collections::BTreeMap;

/// Follower `i`'s cell at offsets `(z_r, z_θ)` from its target (0-based `i`).
pub(super) type CellAt<'c> = &'c dyn Fn(usize, i64, i64) -> Cell;

/// The smallest distance to the predecessor over the transitions (with the 1-based follower, 0
/// for none, and the transition's two cells), and the largest.
type Worst = ((f64, usize, Cell, Cell), f64);

/// Follower `i`'s true initial position minus its initial cell's value (0 when not given).
fn offset(spec: &FlightSpec<'_>, i: usize) -> Vec2 {
    let zero = Vec2::zeros();
    spec.offsets.get(i).copied().unwrap_or(zero)
}

/// Initial offsets: every reachable cell's value plus the offset stays in that cell (made only
/// when some follower has an offset).
pub(super) fn initial_offsets(
    l: &Lattice<'_>,
    spec: &FlightSpec<'_>,
    cell: CellAt<'_>,
) -> FlownCheck {
    let q = l.quantizer;
    let n = l.targets.len();
    let offset = |i: usize| offset(spec, i);
    let (rlo, rhi) = l.radial;
    let (alo, ahi) = l.angular;
    let mut bad: Option<(usize, Cell, Cell)> = None;
    'outer: for i in 0..n {
        let e = offset(i);
        if norm(e) == 0.0 {
            continue;
        }
        for zr in rlo..=rhi {
            for za in alo..=ahi {
                let c = cell(i, zr, za);
                let p = vec_of(&q, c) + e;
                match q.cell_of_cartesian(p.x, p.y) {
                    Ok(got) if got == c => {}
                    Ok(got) => {
                        bad = Some((i + 1, c, got));
                        break 'outer;
                    }
                    Err(_) => {
                        bad = Some((i + 1, c, c));
                        break 'outer;
                    }
                }
            }
        }
    }
    let largest = spec.offsets.iter().map(|e| norm(*e)).fold(0.0, f64::max);
    FlownCheck {
            id: "initial_offsets",
            title: "off-lattice initial positions stay in their cells in every reachable cell",
            holds: bad.is_none(),
            detail: match bad {
                None => format!(
                    "every follower's offset from its cell's value (largest {largest:.3} m) keeps it inside each cell of the box"
                ),
                Some((f, c, got)) => format!(
                    "follower {f}'s initial offset puts it in {got} when its controller cell is {c}"
                ),
            },
            reason: bad.map(|(f, c, got)| {
                format!(
                    "follower {f} starts {:.3} m off its cell's value, and in cell {c} that offset puts its true position in {got}: the perception contract then fails without any perception error; start at the cells' values (initial.z_radial / z_angular) or closer to them",
                    norm(offset(f - 1))
                )
            }),
        }
}

/// The extreme distances to the predecessor over the chord (or spiral) of every transition
/// `tr` × `ta` of every follower.
fn worst_chords(
    l: &Lattice<'_>,
    spec: &FlightSpec<'_>,
    cell: CellAt<'_>,
    tr: &[(i64, i64)],
    ta: &[(i64, i64)],
) -> Worst {
    let q = l.quantizer;
    let n = l.targets.len();
    let offset = |i: usize| offset(spec, i);
    let straight = spec.path == PathKind::Straight;
    let mut worst_min = (f64::INFINITY, 0usize, Cell::new(0, 0), Cell::new(0, 0));
    let mut worst_max = 0.0f64;
    let theta_b = q.step_angle();
    for i in 0..n {
        let e = offset(i);
        let en = norm(e);
        let exact_offsets = en > 0.0 && tr.len() * ta.len() <= MAX_EXACT_TRANSITIONS;
        if exact_offsets {
            for &(zr, zr2) in tr {
                for &(za, za2) in ta {
                    let (c1, c2) = (cell(i, zr, za), cell(i, zr2, za2));
                    let (from, to) = (vec_of(&q, c1), vec_of(&q, c2));
                    let (p, p2) = (from + e, to + e);
                    let dmin = if straight {
                        min_distance_linear(p, p2 - p)
                    } else {
                        (norm(from).min(norm(to)) - en).max(0.0)
                    };
                    let dmax = if straight {
                        norm(p).max(norm(p2))
                    } else {
                        norm(from).max(norm(to)) + en
                    };
                    if dmin < worst_min.0 {
                        worst_min = (dmin, i + 1, c1, c2);
                    }
                    worst_max = worst_max.max(dmax);
                }
            }
            continue;
        }
        // Rotation invariance: the distance depends on the two radii and the angle between.
        let mut dang: BTreeMap<i64, (i64, i64)> = BTreeMap::new();
        for &(za, za2) in ta {
            dang.entry(za2 - za).or_insert((za, za2));
        }
        for &(zr, zr2) in tr {
            let (r1, r2) = (
                q.radial_value(cell(i, zr, 0).k),
                q.radial_value(cell(i, zr2, 0).k),
            );
            for (&d, &(za, za2)) in &dang {
                let phi = d as f64 * theta_b;
                let p = Vec2::new(r1, 0.0);
                let p2 = Vec2::new(r2 * phi.cos(), r2 * phi.sin());
                let d0 = if straight {
                    min_distance_linear(p, p2 - p)
                } else {
                    r1.min(r2)
                };
                let dmin = (d0 - en).max(0.0);
                let dmax = r1.max(r2) + en;
                if dmin < worst_min.0 {
                    worst_min = (dmin, i + 1, cell(i, zr, za), cell(i, zr2, za2));
                }
                worst_max = worst_max.max(dmax);
            }
        }
    }
    (worst_min, worst_max)
}

/// Consecutive drones: the chord (or spiral) of every transition stays in the safe set; the
/// extremes go to `report`.
pub(super) fn consecutive(
    l: &Lattice<'_>,
    spec: &FlightSpec<'_>,
    cell: CellAt<'_>,
    tr: &[(i64, i64)],
    ta: &[(i64, i64)],
    report: &mut FlownReport,
) -> FlownCheck {
    let (worst_min, worst_max) = worst_chords(l, spec, cell, tr, ta);
    let straight = spec.path == PathKind::Straight;
    report.min_consecutive_m = worst_min.0;
    report.min_consecutive_at =
        (worst_min.1 > 0).then_some((worst_min.1, worst_min.2, worst_min.3));
    report.max_consecutive_m = worst_max;
    let cons_ok = worst_min.0 > l.d_min && worst_max < l.d_max;
    let path_name = if straight { "straight" } else { "log-polar" };
    let (f, c1, c2) = (worst_min.1, worst_min.2, worst_min.3);
    FlownCheck {
        id: "motion_consecutive",
        title: "the flown motion keeps consecutive drones in the safe set (every reachable transition)",
        holds: cons_ok,
        detail: format!(
            "{} radial × {} angular transitions per follower, {path_name} paths: closest {:.3} m (follower {f}, {c1} -> {c2}), farthest {:.3} m, against ({}, {}) m",
            tr.len(),
            ta.len(),
            worst_min.0,
            worst_max,
            l.d_min,
            l.d_max
        ),
        reason: (!cons_ok).then(|| {
            if worst_min.0 <= l.d_min {
                let fix = if straight {
                    " (use motion.path = \"log-polar\", whose radius stays between the two cells' radii, or a d_min with more margin)".to_string()
                } else {
                    " (start closer to the targets, or lower d_min)".to_string()
                };
                format!(
                    "the {path_name} path of follower {f} from {c1} to {c2}, which one gossip can fly, passes {:.3} m from its predecessor, not more than d_min = {}{fix}",
                    worst_min.0, l.d_min
                )
            } else {
                format!(
                    "a reachable position is {:.3} m from its predecessor, not less than d_max = {}",
                    worst_max, l.d_max
                )
            }
        }),
    }
}

/// Any two drones: the lower bound over every direction, and a configuration of the box near
/// it (both go to `report`).
pub(super) fn any_pair(
    l: &Lattice<'_>,
    spec: &FlightSpec<'_>,
    cell: CellAt<'_>,
    report: &mut FlownReport,
) -> FlownCheck {
    let q = l.quantizer;
    let n = l.targets.len();
    let zero = Vec2::zeros();
    let offset = |i: usize| offset(spec, i);
    let (rlo, rhi) = l.radial;
    let (alo, ahi) = l.angular;
    let theta_b = q.step_angle();
    let sectors: Vec<SectorRegion> = (0..n)
        .map(|i| {
            let t = l.targets[i];
            SectorRegion {
                r_lo: q.radial_value(cell(i, rlo, 0).k),
                r_hi: q.radial_value(cell(i, rhi, 0).k),
                t_lo: (f64::from(t.s) + alo as f64) * theta_b,
                t_hi: (f64::from(t.s) + ahi as f64) * theta_b,
                e: offset(i),
                grow: spec.tracking_error_m,
            }
        })
        .collect();
    let any = any_pair_bound(&sectors, l.d_min);
    let (a, b, bound, phi) = any;
    // The configuration at the worst direction: each follower at its minimising cell.
    let u = Vec2::new(phi.cos(), phi.sin());
    let mut cells_at: Vec<Cell> = (a..b)
        .map(|i| {
            let s = &sectors[i];
            let (r, th) = s.argmin(u);
            let zr = if (r - s.r_lo).abs() <= (r - s.r_hi).abs() {
                rlo
            } else {
                rhi
            };
            let za = ((th / theta_b) - f64::from(l.targets[i].s))
                .round()
                .clamp(alo as f64, ahi as f64) as i64;
            cell(i, zr, za)
        })
        .collect();
    // A configuration of the box close to the bound: from the cells at the worst direction,
    // each follower in turn moves to the cell of its box that brings the two drones
    // closest (a few sweeps): an upper bound on the box's true minimum, and a witness.
    let pos = |j: usize, c: Cell| vec_of(&q, c) + offset(a + j);
    let mut sum = cells_at
        .iter()
        .enumerate()
        .fold(zero, |acc, (j, c)| acc + pos(j, *c));
    if (rhi - rlo + 1) * (ahi - alo + 1) <= 10_000 {
        for _ in 0..4 {
            for (j, at) in cells_at.iter_mut().enumerate() {
                let rest = sum - pos(j, *at);
                for zr in rlo..=rhi {
                    for za in alo..=ahi {
                        let c = cell(a + j, zr, za);
                        if norm(rest + pos(j, c)) < norm(rest + pos(j, *at)) {
                            *at = c;
                        }
                    }
                }
                sum = rest + pos(j, *at);
            }
        }
    }
    let example = sum;
    report.min_any_lower_bound_m = Some(bound);
    report.min_any_pair = Some((a, b));
    report.min_any_example = Some((cells_at.clone(), norm(example)));
    let ok = bound > l.d_min;
    FlownCheck {
            id: "motion_any_pair",
            title: "any two drones stay more than d_min apart (not only consecutive ones)",
            holds: ok,
            detail: format!(
                "lower bound over every reachable cell and motion ({} directions): drones {a} and {b} at least {:.3} m apart (d_min = {}); the box holds a configuration with followers {}..={b} in cells {} where they are {:.3} m apart",
                FINE_DIRECTIONS,
                bound.max(0.0),
                l.d_min,
                a + 1,
                cells_at
                    .iter()
                    .map(|c| c.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                norm(example)
            ),
            reason: (!ok).then(|| {
                format!(
                    "drones {a} and {b} (not consecutive) can come within {:.3} m of each other{}: the paper's safety covers consecutive drones only; with followers {}..={b} in cells {} they are {:.3} m apart. Choose a formation whose drones {a} and {b} are farther apart (a larger spacing_m), smaller initial errors, or a larger d_min margin",
                    bound.max(0.0),
                    if bound <= 0.0 { " (the bound reaches 0: they may collide)" } else { "" },
                    a + 1,
                    cells_at
                        .iter()
                        .map(|c| c.to_string())
                        .collect::<Vec<_>>()
                        .join(", "),
                    norm(example)
                )
            }),
        }
}
