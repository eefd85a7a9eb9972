//! The agent's part of an `async` run (docs/model.md, "The async schedule"): one event loop
//! serving its own Poisson clock, the lock protocol with its neighbours, the captures its
//! successor asks for, the steps of its own gossip, and the orchestrator's answers.
//!
//! A gossip of the pair `(i, i+1)`, id `g = (i, counter)`:
//!
//! 1. `i`'s clock ticks. Held by another gossip: the tick is dropped (contention, reported).
//!    Else `i` holds itself and sends `LockRequest` to `i+1`, which answers at once: `Grant`
//!    (it was free and is now held) or `Busy` (`i` releases itself: contention, reported).
//! 2. Each mover `m` asks its predecessor `m-1` for a capture (`CaptureRequest`) and captures
//!    itself. A capture is a position query to the orchestrator, delayed by a seeded uniform
//!    draw in `[0, delay_ms]`; the answer carries the orchestrator's time and the true position.
//!    The predecessor publishes its frame there (`vision`) and sends `Captured` (time and
//!    position) to the mover.
//! 3. With both captures the mover perceives `ŷ_m` (the truth-plus-error models perturb the
//!    skewed truth `q_m(t_m) - q_{m-1}(t_{m-1})`; `vision` estimates from the two frames),
//!    sends `Exchange` (`Q(ŷ)`, target) to its partner, and on the partner's exchange applies
//!    eq. 4, reports to the orchestrator, and waits for `Arrived(g)` to release its lock.
//!
//! No request is ever answered by waiting on another agent, and every wait keeps serving the
//! requests that come in (see docs/model.md for why this cannot deadlock).

use crate::error::AgentError;
use crate::noise::Miss;
use crate::round::Participant;
use broker_free_ipc::Subscriber;
use broker_free_ipc::wait::{Waitable, wait_any};
use controller::Cell;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::time::{Duration, Instant};
use swarm_protocol::agent_to_orchestrator::{Action, Estimate, Stay};
use swarm_protocol::config::{AsyncSpec, Fault};
use swarm_protocol::gossip::{
    AsyncReport, CaptureFor, GossipId, GossipReport, PeerBody, PeerMessage,
};
use swarm_protocol::motion::Vec2;
use swarm_protocol::orchestrator_to_agent::{Command, PositionAnswer, RoundCommand};
use swarm_protocol::ports::AsyncAgentPorts;
use swarm_protocol::seeds;
use swarm_protocol::wire::{Maybe, MaybeCell, WireCell};

/// The lock protocol's one decision, made at once and without asking anyone: an agent held by
/// a gossip answers a lock request `Busy`, a free one `Grant` (and is then held).
pub fn answer_lock(held: Option<GossipId>) -> PeerBody {
    match held {
        Some(_) => PeerBody::Busy,
        None => PeerBody::Grant,
    }
}

/// Whether a tick of the clock starts a gossip: only when its agent is free (else the tick is
/// dropped and counted as contention).
pub fn tick_starts_gossip(held: Option<GossipId>) -> bool {
    held.is_none()
}

/// How an `async` run ended for this agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AsyncExit {
    /// [`Command::Stop`].
    Stopped,
    /// The parent process is gone.
    OrchestratorGone,
    /// Nothing heard for longer than the silence deadline.
    Silence,
}

/// A capture this agent has to take: when, for which gossip and whom, and whether its query
/// is out.
#[derive(Debug, Clone, Copy)]
struct Capture {
    due: Instant,
    gossip: GossipId,
    purpose: CaptureFor,
    /// The tag of the query once sent.
    tag: Option<u64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// The initiator waits for its successor's grant.
    AwaitGrant,
    /// Waiting for the own and the predecessor's capture.
    Capturing,
    /// Sent the own exchange, waiting for the partner's.
    Exchanging,
    /// Reported; waiting for the orchestrator's `Arrived`.
    AwaitArrived,
}

/// This agent's part in the gossip it is held by.
#[derive(Debug, Clone)]
struct Mine {
    g: GossipId,
    partner: u32,
    phase: Phase,
    /// Where a wait on a peer gives up.
    deadline: Instant,
    own: Option<(f64, Vec2)>,
    pred: Option<(f64, Vec2)>,
    /// The perceived estimate and its cell, once perceived.
    seen: Option<(Result<Vec2, Miss>, Option<Cell>)>,
    theirs: Option<(MaybeCell, WireCell)>,
}

/// The event loop of one agent of an `async` run.
pub struct AsyncRun<'a> {
    id: u32,
    followers: u32,
    seed: u64,
    spec: AsyncSpec,
    fault: Option<Fault>,
    p: &'a mut Participant,
    ports: &'a AsyncAgentPorts,
    clock: Xoshiro256PlusPlus,
    next_tick: Option<Instant>,
    held: Option<GossipId>,
    counter: u32,
    mine: Option<Mine>,
    captures: Vec<Capture>,
    next_tag: u64,
    /// Gossips this agent took part in as a mover (for the `*-after-round` faults).
    gossips: u64,
    silent: bool,
}

impl std::fmt::Debug for AsyncRun<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AsyncRun")
            .field("id", &self.id)
            .field("held", &self.held)
            .finish_non_exhaustive()
    }
}

impl<'a> AsyncRun<'a> {
    /// The loop of agent `id` (its clock seeded from `seed` and `id`).
    pub fn new(
        p: &'a mut Participant,
        ports: &'a AsyncAgentPorts,
        spec: AsyncSpec,
        seed: u64,
        followers: u32,
        fault: Option<Fault>,
    ) -> Self {
        let id = p.id;
        Self {
            id,
            followers,
            seed,
            spec,
            fault,
            p,
            ports,
            clock: Xoshiro256PlusPlus::seed_from_u64(seeds::clock_seed(seed, id)),
            next_tick: None,
            held: None,
            counter: 0,
            mine: None,
            captures: Vec::new(),
            next_tag: 1,
            gossips: 0,
            silent: false,
        }
    }

    /// An exponential gap of mean `1 / tick_hz` seconds, drawn as the simulation draws it
    /// ([`controller::asynchronous::exponential_gap`]).
    fn gap(&mut self) -> Duration {
        let gap = controller::asynchronous::exponential_gap(&mut self.clock, self.spec.tick_hz);
        Duration::from_secs_f64(gap)
    }

    /// Runs from the orchestrator's `Start` until `Stop`, a dead orchestrator or silence.
    pub fn run(&mut self, poll: Duration, silence: Duration) -> Result<AsyncExit, AgentError> {
        let parent = std::os::unix::process::parent_id();
        if (1..self.followers).contains(&self.id) {
            self.next_tick = Some(Instant::now() + self.gap());
        }
        let mut last_heard = Instant::now();
        loop {
            let now = Instant::now();
            let mut wake = now + poll;
            for t in self
                .next_tick
                .iter()
                .copied()
                .chain(
                    self.captures
                        .iter()
                        .filter(|c| c.tag.is_none())
                        .map(|c| c.due),
                )
                .chain(
                    self.mine
                        .iter()
                        .filter(|m| m.phase != Phase::AwaitArrived)
                        .map(|m| m.deadline),
                )
            {
                wake = wake.min(t);
            }
            let ports = self.ports;
            let mut sources: Vec<&dyn Waitable> = vec![&self.p.ports.commands];
            sources.extend(ports.peer_from_prev.as_ref().map(|s| s as &dyn Waitable));
            sources.extend(ports.peer_from_next.as_ref().map(|s| s as &dyn Waitable));
            let ready = wait_any(&sources, wake.saturating_duration_since(now))?;
            if !ready.is_empty() {
                last_heard = Instant::now();
            }
            while let Some(cmd) = self.p.ports.commands.try_recv()? {
                if let Some(exit) = self.command(cmd)? {
                    return Ok(exit);
                }
            }
            for port in [&ports.peer_from_prev, &ports.peer_from_next]
                .into_iter()
                .flatten()
            {
                drain_peer(port, self)?;
            }
            if self.silent {
                continue;
            }
            self.timers()?;
            if std::os::unix::process::parent_id() != parent {
                return Ok(AsyncExit::OrchestratorGone);
            }
            if last_heard.elapsed() >= silence {
                return Ok(AsyncExit::Silence);
            }
        }
    }

    fn command(&mut self, cmd: Command) -> Result<Option<AsyncExit>, AgentError> {
        match cmd {
            Command::Stop if self.fault == Some(Fault::IgnoreStop) => {
                tracing::warn!(agent = self.id, "fault: ignoring the stop request");
            }
            Command::Stop => return Ok(Some(AsyncExit::Stopped)),
            _ if self.silent => {}
            Command::Position(a) => self.answered(a)?,
            Command::Arrived(g) => {
                if self.mine.as_ref().is_some_and(|m| m.g == g) {
                    self.mine = None;
                    self.held = None;
                }
            }
            Command::Start | Command::Heartbeat | Command::Round(_) => {}
        }
        Ok(None)
    }

    fn send_peer(&self, to: u32, gossip: GossipId, body: PeerBody) -> Result<(), AgentError> {
        self.ports.peer_out.send(&PeerMessage {
            from: self.id,
            to,
            gossip,
            body,
        })?;
        Ok(())
    }

    fn tell(&self, report: &AsyncReport) -> Result<(), AgentError> {
        self.ports.to_orchestrator.send(report)?;
        Ok(())
    }

    /// Applies the `*-after-round` faults, counting gossips as rounds.
    fn joining(&mut self) {
        self.gossips += 1;
        let k = self.gossips;
        match self.fault {
            Some(Fault::CrashAfterRound(n)) if k > n => {
                eprintln!("agent {}: fault: crashing at gossip {k}", self.id);
                std::process::exit(3);
            }
            Some(Fault::AbortAfterRound(n)) if k > n => {
                eprintln!("agent {}: fault: aborting at gossip {k}", self.id);
                std::process::abort();
            }
            Some(Fault::SilentAfterRound(n)) if k > n => {
                eprintln!("agent {}: fault: silent from gossip {k}", self.id);
                self.silent = true;
            }
            _ => {}
        }
    }

    fn peer(&mut self, msg: PeerMessage) -> Result<(), AgentError> {
        if msg.to != self.id || self.silent {
            return Ok(());
        }
        let g = msg.gossip;
        match msg.body {
            PeerBody::LockRequest => {
                let faulty = self.fault == Some(Fault::IgnoreLock)
                    && self
                        .mine
                        .as_ref()
                        .is_some_and(|m| m.phase == Phase::AwaitArrived);
                if faulty {
                    eprintln!(
                        "agent {}: fault: granting while held by {:?}",
                        self.id, self.held
                    );
                }
                if answer_lock(self.held) == PeerBody::Busy && !faulty {
                    self.send_peer(msg.from, g, PeerBody::Busy)?;
                } else {
                    self.held = Some(g);
                    self.send_peer(msg.from, g, PeerBody::Grant)?;
                    self.joining();
                    self.mine = Some(self.gossip(g, msg.from));
                    self.start_capturing()?;
                }
            }
            PeerBody::Grant => {
                if let Some(m) = &self.mine
                    && m.g == g
                    && m.phase == Phase::AwaitGrant
                {
                    self.joining();
                    self.start_capturing()?;
                } else if g.initiator == self.id {
                    // A grant after this agent gave up waiting for it (its lock request
                    // expired): the partner holds itself for a gossip nobody else is in, so
                    // it is told `Busy` and lets go (below), instead of reporting alone.
                    tracing::warn!(agent = self.id, gossip = %g, "late grant: cancelled");
                    self.send_peer(msg.from, g, PeerBody::Busy)?;
                }
            }
            PeerBody::Busy => {
                let cancelled = |m: &Mine| {
                    m.g == g
                        && match m.phase {
                            Phase::AwaitGrant => true,
                            // The initiator cancelled a grant that came too late.
                            Phase::Capturing | Phase::Exchanging => g.initiator != self.id,
                            Phase::AwaitArrived => false,
                        }
                };
                if self.mine.as_ref().is_some_and(cancelled) {
                    self.mine = None;
                    self.held = None;
                    self.tell(&AsyncReport::Contention { agent: self.id })?;
                }
            }
            PeerBody::CaptureRequest => self.schedule(g, CaptureFor::Successor),
            PeerBody::Captured { time_s, position } => {
                if let Some(m) = self.mine.as_mut()
                    && m.g == g
                    && m.phase == Phase::Capturing
                {
                    m.pred = Some((time_s, Vec2::from(position)));
                    self.progress()?;
                }
            }
            PeerBody::Exchange { cell, target } => {
                if let Some(m) = self.mine.as_mut()
                    && m.g == g
                    && matches!(m.phase, Phase::Capturing | Phase::Exchanging)
                {
                    m.theirs = Some((cell, target));
                    self.progress()?;
                }
            }
        }
        Ok(())
    }

    fn gossip(&self, g: GossipId, partner: u32) -> Mine {
        Mine {
            g,
            partner,
            phase: Phase::AwaitGrant,
            deadline: Instant::now() + self.p.peer_wait,
            own: None,
            pred: None,
            seen: None,
            theirs: None,
        }
    }

    /// Schedules a capture after its seeded delay, a uniform draw in `[0, delay_ms]`.
    fn schedule(&mut self, gossip: GossipId, purpose: CaptureFor) {
        let gseed = seeds::gossip_seed(self.seed, gossip.key());
        let own = purpose == CaptureFor::Own;
        let mut rng =
            Xoshiro256PlusPlus::seed_from_u64(seeds::capture_delay_seed(gseed, self.id, own));
        let delay_ms = if self.spec.capture_delay_ms > 0.0 {
            rng.random_range(0.0..=self.spec.capture_delay_ms)
        } else {
            0.0
        };
        self.captures.push(Capture {
            due: Instant::now() + Duration::from_secs_f64(delay_ms / 1e3),
            gossip,
            purpose,
            tag: None,
        });
    }

    fn start_capturing(&mut self) -> Result<(), AgentError> {
        let wait = self.p.peer_wait;
        let Some(m) = self.mine.as_mut() else {
            return Ok(());
        };
        m.phase = Phase::Capturing;
        m.deadline = Instant::now() + wait;
        let g = m.g;
        self.send_peer(self.id - 1, g, PeerBody::CaptureRequest)?;
        self.schedule(g, CaptureFor::Own);
        Ok(())
    }

    /// Ticks, due captures and expired waits.
    fn timers(&mut self) -> Result<(), AgentError> {
        let now = Instant::now();
        if let Some(t) = self.next_tick
            && t <= now
        {
            self.next_tick = Some(t + self.gap());
            self.tick()?;
        }
        let mut due = Vec::new();
        for c in &mut self.captures {
            if c.tag.is_none() && c.due <= now {
                c.tag = Some(self.next_tag);
                due.push(*c);
                self.next_tag += 1;
            }
        }
        for c in due {
            self.tell(&AsyncReport::Query {
                agent: self.id,
                tag: c.tag.unwrap_or_default(),
                gossip: c.gossip,
                purpose: c.purpose,
            })?;
        }
        let expired = self
            .mine
            .as_ref()
            .is_some_and(|m| m.phase != Phase::AwaitArrived && m.deadline <= now);
        if expired {
            self.expire()?;
        }
        Ok(())
    }

    fn tick(&mut self) -> Result<(), AgentError> {
        if !tick_starts_gossip(self.held) {
            return self.tell(&AsyncReport::Contention { agent: self.id });
        }
        self.counter += 1;
        let g = GossipId {
            initiator: self.id,
            counter: self.counter,
        };
        self.held = Some(g);
        self.mine = Some(self.gossip(g, self.id + 1));
        tracing::info!(agent = self.id, counter = g.counter, "tick: lock request");
        self.send_peer(self.id + 1, g, PeerBody::LockRequest)
    }

    /// A wait on a peer gave up.
    fn expire(&mut self) -> Result<(), AgentError> {
        let Some(m) = self.mine.as_mut() else {
            return Ok(());
        };
        match m.phase {
            Phase::AwaitGrant => {
                tracing::warn!(agent = self.id, "no answer to the lock request: released");
                self.mine = None;
                self.held = None;
            }
            Phase::Capturing => {
                if m.own.is_none() {
                    // The orchestrator answers every query at once: it is gone or hung.
                    return Err(AgentError::Config(format!(
                        "gossip {}: no answer to the position query",
                        m.g
                    )));
                }
                m.seen = Some((Err(Miss::FrameTimeout), None));
                self.exchange()?;
            }
            Phase::Exchanging => self.report(Action::Stayed(Stay::GossipTimeout))?,
            Phase::AwaitArrived => {}
        }
        Ok(())
    }

    fn answered(&mut self, a: PositionAnswer) -> Result<(), AgentError> {
        let Some(k) = self.captures.iter().position(|c| c.tag == Some(a.tag)) else {
            return Ok(());
        };
        let c = self.captures.swap_remove(k);
        let position = Vec2::from(a.position);
        match c.purpose {
            CaptureFor::Successor => {
                let cmd = self.command_for(c.gossip, [self.id + 1, self.id + 2], position);
                self.p.perception.capture(self.id, &cmd)?;
                self.send_peer(
                    self.id + 1,
                    c.gossip,
                    PeerBody::Captured {
                        time_s: a.time_s,
                        position: a.position,
                    },
                )?;
            }
            CaptureFor::Own => {
                if let Some(m) = self.mine.as_mut()
                    && m.g == c.gossip
                {
                    m.own = Some((a.time_s, position));
                    self.progress()?;
                }
            }
        }
        Ok(())
    }

    /// The round command a capture or perception of gossip `g` is made of (the gossip's key
    /// as the round, its seed, the pair the frame is for, the true position).
    fn command_for(&self, g: GossipId, pair: [u32; 2], position: Vec2) -> RoundCommand {
        RoundCommand {
            round: g.key(),
            seed: seeds::gossip_seed(self.seed, g.key()),
            pair,
            position: position.into(),
            truth: Maybe::None,
            attitude: Maybe::None,
            seen_shift: Maybe::None,
        }
    }

    /// Moves the own gossip on as far as what has arrived allows.
    fn progress(&mut self) -> Result<(), AgentError> {
        let Some(m) = self.mine.clone() else {
            return Ok(());
        };
        if m.phase == Phase::Capturing
            && let (Some((_, own)), Some((_, pred))) = (m.own, m.pred)
        {
            // An estimate whose captures are too far apart is discarded ([run] max_skew_ms):
            // `swarm check` bounds the error a skew injects by this bound (docs/model.md §7).
            let (t_own, t_pred) = (m.own.map_or(0.0, |o| o.0), m.pred.map_or(0.0, |p| p.0));
            if let Some(max) = self.spec.max_skew_ms
                && (t_own - t_pred).abs() * 1e3 > max
            {
                if let Some(mm) = self.mine.as_mut() {
                    mm.seen = Some((Err(Miss::Skew), None));
                }
                return self.exchange();
            }
            let truth = own - pred;
            let mut cmd = self.command_for(m.g, m.g.pair(), own);
            cmd.truth = Maybe::Some(truth.into());
            let deadline = Instant::now() + self.p.peer_wait;
            let perceived = {
                let _s =
                    tracing::info_span!("perceive", agent = self.id, gossip = m.g.key()).entered();
                self.p
                    .perception
                    .perceive(self.id, &cmd, truth, deadline, None)?
            };
            let q = &self.p.law.quantizer;
            let cell = perceived
                .ok()
                .and_then(|e| q.cell_of_cartesian(e.x, e.y).ok());
            if let Some(mm) = self.mine.as_mut() {
                mm.seen = Some((perceived, cell));
            }
            return self.exchange();
        }
        if m.phase == Phase::Exchanging && m.theirs.is_some() {
            let (Some((perceived, mine)), Some((their_cell, their_target))) = (m.seen, m.theirs)
            else {
                return Ok(());
            };
            let action = match (perceived, mine, their_cell.cell()) {
                (Ok(estimate), Some(mine), Some(theirs)) => {
                    let target = self.p.targets[(self.id - 1) as usize];
                    let new = self
                        .p
                        .law
                        .one(mine, theirs, target, Cell::from(their_target));
                    let by = self.p.displacement(m.g.key(), mine, estimate, new)?;
                    Action::Moved {
                        to: new.into(),
                        by: by.into(),
                    }
                }
                (_, None, _) | (Err(_), _, _) => Action::Stayed(Stay::NoEstimate),
                (_, _, None) => Action::Stayed(Stay::PartnerHasNoEstimate),
            };
            return self.report(action);
        }
        Ok(())
    }

    /// Sends the own exchange (after perceiving or giving up on the predecessor's capture).
    fn exchange(&mut self) -> Result<(), AgentError> {
        let wait = self.p.peer_wait;
        let target = self.p.targets[(self.id - 1) as usize];
        let Some(m) = self.mine.as_mut() else {
            return Ok(());
        };
        m.phase = Phase::Exchanging;
        m.deadline = Instant::now() + wait;
        let cell = m.seen.and_then(|s| s.1);
        let (partner, g) = (m.partner, m.g);
        self.send_peer(
            partner,
            g,
            PeerBody::Exchange {
                cell: cell.into(),
                target: target.into(),
            },
        )?;
        self.progress()
    }

    fn report(&mut self, action: Action) -> Result<(), AgentError> {
        let Some(m) = self.mine.as_mut() else {
            return Ok(());
        };
        m.phase = Phase::AwaitArrived;
        let (perceived, cell) = m.seen.unwrap_or((Err(Miss::FrameTimeout), None));
        let estimate = match (perceived, cell) {
            (Ok(e), Some(_)) => Estimate::Seen(e.into()),
            (Err(miss), _) => Estimate::Missed(miss.wire()),
            (Ok(_), None) => Estimate::Missed(Miss::Failed.wire()),
        };
        let report = GossipReport {
            gossip: m.g,
            agent: self.id,
            own_capture_s: m.own.map_or(-1.0, |o| o.0),
            pred_capture_s: m.pred.map_or(-1.0, |p| p.0),
            estimate,
            cell: cell.into(),
            action,
        };
        self.tell(&AsyncReport::Update(report))
    }
}

fn drain_peer(port: &Subscriber<PeerMessage>, run: &mut AsyncRun<'_>) -> Result<(), AgentError> {
    while let Some(msg) = port.try_recv()? {
        run.peer(msg)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests;
