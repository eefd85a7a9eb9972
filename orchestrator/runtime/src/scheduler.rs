//! The gossip scheduler: one adjacent pair `(i, i+1)` of followers per round, uniformly at
//! random, from a generator seeded by the scenario's seed.
//!
//! It draws exactly as the controller's simulator draws trial 0 (`swarm simulate` with the same
//! seed): a Xoshiro256++ generator seeded with `controller::trial_seed(seed, 0)` and Lemire's
//! bounded draw over the `N - 1` pairs, so with `exact` perception a launched swarm and the
//! simulator go through the same pairs and the same cells. Under the `parallel` schedule the
//! same generator draws each round's set with [`controller::schedule::ParallelSampler`], as the
//! simulator's parallel trial 0 does.

use controller::Schedule;
use controller::schedule::ParallelSampler;
use controller::simulate::bounded;
use controller::trial_seed;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Draws the pairs of a run.
#[derive(Debug, Clone)]
pub struct Scheduler {
    rng: Xoshiro256PlusPlus,
    followers: u32,
    parallel: ParallelSampler,
}

impl Scheduler {
    /// A scheduler for `followers >= 2` followers (pairs `(1,2) .. (N-1,N)`), seeded by `seed`.
    pub fn new(seed: u64, followers: u32) -> Self {
        Self {
            rng: Xoshiro256PlusPlus::seed_from_u64(trial_seed(seed, 0)),
            followers,
            parallel: ParallelSampler::default(),
        }
    }

    /// The lower agent `i` of the next pair `(i, i+1)`, uniform in `1..N`.
    pub fn next_pair(&mut self) -> u32 {
        let pairs = u64::from(self.followers.saturating_sub(1).max(1));
        // bounded() < pairs <= u32::MAX, so the cast is exact.
        bounded(&mut self.rng, pairs) as u32 + 1
    }

    /// The lower agents `i` of the pairs `(i, i+1)` of the next round under `schedule`,
    /// ascending: one pair ([`Scheduler::next_pair`]) under `sequential`, a parallel set (pairs
    /// three or more apart) under `parallel`.
    pub fn next_set(&mut self, schedule: Schedule) -> Vec<u32> {
        match schedule {
            // `async` has no rounds: its launch does not draw pairs (the agents' clocks do).
            Schedule::Sequential | Schedule::Async => vec![self.next_pair()],
            Schedule::Parallel => {
                let pairs = self.followers.saturating_sub(1).max(1) as usize;
                let set = self.parallel.draw(&mut self.rng, pairs);
                set.iter().map(|&p| p as u32 + 1).collect()
            }
        }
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
    fn the_pairs_and_the_step_count_agree_with_the_controller_simulator() {
        use controller::{LogPolarQuantizer, Omega, Outcome, Simulator, ZState, ZSystem};
        let q = LogPolarQuantizer::new(1.25, 16).expect("q");
        let law = controller::GossipLaw::new(q, Omega::new(0.6).expect("w"), Default::default());
        let targets = vec![controller::Cell::new(7, 8); 6];
        let mut cells: Vec<controller::Cell> = [(9, 8), (5, 9), (8, 7), (6, 8), (7, 10), (7, 6)]
            .iter()
            .map(|&(k, s)| controller::Cell::new(k, s))
            .collect();
        let initial = ZState::from_cells(&q, &cells, &targets);
        let system = ZSystem::new(law.omega, law.update, q.sectors());
        let sim = Simulator::new(system, &initial, 10_000).expect("simulator");
        let (outcome, steps) = sim.run_trial(trial_seed(5, 0));
        assert_eq!(outcome, Outcome::Target);
        // Replaying the scheduler's pairs through eq. 4 on cells reaches the target in the
        // same number of steps.
        let mut sched = Scheduler::new(5, 6);
        let mut mine = 0;
        while cells != targets {
            let i = sched.next_pair() as usize;
            let (a, b) = law.pair(cells[i - 1], cells[i], targets[i - 1], targets[i]);
            cells[i - 1] = a;
            cells[i] = b;
            mine += 1;
            assert!(
                mine <= steps,
                "scheduler replay is longer than the simulator's trial"
            );
        }
        assert_eq!(mine, steps);
    }

    #[test]
    fn the_parallel_sets_and_the_step_count_agree_with_the_parallel_simulator() {
        use controller::{LogPolarQuantizer, Omega, Outcome, Simulator, ZState, ZSystem};
        let q = LogPolarQuantizer::new(1.25, 16).expect("q");
        let law = controller::GossipLaw::new(q, Omega::new(0.6).expect("w"), Default::default());
        let targets = vec![controller::Cell::new(7, 8); 9];
        let mut cells: Vec<controller::Cell> = [
            (9, 8),
            (5, 9),
            (8, 7),
            (6, 8),
            (7, 10),
            (7, 6),
            (9, 9),
            (6, 7),
            (6, 8),
        ]
        .iter()
        .map(|&(k, s)| controller::Cell::new(k, s))
        .collect();
        let initial = ZState::from_cells(&q, &cells, &targets);
        let system = ZSystem::new(law.omega, law.update, q.sectors());
        let sim = Simulator::new(system, &initial, 10_000)
            .expect("simulator")
            .with_schedule(Schedule::Parallel);
        let (outcome, steps, rounds) = sim.run_trial_rounds(trial_seed(5, 0));
        assert_eq!(outcome, Outcome::Target);
        let mut sched = Scheduler::new(5, 9);
        let (mut my_steps, mut my_rounds) = (0, 0);
        while cells != targets {
            let set = sched.next_set(Schedule::Parallel);
            assert!(
                set.len() > 1,
                "nine followers: at least two pairs per round"
            );
            let start = cells.clone();
            for &lo in &set {
                let i = lo as usize;
                let (a, b) = law.pair(start[i - 1], start[i], targets[i - 1], targets[i]);
                cells[i - 1] = a;
                cells[i] = b;
            }
            my_steps += set.len() as u64;
            my_rounds += 1;
            assert!(my_rounds <= rounds.expect("parallel counts rounds"));
        }
        assert_eq!((my_steps, Some(my_rounds)), (steps, rounds));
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
