//! The safety geometry: distances between agents over one round's motion, not only at its ends.
//!
//! In a round the movers (the gossip pair) move their bodies by `d_m(s)`, `s` in `[0, 1]` the
//! common normalised time, and every agent behind a mover follows it: agent `k` is at
//! `q_k + Σ_{m <= k} d_m(s)`. For `straight` paths every `d_m(s) = s δ_m` is linear, so the
//! distance of two agents is `|r0 + s v|` and its minimum over the move has a closed form
//! ([`min_distance_linear`](crate::clearance::min_distance_linear)). For `log-polar` paths the distances are sampled at
//! [`LOG_POLAR_SAMPLES`](crate::clearance::LOG_POLAR_SAMPLES)` + 1` evenly spaced times and the smallest sample is refined by a
//! golden-section search on its two neighbouring intervals (the distance is smooth there), so the
//! reported minimum is within ~1e-9 m of the exact one unless two separate local minima fall
//! into one sampling interval of 1/128 of the round.

use crate::motion::{PathKind, Vec2, norm};

/// Samples per round for log-polar motion (see the module docs).
pub const LOG_POLAR_SAMPLES: usize = 128;

/// One mover's path: its belief `from` and its target `to` (relative positions).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoverPath {
    /// Index of the moving agent (1..=N).
    pub agent: usize,
    /// How the relative position travels.
    pub kind: PathKind,
    /// The mover's belief `ŷ` at the start of the move.
    pub from: Vec2,
    /// The value of the mover's new cell.
    pub to: Vec2,
}

impl MoverPath {
    /// The body's displacement at normalised time `s`.
    pub fn displacement(&self, s: f64) -> Vec2 {
        self.kind.displacement(self.from, self.to, s)
    }
}

/// Distances over one round's motion.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Clearance {
    /// Smallest `|q_k - q_{k-1}|` over the motion, any `k`.
    pub min_consecutive: f64,
    /// Largest `|q_k - q_{k-1}|` over the motion, any `k`.
    pub max_consecutive: f64,
    /// Smallest distance between any two agents over the motion.
    pub min_any: f64,
    /// The two agents at `min_any`.
    pub min_any_pair: (usize, usize),
}

/// `min_{s in [0,1]} |r0 + s v|`, in closed form.
pub fn min_distance_linear(r0: Vec2, v: Vec2) -> f64 {
    let vv = v.norm_squared();
    if vv == 0.0 {
        return norm(r0);
    }
    let s = (-r0.dot(&v) / vv).clamp(0.0, 1.0);
    norm(r0 + v * s)
}

/// Distances between the agents at `start` (positions of agents `0..=N`) over the motion of
/// `movers` (sorted by agent, at most one entry per agent). Needs at least two agents.
pub fn clearance(start: &[Vec2], movers: &[MoverPath]) -> Clearance {
    if movers.is_empty() {
        return clearance_at(start);
    }
    let all_straight = movers.iter().all(|m| m.kind == PathKind::Straight);
    if all_straight {
        // Total displacement of every agent at s = 1; positions are linear in s.
        let shift = cumulative(start.len(), movers, |m| m.to - m.from);
        let mut c = Clearance::empty();
        for b in 1..start.len() {
            for a in 0..b {
                let r0 = start[b] - start[a];
                let v = shift[b] - shift[a];
                let dmin = min_distance_linear(r0, v);
                if b == a + 1 {
                    // |r0 + s v| is convex in s: its maximum is at an end.
                    let dmax = norm(r0).max(norm(r0 + v));
                    c.consecutive(dmin, dmax);
                }
                c.any(dmin, a, b);
            }
        }
        c
    } else {
        sampled_clearance(start, movers)
    }
}

/// The distances between the agents at `q`, standing still: the same [`Clearance`] as the
/// all-pairs loop of [`clearance`] (the same distances, and among equal smallest distances the
/// same pair, the first in that loop's order), in `O(N log N)` for a spread-out swarm rather
/// than `O(N²)`: the closest pair by a sweep over the agents sorted by `x` (a pair further apart
/// in `x` than the closest distance so far cannot be closer). The flight world of an `async`
/// run takes one at every position query and every 5 ms of motion, for 1,025 agents.
pub fn clearance_at(q: &[Vec2]) -> Clearance {
    let mut c = Clearance::empty();
    for b in 1..q.len() {
        let d = norm(q[b] - q[b - 1]);
        c.consecutive(d, d);
    }
    let mut order: Vec<usize> = (0..q.len()).collect();
    order.sort_by(|&i, &j| q[i].x.total_cmp(&q[j].x).then(i.cmp(&j)));
    // The best (distance, b, a) so far, b > a: ties go to the smallest (b, a), as in the
    // all-pairs loop, which keeps the first strictly smaller one in the order (b, a).
    let mut best: Option<(f64, usize, usize)> = None;
    for (k, &i) in order.iter().enumerate() {
        for &j in &order[k + 1..] {
            if let Some((d, _, _)) = best
                && q[j].x - q[i].x > d
            {
                break;
            }
            let (a, b) = (i.min(j), i.max(j));
            let d = norm(q[b] - q[a]);
            let better = match best {
                None => !d.is_nan(),
                Some((bd, bb, ba)) => d < bd || (d == bd && (b, a) < (bb, ba)),
            };
            if better {
                best = Some((d, b, a));
            }
        }
    }
    if let Some((d, b, a)) = best {
        c.any(d, a, b);
    }
    c
}

impl Clearance {
    /// Widens `self` by `other`: the smaller minima (with `other`'s pair when it is closer),
    /// the larger maximum. The clearance of a motion sampled in pieces.
    pub fn widen(&mut self, other: &Clearance) {
        self.min_consecutive = self.min_consecutive.min(other.min_consecutive);
        self.max_consecutive = self.max_consecutive.max(other.max_consecutive);
        if other.min_any < self.min_any {
            self.min_any = other.min_any;
            self.min_any_pair = other.min_any_pair;
        }
    }

    fn empty() -> Self {
        Self {
            min_consecutive: f64::INFINITY,
            max_consecutive: 0.0,
            min_any: f64::INFINITY,
            min_any_pair: (0, 0),
        }
    }
    fn consecutive(&mut self, dmin: f64, dmax: f64) {
        self.min_consecutive = self.min_consecutive.min(dmin);
        self.max_consecutive = self.max_consecutive.max(dmax);
    }
    fn any(&mut self, d: f64, a: usize, b: usize) {
        if d < self.min_any {
            self.min_any = d;
            self.min_any_pair = (a, b);
        }
    }
}

/// `D_k = Σ_{m <= k} f(m)` for every agent `k`.
fn cumulative(n: usize, movers: &[MoverPath], f: impl Fn(&MoverPath) -> Vec2) -> Vec<Vec2> {
    let mut out = vec![Vec2::zeros(); n];
    let mut acc = Vec2::zeros();
    let mut next = 0;
    for (k, slot) in out.iter_mut().enumerate() {
        while next < movers.len() && movers[next].agent <= k {
            acc += f(&movers[next]);
            next += 1;
        }
        *slot = acc;
    }
    out
}

fn positions_at(start: &[Vec2], movers: &[MoverPath], s: f64) -> Vec<Vec2> {
    let shift = cumulative(start.len(), movers, |m| m.displacement(s));
    start.iter().zip(&shift).map(|(q, d)| q + d).collect()
}

fn sampled_clearance(start: &[Vec2], movers: &[MoverPath]) -> Clearance {
    let n = start.len();
    let samples: Vec<Vec<Vec2>> = (0..=LOG_POLAR_SAMPLES)
        .map(|j| positions_at(start, movers, j as f64 / LOG_POLAR_SAMPLES as f64))
        .collect();
    let mut c = Clearance::empty();
    for b in 1..n {
        for a in 0..b {
            let dist = |p: &Vec<Vec2>| norm(p[b] - p[a]);
            let (mut jmin, mut dmin, mut dmax) = (0, f64::INFINITY, 0.0f64);
            for (j, p) in samples.iter().enumerate() {
                let d = dist(p);
                if d < dmin {
                    dmin = d;
                    jmin = j;
                }
                dmax = dmax.max(d);
            }
            let lo = jmin.saturating_sub(1) as f64 / LOG_POLAR_SAMPLES as f64;
            let hi = (jmin + 1).min(LOG_POLAR_SAMPLES) as f64 / LOG_POLAR_SAMPLES as f64;
            let refined = golden_min(lo, hi, |s| {
                let p = positions_at(start, movers, s);
                norm(p[b] - p[a])
            });
            let dmin = dmin.min(refined);
            if b == a + 1 {
                c.consecutive(dmin, dmax);
            }
            c.any(dmin, a, b);
        }
    }
    c
}

/// Minimum of a unimodal `f` on `[lo, hi]` by golden-section search (60 iterations).
fn golden_min(mut lo: f64, mut hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..60 {
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = f(x2);
        }
    }
    f1.min(f2)
}

/// `min |c + Σ s_i g_i|` over `s` in `[0, 1]^k`: the distance from the origin to the zonotope
/// spanned by `gens` at `c`, exactly (the zonotope is a convex polygon with up to `2k`
/// vertices). Several motions that started at independent times (`async`) move two drones'
/// difference vector by `s_i g_i` each, at independent phases `s_i`.
pub fn zonotope_min_norm(c: Vec2, gens: &[Vec2]) -> f64 {
    let mut base = c;
    let mut g: Vec<Vec2> = Vec::with_capacity(gens.len());
    for &v in gens {
        if v.norm_squared() == 0.0 {
            continue;
        }
        // Point every generator into the upper half plane: s v = v + (1 - s)(-v).
        if v.y < 0.0 || (v.y == 0.0 && v.x < 0.0) {
            base += v;
            g.push(-v);
        } else {
            g.push(v);
        }
    }
    if g.is_empty() {
        return norm(base);
    }
    if g.len() == 1 {
        return min_distance_linear(base, g[0]);
    }
    g.sort_by(|a, b| a.y.atan2(a.x).total_cmp(&b.y.atan2(b.x)));
    // Counter-clockwise: the lower chain adds the generators by angle, the upper chain
    // subtracts them in the same order.
    let mut verts = Vec::with_capacity(2 * g.len());
    let mut p = base;
    for v in &g {
        verts.push(p);
        p += v;
    }
    for v in &g {
        verts.push(p);
        p -= v;
    }
    let k = verts.len();
    let mut inside = true;
    let mut best = f64::INFINITY;
    let (mut area2, mut perimeter) = (0.0, 0.0);
    for i in 0..k {
        let (a, b) = (verts[i], verts[(i + 1) % k]);
        let e = b - a;
        area2 += a.x * b.y - a.y * b.x;
        perimeter += norm(e);
        // The origin is on the left of every edge of a counter-clockwise polygon iff inside.
        if e.x * (-a.y) - e.y * (-a.x) < 0.0 {
            inside = false;
        }
        best = best.min(min_distance_linear(a, e));
    }
    // Parallel generators span a segment, not an area: rounding decides the signs above, so
    // the origin is "inside" only a polygon with an area.
    if area2.abs() <= 1e-9 * perimeter * perimeter {
        inside = false;
    }
    if inside { 0.0 } else { best }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn v(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    fn sampled_min(r0: Vec2, v: Vec2) -> f64 {
        (0..=10_000)
            .map(|j| {
                let s = j as f64 / 10_000.0;
                norm(r0 + v * s)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The all-pairs loop [`clearance_at`] replaces.
    fn clearance_at_all_pairs(q: &[Vec2]) -> Clearance {
        let mut c = Clearance::empty();
        for b in 1..q.len() {
            for a in 0..b {
                let d = norm(q[b] - q[a]);
                if b == a + 1 {
                    c.consecutive(d, d);
                }
                c.any(d, a, b);
            }
        }
        c
    }

    proptest! {
        /// The sweep gives the all-pairs loop's clearance bit for bit, the pair included, also
        /// with ties (points on a coarse grid, repeated points).
        #[test]
        fn the_sweep_clearance_equals_the_all_pairs_one(
            pts in proptest::collection::vec((-20i32..20, -20i32..20), 2..60),
            scale in prop_oneof![Just(0.5f64), Just(1.0), Just(2.5), Just(0.1)],
            jitter in proptest::collection::vec(-1e-3f64..1e-3, 60),
            jittered in any::<bool>(),
        ) {
            let q: Vec<Vec2> = pts
                .iter()
                .zip(&jitter)
                .map(|(&(x, y), j)| {
                    let e = if jittered { *j } else { 0.0 };
                    v(f64::from(x) * scale + e, f64::from(y) * scale - e)
                })
                .collect();
            let fast = clearance_at(&q);
            let slow = clearance_at_all_pairs(&q);
            prop_assert_eq!(fast.min_any.to_bits(), slow.min_any.to_bits());
            prop_assert_eq!(fast.min_any_pair, slow.min_any_pair);
            prop_assert_eq!(fast.min_consecutive.to_bits(), slow.min_consecutive.to_bits());
            prop_assert_eq!(fast.max_consecutive.to_bits(), slow.max_consecutive.to_bits());
            prop_assert_eq!(clearance(&q, &[]), slow);
        }
    }

    #[test]
    fn a_line_of_1025_agents_has_its_closest_pair_found_by_the_sweep() {
        // The formation of the 1,024-follower runs: 5 m apart along x, one pair 3 m apart.
        let mut q: Vec<Vec2> = (0..1025)
            .map(|k| v(-5.0 * k as f64, 0.1 * (k % 3) as f64))
            .collect();
        q[700].x += 2.0;
        let c = clearance_at(&q);
        assert_eq!(c, clearance_at_all_pairs(&q));
        assert_eq!(c.min_any_pair, (699, 700));
    }

    #[test]
    fn two_agents_crossing_head_on_meet_in_the_middle() {
        // a at (0,0) -> (10,0), b at (10,0) -> (0,0): they pass through each other at s = 0.5.
        let d = min_distance_linear(v(10.0, 0.0), v(-20.0, 0.0));
        assert!(d.abs() < 1e-12);
    }

    #[test]
    fn a_swap_inside_the_chain_is_caught_mid_motion_although_both_ends_are_safe() {
        // Agents 0, 1, 2 on a line 5 m apart. Agent 1 moves 10 m forward past agent 2, agent 2
        // (a mover too) moves back so that its own relative position is unchanged in the end.
        let start = [v(0.0, 0.0), v(5.0, 0.0), v(10.0, 0.0)];
        let movers = [
            MoverPath {
                agent: 1,
                kind: PathKind::Straight,
                from: v(5.0, 0.0),
                to: v(15.0, 0.0),
            },
            MoverPath {
                agent: 2,
                kind: PathKind::Straight,
                from: v(5.0, 0.0),
                to: v(-5.0, 0.0),
            },
        ];
        let c = clearance(&start, &movers);
        // Agent 1 ends at 15 and agent 2 stays at 10: both ends are 5 m apart, but y_2 goes
        // from (5, 0) to (-5, 0) through 0 on the way.
        assert!(c.min_consecutive < 1e-12, "{c:?}");
    }

    proptest! {
        #[test]
        fn closed_form_minimum_matches_dense_sampling(
            x in -20.0..20.0f64, y in -20.0..20.0f64, vx in -40.0..40.0f64, vy in -40.0..40.0f64,
        ) {
            let exact = min_distance_linear(v(x, y), v(vx, vy));
            let sampled = sampled_min(v(x, y), v(vx, vy));
            prop_assert!(exact <= sampled + 1e-12);
            // The distance is |v|-Lipschitz in s and the samples are 1e-4 apart, so the nearest
            // sample is at most |v| * 0.5e-4 above the minimum (attained near a crossing, where
            // the old bound of 1e-5 * (1 + |vx| + |vy|) failed: x = -3.27, y = 2.92,
            // v = (18.1, -16.2) passes 4 mm from the origin).
            prop_assert!(sampled - exact <= norm(v(vx, vy)) * 0.5e-4 + 1e-9);
        }

        #[test]
        fn log_polar_minimum_is_no_larger_than_any_sample_and_close_to_a_fine_grid(
            r1 in 2.5..15.0f64, t1 in -3.0..3.0f64, r2 in 2.5..15.0f64, t2 in -3.0..3.0f64,
            k1 in -2i32..=2, k2 in -2i32..=2,
        ) {
            let y1 = v(r1 * t1.cos(), r1 * t1.sin());
            let y2 = v(r2 * t2.cos(), r2 * t2.sin());
            let start = [v(0.0, 0.0), y1, y1 + y2];
            let to1 = y1 * 1.25f64.powi(k1);
            let to2 = v(-y2.y, y2.x) * 1.25f64.powi(k2);
            let movers = [
                MoverPath { agent: 1, kind: PathKind::LogPolar, from: y1, to: to1 },
                MoverPath { agent: 2, kind: PathKind::LogPolar, from: y2, to: to2 },
            ];
            let c = clearance(&start, &movers);
            let mut fine = f64::INFINITY;
            for j in 0..=20_000 {
                let p = positions_at(&start, &movers, j as f64 / 20_000.0);
                for (a, b) in [(0, 1), (1, 2), (0, 2)] {
                    fine = fine.min(norm(p[b] - p[a]));
                }
            }
            prop_assert!(c.min_any <= fine + 1e-9, "{} > {}", c.min_any, fine);
            prop_assert!(fine - c.min_any < 1e-3, "{} vs {}", c.min_any, fine);
        }

        #[test]
        fn agents_behind_the_movers_keep_their_relative_positions(
            dx in -5.0..5.0f64, dy in -5.0..5.0f64,
        ) {
            // Only agent 1 moves; agents 2 and 3 follow rigidly, so the 2-3 distance is fixed.
            let movers = [MoverPath { agent: 1, kind: PathKind::Straight, from: v(5.0, 0.0), to: v(5.0 + dx, dy) }];
            let shift = cumulative(4, &movers, |m| m.to - m.from);
            prop_assert_eq!(shift[0], Vec2::zeros());
            prop_assert_eq!(shift[2], shift[3]);
            prop_assert_eq!(shift[1], shift[2]);
        }
    }

    #[test]
    fn collinear_generators_with_the_origin_on_their_line_but_outside_keep_their_distance() {
        // Two drones of a line formation whose two moves both run along the line: the zonotope
        // is a segment on the line through the origin, 5 m away from it.
        let dir = v((170f64).to_radians().cos(), (170f64).to_radians().sin());
        let c = dir * 7.0;
        let d = zonotope_min_norm(c, &[dir * -1.0, dir * -1.0000001, dir * 0.5]);
        assert!((d - 5.0).abs() < 1e-6, "{d}");
        assert_eq!(zonotope_min_norm(c, &[dir * -8.0, v(0.0, 1e-3)]), 0.0);
    }

    proptest! {
        /// The zonotope's distance is the minimum over a fine grid of phases, never above it.
        #[test]
        fn the_zonotope_distance_is_the_minimum_over_the_phases(
            cx in -5.0f64..5.0, cy in -5.0f64..5.0,
            gs in proptest::collection::vec((-4.0f64..4.0, -4.0f64..4.0), 1..4),
        ) {
            let c = v(cx, cy);
            let gens: Vec<Vec2> = gs.iter().map(|&(x, y)| v(x, y)).collect();
            let exact = zonotope_min_norm(c, &gens);
            let steps = 24usize;
            let mut sampled = f64::INFINITY;
            let k = gens.len();
            let total = (steps + 1).pow(k as u32);
            for idx in 0..total {
                let mut rest = idx;
                let mut p = c;
                for g in &gens {
                    let s = (rest % (steps + 1)) as f64 / steps as f64;
                    rest /= steps + 1;
                    p += g * s;
                }
                sampled = sampled.min(norm(p));
            }
            let span: f64 = gens.iter().map(|g| norm(*g)).sum();
            prop_assert!(exact <= sampled + 1e-9, "{} > {}", exact, sampled);
            prop_assert!(exact >= sampled - span / steps as f64 - 1e-9, "{} << {}", exact, sampled);
        }
    }
}
