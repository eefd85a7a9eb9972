//! The gossip law of the paper (eq. 4) for one adjacent pair `(i, j)`.
//!
//! [`gossip_pair`] computes it on cells with integer arithmetic (what the agents run);
//! [`gossip_pair_real`] computes it on real values exactly as the paper writes it
//! (`Q(mean_ω(Q(y_i), diff(Q(y_j), diff(y_j*, y_i*))))`). The two agree (property test below).

use crate::quantizer::{AngleUpdate, Cell, LogPolarQuantizer, Omega, Polar, QuantizeError};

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

/// The gossip law (eq. 4) on real values, as the paper writes it:
/// `y_i' = Q(mean_ω(Q(y_i), diff(Q(y_j), diff(y_j*, y_i*))))`, symmetrically for `j`.
/// Floating point; the agents use [`gossip_pair`].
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

#[cfg(test)]
mod tests {
    use super::*;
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

    proptest! {
        #[test]
        fn the_cell_law_agrees_with_the_real_valued_law(
            a in 1.05f64..3.0,
            m in 2u32..40,
            w in 0.5001f64..0.7499,
            update in update_strategy(),
            ki in -20i32..20, kj in -20i32..20, kti in -20i32..20, ktj in -20i32..20,
            si in 0u32..40, sj in 0u32..40, sti in 0u32..40, stj in 0u32..40,
        ) {
            let g = law(a, m, w, update);
            let q = g.quantizer;
            let (ci, cj) = (Cell::new(ki, si % m), Cell::new(kj, sj % m));
            let (ti, tj) = (Cell::new(kti, sti % m), Cell::new(ktj, stj % m));
            let (ni, nj) = g.pair(ci, cj, ti, tj);
            let (ri, rj) = gossip_pair_real(&q, g.omega, update, q.value(ci), q.value(cj), q.value(ti), q.value(tj))
                .expect("quantizable");
            prop_assert_eq!(q.cell(ri).expect("cell"), ni);
            prop_assert_eq!(q.cell(rj).expect("cell"), nj);
        }
    }
}
