//! The `async` schedule as events in continuous time (docs/model.md §5, the shared semantics of
//! `Schedule::Async`): no pair picker, every follower `i` in `1..N-1` has its own Poisson clock
//! of rate `tick_hz`, and on a tick it starts a gossip of the pair `(i, i+1)` unless agent `i`
//! or agent `i+1` is still held by another gossip; then the tick is dropped and counted as
//! contention (no retry, no waiting: the clock just ticks again later). A started gossip holds
//! both agents from its start until its motion has finished, `start + duration`.
//!
//! The controller knows no geometry: the caller computes each started gossip's duration (the
//! flight study and `swarm simulate`: the longest path of the movers over `swarm.speed_mps`) and
//! hands it to [`AsyncClocks::next_gossip`], which returns the gossip's start, end and pair.
//!
//! **Clock streams.** Follower `i`'s clock is a Xoshiro256++ generator seeded with
//! [`clock_seed`]`(seed, i)` = `splitmix64(seed ^ splitmix64(i + 0x4153_594E_4321))` (SplitMix64
//! as in `swarm_protocol::seeds`, the constant spells "ASYNC!"), so each follower's tick
//! times depend only on the seed and its own index, whatever the other clocks do. Its
//! inter-tick gaps are `-ln(1 - u) / tick_hz` with `u = (next_u64 >> 11) · 2^-53` in `[0, 1)`:
//! exponential with mean `1 / tick_hz`, always finite. The first tick is one gap after 0.
//!
//! With zero durations no tick is ever dropped and the next tick is, by memorylessness, the
//! clock of a uniformly random follower: the sequence of pairs is the sequential schedule's.
//!
//! ```
//! use controller::asynchronous::AsyncClocks;
//! let mut clocks = AsyncClocks::new(5, 2.0, 7)?;
//! let mut last_end = 0.0f64;
//! for _ in 0..100 {
//!     // Every gossip lasts 0.1 s of flight.
//!     let g = clocks.next_gossip(|_start, _pair| 0.1)?;
//!     assert!((1..5).contains(&g.pair));
//!     last_end = last_end.max(g.end);
//! }
//! assert_eq!(clocks.gossips(), 100);
//! assert_eq!(clocks.idle_at(), last_end);
//! # Ok::<(), controller::asynchronous::AsyncError>(())
//! ```

use rand::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

/// The constant that separates the clock streams from every other stream of a run.
pub const CLOCK_STREAM: u64 = 0x4153_594E_4321;

fn splitmix64(z: u64) -> u64 {
    let mut z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of follower `follower`'s Poisson clock in a run seeded with `seed`.
pub fn clock_seed(seed: u64, follower: u32) -> u64 {
    splitmix64(seed ^ splitmix64(u64::from(follower).wrapping_add(CLOCK_STREAM)))
}

/// One exponential gap of rate `rate` (> 0) from `rng`.
pub fn exponential_gap(rng: &mut Xoshiro256PlusPlus, rate: f64) -> f64 {
    let u = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    -(1.0 - u).ln() / rate
}

/// Why the async clocks could not start or go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AsyncError {
    /// Fewer than two followers: there is no pair.
    #[error("{followers} followers: the async schedule needs at least 2")]
    TooFewFollowers {
        /// The number given.
        followers: usize,
    },
    /// The tick rate is not a finite number > 0.
    #[error("tick rate {tick_hz} Hz: expected a finite number > 0 (run.tick_hz)")]
    Rate {
        /// The rate given.
        tick_hz: f64,
    },
    /// The caller's duration of a gossip is negative or not finite.
    #[error(
        "gossip of the pair ({pair}, {partner}) started at t = {start} s: duration {duration} s, expected a finite number >= 0",
        partner = pair + 1
    )]
    Duration {
        /// The pair's lower agent.
        pair: u32,
        /// The gossip's start, seconds.
        start: f64,
        /// The duration given.
        duration: f64,
    },
}

/// One started gossip of the pair `(pair, pair + 1)`, holding both agents over
/// `[start, end)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AsyncGossip {
    /// Its sequence number, from 1.
    pub seq: u64,
    /// The lower agent `i` of the pair `(i, i+1)`, in `1..N` (1-based, as the agents count).
    pub pair: u32,
    /// When both perceptions are taken and the cells change, seconds.
    pub start: f64,
    /// When the motion has finished and both agents are released, seconds.
    pub end: f64,
}

/// A pending tick: its time and its follower, ordered by time (then follower, so that equal
/// times, which have probability 0, are still ordered reproducibly).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tick {
    time: f64,
    follower: u32,
}

impl Eq for Tick {}

impl PartialOrd for Tick {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Tick {
    fn cmp(&self, other: &Self) -> Ordering {
        self.time
            .total_cmp(&other.time)
            .then(self.follower.cmp(&other.follower))
    }
}

/// The clocks, the locks and the counters of one async run.
#[derive(Debug, Clone)]
pub struct AsyncClocks {
    tick_hz: f64,
    /// Follower `i`'s clock at `i - 1`.
    clocks: Vec<Xoshiro256PlusPlus>,
    /// Every follower's next tick.
    queue: BinaryHeap<Reverse<Tick>>,
    /// Agent `a` is held until `busy_until[a - 1]` (agents `1..=N`).
    busy_until: Vec<f64>,
    now: f64,
    gossips: u64,
    dropped: u64,
    idle_at: f64,
}

impl AsyncClocks {
    /// The clocks of `followers >= 2` followers (clocks on `1..followers`), rate `tick_hz`,
    /// seeded by `seed` ([`clock_seed`]).
    pub fn new(followers: usize, tick_hz: f64, seed: u64) -> Result<Self, AsyncError> {
        if followers < 2 || followers > u32::MAX as usize {
            return Err(AsyncError::TooFewFollowers { followers });
        }
        if !(tick_hz.is_finite() && tick_hz > 0.0) {
            return Err(AsyncError::Rate { tick_hz });
        }
        let mut clocks = Vec::with_capacity(followers - 1);
        let mut queue = BinaryHeap::with_capacity(followers - 1);
        for f in 1..followers as u32 {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(clock_seed(seed, f));
            let time = exponential_gap(&mut rng, tick_hz);
            clocks.push(rng);
            queue.push(Reverse(Tick { time, follower: f }));
        }
        Ok(Self {
            tick_hz,
            clocks,
            queue,
            busy_until: vec![0.0; followers],
            now: 0.0,
            gossips: 0,
            dropped: 0,
            idle_at: 0.0,
        })
    }

    /// Advances to the next tick that finds both agents of its pair free, drops (and counts)
    /// every tick before it that does not, and starts that gossip: `duration(start, pair)` is
    /// asked for its duration (the caller applies the update and measures the motion; `pair`
    /// is the lower agent, 1-based), and both agents are held until `start + duration`.
    pub fn next_gossip(
        &mut self,
        duration: impl FnOnce(f64, u32) -> f64,
    ) -> Result<AsyncGossip, AsyncError> {
        loop {
            let Some(Reverse(tick)) = self.queue.pop() else {
                // `new` pushes one tick per clock and every pop pushes it back.
                unreachable!("the async clocks have at least one follower");
            };
            let f = tick.follower;
            let t = tick.time;
            self.now = t;
            let rng = &mut self.clocks[f as usize - 1];
            let next = t + exponential_gap(rng, self.tick_hz);
            self.queue.push(Reverse(Tick {
                time: next,
                follower: f,
            }));
            let (a, b) = (f as usize - 1, f as usize);
            if self.busy_until[a] > t || self.busy_until[b] > t {
                self.dropped += 1;
                continue;
            }
            let d = duration(t, f);
            if !(d.is_finite() && d >= 0.0) {
                return Err(AsyncError::Duration {
                    pair: f,
                    start: t,
                    duration: d,
                });
            }
            let end = t + d;
            self.busy_until[a] = end;
            self.busy_until[b] = end;
            self.idle_at = self.idle_at.max(end);
            self.gossips += 1;
            return Ok(AsyncGossip {
                seq: self.gossips,
                pair: f,
                start: t,
                end,
            });
        }
    }

    /// Gossips started so far (steps: one pair update each).
    pub fn gossips(&self) -> u64 {
        self.gossips
    }

    /// Ticks dropped because the follower or its partner was held (contention).
    pub fn contention(&self) -> u64 {
        self.dropped
    }

    /// Ticks so far, started or dropped.
    pub fn ticks(&self) -> u64 {
        self.gossips + self.dropped
    }

    /// The time of the last tick, seconds.
    pub fn now(&self) -> f64 {
        self.now
    }

    /// When every gossip started so far has finished its motion, seconds.
    pub fn idle_at(&self) -> f64 {
        self.idle_at
    }

    /// The rate of every clock, ticks per second.
    pub fn tick_hz(&self) -> f64 {
        self.tick_hz
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::zsystem::{ZState, ZSystem};
    use crate::{AngleUpdate, Omega};
    use proptest::prelude::*;

    /// Every gossip of a run of `followers` followers with durations from `dur`.
    fn run(
        followers: usize,
        tick_hz: f64,
        seed: u64,
        gossips: usize,
        mut dur: impl FnMut(f64, u32) -> f64,
    ) -> (Vec<AsyncGossip>, AsyncClocks) {
        let mut c = AsyncClocks::new(followers, tick_hz, seed).expect("valid clocks");
        let out = (0..gossips)
            .map(|_| c.next_gossip(&mut dur).expect("valid duration"))
            .collect();
        (out, c)
    }

    /// Two gossips that share an agent overlap in time.
    fn overlapping(g: &[AsyncGossip]) -> Option<(AsyncGossip, AsyncGossip)> {
        for (k, a) in g.iter().enumerate() {
            for b in &g[k + 1..] {
                let share = a.pair.abs_diff(b.pair) <= 1;
                if share && a.start < b.end && b.start < a.end {
                    return Some((*a, *b));
                }
            }
        }
        None
    }

    proptest! {
        #[test]
        fn no_two_gossips_that_share_an_agent_overlap_in_time(
            followers in 2usize..12,
            seed in any::<u64>(),
            tick_hz in 0.5f64..8.0,
            durs in proptest::collection::vec(0.0f64..2.0, 300),
        ) {
            let mut k = 0;
            let (g, c) = run(followers, tick_hz, seed, 300, |_, _| {
                k += 1;
                durs[k - 1]
            });
            prop_assert!(overlapping(&g).is_none(), "{:?}", overlapping(&g));
            // Starts come in time order, each gossip ends at its start plus its duration.
            prop_assert!(g.windows(2).all(|w| w[0].start <= w[1].start));
            for (x, d) in g.iter().zip(&durs) {
                prop_assert_eq!(x.end, x.start + d);
            }
            prop_assert_eq!(c.gossips(), 300);
        }

        #[test]
        fn async_updates_keep_the_sum_and_never_widen_the_window(
            z in proptest::collection::vec(-40i64..40, 2..30),
            a in proptest::collection::vec(0u32..16, 30),
            seed in any::<u64>(),
            durs in proptest::collection::vec(0.0f64..1.0, 200),
        ) {
            let sys = ZSystem::new(Omega::new(0.6).expect("ω"), AngleUpdate::ShortestArc, 16);
            let n = z.len();
            let mut s = ZState { radial: z.clone(), angular: a[..n].to_vec() };
            let sum: i64 = z.iter().sum();
            let (mut lo, mut hi) = (*z.iter().min().expect("n>=2"), *z.iter().max().expect("n>=2"));
            let mut c = AsyncClocks::new(n, 2.0, seed).expect("clocks");
            for d in &durs {
                // The update is applied at the gossip's start, on the pair the clocks chose.
                let g = c.next_gossip(|_, _| *d).expect("duration");
                sys.step(&mut s, g.pair as usize - 1);
                prop_assert_eq!(s.radial.iter().sum::<i64>(), sum);
                let (l2, h2) = (*s.radial.iter().min().expect("n"), *s.radial.iter().max().expect("n"));
                prop_assert!(l2 >= lo && h2 <= hi, "window {lo}..{hi} widened to {l2}..{h2}");
                lo = l2;
                hi = h2;
            }
        }
    }

    #[test]
    fn with_zero_durations_the_pairs_are_the_sequential_schedules() {
        // Five followers, four pairs: each gossip's pair uniform on 1..5 and independent of
        // the one before (the sequential schedule). K = 200 000 gossips; every count of a pair
        // is Binomial(K, 1/4) and of a pair after a pair Binomial(K - 1, 1/16); each must lie
        // within 4.5 standard deviations (a false failure has probability below 1e-4 over the
        // 20 counts).
        let k = 200_000usize;
        let (g, c) = run(5, 2.0, 2026, k, |_, _| 0.0);
        assert_eq!(c.contention(), 0);
        let mut single = [0u64; 4];
        let mut after = [[0u64; 4]; 4];
        for w in g.windows(2) {
            after[w[0].pair as usize - 1][w[1].pair as usize - 1] += 1;
        }
        for x in &g {
            single[x.pair as usize - 1] += 1;
        }
        let within = |count: u64, trials: usize, p: f64| {
            let mean = trials as f64 * p;
            let sd = (trials as f64 * p * (1.0 - p)).sqrt();
            (count as f64 - mean).abs() <= 4.5 * sd
        };
        for (i, &s) in single.iter().enumerate() {
            assert!(within(s, k, 0.25), "pair {}: {s} of {k}: {single:?}", i + 1);
        }
        for (i, row) in after.iter().enumerate() {
            for (j, &s) in row.iter().enumerate() {
                assert!(
                    within(s, k - 1, 1.0 / 16.0),
                    "pair {} after pair {}: {s} of {}: {after:?}",
                    j + 1,
                    i + 1,
                    k - 1
                );
            }
        }
        // The ticks come at the total rate 4 · 2 Hz: the mean gap is 1/8 s (the gaps are
        // exponential, sd 1/8 s; 4.5 standard errors).
        let mean_gap = g[k - 1].start / k as f64;
        let se = 0.125 / (k as f64).sqrt();
        assert!((mean_gap - 0.125).abs() < 4.5 * se, "mean gap {mean_gap}");
    }

    #[test]
    fn contention_is_zero_without_duration_and_grows_with_duration_times_rate() {
        // A tick of follower i is dropped when a gossip of (i-1, i), (i, i+1) or (i+1, i+2)
        // holds one of its agents. For small λd each pair is held a fraction ≈ λd of the time,
        // so the dropped fraction is ≈ λd · (3 (N-3) + 2 · 2) / (N-1) for N >= 4 (two pairs can
        // block the end followers): 2.6 λd for N = 11.
        let n = 11;
        let k = 400_000;
        let mut fractions = Vec::new();
        for ld in [0.0, 0.002, 0.02, 0.2, 1.0] {
            let (_, c) = run(n, 2.0, 5, k, |_, _| ld / 2.0);
            let f = c.contention() as f64 / c.ticks() as f64;
            fractions.push((ld, f));
        }
        assert_eq!(fractions[0].1, 0.0, "{fractions:?}");
        assert!(
            fractions.windows(2).all(|w| w[1].1 > w[0].1),
            "the dropped fraction must grow with λd: {fractions:?}"
        );
        // At λd = 0.002 the expected drop fraction is 0.0052, about 2 100 drops in 400 000
        // ticks (1 standard deviation: 2.2 %); second-order terms are below 1 %. 10 % band.
        let small = fractions[1].1 / (0.002 * 2.6);
        assert!((0.9..1.1).contains(&small), "{small}: {fractions:?}");
        // At λd = 1 most ticks find a held agent.
        assert!(fractions[4].1 > 0.5, "{fractions:?}");
    }

    #[test]
    fn each_followers_clock_depends_on_the_seed_and_its_index_only() {
        assert_ne!(clock_seed(7, 1), clock_seed(7, 2));
        assert_ne!(clock_seed(7, 1), clock_seed(8, 1));
        assert_eq!(clock_seed(7, 1), clock_seed(7, 1));
        // The same seed reproduces the run.
        let (a, _) = run(9, 2.0, 3, 500, |_, p| 0.01 * f64::from(p));
        let (b, _) = run(9, 2.0, 3, 500, |_, p| 0.01 * f64::from(p));
        assert_eq!(a, b);
        // Follower 1's gossips with 2 followers (one clock) are follower 1's ticks in 3.
        let (two, _) = run(2, 2.0, 3, 50, |_, _| 0.0);
        let (three, _) = run(3, 2.0, 3, 200, |_, _| 0.0);
        let ones: Vec<f64> = three
            .iter()
            .filter(|g| g.pair == 1)
            .map(|g| g.start)
            .collect();
        let twos: Vec<f64> = two.iter().map(|g| g.start).collect();
        assert_eq!(&ones[..40], &twos[..40]);
    }

    #[test]
    fn bad_rates_sizes_and_durations_are_refused_with_what_was_expected() {
        let e = AsyncClocks::new(1, 2.0, 0).expect_err("one follower");
        assert_eq!(
            e.to_string(),
            "1 followers: the async schedule needs at least 2"
        );
        for r in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = AsyncClocks::new(4, r, 0).expect_err("bad rate");
            assert!(
                e.to_string().contains("expected a finite number > 0"),
                "{e}"
            );
        }
        let mut c = AsyncClocks::new(4, 2.0, 0).expect("valid");
        let e = c.next_gossip(|_, _| f64::NAN).expect_err("NaN duration");
        assert!(
            matches!(e, AsyncError::Duration { .. })
                && e.to_string().contains("expected a finite number >= 0"),
            "{e}"
        );
    }
}
