//! The motions that can start in one state: what `swarm verify` (and `swarm check`'s exact
//! exploration) fly on every transition.

use super::vec_of;
use crate::clearance::{MoverPath, clearance, min_distance_linear, zonotope_min_norm};
use crate::motion::{PathKind, Vec2, norm};
use crate::quantizer::{Cell, LogPolarQuantizer};
use serde::Serialize;

/// Distances over the motions that can start in one state (what the verifier checks on every
/// transition it explores).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StateMotions {
    /// Smallest distance of a follower to its predecessor over the motions.
    pub min_consecutive: f64,
    /// Largest such distance.
    pub max_consecutive: f64,
    /// Smallest distance of any two drones.
    pub min_any: f64,
    /// The two drones at `min_any`.
    pub min_any_pair: (usize, usize),
    /// Smallest distance of two drones that are not consecutive (`b >= a + 2`).
    pub min_nonconsecutive: f64,
    /// The two drones at `min_nonconsecutive`.
    pub min_nonconsecutive_pair: (usize, usize),
}

/// The distances over every motion that can start in the state whose follower cells are
/// `cells`: `moves` lists each choice of the schedule (the pairs it moves, as 0-based pair
/// indices `p` for followers `p + 1, p + 2`, and the cells after it). With `independent`
/// (`async`), single-pair moves may also overlap in time at independent phases: every set of
/// pairwise disjoint pairs (two or more apart) is checked with each at any phase (exactly for
/// `straight` paths, on a grid of 9 phases per motion for `log-polar`). Drones start at the
/// cells' values plus `offsets`.
pub fn state_motions(
    q: &LogPolarQuantizer,
    path: PathKind,
    offsets: &[Vec2],
    cells: &[Cell],
    moves: &[(&[usize], &[Cell])],
    independent: bool,
) -> StateMotions {
    let n = cells.len();
    let off = |i: usize| offsets.get(i).copied().unwrap_or_else(Vec2::zeros);
    let mut start = vec![Vec2::zeros(); n + 1];
    for k in 1..=n {
        start[k] = start[k - 1] + vec_of(q, cells[k - 1]) + off(k - 1);
    }
    let mut out = StateMotions {
        min_consecutive: f64::INFINITY,
        max_consecutive: 0.0,
        min_any: f64::INFINITY,
        min_any_pair: (0, 0),
        min_nonconsecutive: f64::INFINITY,
        min_nonconsecutive_pair: (0, 0),
    };
    let movers_of = |set: &[usize], after: &[Cell]| -> Vec<MoverPath> {
        set.iter()
            .flat_map(|&p| [p, p + 1])
            .map(|i| MoverPath {
                agent: i + 1,
                kind: path,
                from: vec_of(q, cells[i]),
                to: vec_of(q, after[i]),
            })
            .collect()
    };
    let mut singles: Vec<(usize, Vec<MoverPath>)> = Vec::new();
    for (set, after) in moves {
        let movers = movers_of(set, after);
        let c = clearance(&start, &movers);
        out.min_consecutive = out.min_consecutive.min(c.min_consecutive);
        out.max_consecutive = out.max_consecutive.max(c.max_consecutive);
        if c.min_any < out.min_any {
            out.min_any = c.min_any;
            out.min_any_pair = c.min_any_pair;
        }
        // Non-consecutive drones: exactly for straight paths (positions linear in the common
        // phase), from the all-pairs minimum otherwise (never larger than theirs).
        match path {
            PathKind::Straight => nonconsecutive_straight(&start, &movers, &mut out),
            PathKind::LogPolar => {
                if c.min_any < out.min_nonconsecutive {
                    out.min_nonconsecutive = c.min_any;
                    out.min_nonconsecutive_pair = c.min_any_pair;
                }
            }
        }
        if set.len() == 1 {
            singles.push((set[0], movers));
        }
    }
    if !independent || singles.len() < 2 {
        return out;
    }
    overlapping(path, &start, &mut singles, &mut out);
    out
}

/// The exact smallest distance of two non-consecutive drones over one motion of `movers`
/// flown along straight paths at a common phase, from the drones' `start` positions.
fn nonconsecutive_straight(start: &[Vec2], movers: &[MoverPath], out: &mut StateMotions) {
    let n = start.len() - 1;
    let mut shift = vec![Vec2::zeros(); n + 1];
    let mut acc = Vec2::zeros();
    let mut next = 0;
    for (k, slot) in shift.iter_mut().enumerate() {
        while next < movers.len() && movers[next].agent <= k {
            acc += movers[next].to - movers[next].from;
            next += 1;
        }
        *slot = acc;
    }
    for b in 2..=n {
        for a in 0..b - 1 {
            let d = min_distance_linear(start[b] - start[a], shift[b] - shift[a]);
            if d < out.min_nonconsecutive {
                out.min_nonconsecutive = d;
                out.min_nonconsecutive_pair = (a, b);
            }
        }
    }
}

/// Every set of two or more disjoint pairs of `singles` (sorted by pair), as indices into it.
fn disjoint_sets(singles: &[(usize, Vec<MoverPath>)]) -> Vec<Vec<usize>> {
    let mut combos: Vec<Vec<usize>> = Vec::new();
    fn extend(
        from: usize,
        singles: &[(usize, Vec<MoverPath>)],
        cur: &mut Vec<usize>,
        out: &mut Vec<Vec<usize>>,
    ) {
        for j in from..singles.len() {
            if cur.last().is_some_and(|&l| singles[j].0 < singles[l].0 + 2) {
                continue;
            }
            cur.push(j);
            if cur.len() >= 2 {
                out.push(cur.clone());
            }
            extend(j + 1, singles, cur, out);
            cur.pop();
        }
    }
    extend(0, singles, &mut Vec::new(), &mut combos);
    combos
}

/// Every set of two or more disjoint pairs of the single-pair moves, each at its own phase
/// (`async`): the smallest distance of any two drones `a`, `b >= a + 2` over them.
fn overlapping(
    path: PathKind,
    start: &[Vec2],
    singles: &mut [(usize, Vec<MoverPath>)],
    out: &mut StateMotions,
) {
    let n = start.len() - 1;
    singles.sort_by_key(|s| s.0);
    let combos = disjoint_sets(singles);
    for combo in combos {
        for a in 0..n.saturating_sub(1) {
            for b in a + 2..=n {
                let c0 = start[b] - start[a];
                // The part of each motion that changes the difference of drones a and b.
                let parts: Vec<Vec<&MoverPath>> = combo
                    .iter()
                    .map(|&j| {
                        singles[j]
                            .1
                            .iter()
                            .filter(|m| a < m.agent && m.agent <= b)
                            .collect()
                    })
                    .collect();
                let d = phased_distance(path, c0, &parts);
                if d < out.min_any {
                    out.min_any = d;
                    out.min_any_pair = (a, b);
                }
                if d < out.min_nonconsecutive {
                    out.min_nonconsecutive = d;
                    out.min_nonconsecutive_pair = (a, b);
                }
            }
        }
    }
}

/// The smallest norm of `c0` plus the `parts` (each one motion's movers) flown at independent
/// phases: exactly for straight paths (a zonotope), on a grid of 9 phases per motion otherwise.
fn phased_distance(path: PathKind, c0: Vec2, parts: &[Vec<&MoverPath>]) -> f64 {
    match path {
        PathKind::Straight => {
            let gens: Vec<Vec2> = parts
                .iter()
                .map(|ms| {
                    ms.iter()
                        .fold(Vec2::zeros(), |acc, m| acc + (m.to - m.from))
                })
                .collect();
            zonotope_min_norm(c0, &gens)
        }
        PathKind::LogPolar => {
            let grid = 9usize;
            let k = parts.len();
            let mut best = f64::INFINITY;
            for idx in 0..grid.pow(k as u32) {
                let mut rest = idx;
                let mut p = c0;
                for ms in parts {
                    let s = (rest % grid) as f64 / (grid - 1) as f64;
                    rest /= grid;
                    for m in ms {
                        p += m.displacement(s);
                    }
                }
                best = best.min(norm(p));
            }
            best
        }
    }
}
