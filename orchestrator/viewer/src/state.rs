//! The picture of a run after each round, rebuilt from its header and `rounds.jsonl`: absolute
//! positions (the leader at the origin, `q_i = q_{i-1} + y_i`), trails, the active pair, the
//! lattice around the active follower's predecessor, the series and the events. Pure: no I/O
//! and no viewer, so it is tested without one.

use super::header::RunHeader;
use super::rounds::RoundLine;
use std::collections::VecDeque;
use swarm_runtime::record::RoundRecord;

/// Positions kept per agent for its trail.
pub const TRAIL_LEN: usize = 64;

/// Most followers whose `z` is drawn one series each (beyond, only the spread).
pub const MAX_SERIES_FOLLOWERS: usize = 64;

/// How much a recorded position may differ from the rebuilt one before it is reported.
const POSITION_TOLERANCE_M: f64 = 1e-6;

/// The severity of an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Routine progress: the run's start, convergence, a good ending, the viewer stopping.
    Info,
    /// Something to look at (a contract violation, a skipped round).
    Warn,
    /// The run left the safe set, or ended badly.
    Error,
}

/// One line of the event log.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// The Rerun text-log level it is logged at (`INFO`, `WARN`, `ERROR`).
    pub level: Level,
    /// The log line, e.g. `round 12: converged (simulated 3.0 s)`.
    pub text: String,
}

/// The log-polar lattice around one agent: rings `a^k` and the `M` sector rays.
#[derive(Debug, Clone, PartialEq)]
pub struct Lattice {
    /// The centre: the active follower's predecessor.
    pub center: [f64; 2],
    /// The ring radii `a^k`, from `I(d_min) - 1` to `I(d_max) + 1`.
    pub radii: Vec<f64>,
    /// The ray angles `s · 2π/M`.
    pub angles: Vec<f64>,
    /// The active follower's new cell value (absolute), if a follower moved.
    pub cell: Option<[f64; 2]>,
}

/// What to draw at one time step.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The round (0: the initial state).
    pub round: u64,
    /// Simulated seconds at the end of the round.
    pub sim_time_s: f64,
    /// Absolute positions of agents `0..=N` (true positions).
    pub positions: Vec<[f64; 2]>,
    /// The gossip pair, if a round ran.
    pub pair: Option<[u32; 2]>,
    /// The movers' motions, absolute `(from, to)`.
    pub moves: Vec<([f64; 2], [f64; 2])>,
    /// The lattice around the active follower's predecessor.
    pub lattice: Option<Lattice>,
    /// `z` per follower, radial and angular.
    pub z: Vec<[i64; 2]>,
    /// Contract violations in this round.
    pub violations: u32,
    /// Contract violations so far.
    pub violations_total: u64,
    /// Smallest distance of any two agents over the round's motion.
    pub min_any: f64,
    /// Smallest `|y_i|` over the round's motion.
    pub min_consecutive: f64,
    /// Largest `|y_i|` over the round's motion.
    pub max_consecutive: f64,
    /// Simulated seconds this round took.
    pub sim_dt_s: f64,
    /// Wall-clock seconds this round took, when the runtime records wall time.
    pub wall_dt_s: Option<f64>,
    /// Events of this round.
    pub events: Vec<Event>,
}

/// The world of a run as rebuilt from its header and its rounds, one round at a time.
#[derive(Debug, Clone)]
pub struct WorldState {
    header: RunHeader,
    relative: Vec<[f64; 2]>,
    trails: Vec<VecDeque<[f64; 2]>>,
    round: u64,
    sim_time_s: f64,
    wall_time: Option<f64>,
    violations_total: u64,
    converged: bool,
    ring_indices: (i32, i32),
}

fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Absolute positions `0..=N` from relative ones, the leader at the origin.
pub fn absolute(relative: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(relative.len() + 1);
    let mut q = [0.0, 0.0];
    out.push(q);
    for y in relative {
        q = add(q, *y);
        out.push(q);
    }
    out
}

impl WorldState {
    /// The state before the first round.
    pub fn new(header: RunHeader) -> Self {
        let ln_a = header.step_radius.ln();
        let index = |r: f64| (r.ln() / ln_a).round() as i32;
        let lo = index(header.d_min) - 1;
        // At most 64 rings, however fine the lattice.
        let hi = (index(header.d_max) + 1).min(lo + 63);
        let relative = header.initial_relative.clone();
        let trails = absolute(&relative)
            .into_iter()
            .map(|p| VecDeque::from([p]))
            .collect();
        Self {
            header,
            relative,
            trails,
            round: 0,
            sim_time_s: 0.0,
            wall_time: None,
            violations_total: 0,
            converged: false,
            ring_indices: (lo, hi),
        }
    }

    /// The run's header.
    pub fn header(&self) -> &RunHeader {
        &self.header
    }

    /// The last round applied (0 before the first).
    pub fn round(&self) -> u64 {
        self.round
    }

    /// Absolute target positions `0..=N` (the leader at the origin).
    pub fn targets(&self) -> Vec<[f64; 2]> {
        absolute(&self.header.target_relative)
    }

    /// Current absolute positions `0..=N`.
    pub fn positions(&self) -> Vec<[f64; 2]> {
        absolute(&self.relative)
    }

    /// The trails of agents `0..=N`, oldest first.
    pub fn trails(&self) -> Vec<Vec<[f64; 2]>> {
        self.trails
            .iter()
            .map(|t| t.iter().copied().collect())
            .collect()
    }

    /// The initial frame (round 0).
    pub fn initial_frame(&self) -> Frame {
        Frame {
            round: 0,
            sim_time_s: 0.0,
            positions: self.positions(),
            pair: None,
            moves: Vec::new(),
            lattice: None,
            z: Vec::new(),
            violations: 0,
            violations_total: 0,
            min_any: f64::NAN,
            min_consecutive: f64::NAN,
            max_consecutive: f64::NAN,
            sim_dt_s: 0.0,
            wall_dt_s: None,
            events: vec![Event {
                level: Level::Info,
                text: format!(
                    "run {} ({}): {} followers, {} perception, seed {}, a = {}, M = {}, d_min = {} m, d_max = {} m",
                    self.header.run_id,
                    self.header.name,
                    self.header.followers,
                    self.header.perception,
                    self.header.seed,
                    self.header.step_radius,
                    self.header.sectors,
                    self.header.d_min,
                    self.header.d_max
                ),
            }],
        }
    }

    /// Applies one recorded round and returns what to draw.
    pub fn apply(&mut self, line: &RoundLine) -> Frame {
        let r = &line.record;
        let n = self.relative.len();
        let before = self.positions();
        let mut events = Vec::new();
        self.move_agents(r, &mut events);
        let after = self.positions();
        self.extend_trails(&after);
        let moves = r
            .movers
            .iter()
            .filter(|m| (1..=n).contains(&(m.agent as usize)))
            .map(|m| (before[m.agent as usize], after[m.agent as usize]))
            .collect();
        let lattice = self.lattice(r, &after);
        self.violations_total += u64::from(r.contract_violations);
        self.round_events(r, &mut events);
        self.converged = r.converged;
        let sim_dt_s = r.sim_time_s - self.sim_time_s;
        // The recorded round time if there is one, else the difference of the wall times.
        let wall_dt_s = match (line.round_ms, line.wall_time_s, self.wall_time) {
            (Some(ms), _, _) if ms.is_finite() => Some(ms / 1e3),
            (_, Some(now), Some(prev)) => Some(now - prev),
            (_, Some(now), None) => Some(now),
            _ => None,
        };
        self.sim_time_s = r.sim_time_s;
        self.wall_time = line.wall_time_s;
        self.round = r.round;
        Frame {
            round: r.round,
            sim_time_s: r.sim_time_s,
            positions: after,
            pair: Some(r.pair),
            moves,
            lattice,
            z: r.z.clone(),
            violations: r.contract_violations,
            violations_total: self.violations_total,
            min_any: r.clearance.min_any,
            min_consecutive: r.clearance.min_consecutive,
            max_consecutive: r.clearance.max_consecutive,
            sim_dt_s,
            wall_dt_s,
            events,
        }
    }

    /// Moves each of the round's movers to its recorded position: an error event for a mover
    /// that is no follower (ignored), a warning when the recorded start differs from the
    /// rebuilt position.
    fn move_agents(&mut self, r: &RoundRecord, events: &mut Vec<Event>) {
        let n = self.relative.len();
        for m in &r.movers {
            let i = m.agent as usize;
            if i == 0 || i > n {
                events.push(Event {
                    level: Level::Error,
                    text: format!(
                        "round {}: mover {} is not a follower 1..={n}; ignored",
                        r.round, m.agent
                    ),
                });
                continue;
            }
            let d = dist(self.relative[i - 1], m.true_before);
            if d > POSITION_TOLERANCE_M {
                events.push(Event {
                    level: Level::Warn,
                    text: format!(
                        "round {}: agent {i}'s recorded position differs from the rebuilt one by {d:.3} m; taking the recorded one",
                        r.round
                    ),
                });
            }
            self.relative[i - 1] = m.true_after;
        }
    }

    /// Appends each drone's new position to its trail (when it moved), keeping the last
    /// `TRAIL_LEN`.
    fn extend_trails(&mut self, after: &[[f64; 2]]) {
        for (trail, p) in self.trails.iter_mut().zip(after) {
            if trail.back().is_none_or(|last| dist(*last, *p) > 1e-9) {
                trail.push_back(*p);
                if trail.len() > TRAIL_LEN {
                    trail.pop_front();
                }
            }
        }
    }

    /// The log-polar lattice of the pair's lower agent, around its predecessor, with the cell
    /// it moved to.
    fn lattice(&self, r: &RoundRecord, after: &[[f64; 2]]) -> Option<Lattice> {
        let n = self.relative.len();
        let lo = r.pair[0] as usize;
        (lo >= 1 && lo <= n).then(|| {
            let center = after[lo - 1];
            let cell = r.movers.iter().find(|m| m.agent as usize == lo).map(|m| {
                let rr = self.header.step_radius.powf(m.new_cell.k as f64);
                let t =
                    m.new_cell.s as f64 * std::f64::consts::TAU / f64::from(self.header.sectors);
                add(center, [rr * t.cos(), rr * t.sin()])
            });
            Lattice {
                center,
                radii: (self.ring_indices.0..=self.ring_indices.1)
                    .map(|k| self.header.step_radius.powi(k))
                    .collect(),
                angles: (0..self.header.sectors)
                    .map(|s| f64::from(s) * std::f64::consts::TAU / f64::from(self.header.sectors))
                    .collect(),
                cell,
            }
        })
    }

    /// The round's events: perception contract violations, a skipped pair, leaving the safe
    /// set, and convergence (the first round of it).
    fn round_events(&self, r: &RoundRecord, events: &mut Vec<Event>) {
        for m in &r.movers {
            if m.contract_ok == Some(false) {
                events.push(Event {
                    level: Level::Warn,
                    text: format!(
                        "round {}: perception contract violated by agent {}: Q(ŷ) != Q(y)",
                        r.round, m.agent
                    ),
                });
            }
        }
        if r.skipped {
            let why: Vec<String> = r
                .movers
                .iter()
                .filter_map(|m| m.miss.as_ref().map(|w| format!("agent {}: {w}", m.agent)))
                .collect();
            events.push(Event {
                level: Level::Warn,
                text: format!(
                    "round {}: pair ({}, {}) skipped ({})",
                    r.round,
                    r.pair[0],
                    r.pair[1],
                    if why.is_empty() {
                        "no estimate".to_owned()
                    } else {
                        why.join(", ")
                    }
                ),
            });
        }
        if !r.safe {
            events.push(Event {
                level: Level::Error,
                text: format!(
                    "round {}: left the safe set: closest two agents {:.3} m ({} and {}), |y_i| in [{:.3}, {:.3}] m; safe set d_min = {} < |y_i| < d_max = {}",
                    r.round,
                    r.clearance.min_any,
                    r.clearance.min_any_pair.0,
                    r.clearance.min_any_pair.1,
                    r.clearance.min_consecutive,
                    r.clearance.max_consecutive,
                    self.header.d_min,
                    self.header.d_max
                ),
            });
        }
        if r.converged && !self.converged {
            events.push(Event {
                level: Level::Info,
                text: format!(
                    "round {}: converged (simulated {:.1} s)",
                    r.round, r.sim_time_s
                ),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::Cell;
    use proptest::prelude::*;
    use swarm_runtime::record::{MoverRecord, RoundRecord};
    use swarm_runtime::safety::Clearance;

    fn header(n: usize) -> RunHeader {
        RunHeader {
            run_id: "t".into(),
            name: "t".into(),
            seed: 1,
            pid: None,
            followers: n,
            step_radius: 1.25,
            sectors: 16,
            d_min: 2.0,
            d_max: 20.0,
            perception: "exact".into(),
            target_cells: vec![[7, 0]; n],
            target_relative: vec![[5.0, 0.0]; n],
            initial_relative: (0..n).map(|i| [4.0 + i as f64, 1.0]).collect(),
        }
    }

    fn mover(agent: u32, before: [f64; 2], after: [f64; 2], ok: bool) -> MoverRecord {
        MoverRecord {
            agent,
            perceived: Some(before),
            perceived_cell: Some(Cell::new(7, 0)),
            true_cell: Some(Cell::new(7, 0)),
            contract_ok: Some(ok),
            true_before: before,
            displacement: [after[0] - before[0], after[1] - before[1]],
            true_after: after,
            new_cell: Cell::new(7, 0),
            miss: None,
        }
    }

    fn round(k: u64, lo: u32, movers: Vec<MoverRecord>, violations: u32) -> RoundLine {
        let record = RoundRecord {
            round: k,
            pair: [lo, lo + 1],
            pairs: Vec::new(),
            skipped: false,
            movers,
            contract_violations: violations,
            clearance: Clearance {
                min_consecutive: 3.0,
                max_consecutive: 6.0,
                min_any: 3.0,
                min_any_pair: (0, 1),
            },
            safe: true,
            z: vec![[0, 0]; 3],
            sim_time_s: k as f64,
            converged: false,
            flown: None,
        };
        RoundLine {
            record,
            wall_time_s: None,
            round_ms: None,
        }
    }

    #[test]
    fn a_move_of_a_follower_carries_every_agent_behind_it() {
        let mut w = WorldState::new(header(3));
        let y2 = w.header().initial_relative[1];
        let f = w.apply(&round(
            1,
            2,
            vec![
                mover(2, y2, [6.0, 0.0], true),
                mover(3, w.header().initial_relative[2], [5.0, 0.0], true),
            ],
            0,
        ));
        // Agent 1 did not move; 2 moved to q_1 + (6, 0); 3 follows 2 by (5, 0).
        assert_eq!(f.positions[1], [4.0, 1.0]);
        assert_eq!(f.positions[2], [10.0, 1.0]);
        assert_eq!(f.positions[3], [15.0, 1.0]);
        assert!(f.events.is_empty(), "{:?}", f.events);
        let lattice = f.lattice.expect("a lattice around agent 1");
        assert_eq!(lattice.center, [4.0, 1.0]);
        assert_eq!(lattice.angles.len(), 16);
        // Rings from I(2) - 1 = 2 to I(20) + 1 = 14.
        assert_eq!(lattice.radii.len(), 13);
    }

    #[test]
    fn a_contract_violation_is_an_event_and_counted() {
        let mut w = WorldState::new(header(2));
        let y1 = w.header().initial_relative[0];
        let y2 = w.header().initial_relative[1];
        let f = w.apply(&round(
            1,
            1,
            vec![mover(1, y1, y1, false), mover(2, y2, y2, true)],
            1,
        ));
        assert_eq!(f.violations_total, 1);
        assert_eq!(f.events.len(), 1);
        assert_eq!(f.events[0].level, Level::Warn);
        assert!(f.events[0].text.contains("agent 1"));
    }

    #[test]
    fn a_recorded_position_that_differs_is_reported_and_taken() {
        let mut w = WorldState::new(header(2));
        let f = w.apply(&round(
            1,
            1,
            vec![mover(1, [9.0, 9.0], [8.0, 8.0], true)],
            0,
        ));
        assert_eq!(f.positions[1], [8.0, 8.0]);
        assert!(f.events.iter().any(|e| e.text.contains("differs")));
    }

    proptest! {
        /// Rebuilding from movers keeps the rebuilt relative positions equal to the recorded
        /// ones: the absolute positions' differences are exactly the last recorded `y_i`.
        #[test]
        fn absolute_positions_differ_by_the_last_recorded_relative_positions(
            moves in proptest::collection::vec((1u32..5, -10.0f64..10.0, -10.0f64..10.0), 1..40)
        ) {
            let mut w = WorldState::new(header(5));
            let mut y = w.header().initial_relative.clone();
            for (k, (lo, dx, dy)) in moves.iter().enumerate() {
                let i = *lo as usize;
                let a = [y[i - 1][0] + dx, y[i - 1][1] + dy];
                let b = [y[i][0] - dy, y[i][1] + dx];
                let f = w.apply(&round(k as u64 + 1, *lo, vec![
                    mover(*lo, y[i - 1], a, true), mover(lo + 1, y[i], b, true)], 0));
                y[i - 1] = a;
                y[i] = b;
                for j in 1..=5 {
                    let d = [f.positions[j][0] - f.positions[j - 1][0], f.positions[j][1] - f.positions[j - 1][1]];
                    prop_assert!((d[0] - y[j - 1][0]).abs() < 1e-9 && (d[1] - y[j - 1][1]).abs() < 1e-9);
                }
                prop_assert!(f.events.is_empty());
                prop_assert!(w.trails().iter().all(|t| t.len() <= TRAIL_LEN));
            }
        }
    }
}
