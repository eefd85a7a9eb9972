//! The orchestrator's side of an `async` run (docs/model.md, "The async schedule"): it picks no
//! pair. It starts the agents' clocks, answers their position queries from the continuous-time
//! world ([`FlightWorld`]), and for every gossip whose two reports have arrived checks eq. 4 and
//! the perception contract, numbers the update, starts its motion, and when the motion ends
//! records it and tells the two movers (`Arrived`), which then release their locks. It also
//! checks online that no agent ever takes part in two gossips at once (the `[first capture,
//! motion end]` intervals of updates sharing an agent never overlap), and supervises as the
//! lock-step driver does: crashes, hangs, Ctrl-C, safety, budget, convergence.

use super::driver::{LoopEnd, RoundDriver};
use super::flight::{FlightWorld, longest_path};
use super::motion::{Vec2, norm};
use super::record::{AsyncMoverRecord, AsyncRecord, Xy};
use super::safety::{Clearance, MoverPath};
use super::summary::{AsyncStats, EndEvent, RunOutcome};
use super::world::{Totals, miss_reason_of};
use controller::{AngleUpdate, Cell};
use std::collections::HashMap;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use swarm_protocol::agent_to_orchestrator::Action;
use swarm_protocol::gossip::{AsyncReport, CaptureFor, GossipId, GossipReport};
use swarm_protocol::orchestrator_to_agent::{Command, PositionAnswer};
use swarm_protocol::ports::AsyncOrchestratorPorts;
use swarm_scenario::OnUnsafe;

/// One capture as the world answered it: time and the positions of the capturing agent and
/// its two neighbours then.
#[derive(Debug, Clone, Copy)]
struct Snapshot {
    t: f64,
    prev: Option<Vec2>,
    own: Vec2,
    next: Option<Vec2>,
}

/// An update whose motion is in flight.
#[derive(Debug)]
struct Draft {
    gossip: GossipId,
    record: AsyncRecord,
}

/// An end of the run found while handling one event.
type Flow = Result<(), Box<LoopEnd>>;

fn ended(outcome: RunOutcome, message: impl Into<String>) -> Box<LoopEnd> {
    Box::new(LoopEnd::new(outcome, message))
}

/// The state of an `async` run.
struct AsyncLoop {
    fw: FlightWorld,
    cells: Vec<Cell>,
    totals: Totals,
    clock: Instant,
    seq: u64,
    pending: HashMap<GossipId, (Instant, Vec<GossipReport>)>,
    captures: HashMap<(u64, u32, bool), Snapshot>,
    drafts: HashMap<u64, Draft>,
    /// Per agent: the update whose interval is open, and the end of its last closed one.
    open: Vec<Option<u64>>,
    last_end: Vec<(u64, f64)>,
    skews: Vec<f64>,
    in_motion: u64,
    stats: AsyncStats,
    failed_streak: u64,
    converged_at: Option<(u64, f64)>,
}

/// How far apart in time and space the two captures of one mover's estimate were (its own and
/// its predecessor's), when both were answered with the neighbours' positions.
#[derive(Debug, Default, Clone, Copy)]
struct Skew {
    /// The time between the two captures, milliseconds.
    ms: Option<f64>,
    /// Whether the mover was in motion between them.
    in_motion: Option<bool>,
    /// How much the relative position moved between them, metres.
    drift_m: Option<f64>,
    /// How far the skewed truth (own capture's predecessor against the predecessor's own
    /// position) is off, metres.
    error_m: Option<f64>,
}

impl AsyncLoop {
    fn now(&self) -> f64 {
        self.clock.elapsed().as_secs_f64()
    }

    /// Mutual exclusion, online: no agent of the pair of gossip `g` is in another update's
    /// interval; then update `seq` opens the interval of both.
    fn claim(&mut self, g: GossipId, seq: u64, first_capture: f64) -> Flow {
        let pair = g.pair();
        for a in pair {
            let (prev_seq, prev_end) = self.last_end[a as usize];
            let overlap = match self.open[a as usize] {
                Some(other) => Some(format!("update {other} is still in flight")),
                None if prev_end > first_capture => Some(format!(
                    "update {prev_seq} ended at {prev_end:.6} s, after this update's first \
                     capture at {first_capture:.6} s"
                )),
                None => None,
            };
            if let Some(why) = overlap {
                return Err(ended(
                    RunOutcome::Error,
                    format!(
                        "monitor: agent {a} took part in two gossips at once: update {seq} \
                         (gossip {g}) and {why}"
                    ),
                ));
            }
        }
        self.stats.exclusion_checked += 1;
        for a in pair {
            self.open[a as usize] = Some(seq);
        }
        Ok(())
    }

    /// Takes the two captures of mover `m`'s estimate in gossip `g` and measures their skew,
    /// adding it to the run's skew statistics.
    fn capture_skew(&mut self, g: GossipId, m: usize) -> Skew {
        let own = self.captures.remove(&(g.key(), m as u32, true));
        let pred = self.captures.remove(&(g.key(), m as u32 - 1, false));
        let mut skew = Skew::default();
        if let (Some(o), Some(p)) = (own, pred)
            && let (Some(op), Some(pn)) = (o.prev, p.next)
        {
            let ms = (o.t - p.t).abs() * 1e3;
            let drift = norm((o.own - op) - (pn - p.own));
            let error = norm(op - p.own);
            self.stats.skew_error_max_m = self.stats.skew_error_max_m.max(error);
            skew.error_m = Some(error);
            let moving = self.fw.in_motion_between(m, o.t.min(p.t), o.t.max(p.t));
            self.skews.push(ms);
            self.in_motion += u64::from(moving);
            self.stats.skew_drift_max_m = self.stats.skew_drift_max_m.max(drift);
            (skew.ms, skew.in_motion, skew.drift_m) = (Some(ms), Some(moving), Some(drift));
        }
        skew
    }
}

impl RoundDriver<'_> {
    /// Runs an `async` run to its end.
    pub(super) fn run_async(&mut self, ports: &AsyncOrchestratorPorts) -> LoopEnd {
        let s = &self.opts.scenario;
        let n = self.world.followers();
        let q0: Vec<Vec2> = (0..=n).map(|k| self.world.position(k)).collect();
        let mut st = AsyncLoop {
            fw: FlightWorld::new(q0),
            cells: self.world.cells().to_vec(),
            totals: *self.world.totals(),
            clock: Instant::now(),
            seq: 0,
            pending: HashMap::new(),
            captures: HashMap::new(),
            drafts: HashMap::new(),
            open: vec![None; n + 1],
            last_end: vec![(0, 0.0); n + 1],
            skews: Vec::new(),
            in_motion: 0,
            stats: AsyncStats {
                tick_hz: s.run.tick_hz,
                delay_ms: s.perception.delay_ms,
                ..AsyncStats::default()
            },
            failed_streak: 0,
            converged_at: None,
        };
        let mut end = if self.world.converged() && self.opts.rounds.is_none() {
            st.converged_at = Some((0, 0.0));
            LoopEnd::new(
                RunOutcome::Converged,
                "converged: the initial state is the target",
            )
        } else {
            match self.async_events(ports, &mut st) {
                Ok(()) => LoopEnd::new(RunOutcome::Error, "the async loop ended without a reason"),
                Err(e) => *e,
            }
        };
        let t_end = st.now();
        let skews = &mut st.skews;
        skews.sort_by(f64::total_cmp);
        st.stats.skewed_estimates = skews.len() as u64;
        st.stats.skew_max_ms = skews.last().copied().unwrap_or(0.0);
        st.stats.skew_median_ms = if skews.is_empty() {
            0.0
        } else {
            skews[skews.len() / 2]
        };
        st.stats.skew_in_motion_fraction = if skews.is_empty() {
            0.0
        } else {
            st.in_motion as f64 / skews.len() as f64
        };
        let w = st.fw.worst;
        st.totals.worst_min_consecutive_m = w.min_consecutive;
        st.totals.worst_max_consecutive_m = w.max_consecutive;
        st.totals.worst_min_any_m = w.min_any;
        st.totals.worst_pair = w.min_any_pair;
        let sim = st.converged_at.map_or(t_end, |c| c.1);
        self.world
            .adopt(st.fw.positions_at(t_end), st.cells, sim, st.totals);
        end.converged_at = end.converged_at.or(st.converged_at);
        end.async_stats = Some(Box::new(st.stats));
        end
    }

    fn async_events(&mut self, ports: &AsyncOrchestratorPorts, st: &mut AsyncLoop) -> Flow {
        let s = &self.opts.scenario;
        let timeout = Duration::from_millis(s.run.round_timeout_ms.max(1));
        let n = self.world.followers();
        st.clock = Instant::now();
        for k in 0..=n {
            self.send(k as u32, Command::Start, 0)?;
        }
        let mut heartbeat = Instant::now();
        loop {
            if self.interrupt.load(Ordering::Relaxed) {
                return Err(ended(
                    RunOutcome::Interrupted,
                    format!("interrupted after update {}", st.seq),
                ));
            }
            if let Some(mut e) = self.failure(st.seq) {
                e.message = e.message.replace(
                    &format!("during round {}", st.seq),
                    &format!("after update {} of the async run", st.seq),
                );
                return Err(Box::new(e));
            }
            if heartbeat.elapsed() >= Duration::from_secs(1) {
                heartbeat = Instant::now();
                for k in 0..=n {
                    self.send(k as u32, Command::Heartbeat, st.seq)?;
                }
            }
            let now = st.now();
            for m in st.fw.advance(now) {
                self.finish(st, m.seq, m.end(), m.clearance)?;
            }
            st.stats.max_concurrent_motions =
                st.stats.max_concurrent_motions.max(st.fw.motions().len());
            if let Some((g, (_, got))) = st
                .pending
                .iter()
                .find(|(_, (since, _))| since.elapsed() > timeout)
            {
                let missing = g
                    .pair()
                    .into_iter()
                    .find(|a| got.iter().all(|r| r.agent != *a))
                    .unwrap_or(g.initiator);
                let mut e = LoopEnd::new(
                    RunOutcome::AgentHung,
                    format!(
                        "agent {missing} did not report its part of gossip {g} within {} ms \
                         of its partner's report (still running: hung)",
                        timeout.as_millis()
                    ),
                );
                e.failed_agent = Some(missing);
                return Err(Box::new(e));
            }
            let mut wait = Duration::from_millis(50);
            if let Some(next) = st.fw.motions().iter().map(|m| m.end()).reduce(f64::min) {
                wait = wait.min(Duration::from_secs_f64((next - now).max(0.0)));
                wait = wait.min(Duration::from_secs_f64(super::flight::SAMPLE_DT_S));
            }
            let first = ports
                .reports
                .recv_timeout(wait)
                .map_err(|e| ended(RunOutcome::Error, format!("receiving failed: {e}")))?;
            let mut next = first;
            while let Some(msg) = next {
                self.event(st, msg)?;
                next = ports.reports.try_recv().map_err(|e| {
                    LoopEnd::new(RunOutcome::Error, format!("receiving failed: {e}"))
                })?;
            }
        }
    }

    fn send(&mut self, agent: u32, cmd: Command, seq: u64) -> Flow {
        match self.ports.commands[agent as usize].send(&cmd) {
            Ok(_) => Ok(()),
            Err(e) => {
                if let Some(end) = self.failure(seq) {
                    return Err(Box::new(end));
                }
                Err(ended(
                    RunOutcome::Error,
                    format!("sending to agent {agent} failed: {e}"),
                ))
            }
        }
    }

    fn event(&mut self, st: &mut AsyncLoop, msg: AsyncReport) -> Flow {
        let n = self.world.followers();
        match msg {
            AsyncReport::Query {
                agent,
                tag,
                gossip,
                purpose,
            } => {
                let k = agent as usize;
                if k > n {
                    return Err(ended(
                        RunOutcome::Error,
                        format!("a position query names agent {agent} of {n} followers"),
                    ));
                }
                let t = st.now();
                st.fw.check_at(t);
                let q = st.fw.positions_at(t);
                self.send(
                    agent,
                    Command::Position(PositionAnswer {
                        tag,
                        time_s: t,
                        position: q[k].into(),
                    }),
                    st.seq,
                )?;
                st.captures.insert(
                    (gossip.key(), agent, purpose == CaptureFor::Own),
                    Snapshot {
                        t,
                        prev: k.checked_sub(1).map(|p| q[p]),
                        own: q[k],
                        next: q.get(k + 1).copied(),
                    },
                );
            }
            AsyncReport::Contention { .. } => st.stats.contention += 1,
            AsyncReport::Update(r) => {
                let g = r.gossip;
                if g.initiator == 0 || g.initiator as usize >= n || !g.pair().contains(&r.agent) {
                    return Err(ended(
                        RunOutcome::Error,
                        format!(
                            "monitor: agent {} reported for gossip {g}, not a pair of this run",
                            r.agent
                        ),
                    ));
                }
                let entry = st
                    .pending
                    .entry(g)
                    .or_insert_with(|| (Instant::now(), Vec::new()));
                if entry.1.iter().all(|x| x.agent != r.agent) {
                    entry.1.push(r);
                }
                if entry.1.len() == 2
                    && let Some((_, mut rs)) = st.pending.remove(&g)
                {
                    rs.sort_by_key(|x| x.agent);
                    self.start_update(st, g, [rs[0], rs[1]])?;
                }
            }
        }
        Ok(())
    }

    /// Both reports of gossip `g` are in: check, number, and start its motion.
    fn start_update(&mut self, st: &mut AsyncLoop, g: GossipId, rs: [GossipReport; 2]) -> Flow {
        let flight = self.world.flight();
        let law = *self.world.law();
        let targets = self.world.targets().to_vec();
        let pair = g.pair();
        let t = st.now();
        let times: Vec<f64> = rs
            .iter()
            .flat_map(|r| [r.own_capture_s, r.pred_capture_s])
            .filter(|t| *t >= 0.0)
            .collect();
        let first_capture = times.iter().copied().fold(t, f64::min);
        st.seq += 1;
        let seq = st.seq;
        st.claim(g, seq, first_capture)?;
        let q_start = st.fw.positions_at(t);
        let q = &law.quantizer;
        let perceived: Vec<Option<(Vec2, Cell)>> = rs
            .iter()
            .map(|r| {
                let e = r.estimate.value().map(Vec2::from)?;
                Some((e, r.cell.cell()?))
            })
            .collect();
        let mut movers: Vec<MoverPath> = Vec::new();
        let mut mover_records = Vec::new();
        let mut violations = 0u32;
        let mut refused = [false; 2];
        for (idx, r) in rs.iter().enumerate() {
            let m = pair[idx] as usize;
            let truth = q_start[m] - q_start[m - 1];
            let true_cell = q.cell_of_cartesian(truth.x, truth.y).ok();
            let seen = perceived[idx];
            let contract_ok = seen.map(|(_, c)| Some(c) == true_cell);
            if seen.is_some() {
                st.totals.estimates += 1;
            }
            if contract_ok == Some(false) {
                violations += 1;
            }
            let skew = st.capture_skew(g, m);
            let cell_before = st.cells[m - 1];
            let (new_cell, displacement) = match r.action {
                Action::Moved { to, by } => {
                    let got = Cell::from(to);
                    let other = 1 - idx;
                    if let (Some((_, mine)), Some((_, theirs))) = (seen, perceived[other]) {
                        let expected = law.one(
                            mine,
                            theirs,
                            targets[m - 1],
                            targets[pair[other] as usize - 1],
                        );
                        if expected != got {
                            return Err(ended(
                                RunOutcome::Error,
                                format!(
                                    "monitor: update {seq} (gossip {g}): agent {m} moved to \
                                     cell {got}, eq. 4 gives {expected}"
                                ),
                            ));
                        }
                    }
                    let by = Vec2::from(by);
                    if norm(by) > flight.geofence_m {
                        st.totals.refused_moves += 1;
                        refused[idx] = true;
                        (cell_before, by)
                    } else {
                        if let Some((e, _)) = seen {
                            movers.push(MoverPath {
                                agent: m,
                                kind: flight.path,
                                from: e,
                                to: e + by,
                            });
                        }
                        st.cells[m - 1] = got;
                        (got, by)
                    }
                }
                Action::Stayed(_) => (cell_before, Vec2::zeros()),
            };
            mover_records.push(AsyncMoverRecord {
                agent: m as u32,
                own_capture_s: (r.own_capture_s >= 0.0).then_some(r.own_capture_s),
                pred_capture_s: (r.pred_capture_s >= 0.0).then_some(r.pred_capture_s),
                skew_ms: skew.ms,
                skew_in_motion: skew.in_motion,
                skew_drift_m: skew.drift_m,
                skew_error_m: skew.error_m,
                perceived: seen.map(|(e, _)| e.into()),
                perceived_cell: seen.map(|(_, c)| c),
                true_before: truth.into(),
                true_cell,
                contract_ok,
                cell_before,
                new_cell,
                displacement: displacement.into(),
                true_after: truth.into(),
                miss: if refused[idx] {
                    Some("move-refused".to_owned())
                } else {
                    miss_reason_of(r.estimate, r.action)
                },
            });
        }
        st.totals.contract_violations += u64::from(violations);
        let duration = longest_path(flight.path, &movers) / flight.max_speed;
        let skipped = movers.len() < 2;
        let record = AsyncRecord {
            seq,
            gossip: [g.initiator, g.counter],
            pair,
            skipped,
            movers: mover_records,
            first_capture_s: first_capture,
            start_s: t,
            end_s: t,
            positions_before: q_start.iter().map(|v| Xy::from(*v)).collect(),
            positions_after: Vec::new(),
            contract_violations: violations,
            clearance: st.fw.check_at(t),
            safe: true,
            z: Vec::new(),
            sim_time_s: t,
            converged: false,
        };
        st.drafts.insert(seq, Draft { gossip: g, record });
        if duration > 0.0 && duration.is_finite() && !movers.is_empty() {
            st.fw.start(seq, movers, t, duration);
            Ok(())
        } else {
            let c = st.fw.check_at(t);
            self.finish(st, seq, t, c)
        }
    }

    /// Update `seq`'s motion ended at `end` having seen the distances `c`: record it, release
    /// the movers, and apply the guards.
    fn finish(&mut self, st: &mut AsyncLoop, seq: u64, end: f64, c: Clearance) -> Flow {
        let s = &self.opts.scenario;
        let Some(Draft { gossip, mut record }) = st.drafts.remove(&seq) else {
            return Ok(());
        };
        let flight = self.world.flight();
        let law = *self.world.law();
        let targets = self.world.targets().to_vec();
        let q_end = st.fw.positions_at(end);
        for m in &mut record.movers {
            let k = m.agent as usize;
            m.true_after = (q_end[k] - q_end[k - 1]).into();
        }
        record.end_s = end;
        record.sim_time_s = end;
        record.positions_after = q_end.iter().map(|v| Xy::from(*v)).collect();
        record.clearance = c;
        record.safe = c.min_consecutive > flight.d_min
            && c.max_consecutive < flight.d_max
            && c.min_any > flight.d_min;
        let m = law.quantizer.sectors();
        record.z = st
            .cells
            .iter()
            .zip(&targets)
            .map(|(c, t)| {
                let dr = i64::from(c.k) - i64::from(t.k);
                let ds = AngleUpdate::ShortestArc.normalize(i64::from(c.s) - i64::from(t.s), m);
                [dr, ds]
            })
            .collect();
        record.converged = st.cells == targets
            && st.fw.motions().is_empty()
            && (1..q_end.len()).all(|i| {
                let y = q_end[i] - q_end[i - 1];
                law.quantizer.cell_of_cartesian(y.x, y.y).ok() == Some(targets[i - 1])
            });
        st.totals.safety_violations += u64::from(!record.safe);
        st.totals.skipped_rounds += u64::from(record.skipped);
        st.stats.updates += 1;
        st.stats.stays += u64::from(record.skipped);
        for a in gossip.pair() {
            st.open[a as usize] = None;
            st.last_end[a as usize] = (seq, end);
        }
        if let Err(e) = self.log.write_line(&record) {
            return Err(ended(RunOutcome::Error, format!("recording failed: {e}")));
        }
        for a in gossip.pair() {
            self.send(a, Command::Arrived(gossip), seq)?;
        }
        self.async_guard(st, &record)?;
        if record.converged && st.converged_at.is_none() {
            st.converged_at = Some((st.stats.updates, end));
            if self.opts.rounds.is_none() {
                return Err(ended(
                    RunOutcome::Converged,
                    format!("converged after {} updates", st.stats.updates),
                ));
            }
        }
        let budget = self.opts.rounds.unwrap_or(s.run.max_rounds);
        if st.stats.updates >= budget {
            return Err(match self.opts.rounds {
                Some(r) => ended(RunOutcome::RoundsDone, format!("ran {r} updates")),
                None => ended(
                    RunOutcome::NotConverged,
                    format!("did not converge within {budget} updates (run.max_rounds)"),
                ),
            });
        }
        Ok(())
    }

    /// The lock-step guards, per update: the safe set under `run.on_unsafe = "stop" | "hold"`,
    /// the geofence, and `run.max_failed_rounds` updates in a row without an estimate.
    fn async_guard(&self, st: &mut AsyncLoop, record: &AsyncRecord) -> Flow {
        let s = &self.opts.scenario;
        let (seq, pair, c) = (record.seq, record.pair, &record.clearance);
        let event = |bound, distance_m| EndEvent {
            round: seq,
            pair,
            bound,
            distance_m,
        };
        if !record.safe && s.run.on_unsafe != OnUnsafe::Continue {
            let (bound, d, limit) = if c.min_consecutive <= s.safety.d_min {
                ("d_min", c.min_consecutive, s.safety.d_min)
            } else if c.max_consecutive >= s.safety.d_max {
                ("d_max", c.max_consecutive, s.safety.d_max)
            } else {
                ("d_min", c.min_any, s.safety.d_min)
            };
            let (outcome, what) = match s.run.on_unsafe {
                OnUnsafe::Hold => (RunOutcome::Held, "every drone holds its position"),
                _ => (RunOutcome::Unsafe, "stopped (run.on_unsafe = \"stop\")"),
            };
            let mut e = LoopEnd::new(
                outcome,
                format!(
                    "update {seq} (pair {pair:?}) left the safe set: {d:.3} m against {bound} = \
                     {limit}; {what}"
                ),
            );
            e.event = Some(event(bound, Some(d)));
            return Err(Box::new(e));
        }
        if c.max_consecutive > s.safety.geofence_m {
            let mut e = LoopEnd::new(
                RunOutcome::Diverged,
                format!(
                    "diverged in update {seq} (pair {pair:?}): two consecutive agents {:.3} m \
                     apart, beyond the geofence of {} m (safety.geofence_m)",
                    c.max_consecutive, s.safety.geofence_m
                ),
            );
            e.event = Some(event("geofence_m", Some(c.max_consecutive)));
            return Err(Box::new(e));
        }
        if record.movers.iter().all(|m| m.perceived.is_none()) {
            st.failed_streak += 1;
        } else {
            st.failed_streak = 0;
        }
        if st.failed_streak >= s.run.max_failed_rounds {
            let mut e = LoopEnd::new(
                RunOutcome::Diverged,
                format!(
                    "diverged in update {seq}: no estimate succeeded for {} updates in a row \
                     (run.max_failed_rounds)",
                    st.failed_streak
                ),
            );
            e.event = Some(event("max_failed_rounds", None));
            return Err(Box::new(e));
        }
        Ok(())
    }
}
