//! The world's drones as vehicles: every true position of a lock-step run is what a
//! [`Vehicle`] does with the set-point the world commands (`controller::vehicle`).
//!
//! A round's movers shift their own set-points, and every drone behind a mover shifts its
//! set-point with it, along the round's paths over the round's duration (the longest path at
//! `swarm.speed_mps`). With the [`Kinematic`](controller::vehicle::Kinematic) default a drone is
//! at its set-point: the round flies in one command and one step, the positions are bit for bit
//! those of the kinematic world, and safety is the closed form over the commanded motion. A
//! [`Quadrotor`](controller::vehicle::Quadrotor) is stepped every `vehicle.step_s` while the
//! set-points travel and then while they hold, until every drone has settled (within
//! [`SETTLE_M`] of its set-point and slower than [`SETTLE_MPS`]) or [`MAX_SETTLE_S`] have
//! passed; the safety monitor takes the distances of the flown positions at every step.
//!
//! # What sampling can miss
//! Between two samples `h` apart a drone moves at most `v̄ h`, `v̄` its largest speed over the
//! interval, so a distance changes by at most `2 v̄ h` and its minimum (or maximum) between the
//! samples lies within `v̄ h` (the speed bound times half the interval, for each of the two
//! drones) of the nearer sample's. The world bounds `v̄` by the largest sampled speed plus
//! `a h`, `a` the largest sampled acceleration, and records that bound per round
//! ([`FlownRound::sampling_bound_m`]); a round counts as safe only if the sampled distances
//! keep it away from `d_min` and `d_max`.

use super::motion::Vec2;
use super::safety::{Clearance, MoverPath, clearance_at, min_distance_linear};
use controller::vehicle::{Airframe, SetPoint, Vehicle, VehicleModel, wind_seed};
use serde::Serialize;

/// A drone counts as settled within this distance of its set-point, metres.
pub const SETTLE_M: f64 = 0.02;
/// ... and below this speed, m/s.
pub const SETTLE_MPS: f64 = 0.05;
/// The longest a round waits for the drones to settle after the set-points stop, seconds.
pub const MAX_SETTLE_S: f64 = 5.0;

/// What the dynamics did in one round (absent for the kinematic model).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct FlownRound {
    /// Flight seconds the round took (set-points travelling, then settling).
    pub seconds: f64,
    /// Samples the safety monitor took (one per integration step).
    pub samples: u64,
    /// What the sampled distances may miss, metres (module docs).
    pub sampling_bound_m: f64,
    /// Largest distance of any drone from its set-point.
    pub max_tracking_error_m: f64,
    /// Largest path error: over every follower `i` and every sample, the distance of its flown
    /// relative position `y_i = q_i − q_{i−1}` from its commanded path (the relative positions
    /// its set-point and its predecessor's take over the round: the chord of a mover, a point
    /// for the others). `check`'s `vehicle.tracking_error_m` bounds this.
    pub max_path_error_m: f64,
    /// Largest tilt of any drone, degrees.
    pub max_tilt_deg: f64,
    /// Whether every drone settled before [`MAX_SETTLE_S`].
    pub settled: bool,
}

/// Totals of the dynamics over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct VehicleTotals {
    /// Largest distance of any drone from its set-point over the run, metres.
    pub max_tracking_error_m: f64,
    /// Largest path error over the run, metres ([`FlownRound::max_path_error_m`]).
    pub max_path_error_m: f64,
    /// Largest tilt of any drone over the run, degrees.
    pub max_tilt_deg: f64,
    /// Largest per-round sampling bound, metres.
    pub max_sampling_bound_m: f64,
    /// Rounds whose drones had not settled within [`MAX_SETTLE_S`].
    pub unsettled_rounds: u64,
}

/// The drones of a world and their set-points.
#[derive(Debug, Clone)]
pub struct Airframes {
    model: VehicleModel,
    derotate: bool,
    frames: Vec<Airframe>,
    set_points: Vec<Vec2>,
    totals: VehicleTotals,
}

/// How one round's set-points travel: agent `k` at normalised time `s` is at
/// `start_k + Σ_{movers m <= k} d_m(s)`.
struct Travel<'a> {
    start: &'a [Vec2],
    movers: &'a [MoverPath],
}

impl Travel<'_> {
    fn at(&self, s: f64, out: &mut [Vec2]) {
        let mut acc = Vec2::zeros();
        let mut next = 0;
        for (k, slot) in out.iter_mut().enumerate() {
            while next < self.movers.len() && self.movers[next].agent <= k {
                acc += self.movers[next].displacement(s);
                next += 1;
            }
            *slot = self.start[k] + acc;
        }
    }
}

impl Airframes {
    /// Drones of `model` at rest at `positions` (agents `0..=N`), drone `k`'s gusts seeded
    /// `wind_seed(seed, k)`.
    pub fn new(model: VehicleModel, positions: &[Vec2], seed: u64) -> Self {
        let frames: Vec<Airframe> = positions
            .iter()
            .enumerate()
            .map(|(k, p)| model.build(*p, wind_seed(seed, k)))
            .collect();
        Self {
            model,
            derotate: false,
            frames,
            set_points: positions.to_vec(),
            totals: VehicleTotals::default(),
        }
    }

    /// Estimates de-rotate by the IMU attitude (`perception.use_attitude`): the tilt then shifts
    /// no estimate of the noise models ([`Airframes::seen_shift`] is `None`), as the `vision`
    /// pipeline de-rotates its matched points itself.
    pub fn derotating(&mut self, on: bool) {
        self.derotate = on;
    }

    /// The model the drones fly.
    pub fn model(&self) -> &VehicleModel {
        &self.model
    }

    /// The drones' states' positions now.
    pub fn positions(&self) -> Vec<Vec2> {
        self.frames.iter().map(|f| f.state().position).collect()
    }

    /// Drone `k`'s vehicle.
    pub fn frame(&self, k: usize) -> &Airframe {
        &self.frames[k]
    }

    /// Drone `k`'s camera attitude `[roll, pitch]` (radians, heading 0) from its thrust axis'
    /// tilt; `None` for the kinematic model (its cameras are level or drawn by the agents).
    pub fn attitude(&self, k: usize) -> Option<[f64; 2]> {
        if self.model.is_kinematic() {
            return None;
        }
        let t = self.frames[k].state().tilt;
        let a = vision::Attitude::from_thrust_tilt((t.x, t.y), 0.0);
        Some([a.roll_rad, a.pitch_rad])
    }

    /// The shift the tilts of drones `k` and `k − 1` make in an estimate of `y_k` that takes
    /// both cameras for level: each camera sees the ground `h · t` behind its tilt `t`
    /// ([`vision::Attitude::from_thrust_tilt`]), so `ŷ − y = −h (t_k − t_{k−1})`; `None` for the
    /// kinematic model and when the estimates de-rotate ([`Airframes::derotating`]).
    pub fn seen_shift(&self, k: usize) -> Option<[f64; 2]> {
        let VehicleModel::Quadrotor(p) = &self.model else {
            return None;
        };
        if self.derotate {
            return None;
        }
        let t = |i: usize| self.frames[i].state().tilt;
        let s = -(t(k) - t(k - 1)) * p.altitude_m;
        Some([s.x, s.y])
    }

    /// The totals so far.
    pub fn totals(&self) -> &VehicleTotals {
        &self.totals
    }

    /// Kinematic: every drone moves by `shift[k]` at once (`q[k] + shift[k]`, the world's
    /// arithmetic before vehicles); returns the new positions.
    pub fn shift(&mut self, q: &mut [Vec2], shift: &[Vec2], duration: f64) {
        for (k, f) in self.frames.iter_mut().enumerate() {
            let to = q[k] + shift[k];
            f.command(SetPoint::hold(to));
            f.step(duration);
            self.set_points[k] = to;
            q[k] = f.state().position;
        }
    }

    /// Flies one round of a dynamic model: the set-points travel along `movers` (sorted by
    /// agent) over `duration` seconds, then hold while the drones settle. Returns the
    /// distances sampled over the flight and what the dynamics did; `q` gets the positions at
    /// its end.
    pub fn fly(
        &mut self,
        q: &mut [Vec2],
        movers: &[MoverPath],
        duration: f64,
    ) -> (Clearance, FlownRound) {
        let h = match &self.model {
            VehicleModel::Quadrotor(p) => p.step_s,
            VehicleModel::Kinematic => duration.max(1e-3),
        };
        let start = self.set_points.clone();
        let travel = Travel {
            start: &start,
            movers,
        };
        let n = self.frames.len();
        let (mut sp, mut ahead, mut behind) = (
            vec![Vec2::zeros(); n],
            vec![Vec2::zeros(); n],
            vec![Vec2::zeros(); n],
        );
        let mut c = clearance_at(q);
        let mut flown = FlownRound {
            seconds: 0.0,
            samples: 0,
            sampling_bound_m: 0.0,
            max_tracking_error_m: 0.0,
            max_path_error_m: 0.0,
            max_tilt_deg: 0.0,
            settled: false,
        };
        let (mut v_max, mut a_max) = (0.0f64, 0.0f64);
        let paths = commanded_paths(&travel, movers, n);
        let mut velocities: Vec<Vec2> = self.frames.iter().map(|f| f.state().velocity).collect();
        let eps = 1e-4;
        let mut t = 0.0;
        loop {
            let travelling = duration > 0.0 && t < duration;
            let s = if duration > 0.0 {
                (t / duration).min(1.0)
            } else {
                1.0
            };
            travel.at(s, &mut sp);
            if travelling {
                travel.at((s + eps).min(1.0), &mut ahead);
                travel.at((s - eps).max(0.0), &mut behind);
            }
            let ds = (s + eps).min(1.0) - (s - eps).max(0.0);
            for (k, f) in self.frames.iter_mut().enumerate() {
                let velocity = if travelling {
                    (ahead[k] - behind[k]) / (ds * duration)
                } else {
                    Vec2::zeros()
                };
                f.command(SetPoint {
                    position: sp[k],
                    velocity,
                });
                f.step(h);
            }
            t += h;
            flown.samples += 1;
            let mut settled = !travelling;
            for (k, f) in self.frames.iter().enumerate() {
                let st = f.state();
                q[k] = st.position;
                let err = (st.position - sp[k]).norm();
                flown.max_tracking_error_m = flown.max_tracking_error_m.max(err);
                flown.max_tilt_deg = flown.max_tilt_deg.max(st.tilt_angle().to_degrees());
                v_max = v_max.max(st.velocity.norm());
                a_max = a_max.max((st.velocity - velocities[k]).norm() / h);
                velocities[k] = st.velocity;
                settled &= err < SETTLE_M && st.velocity.norm() < SETTLE_MPS;
            }
            flown.max_path_error_m = flown.max_path_error_m.max(path_error(q, &paths));
            c.widen(&clearance_at(q));
            if t >= duration && (settled || t >= duration + MAX_SETTLE_S) {
                flown.settled = settled;
                break;
            }
        }
        travel.at(1.0, &mut self.set_points);
        flown.seconds = t;
        flown.sampling_bound_m = (v_max + a_max * h) * h;
        let tt = &mut self.totals;
        tt.max_tracking_error_m = tt.max_tracking_error_m.max(flown.max_tracking_error_m);
        tt.max_tilt_deg = tt.max_tilt_deg.max(flown.max_tilt_deg);
        tt.max_path_error_m = tt.max_path_error_m.max(flown.max_path_error_m);
        tt.max_sampling_bound_m = tt.max_sampling_bound_m.max(flown.sampling_bound_m);
        tt.unsettled_rounds += u64::from(!flown.settled);
        (c, flown)
    }
}

/// Points per commanded path of a log-polar mover (straight chords are exact segments).
pub const PATH_POINTS: usize = 64;

/// Per follower `i` (index `i − 1`), the polyline of its commanded relative position over the
/// round: `sp_i(s) − sp_{i−1}(s)` at `s = j / K` (`K` = 1 for straight movers, [`PATH_POINTS`]
/// otherwise; one point for a follower whose relative position is not commanded to move).
fn commanded_paths(travel: &Travel<'_>, movers: &[MoverPath], n: usize) -> Vec<Vec<Vec2>> {
    let k = if movers
        .iter()
        .all(|m| m.kind == super::motion::PathKind::Straight)
    {
        1
    } else {
        PATH_POINTS
    };
    let mut at = vec![Vec2::zeros(); n];
    let mut paths = vec![Vec::with_capacity(k + 1); n - 1];
    for j in 0..=k {
        travel.at(j as f64 / k as f64, &mut at);
        for (i, p) in paths.iter_mut().enumerate() {
            let y = at[i + 1] - at[i];
            if j == 0 || movers.iter().any(|m| m.agent == i + 1) {
                p.push(y);
            }
        }
    }
    paths
}

/// The largest distance of a flown relative position `q_i − q_{i−1}` from its commanded path.
fn path_error(q: &[Vec2], paths: &[Vec<Vec2>]) -> f64 {
    let mut worst = 0.0f64;
    for (i, p) in paths.iter().enumerate() {
        let y = q[i + 1] - q[i];
        let d = if p.len() == 1 {
            (y - p[0]).norm()
        } else {
            p.windows(2)
                .map(|w| min_distance_linear(w[0] - y, w[1] - w[0]))
                .fold(f64::INFINITY, f64::min)
        };
        worst = worst.max(d);
    }
    worst
}

#[cfg(test)]
mod tests {
    use crate::motion::{PathKind, Vec2};
    use crate::world::{Flight, World};
    use controller::vehicle::{QuadrotorParams, Vehicle, VehicleModel, WindParams};
    use controller::{AngleUpdate, Cell, GossipLaw, LogPolarQuantizer, Omega};
    use swarm_protocol::agent_to_orchestrator::{Action, Estimate, Miss, RoundReport, Stay};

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

    /// What an exact-perception agent `m` reports with `partner`.
    fn report(w: &World, m: usize, partner: usize) -> RoundReport {
        let q = law().quantizer;
        let cell = |i: usize| {
            let y = w.y(i);
            q.cell_of_cartesian(y.x, y.y).expect("cell")
        };
        let (mine, theirs) = (cell(m), cell(partner));
        let new = law().one(mine, theirs, w.targets()[m - 1], w.targets()[partner - 1]);
        RoundReport {
            round: 1,
            agent: m as u32,
            estimate: Estimate::Seen(w.y(m).into()),
            cell: Some(mine).into(),
            action: Action::Moved {
                to: new.into(),
                by: (value(new) - w.y(m)).into(),
            },
        }
    }

    fn world(model: VehicleModel, seed: u64) -> World {
        world_at(model, seed, [2, -2, 0])
    }

    /// Three followers, the targets 5 m ahead, starting `dk` cells out of them.
    fn world_at(model: VehicleModel, seed: u64, dk: [i32; 3]) -> World {
        world_of(model, seed, &dk)
    }

    /// `dk.len()` followers, the targets 5 m ahead, starting `dk` cells out of them.
    fn world_of(model: VehicleModel, seed: u64, dk: &[i32]) -> World {
        let q = law().quantizer;
        let target = q.cell_of_cartesian(5.0, 0.0).expect("cell");
        let start: Vec<Cell> = dk.iter().map(|d| Cell::new(target.k + d, 0)).collect();
        let y: Vec<Vec2> = start.iter().map(|c| value(*c)).collect();
        World::new(
            Vec2::zeros(),
            &y,
            start.clone(),
            vec![target; dk.len()],
            law(),
            Flight {
                d_min: 1.0,
                d_max: 20.0,
                path: PathKind::Straight,
                max_speed: 2.0,
                geofence_m: 200.0,
            },
        )
        .with_vehicle(model, seed)
    }

    fn quad(p: QuadrotorParams) -> VehicleModel {
        VehicleModel::Quadrotor(p)
    }

    fn round(w: &mut World) -> crate::record::RoundRecord {
        let (r1, r2) = (report(w, 1, 2), report(w, 2, 1));
        w.apply(1, 1, [&r1, &r2]).expect("consistent")
    }

    #[test]
    fn a_calm_unlimited_quadrotor_ends_the_round_where_the_kinematic_world_does() {
        let unlimited = QuadrotorParams {
            max_thrust_n: f64::INFINITY,
            max_tilt_deg: 90.0,
            ..QuadrotorParams::DEFAULT
        };
        let mut k = world(VehicleModel::Kinematic, 11);
        let mut d = world(quad(unlimited), 11);
        let (rk, rd) = (round(&mut k), round(&mut d));
        assert!(rk.flown.is_none() && k.totals().vehicle.is_none());
        let flown = rd.flown.expect("flown");
        assert!(flown.settled && flown.samples > 100, "{flown:?}");
        for i in 0..=3 {
            let e = (k.position(i) - d.position(i)).norm();
            assert!(e < super::SETTLE_M, "agent {i}: {e}");
        }
        assert_eq!(k.cells(), d.cells());
        assert!(d.sim_time_s() > k.sim_time_s(), "settling takes time");
        assert!(flown.max_tracking_error_m > 0.0 && flown.max_tilt_deg > 0.0);
    }

    /// Agent 1 flies 3 m towards the leader (to 2 m of it, `d_min` = 1 m) while agent 2's
    /// estimate failed (so no eq. 4 to recompute): the round's record.
    fn approach(w: &mut World) -> crate::record::RoundRecord {
        let q = law().quantizer;
        let y = w.y(1);
        let to = y + Vec2::new(-3.0, 0.0);
        let r1 = RoundReport {
            round: 1,
            agent: 1,
            estimate: Estimate::Seen(y.into()),
            cell: q.cell_of_cartesian(y.x, y.y).ok().into(),
            action: Action::Moved {
                to: q.cell_of_cartesian(to.x, to.y).expect("cell").into(),
                by: [-3.0, 0.0],
            },
        };
        let r2 = RoundReport {
            round: 1,
            agent: 2,
            estimate: Estimate::Missed(Miss::Dropout),
            cell: Option::<Cell>::None.into(),
            action: Action::Stayed(Stay::NoEstimate),
        };
        w.apply(1, 1, [&r1, &r2]).expect("consistent")
    }

    #[test]
    fn the_safety_monitor_checks_the_flown_overshoot_the_commanded_path_does_not_have() {
        // An underdamped controller (ζ = 0.2, 53 % overshoot of a held step) flies past the
        // commanded end, 1.77 m from the leader, into d_min.
        let soft = QuadrotorParams {
            velocity_gain: 0.8,
            ..QuadrotorParams::DEFAULT
        };
        let mut k = world_at(VehicleModel::Kinematic, 11, [0; 3]);
        let mut d = world_at(quad(soft), 11, [0; 3]);
        let end = k.y(1).x - 3.0;
        let (rk, rd) = (approach(&mut k), approach(&mut d));
        assert!(
            rk.safe && (rk.clearance.min_consecutive - end).abs() < 1e-9,
            "{rk:?}"
        );
        let flown = rd.flown.expect("flown");
        assert!(
            !rd.safe && rd.clearance.min_consecutive < 1.0,
            "{:?}",
            rd.clearance
        );
        assert_eq!(d.totals().safety_violations, 1);
        // 5 ms samples at a few m/s: what sampling can miss is centimetres at most.
        assert!(
            flown.sampling_bound_m > 0.0 && flown.sampling_bound_m < 0.05,
            "{flown:?}"
        );
        assert_eq!(
            d.totals().vehicle.expect("totals").max_sampling_bound_m,
            flown.sampling_bound_m
        );
        // The default gains (ζ = 0.7) overshoot 4.6 % of 3 m: safe, closer than commanded.
        let mut n = world_at(quad(QuadrotorParams::DEFAULT), 11, [0; 3]);
        let rn = approach(&mut n);
        assert!(
            rn.safe && rn.clearance.min_consecutive < end - 0.05,
            "{:?}",
            rn.clearance
        );
    }

    #[test]
    fn gusts_move_the_drones_off_their_set_points_and_the_seed_repeats_them() {
        let windy = QuadrotorParams {
            wind: WindParams {
                speed_mps: 12.0,
                direction_deg: 45.0,
                turbulence: true,
            },
            ..QuadrotorParams::DEFAULT
        };
        let mut a = world(quad(windy), 11);
        let mut b = world(quad(windy), 11);
        let (ra, rb) = (round(&mut a), round(&mut b));
        assert_eq!(ra.flown, rb.flown);
        assert_eq!(a.position(3), b.position(3));
        let f = ra.flown.expect("flown");
        assert!(f.max_tracking_error_m > 0.05, "{f:?}");
        let mut c = world(quad(windy), 12);
        round(&mut c);
        assert_ne!(c.position(2), a.position(2), "another seed, other gusts");
    }

    #[test]
    fn the_path_error_is_the_distance_to_the_commanded_chord_or_point() {
        let q = [Vec2::zeros(), Vec2::new(1.0, 1.0), Vec2::new(1.0, 4.0)];
        // Follower 1 commanded along (0,0)->(2,0): 1 m off it; follower 2 held at (0, 2): 1 m off.
        let chord = vec![
            vec![Vec2::zeros(), Vec2::new(2.0, 0.0)],
            vec![Vec2::new(0.0, 2.0)],
        ];
        assert!((super::path_error(&q, &chord) - 1.0).abs() < 1e-12);
        // Past the end of the chord: the distance to its end.
        let q = [Vec2::zeros(), Vec2::new(5.0, 0.0), Vec2::new(5.0, 2.0)];
        assert!((super::path_error(&q, &chord) - 3.0).abs() < 1e-12);
        assert_eq!(
            super::path_error(&[Vec2::zeros(), Vec2::new(2.0, 0.0)], &chord[..1]),
            0.0
        );
    }

    #[test]
    fn a_parallel_round_flies_both_pairs_at_once_and_ends_where_the_kinematic_world_does() {
        let unlimited = QuadrotorParams {
            max_thrust_n: f64::INFINITY,
            max_tilt_deg: 90.0,
            ..QuadrotorParams::DEFAULT
        };
        let dk = [2, -2, 0, 2, -2, 0];
        let mut k = world_of(VehicleModel::Kinematic, 3, &dk);
        let mut d = world_of(quad(unlimited), 3, &dk);
        let apply = |w: &mut World| {
            let rs = [
                report(w, 1, 2),
                report(w, 2, 1),
                report(w, 4, 5),
                report(w, 5, 4),
            ];
            let refs: Vec<&RoundReport> = rs.iter().collect();
            w.apply_set(1, &[1, 4], &refs).expect("consistent")
        };
        let (rk, rd) = (apply(&mut k), apply(&mut d));
        assert_eq!(rk.pairs, rd.pairs);
        let flown = rd.flown.expect("flown");
        assert!(flown.settled, "{flown:?}");
        for i in 0..=6 {
            let e = (k.position(i) - d.position(i)).norm();
            assert!(e < super::SETTLE_M, "agent {i}: {e}");
        }
        assert_eq!(k.cells(), d.cells());
        // The path error bounds how far every flown relative position strayed from its chord.
        assert!(
            flown.max_path_error_m > 0.0 && flown.max_path_error_m < 0.5,
            "{flown:?}"
        );
    }

    #[test]
    fn the_command_carries_the_vehicles_attitude_and_the_shift_its_tilt_makes() {
        let k = world(VehicleModel::Kinematic, 11);
        let c = k.command(1, 5, 1, 2);
        assert_eq!((c.attitude.get(), c.seen_shift.get()), (None, None));
        let windy = QuadrotorParams {
            wind: WindParams {
                speed_mps: 10.0,
                direction_deg: 0.0,
                turbulence: true,
            },
            ..QuadrotorParams::DEFAULT
        };
        let mut w = world(quad(windy), 11);
        round(&mut w);
        let t = |i: usize| w.airframes().frame(i).state().tilt;
        let c = w.command(2, 5, 1, 2);
        let [roll, pitch] = c.attitude.get().expect("attitude");
        let a = vision::Attitude::from_thrust_tilt((t(2).x, t(2).y), 0.0);
        assert_eq!([roll, pitch], [a.roll_rad, a.pitch_rad]);
        // Leaning into a wind towards +x: nose up.
        assert!(pitch > 5f64.to_radians(), "{}", pitch.to_degrees());
        let shift = Vec2::from(c.seen_shift.get().expect("shift"));
        let want = -(t(2) - t(1)) * windy.altitude_m;
        assert!(
            (shift - want).norm() < 1e-15 && shift.norm() > 0.0,
            "{shift:?}"
        );
        // Not for the predecessor of the pair, nor when the estimates de-rotate.
        assert_eq!(w.command(2, 5, 2, 1).seen_shift.get(), None);
        let w = w.with_derotation(true);
        assert_eq!(w.command(2, 5, 1, 2).seen_shift.get(), None);
        assert!(w.command(2, 5, 1, 2).attitude.get().is_some());
        assert!(w.command(2, 5, 2, 1).attitude.get().is_some());
    }
}
