//! The gossip scheduler: one adjacent pair `(i, i+1)` of followers per round, uniformly at
//! random, from a generator seeded by the scenario's seed.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Draws the pairs of a run.
#[derive(Debug, Clone)]
pub struct Scheduler {
    rng: Xoshiro256PlusPlus,
    followers: u32,
}

impl Scheduler {
    /// A scheduler for `followers >= 2` followers (pairs `(1,2) .. (N-1,N)`), seeded by `seed`.
    pub fn new(seed: u64, followers: u32) -> Self {
        Self {
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            followers,
        }
    }

    /// The lower agent `i` of the next pair `(i, i+1)`, uniform in `1..N`.
    pub fn next_pair(&mut self) -> u32 {
        self.rng.random_range(1..self.followers)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_adjacent_pair_is_drawn_about_equally_often() {
        let mut s = Scheduler::new(7, 5);
        let mut counts = [0u32; 5];
        for _ in 0..40_000 {
            let i = s.next_pair();
            assert!((1..5).contains(&i));
            counts[i as usize] += 1;
        }
        assert_eq!(counts[0], 0);
        for c in &counts[1..] {
            assert!((9_000..11_000).contains(c), "{counts:?}");
        }
    }

    #[test]
    fn the_same_seed_draws_the_same_pairs() {
        let a: Vec<u32> = {
            let mut s = Scheduler::new(11, 9);
            (0..100).map(|_| s.next_pair()).collect()
        };
        let mut s = Scheduler::new(11, 9);
        let b: Vec<u32> = (0..100).map(|_| s.next_pair()).collect();
        assert_eq!(a, b);
    }
}
