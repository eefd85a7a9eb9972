//! The orchestrator's model of the world during a launched run, and its monitors.
//!
//! The world is the one owner of the true positions (a simulator): every round command carries
//! the receiving agent's true position from here, and after the round the world moves the true
//! positions by the displacements the two movers report (every agent behind a mover follows
//! it). It also holds every follower's controller cell and checks each round: the perception
//! contract `Q(ŷ) == Q(y)` for every estimate, that each mover applied eq. 4 to the exchanged
//! cells (recomputed here independently), safety over the whole motion (not only at its ends),
//! and convergence.

use super::airframes::{Airframes, VehicleTotals};
use super::motion::{PathKind, Vec2, norm, sampled_length};
use super::record::{MoverRecord, RoundRecord};
use super::safety::{Clearance, MoverPath, clearance};
use controller::vehicle::VehicleModel;
use controller::{AngleUpdate, Cell, GossipLaw};
use swarm_protocol::agent_to_orchestrator::{Action, Estimate, Miss, RoundReport, Stay};
use swarm_protocol::orchestrator_to_agent::RoundCommand;

/// What a round's reports disagree with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// A report is for another agent than expected.
    #[error("round {round}: expected reports of agents {expected:?}, got one of agent {agent}")]
    UnexpectedReport {
        /// The round (from 1) being checked.
        round: u64,
        /// The round's active pair `(i, i+1)`, whose reports were expected.
        expected: [u32; 2],
        /// The agent id the report carried.
        agent: u32,
    },
    /// An agent computed another cell than eq. 4 gives for the exchanged cells.
    #[error("round {round}: agent {agent} moved to cell {got}, eq. 4 gives {expected}")]
    Law {
        /// The round (from 1) being checked.
        round: u64,
        /// The mover whose reported cell disagrees.
        agent: u32,
        /// The cell it reported moving to.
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
    /// Commanded moves longer than the geofence, refused and not flown.
    pub refused_moves: u64,
    /// What the vehicles' dynamics did (absent for the kinematic model).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<VehicleTotals>,
}

/// The true positions, controller cells and monitor totals of one launched run.
#[derive(Debug, Clone)]
pub struct World {
    q: Vec<Vec2>,
    cells: Vec<Cell>,
    targets: Vec<Cell>,
    law: GossipLaw,
    d_min: f64,
    d_max: f64,
    path: PathKind,
    max_speed: f64,
    geofence_m: f64,
    sim_time_s: f64,
    totals: Totals,
    airframes: Airframes,
}

/// How the drones of a world may fly: the safe set `d_min < |y_i| < d_max` the monitors check,
/// the path a mover's relative position travels, and the speed that times every round.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flight {
    /// The smallest safe distance, metres.
    pub d_min: f64,
    /// The largest safe distance between consecutive agents, metres.
    pub d_max: f64,
    /// The path of a mover's relative position.
    pub path: PathKind,
    /// The speed of every drone, metres per second: a round lasts its longest path over it.
    pub max_speed: f64,
    /// A commanded move longer than this (metres) is refused and counted, not flown.
    pub geofence_m: f64,
}

impl World {
    /// A world with the leader at `leader` and followers at the relative positions `y`
    /// (element `i - 1` is `y_i`), controller cells `Q(y_i)`, the target cells, the gossip law
    /// the monitor recomputes, and how the drones fly.
    pub fn new(
        leader: Vec2,
        y: &[Vec2],
        cells: Vec<Cell>,
        targets: Vec<Cell>,
        law: GossipLaw,
        flight: Flight,
    ) -> Self {
        let Flight {
            d_min,
            d_max,
            path,
            max_speed,
            geofence_m,
        } = flight;
        let mut q = vec![leader];
        for yi in y {
            let last = q[q.len() - 1];
            q.push(last + yi);
        }
        let start = clearance(&q, &[]);
        let airframes = Airframes::new(VehicleModel::Kinematic, &q, 0);
        Self {
            airframes,
            q,
            cells,
            targets,
            law,
            d_min,
            d_max,
            path,
            max_speed,
            geofence_m,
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

    /// The world's drones fly `model` from here on (from their positions at rest), drone `k`'s
    /// gusts seeded `controller::vehicle::wind_seed(wind_seed, k)`.
    pub fn with_vehicle(mut self, model: VehicleModel, wind_seed: u64) -> Self {
        self.airframes = Airframes::new(model, &self.q, wind_seed);
        if !model.is_kinematic() {
            self.q = self.airframes.positions();
            self.totals.vehicle = Some(VehicleTotals::default());
        }
        self
    }

    /// Estimates de-rotate by the IMU attitude (`perception.use_attitude`): the commands then
    /// carry no tilt shift for the noise models.
    pub fn with_derotation(mut self, on: bool) -> Self {
        self.airframes.derotating(on);
        self
    }

    /// The drones' vehicles.
    pub fn airframes(&self) -> &Airframes {
        &self.airframes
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
        self.q[i] - self.q[i - 1]
    }

    /// The controller cells, followers `1..=N`.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// The target cells, followers `1..=N`.
    pub fn targets(&self) -> &[Cell] {
        &self.targets
    }

    /// The gossip law the monitor recomputes.
    pub fn law(&self) -> &GossipLaw {
        &self.law
    }

    /// How the drones fly.
    pub fn flight(&self) -> Flight {
        Flight {
            d_min: self.d_min,
            d_max: self.d_max,
            path: self.path,
            max_speed: self.max_speed,
            geofence_m: self.geofence_m,
        }
    }

    /// Takes over the end state of an `async` run (its continuous-time world), so that the
    /// summary reads one world either way.
    pub fn adopt(&mut self, q: Vec<Vec2>, cells: Vec<Cell>, sim_time_s: f64, totals: Totals) {
        self.q = q;
        self.cells = cells;
        self.sim_time_s = sim_time_s;
        self.totals = totals;
    }

    /// Simulated time so far, seconds.
    pub fn sim_time_s(&self) -> f64 {
        self.sim_time_s
    }

    /// The monitors' totals.
    pub fn totals(&self) -> &Totals {
        &self.totals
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
                self.law.quantizer.cell_of_cartesian(y.x, y.y).ok() == Some(self.targets[i - 1])
            })
    }

    /// The command of round `round` (pair `(lo, lo + 1)`, perception seed `seed`) for agent `k`:
    /// its true position, and for the two agents of the pair their true relative position;
    /// under a dynamic vehicle also its true camera attitude and, for the pair, the shift the
    /// two cameras' tilts make.
    pub fn command(&self, round: u64, seed: u64, lo: u32, k: u32) -> RoundCommand {
        let in_pair = k == lo || k == lo + 1;
        RoundCommand {
            round,
            seed,
            pair: [lo, lo + 1],
            position: self.q[k as usize].into(),
            truth: in_pair.then(|| self.y(k as usize).into()).into(),
            attitude: self.airframes.attitude(k as usize).into(),
            seen_shift: in_pair
                .then(|| self.airframes.seen_shift(k as usize))
                .flatten()
                .into(),
        }
    }

    /// Applies the reports of round `round` of the pair `(lo, lo + 1)`: checks them, moves the
    /// true positions, and returns the round's record.
    pub fn apply(
        &mut self,
        round: u64,
        lo: usize,
        reports: [&RoundReport; 2],
    ) -> Result<RoundRecord, WorldError> {
        self.apply_set(round, &[lo], &reports)
    }

    /// Applies the reports of round `round` of the pairs `(lo, lo + 1)` for every `lo` of `los`
    /// (ascending, three or more apart: the `parallel` schedule; one pair: `sequential`), two
    /// reports per pair in the order of `los`: checks them, moves the true positions by every
    /// mover's displacement at once (an agent follows every mover ahead of it), and returns the
    /// round's record. The round lasts as long as the longest path of any agent.
    pub fn apply_set(
        &mut self,
        round: u64,
        los: &[usize],
        reports: &[&RoundReport],
    ) -> Result<RoundRecord, WorldError> {
        let start = self.q.clone();
        let mut movers = Vec::new();
        let mut records = Vec::new();
        let mut violations = 0u32;
        let mut refused = vec![false; reports.len()];
        let mut skipped_pairs = 0usize;
        for (j, &lo) in los.iter().enumerate() {
            let pair = [lo as u32, lo as u32 + 1];
            let rs = [reports[2 * j], reports[2 * j + 1]];
            for (r, want) in rs.iter().zip(pair) {
                if r.agent != want {
                    return Err(WorldError::UnexpectedReport {
                        round,
                        expected: pair,
                        agent: r.agent,
                    });
                }
            }
            let before = movers.len();
            let mut pair_refused = [false; 2];
            self.check_pair(
                round,
                pair,
                rs,
                &mut movers,
                &mut records,
                &mut violations,
                &mut pair_refused,
            )?;
            refused[2 * j] = pair_refused[0];
            refused[2 * j + 1] = pair_refused[1];
            skipped_pairs += usize::from(movers.len() - before < 2);
        }
        let skipped = skipped_pairs == los.len();
        // The round lasts as long as the longest path at the speed limit.
        let longest = self.longest_path(&movers);
        let duration = longest / self.max_speed;
        let (c, flown) = if self.airframes.model().is_kinematic() {
            // Agent k goes by the sum of the displacements of the movers <= k; safety in
            // closed form over the commanded motion.
            let c = clearance(&start, &movers);
            let mut shift = vec![Vec2::zeros(); self.q.len()];
            let mut acc = Vec2::zeros();
            let mut next = 0;
            for (k, slot) in shift.iter_mut().enumerate() {
                while next < movers.len() && movers[next].agent <= k {
                    acc += movers[next].to - movers[next].from;
                    next += 1;
                }
                *slot = acc;
            }
            self.airframes.shift(&mut self.q, &shift, duration);
            (c, None)
        } else {
            let (c, flown) = self.airframes.fly(&mut self.q, &movers, duration);
            (c, Some(flown))
        };
        for (idx, r) in reports.iter().enumerate() {
            let m = r.agent as usize;
            if let Action::Moved { .. } = r.action
                && !refused[idx]
            {
                self.cells[m - 1] = records[idx].new_cell;
            }
            records[idx].true_after = self.y(m).into();
        }
        let miss = flown.map_or(0.0, |f| f.sampling_bound_m);
        self.sim_time_s += flown.map_or(duration, |f| f.seconds);
        let safe = c.min_consecutive - miss > self.d_min
            && c.max_consecutive + miss < self.d_max
            && c.min_any - miss > self.d_min;
        if self.totals.vehicle.is_some() {
            self.totals.vehicle = Some(*self.airframes.totals());
        }
        self.account(&c, safe, skipped, violations);
        let pairs: Vec<[u32; 2]> = los.iter().map(|&lo| [lo as u32, lo as u32 + 1]).collect();
        Ok(RoundRecord {
            round,
            pair: pairs[0],
            pairs: if pairs.len() > 1 { pairs } else { Vec::new() },
            skipped,
            movers: records,
            contract_violations: violations,
            clearance: c,
            safe,
            z: self.z(),
            sim_time_s: self.sim_time_s,
            converged: self.converged(),
            flown,
        })
    }

    /// Checks the two reports of one pair against the truth and eq. 4, and collects their
    /// records and the paths of the movers that fly.
    #[allow(clippy::too_many_arguments)]
    fn check_pair(
        &mut self,
        round: u64,
        pair: [u32; 2],
        reports: [&RoundReport; 2],
        movers: &mut Vec<MoverPath>,
        records: &mut Vec<MoverRecord>,
        violations: &mut u32,
        refused: &mut [bool; 2],
    ) -> Result<(), WorldError> {
        let q = &self.law.quantizer;
        let estimates: Vec<Option<Vec2>> = reports
            .iter()
            .map(|r| r.estimate.value().map(Vec2::from))
            .collect();
        let perceived_cells: Vec<Option<Cell>> = reports
            .iter()
            .zip(&estimates)
            .map(|(r, e)| e.and(r.cell.cell()))
            .collect();
        for (idx, r) in reports.iter().enumerate() {
            let m = pair[idx] as usize;
            let truth = self.y(m);
            let estimate = estimates[idx];
            let true_cell = q.cell_of_cartesian(truth.x, truth.y).ok();
            let perceived_cell = perceived_cells[idx];
            let contract_ok = perceived_cell.map(|c| Some(c) == true_cell);
            if perceived_cell.is_some() {
                self.totals.estimates += 1;
            }
            if contract_ok == Some(false) {
                *violations += 1;
            }
            let (new_cell, displacement) = match r.action {
                Action::Moved { to, by } => {
                    let got = Cell::from(to);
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
                    let by = Vec2::from(by);
                    if norm(by) > self.geofence_m {
                        // No drone flies such a move: the mover stays where it is, in its cell.
                        self.totals.refused_moves += 1;
                        refused[idx] = true;
                        (self.cells[m - 1], by)
                    } else {
                        if let Some(e) = estimate {
                            movers.push(MoverPath {
                                agent: m,
                                kind: self.path,
                                from: e,
                                to: e + by,
                            });
                        }
                        (got, by)
                    }
                }
                Action::Stayed(_) => (self.cells[m - 1], Vec2::zeros()),
            };
            records.push(MoverRecord {
                agent: m as u32,
                perceived: estimate.map(Into::into),
                perceived_cell,
                true_before: truth.into(),
                true_cell,
                contract_ok,
                new_cell,
                displacement: displacement.into(),
                true_after: truth.into(), // filled in by apply_set
                miss: if refused[idx] {
                    Some("move-refused".to_owned())
                } else {
                    miss_reason(r)
                },
            });
        }
        Ok(())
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
                norm(ahead.iter().fold(Vec2::zeros(), |a, m| a + (m.to - m.from)))
            } else if ahead.len() == 1 {
                m.kind.length(m.from, m.to)
            } else {
                sampled_length(256, |s| {
                    ahead
                        .iter()
                        .fold(Vec2::zeros(), |a, m| a + m.displacement(s))
                })
            };
            longest = longest.max(len);
        }
        longest
    }
}

/// Why a mover did not move, as `rounds.jsonl` has always spelled it (`None` for a mover that
/// moved).
fn miss_reason(r: &RoundReport) -> Option<String> {
    miss_reason_of(r.estimate, r.action)
}

/// Why a mover with `estimate` that did `action` did not move (`None`: it moved).
pub(super) fn miss_reason_of(estimate: Estimate, action: Action) -> Option<String> {
    let Action::Stayed(stay) = action else {
        return None;
    };
    let reason = match (estimate, stay) {
        (Estimate::Missed(Miss::FrameTimeout), _) => "frame-timeout",
        (Estimate::Missed(Miss::Skew), _) => "skew-too-large",
        (_, Stay::GossipTimeout) => "gossip-timeout",
        (Estimate::Missed(_), _) | (_, Stay::NoEstimate) => "estimate-failed",
        (_, Stay::PartnerHasNoEstimate) => "partner-estimate-failed",
    };
    Some(reason.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::{LogPolarQuantizer, Omega};
    use swarm_protocol::agent_to_orchestrator::Action;

    fn law() -> GossipLaw {
        GossipLaw::new(
            LogPolarQuantizer::new(1.25, 16).expect("q"),
            Omega::new(0.6).expect("omega"),
            AngleUpdate::ShortestArc,
        )
    }

    fn value(c: Cell) -> Vec2 {
        let (x, y) = law().quantizer.cartesian(c);
        Vec2::new(x, y)
    }

    /// What an exact-perception agent `m` would report after its move with `partner`.
    fn report(w: &World, m: usize, partner: usize) -> RoundReport {
        let q = law().quantizer;
        let y = w.y(m);
        let mine = q.cell_of_cartesian(y.x, y.y).expect("cell");
        let yp = w.y(partner);
        let theirs = q.cell_of_cartesian(yp.x, yp.y).expect("cell");
        let new = law().one(mine, theirs, w.targets[m - 1], w.targets[partner - 1]);
        RoundReport {
            round: 1,
            agent: m as u32,
            estimate: Estimate::Seen(y.into()),
            cell: Some(mine).into(),
            action: Action::Moved {
                to: new.into(),
                by: (value(new) - y).into(),
            },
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
        let y: Vec<Vec2> = start.iter().map(|c| value(*c)).collect();
        World::new(
            Vec2::zeros(),
            &y,
            start.to_vec(),
            vec![target; 3],
            law(),
            Flight {
                d_min: 2.0,
                d_max: 20.0,
                path: PathKind::Straight,
                max_speed: 5.0,
                geofence_m: 200.0,
            },
        )
    }

    #[test]
    fn an_exact_round_converges_the_pair_and_agents_behind_follow() {
        let mut w = world();
        let (p1, p3) = (w.position(1), w.position(3));
        let y3 = w.y(3);
        let (r1, r2) = (report(&w, 1, 2), report(&w, 2, 1));
        let Action::Moved { by: d1, .. } = r1.action else {
            panic!("moved")
        };
        let Action::Moved { by: d2, .. } = r2.action else {
            panic!("moved")
        };
        let rec = w.apply(1, 1, [&r1, &r2]).expect("consistent");
        assert!(!rec.skipped && rec.safe, "{rec:?}");
        assert_eq!(rec.contract_violations, 0);
        assert_eq!(w.cells(), &w.targets[..]);
        assert!(w.converged());
        // Agent 1 moved by its displacement; agent 3 followed both movers rigidly.
        assert!(norm(w.position(1) - (p1 + Vec2::from(d1))) < 1e-12);
        assert!(norm(w.y(3) - y3) < 1e-12);
        assert!(norm(w.position(3) - (p3 + Vec2::from(d1) + Vec2::from(d2))) < 1e-12);
        assert!(w.sim_time_s() > 0.0);
    }

    #[test]
    fn the_command_carries_the_true_position_and_the_truth_only_to_the_pair() {
        let w = world();
        let c = w.command(4, 99, 2, 1);
        assert_eq!((c.round, c.seed, c.pair), (4, 99, [2, 3]));
        assert_eq!(Vec2::from(c.position), w.position(1));
        assert_eq!(c.truth.get(), None);
        let c = w.command(4, 99, 2, 3);
        assert_eq!(c.truth.get().map(Vec2::from), Some(w.y(3)));
    }

    #[test]
    fn a_wrong_cell_is_caught_as_a_violation_of_eq_4() {
        let mut w = world();
        let r1 = report(&w, 1, 2);
        let mut r2 = report(&w, 2, 1);
        if let Action::Moved { to, .. } = &mut r2.action {
            to.k += 1;
        }
        let e = w.apply(1, 1, [&r1, &r2]).expect_err("eq. 4 violated");
        assert!(matches!(e, WorldError::Law { agent: 2, .. }), "{e}");
    }

    #[test]
    fn an_estimate_in_another_cell_counts_as_a_contract_violation() {
        let mut w = world();
        let before = (w.position(1), w.position(2));
        let mut r1 = report(&w, 1, 2);
        let mut r2 = report(&w, 2, 1);
        // Agent 1 claims an estimate and cell one step further out; neither moved.
        let y1 = w.y(1);
        r1.estimate = Estimate::Seen((y1 * 1.25).into());
        let c = r1.cell.cell().expect("agent 1 reports its cell");
        r1.cell = Some(Cell::new(c.k + 1, c.s)).into();
        r1.action = Action::Stayed(Stay::PartnerHasNoEstimate);
        r2.action = Action::Stayed(Stay::PartnerHasNoEstimate);
        let rec = w.apply(1, 1, [&r1, &r2]).expect("consistent");
        assert_eq!(rec.contract_violations, 1);
        assert!(rec.skipped);
        assert_eq!(w.totals().skipped_rounds, 1);
        assert_eq!((w.position(1), w.position(2)), before, "nobody moved");
        assert_eq!(
            rec.movers[0].miss.as_deref(),
            Some("partner-estimate-failed")
        );
    }

    #[test]
    fn the_miss_reasons_keep_their_recorded_spelling_and_priority() {
        let mut r = report(&world(), 1, 2);
        r.estimate = Estimate::Missed(Miss::FrameTimeout);
        r.action = Action::Stayed(Stay::GossipTimeout);
        assert_eq!(miss_reason(&r).as_deref(), Some("frame-timeout"));
        r.estimate = Estimate::Missed(Miss::Dropout);
        assert_eq!(miss_reason(&r).as_deref(), Some("gossip-timeout"));
        r.action = Action::Stayed(Stay::NoEstimate);
        assert_eq!(miss_reason(&r).as_deref(), Some("estimate-failed"));
        r.estimate = Estimate::Seen([1.0, 0.0]);
        r.action = Action::Stayed(Stay::PartnerHasNoEstimate);
        assert_eq!(miss_reason(&r).as_deref(), Some("partner-estimate-failed"));
        r.action = Action::Moved {
            to: Cell::new(0, 0).into(),
            by: [0.0, 0.0],
        };
        assert_eq!(miss_reason(&r), None);
    }
}
