//! The orchestrator's model of the world during a launched run, and its monitors.
//!
//! The world holds every agent's true position (the simulator's ground truth) and every
//! follower's controller cell. After each round it checks what the two movers reported against
//! it: the perception contract `Q(ŷ) == Q(y)` for every estimate, that each agent applied eq. 4
//! to the exchanged cells, that the bodies are where the motion puts them, safety over the whole
//! motion (not only at its ends), and convergence.

use super::motion::{PathKind, Vec2, add, norm, sampled_length, sub};
use super::record::{MoverRecord, RoundRecord};
use super::safety::{Clearance, MoverPath, clearance};
use broker_free_ipc::agent_to_orchestrator::{Report, ReportFlags};
use controller::{AngleUpdate, Cell, GossipLaw, Polar};

/// Positions (metres) reported by an agent may differ from the world's by this much (plus a
/// relative 1e-9: the agent and the world add the same displacements in different orders).
pub const POSITION_TOLERANCE_M: f64 = 1e-6;

/// Whether a reported position matches the world's.
pub fn same_position(world: Vec2, reported: Vec2) -> bool {
    norm(sub(world, reported)) <= POSITION_TOLERANCE_M + 1e-9 * norm(world)
}

/// What a round's reports disagree with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// A report is for another agent than expected.
    #[error("round {round}: expected reports of agents {expected:?}, got one of agent {agent}")]
    UnexpectedReport {
        /// The round.
        round: u64,
        /// The pair.
        expected: [u32; 2],
        /// The reporting agent.
        agent: u32,
    },
    /// An agent's body is not where the motion puts it.
    #[error("round {round}: agent {agent} reports position ({x}, {y}), the world has ({wx}, {wy})")]
    Position {
        /// The round.
        round: u64,
        /// The agent.
        agent: u32,
        /// Reported x.
        x: f64,
        /// Reported y.
        y: f64,
        /// World x.
        wx: f64,
        /// World y.
        wy: f64,
    },
    /// An agent computed another cell than eq. 4 gives for the exchanged cells.
    #[error("round {round}: agent {agent} moved to cell {got}, eq. 4 gives {expected}")]
    Law {
        /// The round.
        round: u64,
        /// The agent.
        agent: u32,
        /// Its new cell.
        got: Cell,
        /// Eq. 4's cell.
        expected: Cell,
    },
}

/// Running totals of the monitors.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Totals {
    /// Estimates made (one per mover per round with an estimate).
    pub estimates: u64,
    /// Estimates with `Q(ŷ) != Q(y)`.
    pub contract_violations: u64,
    /// Rounds in which the pair skipped the move (a failed estimate).
    pub skipped_rounds: u64,
    /// Rounds that left the safe set at some time of their motion.
    pub safety_violations: u64,
    /// Smallest distance between consecutive agents seen over all motions.
    pub worst_min_consecutive_m: f64,
    /// Largest distance between consecutive agents seen over all motions.
    pub worst_max_consecutive_m: f64,
    /// Smallest distance between any two agents seen over all motions.
    pub worst_min_any_m: f64,
    /// The two agents at `worst_min_any_m`.
    pub worst_pair: (usize, usize),
}

/// The world of one launched run.
#[derive(Debug, Clone)]
pub struct World {
    q: Vec<Vec2>,
    pending: Vec<Vec2>,
    cells: Vec<Cell>,
    targets: Vec<Cell>,
    law: GossipLaw,
    d_min: f64,
    d_max: f64,
    path: PathKind,
    max_speed: f64,
    sim_time_s: f64,
    totals: Totals,
}

impl World {
    /// A world with the leader at `leader` and followers at the relative positions `y`
    /// (element `i - 1` is `y_i`), controller cells `Q(y_i)`, and the target cells.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        leader: Vec2,
        y: &[Vec2],
        cells: Vec<Cell>,
        targets: Vec<Cell>,
        law: GossipLaw,
        (d_min, d_max): (f64, f64),
        path: PathKind,
        max_speed: f64,
    ) -> Self {
        let mut q = vec![leader];
        for yi in y {
            let last = q[q.len() - 1];
            q.push(add(last, *yi));
        }
        let n = q.len();
        let start = clearance(&q, &[]);
        Self {
            q,
            pending: vec![[0.0, 0.0]; n],
            cells,
            targets,
            law,
            d_min,
            d_max,
            path,
            max_speed,
            sim_time_s: 0.0,
            totals: Totals {
                worst_min_consecutive_m: start.min_consecutive,
                worst_max_consecutive_m: start.max_consecutive,
                worst_min_any_m: start.min_any,
                worst_pair: start.min_any_pair,
                ..Totals::default()
            },
        }
    }

    /// Number of followers `N`.
    pub fn followers(&self) -> usize {
        self.q.len() - 1
    }

    /// True position of agent `k`.
    pub fn position(&self, k: usize) -> Vec2 {
        self.q[k]
    }

    /// True relative position `y_i = q_i - q_{i-1}` (`i >= 1`).
    pub fn y(&self, i: usize) -> Vec2 {
        sub(self.q[i], self.q[i - 1])
    }

    /// The controller cells, followers `1..=N`.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// Simulated time so far, seconds.
    pub fn sim_time_s(&self) -> f64 {
        self.sim_time_s
    }

    /// The monitors' totals.
    pub fn totals(&self) -> &Totals {
        &self.totals
    }

    /// The follow displacement agent `k` has not been told yet; resets it.
    pub fn take_follow(&mut self, k: usize) -> Vec2 {
        std::mem::replace(&mut self.pending[k], [0.0, 0.0])
    }

    /// `z_i` per follower: radial index error and angular index error (shortest arc).
    pub fn z(&self) -> Vec<[i64; 2]> {
        let m = self.law.quantizer.sectors();
        self.cells
            .iter()
            .zip(&self.targets)
            .map(|(c, t)| {
                let dr = i64::from(c.k) - i64::from(t.k);
                let ds = AngleUpdate::ShortestArc.normalize(i64::from(c.s) - i64::from(t.s), m);
                [dr, ds]
            })
            .collect()
    }

    /// Largest minus smallest `z` over followers and both coordinates' spreads, whichever is
    /// larger (0 at the target).
    pub fn z_spread(&self) -> i64 {
        let z = self.z();
        let spread = |c: usize| {
            let (lo, hi) = z.iter().fold((i64::MAX, i64::MIN), |(lo, hi), v| {
                (lo.min(v[c]), hi.max(v[c]))
            });
            if z.is_empty() { 0 } else { hi - lo }
        };
        let max_abs = z
            .iter()
            .flat_map(|v| v.iter())
            .map(|v| v.abs())
            .max()
            .unwrap_or(0);
        spread(0).max(spread(1)).max(max_abs)
    }

    /// Converged: every controller cell equals its target, and every true `y_i` lies in its
    /// target cell.
    pub fn converged(&self) -> bool {
        self.cells == self.targets
            && (1..=self.followers()).all(|i| {
                let y = self.y(i);
                self.law.quantizer.cell_of_cartesian(y[0], y[1]).ok() == Some(self.targets[i - 1])
            })
    }

    /// Applies the reports of round `round` of the pair `(lo, lo + 1)` and returns its record.
    pub fn apply(
        &mut self,
        round: u64,
        lo: usize,
        reports: [&Report; 2],
    ) -> Result<RoundRecord, WorldError> {
        let hi = lo + 1;
        let pair = [lo as u32, hi as u32];
        for (r, want) in reports.iter().zip(pair) {
            if r.agent != want {
                return Err(WorldError::UnexpectedReport {
                    round,
                    expected: pair,
                    agent: r.agent,
                });
            }
        }
        let q = &self.law.quantizer;
        let start = self.q.clone();
        let mut movers = Vec::new();
        let mut records = Vec::new();
        let mut violations = 0u32;
        let estimate_of = |r: &Report| -> Option<Vec2> {
            let ok = !r.flags.contains(ReportFlags::ESTIMATE_FAILED)
                && r.perceived_r.is_finite()
                && r.perceived_theta.is_finite();
            ok.then(|| {
                let (x, y) = Polar::new(r.perceived_r, r.perceived_theta).to_cartesian();
                [x, y]
            })
        };
        let perceived_cells: Vec<Option<Cell>> = reports
            .iter()
            .map(|r| {
                estimate_of(r).map(|_| Cell::new(r.cell_k, u32::try_from(r.cell_s).unwrap_or(0)))
            })
            .collect();
        for (idx, r) in reports.iter().enumerate() {
            let m = pair[idx] as usize;
            let truth = self.y(m);
            let estimate = estimate_of(r);
            let true_cell = q.cell_of_cartesian(truth[0], truth[1]).ok();
            let perceived_cell = perceived_cells[idx];
            let contract_ok = perceived_cell.map(|c| Some(c) == true_cell);
            if perceived_cell.is_some() {
                self.totals.estimates += 1;
            }
            if contract_ok == Some(false) {
                violations += 1;
            }
            let moved = r.flags.contains(ReportFlags::MOVED);
            let displacement = if moved {
                [r.moved_dx, r.moved_dy]
            } else {
                [0.0, 0.0]
            };
            let new_cell = if moved {
                let got = Cell::new(r.new_cell_k, u32::try_from(r.new_cell_s).unwrap_or(0));
                let other = 1 - idx;
                if let (Some(mine), Some(theirs)) = (perceived_cell, perceived_cells[other]) {
                    let expected = self.law.one(
                        mine,
                        theirs,
                        self.targets[m - 1],
                        self.targets[pair[other] as usize - 1],
                    );
                    if expected != got {
                        return Err(WorldError::Law {
                            round,
                            agent: m as u32,
                            got,
                            expected,
                        });
                    }
                }
                if let Some(e) = estimate {
                    movers.push(MoverPath {
                        agent: m,
                        kind: self.path,
                        from: e,
                        to: add(e, displacement),
                    });
                }
                got
            } else {
                self.cells[m - 1]
            };
            records.push(MoverRecord {
                agent: m as u32,
                perceived: estimate,
                perceived_cell,
                true_before: truth,
                true_cell,
                contract_ok,
                new_cell,
                displacement,
                true_after: truth, // filled in below
                miss: (!moved).then(|| miss_reason(r.flags)).flatten(),
            });
        }
        let skipped = movers.len() < 2;
        let c = clearance(&start, &movers);
        // Move the world: agent k goes by the sum of the displacements of the movers <= k.
        let mut acc = [0.0, 0.0];
        let mut next = 0;
        let mut own = vec![[0.0, 0.0]; self.q.len()];
        for k in 0..self.q.len() {
            while next < movers.len() && movers[next].agent <= k {
                let d = sub(movers[next].to, movers[next].from);
                own[movers[next].agent] = d;
                acc = add(acc, d);
                next += 1;
            }
            self.q[k] = add(self.q[k], acc);
            // The movers applied their own displacement; the rest is followed lazily.
            self.pending[k] = add(self.pending[k], sub(acc, own[k]));
        }
        for (idx, r) in reports.iter().enumerate() {
            let m = pair[idx] as usize;
            let expect = sub(self.q[m], self.pending[m]);
            if !same_position(expect, [r.position_x, r.position_y]) {
                return Err(WorldError::Position {
                    round,
                    agent: m as u32,
                    x: r.position_x,
                    y: r.position_y,
                    wx: expect[0],
                    wy: expect[1],
                });
            }
            if r.flags.contains(ReportFlags::MOVED) {
                self.cells[m - 1] = records[idx].new_cell;
            }
            records[idx].true_after = self.y(m);
        }
        // Common timing: the round lasts as long as the longest path at the speed limit.
        let longest = self.longest_path(&movers);
        self.sim_time_s += longest / self.max_speed;
        let safe = c.min_consecutive > self.d_min
            && c.max_consecutive < self.d_max
            && c.min_any > self.d_min;
        self.account(&c, safe, skipped, violations);
        Ok(RoundRecord {
            round,
            pair,
            skipped,
            movers: records,
            contract_violations: violations,
            clearance: c,
            safe,
            z: self.z(),
            sim_time_s: self.sim_time_s,
            converged: self.converged(),
        })
    }

    fn account(&mut self, c: &Clearance, safe: bool, skipped: bool, violations: u32) {
        let t = &mut self.totals;
        t.contract_violations += u64::from(violations);
        t.skipped_rounds += u64::from(skipped);
        t.safety_violations += u64::from(!safe);
        t.worst_min_consecutive_m = t.worst_min_consecutive_m.min(c.min_consecutive);
        t.worst_max_consecutive_m = t.worst_max_consecutive_m.max(c.max_consecutive);
        if c.min_any < t.worst_min_any_m {
            t.worst_min_any_m = c.min_any;
            t.worst_pair = c.min_any_pair;
        }
    }

    /// Longest absolute path of any agent this round (agents behind a mover travel the sum).
    fn longest_path(&self, movers: &[MoverPath]) -> f64 {
        let mut longest = 0.0f64;
        for (j, m) in movers.iter().enumerate() {
            let ahead = &movers[..=j];
            let len = if self.path == PathKind::Straight {
                norm(
                    ahead
                        .iter()
                        .fold([0.0, 0.0], |a, m| add(a, sub(m.to, m.from))),
                )
            } else if ahead.len() == 1 {
                m.kind.length(m.from, m.to)
            } else {
                sampled_length(256, |s| {
                    ahead
                        .iter()
                        .fold([0.0, 0.0], |a, m| add(a, m.displacement(s)))
                })
            };
            longest = longest.max(len);
        }
        longest
    }
}

fn miss_reason(flags: ReportFlags) -> Option<String> {
    if flags.contains(ReportFlags::FRAME_TIMEOUT) {
        Some("frame-timeout".into())
    } else if flags.contains(ReportFlags::GOSSIP_TIMEOUT) {
        Some("gossip-timeout".into())
    } else if flags.contains(ReportFlags::ESTIMATE_FAILED) {
        Some("estimate-failed".into())
    } else {
        Some("partner-estimate-failed".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::{LogPolarQuantizer, Omega};

    fn law() -> GossipLaw {
        GossipLaw::new(
            LogPolarQuantizer::new(1.25, 16).expect("q"),
            Omega::new(0.6).expect("omega"),
            AngleUpdate::ShortestArc,
        )
    }

    /// What an exact-perception agent would report after its move.
    fn report(w: &World, m: usize, partner: usize, pos_before: Vec2) -> Report {
        let q = law().quantizer;
        let y = w.y(m);
        let mine = q.cell_of_cartesian(y[0], y[1]).expect("cell");
        let yp = w.y(partner);
        let theirs = q.cell_of_cartesian(yp[0], yp[1]).expect("cell");
        let new = law().one(mine, theirs, w.targets[m - 1], w.targets[partner - 1]);
        let (x, yv) = q.cartesian(new);
        let d = sub([x, yv], y);
        let p = Polar::from_cartesian(y[0], y[1]);
        Report {
            round: 1,
            agent: m as u32,
            flags: ReportFlags::MOVED,
            perceived_r: p.r,
            perceived_theta: p.theta,
            cell_k: mine.k,
            cell_s: mine.s as i32,
            true_dx: y[0],
            true_dy: y[1],
            moved_dx: d[0],
            moved_dy: d[1],
            new_cell_k: new.k,
            new_cell_s: new.s as i32,
            position_x: pos_before[0] + d[0],
            position_y: pos_before[1] + d[1],
            ..Default::default()
        }
    }

    fn world() -> World {
        let q = law().quantizer;
        let target = q.cell_of_cartesian(5.0, 0.0).expect("cell");
        let start = [
            Cell::new(target.k + 1, 0),
            Cell::new(target.k - 1, 0),
            target,
        ];
        let y: Vec<Vec2> = start
            .iter()
            .map(|c| {
                let (x, y) = q.cartesian(*c);
                [x, y]
            })
            .collect();
        World::new(
            [0.0, 0.0],
            &y,
            start.to_vec(),
            vec![target; 3],
            law(),
            (2.0, 20.0),
            PathKind::Straight,
            5.0,
        )
    }

    #[test]
    fn an_exact_round_converges_the_pair_and_agents_behind_follow() {
        let mut w = world();
        let (p1, p2, p3) = (w.position(1), w.position(2), w.position(3));
        let y3 = w.y(3);
        let r1 = report(&w, 1, 2, p1);
        // Agent 2's body applies only its own displacement; agent 1's comes with its next command.
        let r2 = report(&w, 2, 1, p2);
        let rec = w.apply(1, 1, [&r1, &r2]).expect("consistent");
        assert!(!rec.skipped && rec.safe, "{rec:?}");
        assert_eq!(rec.contract_violations, 0);
        assert_eq!(w.cells(), &w.targets[..]);
        assert!(w.converged());
        // Agent 3 did not move relative to agent 2.
        assert!(norm(sub(w.y(3), y3)) < 1e-12);
        let follow3 = w.take_follow(3);
        assert!(norm(sub(add(p3, follow3), w.position(3))) < 1e-12);
        assert!(norm(w.take_follow(1)) == 0.0);
        assert!(w.sim_time_s() > 0.0);
    }

    #[test]
    fn a_wrong_cell_is_caught_as_a_violation_of_eq_4() {
        let mut w = world();
        let (p1, p2) = (w.position(1), w.position(2));
        let r1 = report(&w, 1, 2, p1);
        let mut r2 = report(&w, 2, 1, p2);
        r2.new_cell_k += 1;
        let e = w.apply(1, 1, [&r1, &r2]).expect_err("eq. 4 violated");
        assert!(matches!(e, WorldError::Law { agent: 2, .. }), "{e}");
    }

    #[test]
    fn an_estimate_in_another_cell_counts_as_a_contract_violation() {
        let mut w = world();
        let (p1, p2) = (w.position(1), w.position(2));
        let mut r1 = report(&w, 1, 2, p1);
        let r2 = report(&w, 2, 1, p2);
        // Agent 1 claims an estimate and cell one step further out but did not move.
        r1.perceived_r *= 1.25;
        r1.cell_k += 1;
        r1.flags = ReportFlags::NONE;
        r1.moved_dx = 0.0;
        r1.moved_dy = 0.0;
        r1.position_x = p1[0];
        r1.position_y = p1[1];
        let mut r2 = r2;
        r2.flags = ReportFlags::NONE;
        r2.position_x = p2[0];
        r2.position_y = p2[1];
        let rec = w.apply(1, 1, [&r1, &r2]).expect("consistent");
        assert_eq!(rec.contract_violations, 1);
        assert!(rec.skipped);
        assert_eq!(w.totals().skipped_rounds, 1);
    }
}
