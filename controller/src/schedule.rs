//! Gossip schedules: which pairs update in one round.
//!
//! - [`Schedule::Sequential`]: one adjacent pair per round, uniform over the `N - 1` pairs (the
//!   paper's model, and the default).
//! - [`Schedule::Parallel`]: every round a seeded random set of pairs that do not disturb each
//!   other updates at once. Pairs `(i, i+1)` and `(j, j+1)` may share a round only when
//!   `|i - j| >= 3` ([`PARALLEL_GAP`]): the round of a pair addresses the agents `i-1` (its frame
//!   provider), `i` and `i+1`, and these triples must be disjoint, so no agent moves while it
//!   takes part in another pair's perception, and no relative position one pair perceives is
//!   changed by another pair's motion (docs/model.md §5 has the argument that such updates
//!   commute, so a parallel round equals a sequence of sequential steps).
//!
//! The parallel set is drawn greedily: pick a pair uniformly among the pairs still available
//! (Lemire's bounded draw), remove it and every pair within distance 2 of it, repeat until none
//! is left. The result is a maximal set with the distribution of a greedy pick over a uniformly
//! random permutation of the pairs; [`parallel_sets`] computes that distribution exactly (for the
//! verifier).

use rand::RngCore;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Lemire's unbiased bounded draw in `0..n` (`n >= 1`) (also `controller::simulate::bounded`).
#[inline(always)]
pub fn bounded(rng: &mut Xoshiro256PlusPlus, n: u64) -> u64 {
    let mut m = u128::from(rng.next_u64()) * u128::from(n);
    let mut low = m as u64;
    if low < n {
        let threshold = n.wrapping_neg() % n;
        while low < threshold {
            m = u128::from(rng.next_u64()) * u128::from(n);
            low = m as u64;
        }
    }
    (m >> 64) as u64
}

/// Two pairs of one parallel round have lower indices at least this far apart.
pub const PARALLEL_GAP: usize = 3;

/// Which pairs update in one round.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Schedule {
    /// One uniformly random adjacent pair per round.
    #[default]
    Sequential,
    /// A seeded random maximal set of pairs `PARALLEL_GAP` or more apart per round.
    Parallel,
    /// No rounds: every follower `i < N` has its own seeded Poisson clock and on a tick starts a
    /// gossip of `(i, i+1)` unless one of the two is already in a gossip (docs/model.md §5).
    Async,
}

/// A schedule name that is not one of the schedules.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown schedule {given:?}: expected \"sequential\", \"parallel\" or \"async\"")]
pub struct ScheduleError {
    /// The name given.
    pub given: String,
}

impl Schedule {
    /// Every schedule, in the order of the docs.
    pub const ALL: [Schedule; 3] = [Schedule::Sequential, Schedule::Parallel, Schedule::Async];

    /// `sequential`, `parallel` or `async`.
    pub fn name(self) -> &'static str {
        match self {
            Schedule::Sequential => "sequential",
            Schedule::Parallel => "parallel",
            Schedule::Async => "async",
        }
    }
}

impl std::fmt::Display for Schedule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Schedule {
    type Err = ScheduleError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sequential" => Ok(Schedule::Sequential),
            "parallel" => Ok(Schedule::Parallel),
            "async" => Ok(Schedule::Async),
            _ => Err(ScheduleError {
                given: s.to_owned(),
            }),
        }
    }
}

/// Whether the pairs with lower indices `a` and `b` may update in the same round.
pub fn compatible(a: usize, b: usize) -> bool {
    a.abs_diff(b) >= PARALLEL_GAP
}

/// Draws the sets of the `parallel` schedule, reusing its buffers from round to round.
#[derive(Debug, Clone, Default)]
pub struct ParallelSampler {
    /// The pairs still available, in no particular order.
    avail: Vec<usize>,
    /// Where each pair is in `avail` (`usize::MAX`: not available).
    pos: Vec<usize>,
    /// The last set drawn.
    set: Vec<usize>,
}

impl ParallelSampler {
    /// Draws one parallel round's set of pairs (0-based lower indices in `0..pairs`, sorted
    /// ascending), `pairs >= 1`: while pairs are available, pick one uniformly
    /// (`avail[bounded(len)]`), then remove the pairs `p-2 ..= p+2` from `avail` in ascending
    /// order, each by a swap with the last available pair. O(`pairs`) per round.
    pub fn draw(&mut self, rng: &mut Xoshiro256PlusPlus, pairs: usize) -> &[usize] {
        self.avail.clear();
        self.avail.extend(0..pairs);
        self.pos.clear();
        self.pos.extend(0..pairs);
        self.set.clear();
        while !self.avail.is_empty() {
            let p = self.avail[bounded(rng, self.avail.len() as u64) as usize];
            self.set.push(p);
            let lo = p.saturating_sub(PARALLEL_GAP - 1);
            let hi = (p + PARALLEL_GAP - 1).min(pairs - 1);
            for q in lo..=hi {
                let i = self.pos[q];
                if i == usize::MAX {
                    continue;
                }
                let last = self.avail.pop().unwrap_or(q);
                if i < self.avail.len() {
                    self.avail[i] = last;
                    self.pos[last] = i;
                }
                self.pos[q] = usize::MAX;
            }
        }
        self.set.sort_unstable();
        &self.set
    }
}

/// The exact distribution of [`ParallelSampler::draw`] over `pairs` pairs: every set it can draw (as
/// sorted lower indices) with its probability; the probabilities add up to 1. Exponential in
/// `pairs` in the worst case, meant for the verifier's small swarms (`pairs <= 40`).
pub fn parallel_sets(pairs: usize) -> Vec<(Vec<usize>, f64)> {
    assert!(pairs <= 64, "parallel_sets is for at most 64 pairs");
    let all = if pairs == 64 {
        u64::MAX
    } else {
        (1u64 << pairs) - 1
    };
    let mut memo: HashMap<u64, Vec<(u64, f64)>> = HashMap::new();
    let dist = sets_of(all, &mut memo);
    let mut out: Vec<(Vec<usize>, f64)> = dist
        .into_iter()
        .map(|(mask, p)| ((0..pairs).filter(|&i| mask >> i & 1 == 1).collect(), p))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// Distribution of the set drawn from the available pairs `avail` (a bit mask): the first pick
/// is uniform over `avail` (the first available pair of a uniform permutation), then recurse on
/// the pairs compatible with it.
fn sets_of(avail: u64, memo: &mut HashMap<u64, Vec<(u64, f64)>>) -> Vec<(u64, f64)> {
    if avail == 0 {
        return vec![(0, 1.0)];
    }
    if let Some(d) = memo.get(&avail) {
        return d.clone();
    }
    let count = f64::from(avail.count_ones());
    let mut acc: HashMap<u64, f64> = HashMap::new();
    let mut rest = avail;
    while rest != 0 {
        let p = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        let lo = p.saturating_sub(PARALLEL_GAP - 1);
        let hi = (p + PARALLEL_GAP - 1).min(63);
        let mut blocked = 0u64;
        for b in lo..=hi {
            blocked |= 1 << b;
        }
        for (mask, q) in sets_of(avail & !blocked, memo) {
            *acc.entry(mask | 1 << p).or_insert(0.0) += q / count;
        }
    }
    let mut d: Vec<(u64, f64)> = acc.into_iter().collect();
    d.sort_by_key(|e| e.0);
    memo.insert(avail, d.clone());
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::zsystem::{ZState, ZSystem};
    use crate::{AngleUpdate, Omega};
    use proptest::prelude::*;
    use rand::SeedableRng;

    #[test]
    fn a_drawn_set_is_maximal_and_its_pairs_are_three_or_more_apart() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let mut sampler = ParallelSampler::default();
        for pairs in 1..40 {
            for _ in 0..50 {
                let out = sampler.draw(&mut rng, pairs).to_vec();
                assert!(
                    out.windows(2).all(|w| w[1] - w[0] >= PARALLEL_GAP),
                    "{out:?}"
                );
                // Maximal: every pair not drawn conflicts with one drawn.
                for p in 0..pairs {
                    assert!(out.contains(&p) || out.iter().any(|&q| !compatible(p, q)));
                }
            }
        }
    }

    #[test]
    fn the_exact_distribution_matches_the_draws_and_sums_to_one() {
        for pairs in 1..=9 {
            let d = parallel_sets(pairs);
            let total: f64 = d.iter().map(|e| e.1).sum();
            assert!((total - 1.0).abs() < 1e-12, "{pairs}: {total}");
        }
        // 5 pairs: the first pick is uniform; {0,3} {0,4} {1,4} {2} are the sets.
        let d = parallel_sets(5);
        let sets: Vec<&Vec<usize>> = d.iter().map(|e| &e.0).collect();
        assert_eq!(sets, [&vec![0, 3], &vec![0, 4], &vec![1, 4], &vec![2]]);
        let p = |s: &[usize]| d.iter().find(|e| e.0 == s).map(|e| e.1).unwrap_or(0.0);
        // {2}: first pick 2 (1/5). {0,3}: first 3 (1/5), or first 0 then 3 of {3,4} (1/10).
        // {1,4}: first 1 (1/5), or first 4 then 1 of {0,1} (1/10). {0,4}: the other halves.
        assert!((p(&[2]) - 0.2).abs() < 1e-12);
        assert!((p(&[0, 3]) - 0.3).abs() < 1e-12);
        assert!((p(&[1, 4]) - 0.3).abs() < 1e-12);
        assert!((p(&[0, 4]) - 0.2).abs() < 1e-12);
        // Empirical frequencies of the sampler within 5 standard errors.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let mut sampler = ParallelSampler::default();
        let k = 100_000;
        let mut counts: HashMap<Vec<usize>, u32> = HashMap::new();
        for _ in 0..k {
            let out = sampler.draw(&mut rng, 5).to_vec();
            *counts.entry(out).or_insert(0) += 1;
        }
        for (s, prob) in &d {
            let f = f64::from(counts.get(s).copied().unwrap_or(0)) / f64::from(k);
            let se = (prob * (1.0 - prob) / f64::from(k)).sqrt();
            assert!((f - prob).abs() < 5.0 * se, "{s:?}: {f} vs {prob}");
        }
        assert_eq!(counts.len(), d.len());
    }

    #[test]
    fn schedules_parse_by_name_and_a_wrong_name_says_what_is_expected() {
        assert_eq!("parallel".parse::<Schedule>(), Ok(Schedule::Parallel));
        assert_eq!("sequential".parse::<Schedule>(), Ok(Schedule::Sequential));
        assert_eq!("async".parse::<Schedule>(), Ok(Schedule::Async));
        for s in Schedule::ALL {
            assert_eq!(s.name().parse::<Schedule>(), Ok(s));
        }
        let e = "gossip".parse::<Schedule>().expect_err("not a schedule");
        assert_eq!(
            e.to_string(),
            "unknown schedule \"gossip\": expected \"sequential\", \"parallel\" or \"async\""
        );
    }

    fn system(m: u32) -> ZSystem {
        ZSystem::new(Omega::new(0.6).expect("ω"), AngleUpdate::ShortestArc, m)
    }

    proptest! {
        #[test]
        fn a_parallel_round_keeps_the_sum_and_never_widens_the_window(
            z in proptest::collection::vec(-40i64..40, 2..30),
            seed in any::<u64>(),
            rounds in 1usize..30,
        ) {
            let sys = system(16);
            let n = z.len();
            let mut s = ZState { radial: z.clone(), angular: vec![0; n] };
            let sum: i64 = z.iter().sum();
            let (mut lo, mut hi) = (*z.iter().min().expect("n>=2"), *z.iter().max().expect("n>=2"));
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let mut sampler = ParallelSampler::default();
            for _ in 0..rounds {
                let set = sampler.draw(&mut rng, n - 1).to_vec();
                for &p in &set {
                    sys.step(&mut s, p);
                }
                prop_assert_eq!(s.radial.iter().sum::<i64>(), sum);
                let (l2, h2) = (*s.radial.iter().min().expect("n"), *s.radial.iter().max().expect("n"));
                prop_assert!(l2 >= lo && h2 <= hi, "window {lo}..{hi} widened to {l2}..{h2}");
                lo = l2;
                hi = h2;
            }
        }

        #[test]
        fn a_parallel_round_equals_its_pairs_applied_one_by_one_in_any_order(
            z in proptest::collection::vec(-40i64..40, 2..30),
            a in proptest::collection::vec(0u32..16, 30),
            seed in any::<u64>(),
            order_seed in any::<u64>(),
        ) {
            let sys = system(16);
            let n = z.len();
            let start = ZState { radial: z, angular: a[..n].to_vec() };
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let set = ParallelSampler::default().draw(&mut rng, n - 1).to_vec();
            // Simultaneous: every pair reads the start state, writes its own two entries.
            let mut together = start.clone();
            for &p in &set {
                let one = sys.successor(&start, p);
                together.radial[p] = one.radial[p];
                together.radial[p + 1] = one.radial[p + 1];
                together.angular[p] = one.angular[p];
                together.angular[p + 1] = one.angular[p + 1];
            }
            // Sequential in a random order.
            let mut order = set.clone();
            let mut orng = Xoshiro256PlusPlus::seed_from_u64(order_seed);
            for i in (1..order.len()).rev() {
                order.swap(i, bounded(&mut orng, i as u64 + 1) as usize);
            }
            let mut one_by_one = start.clone();
            for &p in &order {
                sys.step(&mut one_by_one, p);
            }
            prop_assert_eq!(together, one_by_one);
        }
    }
}
