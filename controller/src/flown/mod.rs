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

/// The checks on the reachable box: initial offsets, consecutive drones, any two drones.
mod checks;
/// The any-pair bound: the annular sectors and their support functions.
mod region;
/// The capture skew of the schedule.
mod skew;
/// The motions that start in one state, for the verifier.
mod state;

pub use state::{StateMotions, state_motions};

use crate::motion::{PathKind, Vec2, norm};
use crate::quantizer::{Cell, LogPolarQuantizer, Omega};
use crate::schedule::Schedule;
use serde::Serialize;
use skew::skew_check;
use std::collections::BTreeSet;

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
    /// `[vehicle] tracking_error_m`: a bound on how far a flown relative position `y_i` may be
    /// from its commanded path (the vehicles' tracking error); the chords are then decided
    /// against `d_min + e` and `d_max − e`, and each region of the any-pair bound grows by `e`.
    pub tracking_error_m: f64,
    /// Whether the drones fly their commanded paths exactly (the kinematic vehicle). A dynamic
    /// vehicle (a quadrotor) lags, overshoots and drifts in the wind: without a
    /// [`FlightSpec::tracking_error_m`] nothing bounds its flown path, and the
    /// `vehicle_tracking` check fails.
    pub tracks_exactly: bool,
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

    if spec.offsets.iter().any(|e| norm(*e) > 0.0) {
        checks.push(checks::initial_offsets(l, spec, &cell));
    }
    // The vehicles' tracking error: every flown relative position is within `e` of its
    // commanded path, so consecutive distances are within `e` of the commanded ones (the chords
    // are decided against `d_min + e`, `d_max − e`), and two drones `b − a` links apart within
    // `(b − a) e` (each region of the any-pair bound grows by `e`).
    let e = spec.tracking_error_m;
    let widened = Lattice {
        d_min: l.d_min + e,
        d_max: l.d_max - e,
        ..*l
    };
    if e > 0.0 {
        checks.push(tracking_check(l, &widened, e));
    } else if !spec.tracks_exactly {
        checks.push(untracked_check());
    }
    let tr = transitions(l.omega, rlo, rhi);
    let ta = transitions(l.omega, alo, ahi);
    checks.push(checks::consecutive(
        &widened,
        spec,
        &cell,
        &tr,
        &ta,
        &mut report,
    ));
    if n >= 2 {
        checks.push(checks::any_pair(l, spec, &cell, &mut report));
    }
    // The capture skew of the schedule.
    checks.push(skew_check(l, spec, &tr, &cell, &mut report.skew_error_m));
    report.checks = checks;
    report
}

/// The `vehicle_tracking` check of a dynamic vehicle without a margin: the theorems are about
/// the commanded paths, and nothing bounds how far the flown ones are from them.
fn untracked_check() -> FlownCheck {
    FlownCheck {
        id: "vehicle_tracking",
        title: "the vehicles' tracking error fits inside the safe set",
        holds: false,
        detail: "the vehicles are dynamic (vehicle.model = \"quadrotor\"): they lag, overshoot \
                 and drift in the wind, so the flown relative positions leave the commanded \
                 paths the other checks decide, by an amount no key bounds"
            .to_owned(),
        reason: Some(
            "a dynamic vehicle does not fly its commanded path exactly and vehicle.tracking_error_m \
             is not set: give the bound on its tracking error (measure it with `swarm bench \
             --wind`) so the checks keep that margin from d_min and d_max"
                .to_owned(),
        ),
    }
}

/// The `vehicle_tracking` check: the margin fits between the bounds.
fn tracking_check(l: &Lattice<'_>, widened: &Lattice<'_>, e: f64) -> FlownCheck {
    let holds = widened.d_min < widened.d_max;
    FlownCheck {
        id: "vehicle_tracking",
        title: "the vehicles' tracking error fits inside the safe set",
        holds,
        detail: format!(
            "every relative position flown is within vehicle.tracking_error_m = {e} m of its commanded path: the chords are decided against d_min + {e} = {:.3} m and d_max − {e} = {:.3} m, and two drones k links apart may be k · {e} m closer than their commanded positions",
            widened.d_min, widened.d_max
        ),
        reason: (!holds).then(|| {
            format!(
                "vehicle.tracking_error_m = {e} m leaves no distance between d_min = {} m and d_max = {} m: lower it (stiffer gains, less wind) or widen the safe set",
                l.d_min, l.d_max
            )
        }),
    }
}

#[cfg(test)]
mod tests;
