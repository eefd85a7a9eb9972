//! The z-system (paper eq. 5): index errors `z_i = I(y_i) - I(y_i*)` per coordinate, evolving
//! by quantized averaging `z_i' = z_i + round(ω (z_j - z_i))` on the pair `(i, i+1)`.
//!
//! Radial errors are integers; angular errors are residues modulo `M`, and their difference is
//! normalised as the [`AngleUpdate`] says before scaling by `ω`.

use crate::quantizer::{AngleUpdate, Cell, LogPolarQuantizer, Omega};
use serde::Serialize;

/// Radial and angular index errors of all followers.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize)]
pub struct ZState {
    /// Radial index errors `k_i - k_i*`.
    pub radial: Vec<i64>,
    /// Angular index errors `s_i - s_i* (mod M)`, in `0..M`.
    pub angular: Vec<u32>,
}

impl ZState {
    /// The errors of `cells` with respect to `targets` (same length).
    pub fn from_cells(q: &LogPolarQuantizer, cells: &[Cell], targets: &[Cell]) -> Self {
        Self {
            radial: cells
                .iter()
                .zip(targets)
                .map(|(c, t)| i64::from(c.k) - i64::from(t.k))
                .collect(),
            angular: cells
                .iter()
                .zip(targets)
                .map(|(c, t)| q.sector_sub(c.s, t.s))
                .collect(),
        }
    }

    /// The cells these errors put the followers in, given the targets.
    pub fn to_cells(&self, q: &LogPolarQuantizer, targets: &[Cell]) -> Vec<Cell> {
        targets
            .iter()
            .zip(self.radial.iter().zip(&self.angular))
            .map(|(t, (r, a))| {
                let k = (i64::from(t.k) + r).clamp(i64::from(i32::MIN), i64::from(i32::MAX));
                Cell::new(k as i32, q.sector_add(t.s, i64::from(*a)))
            })
            .collect()
    }

    /// Number of followers.
    pub fn len(&self) -> usize {
        self.radial.len()
    }

    /// True when there are no followers.
    pub fn is_empty(&self) -> bool {
        self.radial.is_empty()
    }

    /// True when every error is zero: the controller state equals `y*`.
    pub fn is_target(&self) -> bool {
        self.radial.iter().all(|&z| z == 0) && self.angular.iter().all(|&z| z == 0)
    }
}

/// The z-system's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZSystem {
    /// `ω`.
    pub omega: Omega,
    /// How the angular mean normalises the difference (the paper's or the shortest arc).
    pub update: AngleUpdate,
    /// The number of sectors `M`.
    pub sectors: u32,
}

impl ZSystem {
    /// Bundles the parameters.
    pub fn new(omega: Omega, update: AngleUpdate, sectors: u32) -> Self {
        Self {
            omega,
            update,
            sectors,
        }
    }

    /// One gossip step on the pair `(i, i+1)` (0-based), both coordinates.
    ///
    /// # Panics
    /// If `i + 1 >= state.len()` (a programming error: pairs are drawn in `0..N-1`).
    pub fn step(&self, state: &mut ZState, i: usize) {
        radial_pair_step(self.omega, &mut state.radial, i);
        angular_pair_step(self.omega, self.update, self.sectors, &mut state.angular, i);
    }

    /// The successor of `state` under the pair `(i, i+1)`.
    pub fn successor(&self, state: &ZState, i: usize) -> ZState {
        let mut s = state.clone();
        self.step(&mut s, i);
        s
    }
}

/// Eq. 5 on radial errors for the pair `(i, i+1)`: keeps `Σ z` exactly.
#[inline]
pub fn radial_pair_step(omega: Omega, z: &mut [i64], i: usize) {
    let (a, b) = (z[i], z[i + 1]);
    z[i] = a + omega.round_times(b - a);
    z[i + 1] = b + omega.round_times(a - b);
}

/// Eq. 5 on angular residues (mod `m`) for the pair `(i, i+1)`, the difference normalised
/// by `update`.
#[inline]
pub fn angular_pair_step(omega: Omega, update: AngleUpdate, m: u32, z: &mut [u32], i: usize) {
    let (a, b) = (i64::from(z[i]), i64::from(z[i + 1]));
    let mm = i64::from(m);
    z[i] = (a + omega.round_times(update.normalize(b - a, m))).rem_euclid(mm) as u32;
    z[i + 1] = (b + omega.round_times(update.normalize(a - b, m))).rem_euclid(mm) as u32;
}

/// Radial errors in the equilibrium set ξ of Proposition 1 (`z_i ∈ {L, L+1}`, i.e.
/// `max - min <= 1`).
pub fn radial_in_xi(z: &[i64]) -> bool {
    match (z.iter().min(), z.iter().max()) {
        (Some(lo), Some(hi)) => hi - lo <= 1,
        _ => true,
    }
}

/// Angular residues in the closed set the update can never leave nor use to reach all-zero
/// (unless already all zero): for `shortest-arc`, every residue in `{c, c+1 (mod M)}` for one
/// `c` (the steps are exact swaps); for `paper`, all residues equal (nothing moves).
pub fn angular_trapped(update: AngleUpdate, m: u32, z: &[u32]) -> bool {
    let Some(&first) = z.first() else { return true };
    match update {
        AngleUpdate::Paper => z.iter().all(|&v| v == first),
        AngleUpdate::ShortestArc => {
            // There is c with every value in {c, c+1}: try c = each value present.
            let mut distinct: Vec<u32> = z.to_vec();
            distinct.sort_unstable();
            distinct.dedup();
            match distinct.len() {
                0 | 1 => true,
                2 => {
                    let (x, y) = (distinct[0], distinct[1]);
                    (x + 1) % m == y || (y + 1) % m == x
                }
                _ => false,
            }
        }
    }
}

/// True when the state can never change its multiset of errors again in a way that reaches
/// the target: each coordinate is all zero or trapped ([`radial_in_xi`], [`angular_trapped`]).
/// Both sets are closed under every gossip step.
pub fn at_equilibrium(update: AngleUpdate, m: u32, state: &ZState) -> bool {
    radial_in_xi(&state.radial) && angular_trapped(update, m, &state.angular)
}

/// Lifts angular residues to integers lying in one window narrower than `M/2` with sum
/// exactly 0, when such a lift exists (the sound angular condition of docs/model.md §2).
pub fn lift_angular(z: &[u32], m: u32) -> Option<Vec<i64>> {
    if z.is_empty() {
        return Some(Vec::new());
    }
    let mm = i64::from(m);
    let n = z.len() as i64;
    // The narrowest arc covering all residues: start it at each residue in turn.
    let mut best: Option<(i64, Vec<i64>)> = None;
    for &c in z {
        let c = i64::from(c);
        let lifts: Vec<i64> = z
            .iter()
            .map(|&v| c + (i64::from(v) - c).rem_euclid(mm))
            .collect();
        let width = lifts.iter().max().copied().unwrap_or(c) - c;
        if best.as_ref().is_none_or(|(w, _)| width < *w) {
            best = Some((width, lifts));
        }
    }
    let (width, lifts) = best?;
    if 2 * width >= mm {
        return None;
    }
    // The lift is unique up to a common shift by M, which moves the sum by N·M.
    let sum: i64 = lifts.iter().sum();
    if sum.rem_euclid(n * mm) != 0 {
        return None;
    }
    let shift = -sum / (n * mm) * mm;
    Some(lifts.into_iter().map(|l| l + shift).collect())
}

/// Lifts residues to the signed representatives in `[-M/2, M/2)`.
pub fn signed_angular(z: &[u32], m: u32) -> Vec<i64> {
    z.iter()
        .map(|&v| AngleUpdate::ShortestArc.normalize(i64::from(v), m))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn omega(w: f64) -> Omega {
        Omega::new(w).expect("valid omega")
    }

    #[test]
    fn the_angular_counterexample_never_reaches_zero_under_paper() {
        // docs/model.md §2: M = 8, ω = 0.6, z = (1, 7): N = 2, only one pair, deterministic.
        let sys = ZSystem::new(omega(0.6), AngleUpdate::Paper, 8);
        let mut s = ZState {
            radial: vec![0, 0],
            angular: vec![1, 7],
        };
        let mut seen = std::collections::HashSet::new();
        while seen.insert(s.angular.clone()) {
            assert_ne!(s.angular, vec![0, 0], "reached the target");
            sys.step(&mut s, 0);
        }
        // A cycle closed without visiting (0, 0): it never gets there.
        assert!(!seen.contains(&vec![0, 0]));
        // The shortest-arc update reaches it in one step.
        let sa = ZSystem::new(omega(0.6), AngleUpdate::ShortestArc, 8);
        let mut s = ZState {
            radial: vec![0, 0],
            angular: vec![1, 7],
        };
        sa.step(&mut s, 0);
        assert!(s.is_target());
    }

    #[test]
    fn equal_nonzero_angles_are_a_fixed_point_of_shortest_arc() {
        let sa = ZSystem::new(omega(0.6), AngleUpdate::ShortestArc, 8);
        let mut s = ZState {
            radial: vec![0, 0],
            angular: vec![4, 4],
        };
        sa.step(&mut s, 0);
        assert_eq!(s.angular, vec![4, 4]);
        assert!(at_equilibrium(AngleUpdate::ShortestArc, 8, &s));
    }

    #[test]
    fn the_lift_finds_a_narrow_zero_sum_window_or_none() {
        assert_eq!(lift_angular(&[1, 7], 8), Some(vec![1, -1]));
        assert_eq!(lift_angular(&[4, 4], 8), None);
        assert_eq!(lift_angular(&[0, 0, 0], 8), Some(vec![0, 0, 0]));
        assert_eq!(lift_angular(&[2, 6], 8), None); // window 4 = M/2 is not narrower
    }

    proptest! {
        #[test]
        fn every_radial_step_keeps_the_sum_and_never_widens_the_window(
            z in proptest::collection::vec(-50i64..50, 2..12),
            w in 0.5001f64..0.7499,
            pairs in proptest::collection::vec(0usize..1000, 1..50),
        ) {
            let mut z = z;
            let sum: i64 = z.iter().sum();
            let (lo, hi) = (*z.iter().min().expect("non-empty"), *z.iter().max().expect("non-empty"));
            for p in pairs {
                let i = p % (z.len() - 1);
                radial_pair_step(omega(w), &mut z, i);
                prop_assert_eq!(z.iter().sum::<i64>(), sum);
                prop_assert!(z.iter().all(|&v| v >= lo && v <= hi));
            }
        }

        #[test]
        fn the_equilibrium_sets_are_closed_under_every_step(
            m in 2u32..12,
            base in 0u32..12,
            bits in proptest::collection::vec(0u32..2, 2..8),
            r in -5i64..5,
            rbits in proptest::collection::vec(0i64..2, 2..8),
            w in 0.5001f64..0.7499,
            pairs in proptest::collection::vec(0usize..1000, 1..30),
        ) {
            let n = bits.len().min(rbits.len());
            let mut s = ZState {
                radial: rbits[..n].iter().map(|b| r + b).collect(),
                angular: bits[..n].iter().map(|b| (base + b) % m).collect(),
            };
            let sys = ZSystem::new(omega(w), AngleUpdate::ShortestArc, m);
            let was_target = s.is_target();
            for p in pairs {
                sys.step(&mut s, p % (n - 1));
                prop_assert!(at_equilibrium(AngleUpdate::ShortestArc, m, &s));
                prop_assert_eq!(s.is_target(), was_target);
            }
        }
    }

    /// A liftable angular state built directly (an earlier version filtered random residues
    /// through `lift_angular`, which let about 1 % of the cases reach the property): `n`
    /// integers in `[0, w]` with `2w < m`, shifted so their sum is a multiple of `n` closest to
    /// 0 and the remainder taken one from each of the largest, which keeps the width at most
    /// `max(w, 1)`; the residues are these integers mod `m`.
    fn liftable() -> impl Strategy<Value = (u32, Vec<i64>)> {
        (3u32..40)
            .prop_flat_map(|m| (Just(m), 0..=i64::from((m - 1) / 2)))
            .prop_flat_map(|(m, w)| (Just(m), proptest::collection::vec(0..=w, 2..8)))
            .prop_map(|(m, mut v)| {
                let n = v.len() as i64;
                let sum: i64 = v.iter().sum();
                let shift = sum.div_euclid(n);
                let rest = sum.rem_euclid(n) as usize;
                let mut order: Vec<usize> = (0..v.len()).collect();
                order.sort_by_key(|&i| std::cmp::Reverse(v[i]));
                for &i in &order[..rest] {
                    v[i] -= 1;
                }
                for x in &mut v {
                    *x -= shift;
                }
                (m, v)
            })
    }

    #[test]
    fn a_lifted_angular_state_stays_lifted_with_zero_sum_under_shortest_arc() {
        use proptest::test_runner::{Config, TestCaseError, TestRunner};
        // No failure file: this runner is not the `proptest!` macro and knows no source path.
        let config = Config {
            failure_persistence: None,
            ..Config::default()
        };
        let mut runner = TestRunner::new(config.clone());
        let ran = std::cell::Cell::new(0u32);
        let moved = std::cell::Cell::new(0u32);
        let strategy = (
            liftable(),
            0.5001f64..0.7499,
            proptest::collection::vec(0usize..1000, 1..50),
        );
        runner
            .run(&strategy, |((m, l0), w, pairs)| {
                ran.set(ran.get() + 1);
                let (lo, hi) = (
                    *l0.iter().min().expect("non-empty"),
                    *l0.iter().max().expect("non-empty"),
                );
                prop_assert_eq!(l0.iter().sum::<i64>(), 0);
                prop_assert!(
                    2 * (hi - lo) < i64::from(m),
                    "{:?} is not narrower than {}/2",
                    l0,
                    m
                );
                let mut z: Vec<u32> = l0
                    .iter()
                    .map(|&v| v.rem_euclid(i64::from(m)) as u32)
                    .collect();
                // The lift of the residues is the state they came from (it is unique).
                prop_assert_eq!(lift_angular(&z, m), Some(l0.clone()));
                let start = z.clone();
                for p in pairs {
                    let i = p % (z.len() - 1);
                    angular_pair_step(omega(w), AngleUpdate::ShortestArc, m, &mut z, i);
                    let l = lift_angular(&z, m)
                        .ok_or_else(|| TestCaseError::fail(format!("lost the lift at {z:?}")))?;
                    prop_assert_eq!(l.iter().sum::<i64>(), 0);
                    let (llo, lhi) = (
                        *l.iter().min().expect("non-empty"),
                        *l.iter().max().expect("non-empty"),
                    );
                    prop_assert!(
                        llo >= lo && lhi <= hi,
                        "{:?} left the window [{}, {}]",
                        l,
                        lo,
                        hi
                    );
                }
                if z != start {
                    moved.set(moved.get() + 1);
                }
                Ok(())
            })
            .expect("property");
        // Every generated case runs the property; most of them move (the rest start at or
        // reach an equilibrium in no step). Measured: 256 of 256 ran, 158 of 256 moved.
        eprintln!(
            "{} cases ran the property, {} of them moved",
            ran.get(),
            moved.get()
        );
        assert_eq!(ran.get(), config.cases);
        assert!(
            2 * moved.get() >= config.cases,
            "only {} of {} cases moved",
            moved.get(),
            config.cases
        );
    }
}
