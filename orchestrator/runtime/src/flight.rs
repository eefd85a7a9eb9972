//! The world of an `async` run in continuous flight time (docs/model.md, "The async schedule").
//!
//! Flight time is wall-clock seconds since the orchestrator started the agents' clocks. A motion
//! started at `t0` with duration `D` moves its movers, and every agent behind them, along their
//! paths: at time `t` by `path.displacement(from, to, f)` with `f = clamp((t - t0) / D, 0, 1)`;
//! several motions superpose (an agent behind two moving pairs follows both). A finished motion
//! is folded into the base positions.
//!
//! Safety is sampled on a grid of flight time every [`SAMPLE_DT_S`] while any motion is in
//! flight, at every motion's start and end, and at every position query: the closed form of
//! [`super::safety`] holds for one lock-step motion only.

use super::motion::{PathKind, Vec2, norm};
use super::safety::{Clearance, MoverPath, clearance};

/// The safety monitor's sampling step, flight seconds. Between two samples a distance changes
/// by at most `2 c v dt` (`c` motions ahead of either agent at once, each moving at up to `v`
/// = `swarm.speed_mps`), so the sampled minimum is within `c v dt` of the true one: 5 mm for one
/// motion at 1 m/s.
pub const SAMPLE_DT_S: f64 = 0.005;

/// One motion in flight.
#[derive(Debug, Clone)]
pub struct Motion {
    /// The update's sequence number.
    pub seq: u64,
    /// The movers' paths (sorted by agent).
    pub movers: Vec<MoverPath>,
    /// Flight seconds at its start.
    pub t0: f64,
    /// Its duration, seconds (> 0).
    pub duration: f64,
    /// The distances seen while it was in flight (the whole world's, sampled).
    pub clearance: Clearance,
}

impl Motion {
    /// Its end, flight seconds.
    pub fn end(&self) -> f64 {
        self.t0 + self.duration
    }

    fn fraction(&self, t: f64) -> f64 {
        ((t - self.t0) / self.duration).clamp(0.0, 1.0)
    }
}

/// The true positions of an `async` run over flight time.
#[derive(Debug, Clone)]
pub struct FlightWorld {
    base: Vec<Vec2>,
    motions: Vec<Motion>,
    /// `(t0, end, lowest mover)` of every motion so far: who moved when.
    log: Vec<(f64, f64, usize)>,
    next_sample: f64,
    /// The distances over the whole run.
    pub worst: Clearance,
}

impl FlightWorld {
    /// A world at rest at `positions` (agents `0..=N`).
    pub fn new(positions: Vec<Vec2>) -> Self {
        let worst = clearance(&positions, &[]);
        Self {
            base: positions,
            motions: Vec::new(),
            log: Vec::new(),
            next_sample: 0.0,
            worst,
        }
    }

    /// Number of agents `N + 1`.
    pub fn agents(&self) -> usize {
        self.base.len()
    }

    /// Every agent's true position at flight time `t` (no earlier than the last event).
    pub fn positions_at(&self, t: f64) -> Vec<Vec2> {
        let mut q = self.base.clone();
        for m in &self.motions {
            let f = m.fraction(t);
            let mut acc = Vec2::zeros();
            let mut next = 0;
            for (k, qk) in q.iter_mut().enumerate() {
                while next < m.movers.len() && m.movers[next].agent <= k {
                    acc += m.movers[next].displacement(f);
                    next += 1;
                }
                *qk += acc;
            }
        }
        q
    }

    /// Agent `k`'s true position at `t`.
    pub fn position_at(&self, k: usize, t: f64) -> Vec2 {
        self.positions_at(t)[k]
    }

    /// `y_i(t) = q_i(t) - q_{i-1}(t)`.
    pub fn y_at(&self, i: usize, t: f64) -> Vec2 {
        let q = self.positions_at(t);
        q[i] - q[i - 1]
    }

    /// The motions in flight.
    pub fn motions(&self) -> &[Motion] {
        &self.motions
    }

    /// Whether agent `k` is a mover of a motion in flight.
    pub fn moving(&self, k: usize) -> bool {
        self.motions
            .iter()
            .any(|m| m.movers.iter().any(|p| p.agent == k))
    }

    /// Whether drone `k` (or one it follows) was in motion at some time of `[a, b]`: some motion
    /// overlapping the interval had a mover at or ahead of `k`.
    pub fn in_motion_between(&self, k: usize, a: f64, b: f64) -> bool {
        self.log
            .iter()
            .any(|&(t0, end, lo)| lo <= k && t0 < b && end > a)
    }

    /// Samples the distances at `t` into the run's and every flying motion's record.
    fn sample(&mut self, t: f64) -> Clearance {
        let c = clearance(&self.positions_at(t), &[]);
        self.worst.widen(&c);
        for m in &mut self.motions {
            if m.t0 <= t {
                m.clearance.widen(&c);
            }
        }
        c
    }

    /// Samples the grid up to `now`, then ends the motions whose end has passed (each sampled
    /// at its exact end and folded into the base positions), returned in the order they ended.
    pub fn advance(&mut self, now: f64) -> Vec<Motion> {
        let mut ended = Vec::new();
        loop {
            let next_end = self
                .motions
                .iter()
                .enumerate()
                .filter(|(_, m)| m.end() <= now)
                .min_by(|a, b| a.1.end().total_cmp(&b.1.end()))
                .map(|(i, m)| (i, m.end()));
            let horizon = next_end.map_or(now, |(_, e)| e);
            if self.motions.is_empty() {
                self.next_sample = self.next_sample.max(now);
            }
            while self.next_sample <= horizon && !self.motions.is_empty() {
                let t = self.next_sample;
                self.sample(t);
                self.next_sample += SAMPLE_DT_S;
            }
            let Some((i, end)) = next_end else {
                break;
            };
            self.sample(end);
            let m = self.motions.remove(i);
            let mut acc = Vec2::zeros();
            let mut next = 0;
            for (k, qk) in self.base.iter_mut().enumerate() {
                while next < m.movers.len() && m.movers[next].agent <= k {
                    acc += m.movers[next].displacement(1.0);
                    next += 1;
                }
                *qk += acc;
            }
            ended.push(m);
        }
        ended
    }

    /// Starts a motion of `movers` at `t0` lasting `duration` seconds (> 0), sampled at once.
    pub fn start(&mut self, seq: u64, movers: Vec<MoverPath>, t0: f64, duration: f64) {
        let lo = movers.iter().map(|m| m.agent).min().unwrap_or(usize::MAX);
        self.log.push((t0, t0 + duration, lo));
        let c = clearance(&self.positions_at(t0), &[]);
        self.motions.push(Motion {
            seq,
            movers,
            t0,
            duration,
            clearance: c,
        });
        self.sample(t0);
    }

    /// The distances at `t` (an event), also merged into the records.
    pub fn check_at(&mut self, t: f64) -> Clearance {
        self.sample(t)
    }
}

/// The longest absolute path of any agent of one motion of `movers` (sorted by agent; agents
/// behind a mover travel the sum), for paths of `kind`.
pub fn longest_path(kind: PathKind, movers: &[MoverPath]) -> f64 {
    let mut longest = 0.0f64;
    for (j, m) in movers.iter().enumerate() {
        let ahead = &movers[..=j];
        let len = if kind == PathKind::Straight {
            norm(ahead.iter().fold(Vec2::zeros(), |a, m| a + (m.to - m.from)))
        } else if ahead.len() == 1 {
            m.kind.length(m.from, m.to)
        } else {
            super::motion::sampled_length(256, |s| {
                ahead
                    .iter()
                    .fold(Vec2::zeros(), |a, m| a + m.displacement(s))
            })
        };
        longest = longest.max(len);
    }
    longest
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mover(agent: usize, by: Vec2) -> MoverPath {
        MoverPath {
            agent,
            kind: PathKind::Straight,
            from: Vec2::new(5.0, 0.0),
            to: Vec2::new(5.0, 0.0) + by,
        }
    }

    fn line() -> FlightWorld {
        FlightWorld::new((0..4).map(|k| Vec2::new(5.0 * k as f64, 0.0)).collect())
    }

    #[test]
    fn two_overlapping_motions_superpose_and_agents_behind_follow_both() {
        let mut w = line();
        w.start(1, vec![mover(1, Vec2::new(1.0, 0.0))], 0.0, 1.0);
        w.start(2, vec![mover(3, Vec2::new(0.0, 2.0))], 0.5, 2.0);
        // At t = 1: motion 1 done (agent 1 +1 m, agents 2, 3 follow), motion 2 a quarter done.
        let q = w.positions_at(1.0);
        assert!(norm(q[1] - Vec2::new(6.0, 0.0)) < 1e-12, "{q:?}");
        assert!(norm(q[2] - Vec2::new(11.0, 0.0)) < 1e-12, "{q:?}");
        assert!(norm(q[3] - Vec2::new(16.0, 0.5)) < 1e-12, "{q:?}");
        let ended = w.advance(1.2);
        assert_eq!(ended.iter().map(|m| m.seq).collect::<Vec<_>>(), vec![1]);
        assert_eq!(w.motions().len(), 1);
        // Folding motion 1 into the base changes no position.
        assert!(norm(w.positions_at(1.0)[3] - q[3]) < 1e-12);
        let ended = w.advance(10.0);
        assert_eq!(ended.len(), 1);
        assert!(norm(w.positions_at(10.0)[3] - Vec2::new(16.0, 2.0)) < 1e-12);
        assert!(w.in_motion_between(3, 0.9, 1.1));
        assert!(!w.in_motion_between(0, 0.0, 10.0), "the leader never moved");
    }

    #[test]
    fn the_sampled_clearance_sees_a_close_pass_inside_a_motion() {
        let mut w = line();
        // Agent 2 passes 5 cm from agent 1 half way through the motion (y_2 goes from (5, 0)
        // to (-5, 0.1)); both ends are 5 m apart.
        let m = MoverPath {
            agent: 2,
            kind: PathKind::Straight,
            from: Vec2::new(5.0, 0.0),
            to: Vec2::new(-5.0, 0.1),
        };
        w.start(1, vec![m], 0.0, 1.0);
        let ended = w.advance(2.0);
        // The exact minimum of |y_2(s)| over the motion, and the sampling's bound: the
        // distance changes at |v| / D = 10 m/s, so a sample lies within 10 * dt / 2 of it.
        let exact = super::super::safety::min_distance_linear(m.from, m.to - m.from);
        let sampled = ended[0].clearance.min_consecutive;
        assert!(exact < 0.06, "{exact}");
        assert!(
            sampled >= exact - 1e-12 && sampled <= exact + 10.0 * SAMPLE_DT_S / 2.0,
            "sampled {sampled}, exact {exact}"
        );
        assert_eq!(w.worst.min_consecutive, sampled);
    }
}
