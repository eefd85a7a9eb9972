//! The gossip law of the paper (eq. 4) for one adjacent pair `(i, j)`.
//!
//! [`gossip_pair`] computes it on cells with integer arithmetic (what the agents run);
//! [`gossip_pair_real`] computes it on real values, as a cross-check. The two agree (property
//! test below) because both follow the same rounding rule:
//!
//! > **The rule.** Each agent rounds its *step*, not its new position: its new index is its
//! > current index plus `round(ω · d)`, where `d` is the (normalised) index difference to its
//! > partner's shifted cell and `round` is [`round_half_away`](crate::round_half_away): to the
//! > nearest integer, a half-integer away from zero (so away from its own cell, towards its
//! > partner).
//!
//! This is eq. 5 (`z_i' = z_i + round(ω (z_j − z_i))`). Eq. 4 as the paper writes it rounds the
//! new *position*, `Q(mean_ω(…))`, instead; the two differ exactly when `ω · d` is a half-integer
//! (a tie: `ω = 0.625` and `d = 4` give `2.5`; [`Omega::first_tie`] finds them). No rounding
//! can satisfy both `round(−x) = −round(x)` (what keeps `Σ z`) and `round(n + x) = n + round(x)`
//! (what would make rounding the position the same as rounding the step) at a tie: with
//! `x = −½`, `n = 1` the first gives `round(½) = −round(−½)`, the second `round(½) = 1 + round(−½)`,
//! so `round(−½) = −½`, not an integer. Rounding the position with halves away from zero gives
//! the two agents of a pair steps of `−2` and `+3` at `ω d = ∓2.5` (when both new indices are
//! positive) and breaks `Σ z` (unit test `rounding_the_position_breaks_the_sum_at_a_tie`).
//! The runtime rounds the step; so does [`gossip_pair_real`]. See docs/model.md §1.

use crate::quantizer::{
    AngleUpdate, Cell, LogPolarQuantizer, Omega, Polar, QuantizeError, round_half_away,
};

/// The parameters of the gossip law: the quantizer, `ω` and the angular update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GossipLaw {
    /// The log-polar quantizer.
    pub quantizer: LogPolarQuantizer,
    /// The weight `ω ∈ (1/2, 3/4)`.
    pub omega: Omega,
    /// `paper` or `shortest-arc`.
    pub update: AngleUpdate,
}

impl GossipLaw {
    /// Bundles the parameters.
    pub fn new(quantizer: LogPolarQuantizer, omega: Omega, update: AngleUpdate) -> Self {
        Self {
            quantizer,
            omega,
            update,
        }
    }

    /// [`gossip_pair`] with these parameters.
    pub fn pair(&self, cell_i: Cell, cell_j: Cell, target_i: Cell, target_j: Cell) -> (Cell, Cell) {
        gossip_pair(
            &self.quantizer,
            self.omega,
            self.update,
            cell_i,
            cell_j,
            target_i,
            target_j,
        )
    }

    /// The new cell of one agent `i` given its pair `j` (half of [`gossip_pair`]).
    pub fn one(&self, cell_i: Cell, cell_j: Cell, target_i: Cell, target_j: Cell) -> Cell {
        gossip_one(
            &self.quantizer,
            self.omega,
            self.update,
            cell_i,
            cell_j,
            target_i,
            target_j,
        )
    }
}

/// The radial index step of eq. 5: `z_i' - z_i = round(ω (z_j - z_i))`.
#[inline]
pub fn radial_step(omega: Omega, z_i: i64, z_j: i64) -> i64 {
    omega.round_times(z_j - z_i)
}

/// The angular index step: `round(ω · normalize(e_j - e_i))` where `e = s - s*` and the
/// difference is normalised as `update` says.
#[inline]
pub fn angular_step(omega: Omega, update: AngleUpdate, m: u32, e_i: i64, e_j: i64) -> i64 {
    omega.round_times(update.normalize(e_j - e_i, m))
}

fn clamp_i32(v: i64) -> i32 {
    v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

/// The new cell of agent `i` when it gossips with `j` (eq. 4, on cells).
pub fn gossip_one(
    q: &LogPolarQuantizer,
    omega: Omega,
    update: AngleUpdate,
    cell_i: Cell,
    cell_j: Cell,
    target_i: Cell,
    target_j: Cell,
) -> Cell {
    let z_i = i64::from(cell_i.k) - i64::from(target_i.k);
    let z_j = i64::from(cell_j.k) - i64::from(target_j.k);
    let k = i64::from(cell_i.k) + radial_step(omega, z_i, z_j);
    let e_i = i64::from(cell_i.s) - i64::from(target_i.s);
    let e_j = i64::from(cell_j.s) - i64::from(target_j.s);
    let s = q.sector_add(cell_i.s, angular_step(omega, update, q.sectors(), e_i, e_j));
    Cell { k: clamp_i32(k), s }
}

/// The gossip law (eq. 4) for the pair `(i, j)` on cells, integer arithmetic only:
/// returns the new cells `(y_i', y_j')`. Radial indices saturate at the `i32` range.
///
/// ```
/// use controller::{gossip_pair, AngleUpdate, Cell, LogPolarQuantizer, Omega};
/// let q = LogPolarQuantizer::new(1.25, 16)?;
/// let w = Omega::new(0.6)?;
/// let t = Cell::new(7, 0);
/// // i is 2 steps too far, j 2 steps too near: one step brings both to the target.
/// let (a, b) = gossip_pair(&q, w, AngleUpdate::ShortestArc, Cell::new(9, 0), Cell::new(5, 0), t, t);
/// assert_eq!((a, b), (Cell::new(7, 0), Cell::new(7, 0)));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn gossip_pair(
    q: &LogPolarQuantizer,
    omega: Omega,
    update: AngleUpdate,
    cell_i: Cell,
    cell_j: Cell,
    target_i: Cell,
    target_j: Cell,
) -> (Cell, Cell) {
    (
        gossip_one(q, omega, update, cell_i, cell_j, target_i, target_j),
        gossip_one(q, omega, update, cell_j, cell_i, target_j, target_i),
    )
}

/// `diff` of two polar values, coordinate-wise: `(r_i / r_j, θ_i ⊕ -θ_j)`.
pub fn polar_diff(y_i: Polar, y_j: Polar) -> Polar {
    Polar {
        r: LogPolarQuantizer::radial_diff(y_i.r, y_j.r),
        theta: LogPolarQuantizer::angular_diff(y_i.theta, y_j.theta),
    }
}

/// `mean_ω` of two polar values, coordinate-wise.
pub fn polar_mean(omega: Omega, update: AngleUpdate, y_i: Polar, y_j: Polar) -> Polar {
    Polar {
        r: LogPolarQuantizer::radial_mean(omega, y_i.r, y_j.r),
        theta: LogPolarQuantizer::angular_mean(omega, update, y_i.theta, y_j.theta),
    }
}

/// A real index difference within this distance of an integer `n` is taken as `n`: the
/// real-valued law computes its differences through `ln` and `powf`, which carry rounding
/// errors of about `1e-15` relative, so the difference of two lattice values (an integer number
/// of steps) comes out as, say, `3.9999999999999996`.
pub const REAL_DIFFERENCE_TOLERANCE: f64 = 1e-9;

/// The rounded step of the rule (module docs) for a real index difference `delta`:
/// `round_half_away(ω · delta)`, where a `delta` within [`REAL_DIFFERENCE_TOLERANCE`] of an
/// integer `n` is taken as `n`, so that the product is the same `f64` product
/// [`Omega::round_times`] rounds and ties fall exactly where the runtime has them.
pub fn round_real_step(omega: Omega, delta: f64) -> f64 {
    let n = delta.round();
    let d = if (delta - n).abs() <= REAL_DIFFERENCE_TOLERANCE {
        n
    } else {
        delta
    };
    round_half_away(omega.get() * d)
}

/// The step of agent `i` towards `y` (both polar values, `y_i` a lattice value), in index units:
/// radial `ω · log_a(y / y_i)`, angular `ω · normalize(θ ⊕ −θ_i) / θ_b` (`mean_ω` of eqs. 2-3 as
/// a displacement from `y_i`), each rounded by [`round_real_step`], then added to `y_i`'s cell.
fn real_step(
    q: &LogPolarQuantizer,
    omega: Omega,
    update: AngleUpdate,
    y_i: Polar,
    y: Polar,
) -> Result<Polar, QuantizeError> {
    let from = q.cell(y_i)?;
    let dk = q.log_a(y.r)? - q.log_a(y_i.r)?;
    let ds = update.normalize_radians(y.theta - y_i.theta) / q.step_angle();
    let k = f64::from(from.k) + round_real_step(omega, dk);
    let s = f64::from(from.s) + round_real_step(omega, ds);
    if !(k.is_finite() && s.is_finite()) || k.abs() > f64::from(i32::MAX) {
        return Err(QuantizeError::IndexRange { r: y.r, index: k });
    }
    let m = i64::from(q.sectors());
    Ok(q.value(Cell::new(k as i32, (s as i64).rem_euclid(m) as u32)))
}

/// The gossip law (eq. 4) on real values, with the rounding rule of the runtime (module docs):
/// `y_i' = Q(y_i) ⊕ round(mean_ω(Q(y_i), t_i) ⊖ Q(y_i))` with
/// `t_i = diff(Q(y_j), diff(y_j*, y_i*))`, symmetrically for `j`: the weighted mean is taken as
/// a real displacement from `Q(y_i)` and that displacement is rounded (halves away from zero),
/// not the position it leads to. Floating point; the agents use [`gossip_pair`].
pub fn gossip_pair_real(
    q: &LogPolarQuantizer,
    omega: Omega,
    update: AngleUpdate,
    y_i: Polar,
    y_j: Polar,
    target_i: Polar,
    target_j: Polar,
) -> Result<(Polar, Polar), QuantizeError> {
    let qi = q.quantize(y_i)?;
    let qj = q.quantize(y_j)?;
    let new_i = real_step(
        q,
        omega,
        update,
        qi,
        polar_diff(qj, polar_diff(target_j, target_i)),
    )?;
    let new_j = real_step(
        q,
        omega,
        update,
        qj,
        polar_diff(qi, polar_diff(target_i, target_j)),
    )?;
    Ok((new_i, new_j))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quantizer::OmegaError;
    use proptest::prelude::*;

    fn law(a: f64, m: u32, w: f64, update: AngleUpdate) -> GossipLaw {
        GossipLaw::new(
            LogPolarQuantizer::new(a, m).expect("valid quantizer"),
            Omega::new(w).expect("valid omega"),
            update,
        )
    }

    #[test]
    fn a_pair_at_its_target_stays_there() {
        let g = law(1.25, 16, 0.6, AngleUpdate::ShortestArc);
        let (ti, tj) = (Cell::new(7, 3), Cell::new(4, 15));
        assert_eq!(g.pair(ti, tj, ti, tj), (ti, tj));
    }

    #[test]
    fn the_paper_update_breaks_the_angular_sum_where_shortest_arc_keeps_it() {
        // M = 8, ω = 0.6, angular errors (1, 7).
        let t = Cell::new(0, 0);
        let p = law(1.5, 8, 0.6, AngleUpdate::Paper);
        let (a, b) = p.pair(Cell::new(0, 1), Cell::new(0, 7), t, t);
        assert_ne!((a.s + b.s) % 8, 0, "paper: {a} {b}");
        let s = law(1.5, 8, 0.6, AngleUpdate::ShortestArc);
        let (a, b) = s.pair(Cell::new(0, 1), Cell::new(0, 7), t, t);
        assert_eq!((a, b), (t, t));
    }

    fn update_strategy() -> impl Strategy<Value = AngleUpdate> {
        prop_oneof![Just(AngleUpdate::Paper), Just(AngleUpdate::ShortestArc)]
    }

    /// `ω` values with ties (`ω · d` a half-integer for some small `d`: 0.625 at `d = 4`,
    /// 0.5625 and 0.6875 at 8, 0.53125 and 0.71875 at 16, 0.7 at 5 (as an `f64` product),
    /// 0.55 and 0.65 at 10), one without (0.6), and the whole open interval. 0.5 and 0.375 have
    /// ties too but lie outside `ω`'s interval `(1/2, 3/4)`.
    fn omega_strategy() -> impl Strategy<Value = f64> {
        prop_oneof![
            3 => prop::sample::select(vec![0.625, 0.5625, 0.6875, 0.53125, 0.71875, 0.7, 0.55, 0.65, 0.6]),
            1 => 0.5001f64..0.7499,
        ]
    }

    /// The real-valued law as it stood before ties were handled: eq. 4 as the paper writes it,
    /// `Q(mean_ω(Q(y_i), diff(Q(y_j), diff(y_j*, y_i*))))`, rounding the new position.
    fn position_rounding_law(
        q: &LogPolarQuantizer,
        omega: Omega,
        update: AngleUpdate,
        y_i: Polar,
        y_j: Polar,
        target_i: Polar,
        target_j: Polar,
    ) -> Result<(Polar, Polar), QuantizeError> {
        let qi = q.quantize(y_i)?;
        let qj = q.quantize(y_j)?;
        let new_i = q.quantize(polar_mean(
            omega,
            update,
            qi,
            polar_diff(qj, polar_diff(target_j, target_i)),
        ))?;
        let new_j = q.quantize(polar_mean(
            omega,
            update,
            qj,
            polar_diff(qi, polar_diff(target_i, target_j)),
        ))?;
        Ok((new_i, new_j))
    }

    #[test]
    fn rounding_the_position_breaks_the_sum_at_a_tie() -> Result<(), Box<dyn std::error::Error>> {
        // a = 2, M = 16, ω = 5/8; both targets at (7, 0); i at k = 9 (z = +2), j at k = 5
        // (z = −2): d = ∓4 and ω·d = ∓2.5, a tie. The positions i and j would move to are
        // 9 − 2.5 = 6.5 and 5 + 2.5 = 7.5, both positive: rounding halves away from zero sends
        // both up, to 7 and 8, so z goes from (2, −2) (sum 0) to (0, 1) (sum 1).
        let g = law(2.0, 16, 0.625, AngleUpdate::ShortestArc);
        let q = g.quantizer;
        let t = Cell::new(7, 0);
        let (ci, cj) = (Cell::new(9, 0), Cell::new(5, 0));
        let (vi, vj, vt) = (q.value(ci), q.value(cj), q.value(t));
        let (oi, oj) = position_rounding_law(&q, g.omega, g.update, vi, vj, vt, vt)?;
        let (oi, oj) = (q.cell(oi)?, q.cell(oj)?);
        assert_eq!((oi.k, oj.k), (7, 8), "position rounding");
        assert_eq!(oi.k + oj.k - 2 * t.k, 1, "the sum of z_r moved from 0 to 1");
        // The runtime's rule (round the step): steps −3 and +3, sum kept.
        let (ni, nj) = g.pair(ci, cj, t, t);
        assert_eq!((ni.k, nj.k), (6, 8));
        let (ri, rj) = gossip_pair_real(&q, g.omega, g.update, vi, vj, vt, vt)?;
        assert_eq!((q.cell(ri)?, q.cell(rj)?), (ni, nj));
        Ok(())
    }

    #[test]
    fn a_real_step_is_rounded_as_the_runtime_rounds_the_integer_step() -> Result<(), OmegaError> {
        let w = Omega::new(0.625)?;
        // ω·4 = 2.5, a tie, away from zero; a difference a few ulps off 4 is still 4.
        assert_eq!(round_real_step(w, 4.0), 3.0);
        assert_eq!(round_real_step(w, 4.0 - 8e-16), 3.0);
        assert_eq!(round_real_step(w, -4.0 + 8e-16), -3.0);
        assert_eq!(round_real_step(w, 3.9), 2.0);
        // ω = 0.7: the f64 products 0.7·5 = 3.5 (a tie) and 0.7·45 = 31.499999999999996 (not one).
        let w = Omega::new(0.7)?;
        assert_eq!(round_real_step(w, 5.0), w.round_times(5) as f64);
        assert_eq!(round_real_step(w, 45.0 + 1e-14), w.round_times(45) as f64);
        assert_eq!((w.round_times(5), w.round_times(45)), (4, 31));
        Ok(())
    }

    /// The cell law against the real-valued law on random pairs, `ω` drawn with ties; counts the
    /// cases where a step of the pair was a tie and requires some.
    #[test]
    fn the_cell_law_agrees_with_the_real_valued_law_ties_included() {
        use proptest::test_runner::{Config, TestRunner};
        use std::sync::atomic::{AtomicUsize, Ordering};
        let ties = AtomicUsize::new(0);
        let cases = AtomicUsize::new(0);
        let mut runner = TestRunner::new(Config::with_cases(4000));
        let strategy = (
            (1.05f64..3.0, 2u32..40, omega_strategy(), update_strategy()),
            (-20i32..20, -20i32..20, -20i32..20, -20i32..20),
            (0u32..40, 0u32..40, 0u32..40, 0u32..40),
        );
        let result = runner.run(
            &strategy,
            |((a, m, w, update), (ki, kj, kti, ktj), (si, sj, sti, stj))| {
                let g = law(a, m, w, update);
                let q = g.quantizer;
                let (ci, cj) = (Cell::new(ki, si % m), Cell::new(kj, sj % m));
                let (ti, tj) = (Cell::new(kti, sti % m), Cell::new(ktj, stj % m));
                let dz = i64::from(kj - ktj) - i64::from(ki - kti);
                let de = (i64::from(sj % m) - i64::from(stj % m))
                    - (i64::from(si % m) - i64::from(sti % m));
                let tie = g.omega.is_tie(dz)
                    || g.omega.is_tie(update.normalize(de, m))
                    || g.omega.is_tie(update.normalize(-de, m));
                let (ni, nj) = g.pair(ci, cj, ti, tj);
                let (ri, rj) = gossip_pair_real(
                    &q,
                    g.omega,
                    update,
                    q.value(ci),
                    q.value(cj),
                    q.value(ti),
                    q.value(tj),
                )
                .expect("quantizable");
                prop_assert_eq!(q.cell(ri).expect("cell"), ni);
                prop_assert_eq!(q.cell(rj).expect("cell"), nj);
                cases.fetch_add(1, Ordering::Relaxed);
                ties.fetch_add(usize::from(tie), Ordering::Relaxed);
                Ok(())
            },
        );
        if let Err(e) = result {
            panic!("{e}");
        }
        let (ties, cases) = (ties.into_inner(), cases.into_inner());
        eprintln!("{ties} of {cases} passing cases had a tie");
        assert!(
            ties > 0,
            "no case had a tie: the test does not exercise them"
        );
    }
}
