//! Safety of the motion that is flown (docs/model.md §7).
//!
//! The paper's Theorem 2 is about cells: every cell the z-system visits lies in the safe band.
//! The drones fly between cells, and every drone of the swarm can meet every other one, not
//! only its predecessor. This module decides safety for the motion the runtime flies, over
//! every state the z-system can reach, in three parts:
//!
//! - **The reachable box.** The radial offsets never leave `[min z_r, max z_r]` of the initial
//!   state and, under the sound angular condition, the lifted angular offsets never leave
//!   `[min ẑ_θ, max ẑ_θ]` (both windows never widen, docs/model.md §1 and §2). So follower
//!   `i`'s cell is always `(k_i* + z_r, s_i* + ẑ_θ)` with both offsets in their windows, and its
//!   true relative position is that cell's value plus its initial offset `e_i` (the true initial
//!   position minus the value of its initial cell; 0 when the initial state is given as cells):
//!   a mover moves by `value(new) - value(old)` (moves from the cell, docs/model.md §3), so
//!   `y_i - value(c_i)` never changes while the perception contract holds.
//! - **Consecutive drones: the chords.** One gossip takes a follower from offset `z` to
//!   `z + round(ω (w - z))` for a partner offset `w`; with both in the window, the set of
//!   transitions per coordinate is finite. Every (radial, angular) pair of transitions is
//!   enumerated (a superset of what one gossip does) and the distance of the flown path to the
//!   predecessor is computed exactly: for `straight` the minimum over a segment (closed form),
//!   for `log-polar` the smaller end radius (the radius is monotone between the two). Under
//!   every schedule a relative position `y_i` changes only while `i` itself moves (an agent
//!   behind a moving pair translates with its predecessor), so this covers `parallel` and
//!   `async` too.
//! - **Any two drones.** Drones `a < b` are `Σ_{i=a+1..b} y_i` apart. Each `y_i` stays, at every
//!   instant of every schedule, inside the region `G_i`: the annular sector of its box (for
//!   `straight`, whose chords leave the sector, its convex hull, which has the same minimum of
//!   every linear function). For a unit vector `u`, `|Σ y_i| >= u · Σ y_i >= Σ_i min_{G_i} u · p`,
//!   so the maximum over directions of that sum is a lower bound on the distance; it is
//!   computed over 2,048 directions (a coarse pass of 32 first), each exact, so the bound is
//!   sound whatever the resolution.
//! - **The capture skew of the schedule.** Under `sequential` and `parallel` the drones are at
//!   rest while they capture (a round starts when the last motion has ended), so a capture
//!   delay moves nothing. Under `async` a gossip holds its two movers, so `y_m` does not change
//!   while `m` waits for its captures; what the skew `τ` between the two captures injects is the
//!   predecessor's displacement, moved by the motions of other pairs ahead of it: at most
//!   `c(m)` of them at once (`floor((m - 1) / 2)` disjoint pairs among agents `1..m-1`), each
//!   moving an agent at most `κ v` (`κ = 1` for `straight`, whose motions are timed by the
//!   longest path; `2 a^{Δk}` for `log-polar`, whose speed varies along the spiral). So the
//!   estimate is off by `ε_m <= c(m) κ v τ` (not `2 v τ`: the mover itself is held). The contract
//!   of the flown quantizer still holds when the disc of radius `ε_m` around every reachable
//!   position lies inside its cell; `τ` must be bounded by `[run] max_skew_ms`, which the agents
//!   enforce (an estimate whose captures are further apart is discarded).

/// The any-pair bound: the annular sectors and their support functions.
mod region;
/// The capture skew of the schedule.
mod skew;
/// The motions that start in one state, for the verifier.
mod state;

pub use state::{StateMotions, state_motions};

use crate::clearance::min_distance_linear;
use crate::motion::{PathKind, Vec2, norm};
use crate::quantizer::{Cell, LogPolarQuantizer, Omega};
use crate::schedule::Schedule;
use region::{SectorRegion, any_pair_bound};
use serde::Serialize;
use skew::skew_check;
use std::collections::{BTreeMap, BTreeSet};

/// Directions of the coarse pass of the any-pair bound.
const COARSE_DIRECTIONS: usize = 32;
/// Directions of the fine pass of the any-pair bound.
pub const FINE_DIRECTIONS: usize = 2048;
/// The largest window (offsets in it) whose transitions are enumerated.
const MAX_WINDOW: i64 = 4096;
/// Above this many (radial × angular) transitions per follower, a follower with an initial
/// offset is checked with the bound `|p + e| >= |p| - |e|` instead of exactly.
const MAX_EXACT_TRANSITIONS: usize = 200_000;

/// How the perception model relates to the contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PerceptionClass {
    /// `exact`: the estimate is the truth (the skewed truth under `async`).
    Exact,
    /// `contract`: the estimate is uniform in the cell of the (skewed) truth.
    Contract,
    /// Any other model: the contract is assumed and monitored at runtime, not proven.
    Assumed,
}

/// The capture skew a schedule allows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum SkewSpec {
    /// Lock-step rounds: the drones are at rest while they capture.
    AtRest,
    /// `async` with the captures of an estimate at most this many seconds apart (enforced).
    Bounded {
        /// `τ`, seconds.
        max_skew_s: f64,
    },
    /// `async` without a bound on the capture skew.
    Unbounded,
}

/// The motion the runtime flies.
#[derive(Debug, Clone)]
pub struct FlightSpec<'a> {
    /// How a mover's relative position travels between cells.
    pub path: PathKind,
    /// Which pairs move at once.
    pub schedule: Schedule,
    /// Per follower, the true initial relative position minus the value of its initial cell,
    /// metres; empty when every follower starts at its cell's value.
    pub offsets: &'a [Vec2],
    /// The capture skew.
    pub skew: SkewSpec,
    /// How the perception model relates to the contract.
    pub perception: PerceptionClass,
    /// `swarm.speed_mps`: the speed every motion is timed by.
    pub speed_mps: f64,
}

/// What the cells-only checks established and the flight checks build on.
#[derive(Debug, Clone, Copy)]
pub struct Lattice<'a> {
    /// The flown quantizer.
    pub quantizer: LogPolarQuantizer,
    /// `ω`.
    pub omega: Omega,
    /// `d_min`, metres.
    pub d_min: f64,
    /// `d_max`, metres.
    pub d_max: f64,
    /// Target cells.
    pub targets: &'a [Cell],
    /// The radial window `[min z_r, max z_r]`.
    pub radial: (i64, i64),
    /// The lifted angular window `[min ẑ_θ, max ẑ_θ]` (`(0, 0)` when nothing turns).
    pub angular: (i64, i64),
}

/// One check of the flown motion.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlownCheck {
    /// Stable id: `initial_offsets`, `motion_consecutive`, `motion_any_pair`, `capture_skew`.
    pub id: &'static str,
    /// Human title.
    pub title: &'static str,
    /// Whether it holds.
    pub holds: bool,
    /// What was computed.
    pub detail: String,
    /// Why the verdict is `not-guaranteed` because of it, and what would make it safe.
    pub reason: Option<String>,
}

/// The numbers behind the checks (`swarm check --json`, key `flight`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlownReport {
    /// The path flown.
    pub path: PathKind,
    /// The schedule.
    pub schedule: Schedule,
    /// How the perception model relates to the contract (the verdict assumes the contract
    /// for [`PerceptionClass::Assumed`]).
    pub perception: PerceptionClass,
    /// The checks, in order.
    pub checks: Vec<FlownCheck>,
    /// Smallest distance of a follower to its predecessor over every reachable transition.
    pub min_consecutive_m: f64,
    /// The follower, and the cells of that transition.
    pub min_consecutive_at: Option<(usize, Cell, Cell)>,
    /// Largest distance of a follower to its predecessor.
    pub max_consecutive_m: f64,
    /// Lower bound on the distance of any two non-consecutive drones (`None` with fewer than
    /// two followers).
    pub min_any_lower_bound_m: Option<f64>,
    /// The two drones of that bound.
    pub min_any_pair: Option<(usize, usize)>,
    /// Cells of the followers between them at the bound's worst direction, and the distance
    /// that configuration of the box really has.
    pub min_any_example: Option<(Vec<Cell>, f64)>,
    /// `ε_m` per follower: the largest error the capture skew adds to its estimate, metres.
    pub skew_error_m: Vec<f64>,
    /// When the box bound failed and `check` explored the reachable states exactly instead,
    /// their number (the checks' details then give the exact distances).
    pub exact_states: Option<usize>,
}

impl FlownReport {
    /// Whether every check holds.
    pub fn holds(&self) -> bool {
        self.checks.iter().all(|c| c.holds)
    }

    /// The check with this [`FlownCheck::id`], `None` when it was not made.
    pub fn get(&self, id: &str) -> Option<&FlownCheck> {
        self.checks.iter().find(|c| c.id == id)
    }
}

/// `(z, z + round(ω (w - z)))` for every `z`, `w` in `[lo, hi]`.
pub fn transitions(omega: Omega, lo: i64, hi: i64) -> Vec<(i64, i64)> {
    let mut set = BTreeSet::new();
    for z in lo..=hi {
        for w in lo..=hi {
            set.insert((z, z + omega.round_times(w - z)));
        }
    }
    set.into_iter().collect()
}

fn vec_of(q: &LogPolarQuantizer, c: Cell) -> Vec2 {
    let (x, y) = q.cartesian(c);
    Vec2::new(x, y)
}

/// The number of motions of other pairs that can move follower `m`'s predecessor while `m`
/// captures under `async` (1-based `m` of `n` followers).
pub fn concurrent_ahead(m: usize, n: usize) -> usize {
    // Lower mover of (m, m+1): predecessor m-1, moved by pairs (j, j+1), j + 1 <= m - 1.
    // Upper mover of (m-1, m): predecessor m-1 is held; moved by pairs j + 1 <= m - 2.
    let lower = if m < n { (m.saturating_sub(1)) / 2 } else { 0 };
    let upper = if m >= 2 { (m.saturating_sub(2)) / 2 } else { 0 };
    lower.max(upper)
}

/// Decides the flown motion (see the module docs).
pub fn check_flight(l: &Lattice<'_>, spec: &FlightSpec<'_>) -> FlownReport {
    let q = l.quantizer;
    let n = l.targets.len();
    let zero = Vec2::zeros();
    let offset = |i: usize| spec.offsets.get(i).copied().unwrap_or(zero);
    let mut checks = Vec::new();
    let (rlo, rhi) = l.radial;
    let (alo, ahi) = l.angular;
    let mut report = FlownReport {
        path: spec.path,
        schedule: spec.schedule,
        perception: spec.perception,
        checks: Vec::new(),
        min_consecutive_m: f64::INFINITY,
        min_consecutive_at: None,
        max_consecutive_m: 0.0,
        min_any_lower_bound_m: None,
        min_any_pair: None,
        min_any_example: None,
        skew_error_m: vec![0.0; n],
        exact_states: None,
    };
    if rhi - rlo > MAX_WINDOW || ahi - alo > MAX_WINDOW {
        checks.push(FlownCheck {
            id: "motion_consecutive",
            title: "the flown motion keeps consecutive drones in the safe set",
            holds: false,
            detail: format!(
                "the windows of the offsets (radial {rlo}..={rhi}, angular {alo}..={ahi}) are too wide to enumerate (more than {MAX_WINDOW})"
            ),
            reason: Some(format!(
                "the offsets span more than {MAX_WINDOW} cells: the motion between them is not decided"
            )),
        });
        report.checks = checks;
        return report;
    }
    let cell = |i: usize, zr: i64, za: i64| -> Cell {
        let t = l.targets[i];
        let k = (i64::from(t.k) + zr).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
        Cell::new(k, q.sector_add(t.s, za))
    };

    // Initial offsets: every reachable cell's value plus the offset stays in that cell.
    if spec.offsets.iter().any(|e| norm(*e) > 0.0) {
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
        checks.push(FlownCheck {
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
        });
    }

    // Consecutive drones: the chord (or spiral) of every transition.
    let tr = transitions(l.omega, rlo, rhi);
    let ta = transitions(l.omega, alo, ahi);
    let straight = spec.path == PathKind::Straight;
    let mut worst_min = (f64::INFINITY, 0usize, Cell::new(0, 0), Cell::new(0, 0));
    let mut worst_max = 0.0f64;
    let theta_b = q.step_angle();
    for i in 0..n {
        let e = offset(i);
        let en = norm(e);
        let exact_offsets = en > 0.0 && tr.len() * ta.len() <= MAX_EXACT_TRANSITIONS;
        if exact_offsets {
            for &(zr, zr2) in &tr {
                for &(za, za2) in &ta {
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
        for &(za, za2) in &ta {
            dang.entry(za2 - za).or_insert((za, za2));
        }
        for &(zr, zr2) in &tr {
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
    report.min_consecutive_m = worst_min.0;
    report.min_consecutive_at =
        (worst_min.1 > 0).then_some((worst_min.1, worst_min.2, worst_min.3));
    report.max_consecutive_m = worst_max;
    let cons_ok = worst_min.0 > l.d_min && worst_max < l.d_max;
    let path_name = if straight { "straight" } else { "log-polar" };
    let (f, c1, c2) = (worst_min.1, worst_min.2, worst_min.3);
    checks.push(FlownCheck {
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
    });

    // Any two drones.
    if n >= 2 {
        let sectors: Vec<SectorRegion> = (0..n)
            .map(|i| {
                let t = l.targets[i];
                SectorRegion {
                    r_lo: q.radial_value(cell(i, rlo, 0).k),
                    r_hi: q.radial_value(cell(i, rhi, 0).k),
                    t_lo: (f64::from(t.s) + alo as f64) * theta_b,
                    t_hi: (f64::from(t.s) + ahi as f64) * theta_b,
                    e: offset(i),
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
        checks.push(FlownCheck {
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
        });
    }

    // The capture skew of the schedule.
    checks.push(skew_check(l, spec, &tr, &cell, &mut report.skew_error_m));
    report.checks = checks;
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn lattice<'a>(
        q: LogPolarQuantizer,
        targets: &'a [Cell],
        r: (i64, i64),
        a: (i64, i64),
    ) -> Lattice<'a> {
        Lattice {
            quantizer: q,
            omega: Omega::new(0.6).expect("omega"),
            d_min: 2.0,
            d_max: 20.0,
            targets,
            radial: r,
            angular: a,
        }
    }

    fn spec(path: PathKind, schedule: Schedule, skew: SkewSpec) -> FlightSpec<'static> {
        FlightSpec {
            path,
            schedule,
            offsets: &[],
            skew,
            perception: PerceptionClass::Exact,
            speed_mps: 5.0,
        }
    }

    #[test]
    fn the_issue_chord_is_found_and_log_polar_paths_avoid_it() {
        // Targets (7, 0) x3, z_r = (-3, -2, 5), lifted z_θ = (-3, 3, 0): follower 1 flies
        // (4, 13) -> (5, 1), a straight chord 1.906 m from its predecessor.
        let q = LogPolarQuantizer::new(1.25, 16).expect("q");
        let t = [Cell::new(7, 0); 3];
        let l = lattice(q, &t, (-3, 5), (-3, 3));
        let r = check_flight(
            &l,
            &spec(PathKind::Straight, Schedule::Sequential, SkewSpec::AtRest),
        );
        let c = r.get("motion_consecutive").expect("check");
        assert!(!c.holds, "{c:?}");
        assert!(r.min_consecutive_m < 1.907, "{}", r.min_consecutive_m);
        assert!(c.reason.as_deref().is_some_and(|s| s.contains("log-polar")));
        let r = check_flight(
            &l,
            &spec(PathKind::LogPolar, Schedule::Sequential, SkewSpec::AtRest),
        );
        let c = r.get("motion_consecutive").expect("check");
        assert!(c.holds, "{c:?}");
        assert!((r.min_consecutive_m - q.radial_value(4)).abs() < 1e-9);
    }

    #[test]
    fn the_chord_minimum_matches_a_fine_sampling_of_every_transition() {
        let q = LogPolarQuantizer::new(1.3, 12).expect("q");
        let t = [Cell::new(6, 3), Cell::new(5, 9)];
        let l = lattice(q, &t, (-2, 1), (-2, 2));
        let r = check_flight(
            &l,
            &spec(PathKind::Straight, Schedule::Sequential, SkewSpec::AtRest),
        );
        let mut sampled = f64::INFINITY;
        let omega = l.omega;
        for (i, tc) in t.iter().enumerate() {
            let _ = i;
            for (zr, zr2) in transitions(omega, -2, 1) {
                for (za, za2) in transitions(omega, -2, 2) {
                    let c1 = Cell::new(tc.k + zr as i32, q.sector_add(tc.s, za));
                    let c2 = Cell::new(tc.k + zr2 as i32, q.sector_add(tc.s, za2));
                    let (p, p2) = (vec_of(&q, c1), vec_of(&q, c2));
                    for j in 0..=2000 {
                        let s = j as f64 / 2000.0;
                        sampled = sampled.min(norm(p + (p2 - p) * s));
                    }
                }
            }
        }
        assert!(r.min_consecutive_m <= sampled + 1e-12);
        assert!(
            r.min_consecutive_m >= sampled - 1e-3,
            "{} vs {sampled}",
            r.min_consecutive_m
        );
    }

    proptest! {
        /// The any-pair bound never exceeds the distance of any configuration of the box, nor
        /// of any point on the chords between box cells.
        #[test]
        fn the_any_pair_bound_is_below_every_configuration_of_the_box(
            ks in proptest::collection::vec(4i32..9, 3..5),
            ss in proptest::collection::vec(0u32..16, 3..5),
            picks in proptest::collection::vec((0i64..3, 0i64..3, 0i64..3, 0i64..3, 0.0f64..=1.0), 5),
        ) {
            let n = ks.len().min(ss.len());
            let q = LogPolarQuantizer::new(1.25, 16).expect("q");
            let t: Vec<Cell> = (0..n).map(|i| Cell::new(ks[i], ss[i])).collect();
            let l = Lattice { d_min: 0.5, ..lattice(q, &t, (-1, 1), (-1, 1)) };
            let r = check_flight(&l, &spec(PathKind::Straight, Schedule::Async, SkewSpec::AtRest));
            let bound = r.min_any_lower_bound_m.expect("bound");
            let (a, b) = r.min_any_pair.expect("pair");
            prop_assert!(b >= a + 2);
            // Every pair of drones: the sum over any configuration with chords.
            for a in 0..n - 1 {
                for b in a + 2..=n {
                    let mut sum = Vec2::zeros();
                    for i in a..b {
                        let (z1, w1, z2, w2, s) = picks[i % picks.len()];
                        let c1 = Cell::new(t[i].k + z1 as i32 - 1, q.sector_add(t[i].s, w1 - 1));
                        let c2 = Cell::new(t[i].k + z2 as i32 - 1, q.sector_add(t[i].s, w2 - 1));
                        let (p, p2) = (vec_of(&q, c1), vec_of(&q, c2));
                        sum += p + (p2 - p) * s;
                    }
                    prop_assert!(bound <= norm(sum) + 1e-9, "bound {} > {} for ({}, {})", bound, norm(sum), a, b);
                }
            }
        }
    }

    #[test]
    fn a_v_formation_lets_two_non_consecutive_drones_meet() {
        // Followers alternate left and right of the leader's line: 1 and 3 can coincide.
        let q = LogPolarQuantizer::new(1.25, 16).expect("q");
        let t = [
            Cell::new(5, 6),
            Cell::new(7, 12),
            Cell::new(7, 4),
            Cell::new(7, 12),
        ];
        let l = lattice(q, &t, (-2, 2), (-1, 1));
        let r = check_flight(
            &l,
            &spec(PathKind::Straight, Schedule::Sequential, SkewSpec::AtRest),
        );
        let c = r.get("motion_any_pair").expect("check");
        assert!(!c.holds, "{c:?}");
        let (a, b) = r.min_any_pair.expect("pair");
        assert!(b >= a + 2);
        assert!(
            c.reason
                .as_deref()
                .is_some_and(|s| s.contains(&format!("drones {a} and {b}")))
        );
    }

    #[test]
    fn async_needs_a_skew_bound_only_where_other_pairs_can_move() {
        let q = LogPolarQuantizer::new(1.25, 16).expect("q");
        for n in [2usize, 3] {
            assert!((1..=n).all(|m| concurrent_ahead(m, n) == 0));
        }
        assert_eq!(concurrent_ahead(3, 4), 1);
        assert_eq!(concurrent_ahead(4, 4), 1);
        assert_eq!(concurrent_ahead(5, 6), 2);
        let t = [Cell::new(7, 8); 6];
        let l = lattice(q, &t, (-1, 1), (-1, 1));
        let r = check_flight(
            &l,
            &spec(PathKind::Straight, Schedule::Async, SkewSpec::Unbounded),
        );
        let c = r.get("capture_skew").expect("check");
        assert!(
            !c.holds
                && c.reason
                    .as_deref()
                    .is_some_and(|s| s.contains("run.max_skew_ms"))
        );
        let r = check_flight(
            &l,
            &spec(
                PathKind::Straight,
                Schedule::Async,
                SkewSpec::Bounded { max_skew_s: 0.01 },
            ),
        );
        let c = r.get("capture_skew").expect("check");
        assert!(c.holds, "{c:?}");
        // 2 motions ahead x 5 m/s x 10 ms = 0.1 m for follower 5.
        assert!((r.skew_error_m[4] - 0.1).abs() < 1e-12);
        let r = check_flight(
            &l,
            &spec(
                PathKind::Straight,
                Schedule::Async,
                SkewSpec::Bounded { max_skew_s: 0.5 },
            ),
        );
        let c = r.get("capture_skew").expect("check");
        assert!(!c.holds, "{c:?}");
        let r = check_flight(
            &l,
            &spec(
                PathKind::Straight,
                Schedule::Sequential,
                SkewSpec::Unbounded,
            ),
        );
        assert!(r.checks.iter().all(|c| c.id != "capture_skew" || c.holds));
    }

    #[test]
    fn an_offset_that_leaves_its_cell_is_refused() {
        let q = LogPolarQuantizer::new(1.25, 16).expect("q");
        let t = [Cell::new(7, 0); 2];
        let l = lattice(q, &t, (-1, 1), (0, 0));
        // 0.4 m outward at r = 4.77 m is ln(5.17/4.77) = 0.08 < ½ ln 1.25 = 0.11 in (7, 0), but at
        // k = 6 (3.81 m) it is ln(4.21/3.81) = 0.1, and tangentially 0.6 m is 9° > 11.25°/...
        let off = [Vec2::new(0.0, 0.9), Vec2::zeros()];
        let s = FlightSpec {
            offsets: &off,
            ..spec(PathKind::Straight, Schedule::Sequential, SkewSpec::AtRest)
        };
        let r = check_flight(&l, &s);
        let c = r.get("initial_offsets").expect("check");
        assert!(!c.holds, "{c:?}");
        let off = [Vec2::new(0.0, 0.05), Vec2::zeros()];
        let s = FlightSpec {
            offsets: &off,
            ..spec(PathKind::Straight, Schedule::Sequential, SkewSpec::AtRest)
        };
        let r = check_flight(&l, &s);
        let c = r.get("initial_offsets").expect("check");
        assert!(c.holds, "{c:?}");
    }
}
