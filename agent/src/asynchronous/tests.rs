//! An exhaustive model check of the lock protocol (docs/model.md, "Why the lock protocol
//! cannot deadlock"): agents `0..=N` as abstract state machines making the protocol's
//! decisions with [`answer_lock`] and [`tick_starts_gossip`] (the functions the agent
//! uses), one FIFO queue per sender and receiver (the orchestrator is one more process),
//! every interleaving of ticks and deliveries explored. No waits time out in the model, so
//! no property depends on a deadline.

use super::*;
use std::collections::{BTreeMap, BTreeSet, HashSet, VecDeque};

const ORCH: u32 = 999;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Msg {
    Lock(GossipId),
    Grant(GossipId),
    Busy(GossipId),
    CaptureRequest(GossipId),
    Captured(GossipId),
    Exchange(GossipId),
    Report(GossipId),
    Arrived(GossipId),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Ph {
    AwaitGrant,
    Capturing { theirs: bool },
    Exchanging,
    AwaitArrived,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct A {
    held: Option<GossipId>,
    mine: Option<(GossipId, u32, Ph)>,
    counter: u32,
    ticks_left: u8,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct S {
    agents: Vec<A>,
    queues: BTreeMap<(u32, u32), VecDeque<Msg>>,
    /// Reports the orchestrator holds per gossip.
    reports: BTreeMap<GossipId, u8>,
    /// Live gossips (granted, not yet released by every member) and their members.
    live: BTreeMap<GossipId, BTreeSet<u32>>,
    /// Whether a lock request's wait may expire (an initiator gives up on its grant).
    expiry: bool,
}

impl S {
    fn send(&mut self, from: u32, to: u32, m: Msg) {
        self.queues.entry((from, to)).or_default().push_back(m);
    }

    fn start_capturing(&mut self, a: u32, g: GossipId, partner: u32) {
        self.agents[a as usize].mine = Some((g, partner, Ph::Capturing { theirs: false }));
        self.send(a, a - 1, Msg::CaptureRequest(g));
        self.live.entry(g).or_default().insert(a);
    }

    /// Agent `a` perceived (both captures in): it exchanges, and reports if the partner's
    /// exchange is already there.
    fn exchange(&mut self, a: u32, g: GossipId, partner: u32, theirs: bool) {
        self.send(a, partner, Msg::Exchange(g));
        if theirs {
            self.report(a, g, partner);
        } else {
            self.agents[a as usize].mine = Some((g, partner, Ph::Exchanging));
        }
    }

    fn report(&mut self, a: u32, g: GossipId, partner: u32) {
        self.agents[a as usize].mine = Some((g, partner, Ph::AwaitArrived));
        self.send(a, ORCH, Msg::Report(g));
    }

    fn tick(&mut self, i: u32) {
        let ag = &mut self.agents[i as usize];
        ag.ticks_left -= 1;
        if !tick_starts_gossip(ag.held) {
            return;
        }
        ag.counter += 1;
        let g = GossipId {
            initiator: i,
            counter: ag.counter,
        };
        ag.held = Some(g);
        ag.mine = Some((g, i + 1, Ph::AwaitGrant));
        self.send(i, i + 1, Msg::Lock(g));
    }

    fn deliver(&mut self, from: u32, to: u32, m: Msg) {
        if to == ORCH {
            let Msg::Report(g) = m else { unreachable!() };
            let n = self.reports.entry(g).or_default();
            *n += 1;
            if *n == 2 {
                self.reports.remove(&g);
                for a in g.pair() {
                    self.send(ORCH, a, Msg::Arrived(g));
                }
            }
            return;
        }
        let mine = self.agents[to as usize].mine;
        match m {
            Msg::Lock(g) => match answer_lock(self.agents[to as usize].held) {
                PeerBody::Grant => {
                    self.agents[to as usize].held = Some(g);
                    self.send(to, from, Msg::Grant(g));
                    self.start_capturing(to, g, from);
                }
                _ => self.send(to, from, Msg::Busy(g)),
            },
            Msg::Grant(g) => {
                if let Some((h, p, Ph::AwaitGrant)) = mine
                    && h == g
                {
                    self.start_capturing(to, g, p);
                } else if g.initiator == to {
                    // Late: the initiator's wait expired; it cancels.
                    self.send(to, from, Msg::Busy(g));
                }
            }
            Msg::Busy(g) => match mine {
                Some((h, _, Ph::AwaitGrant)) if h == g => {
                    self.agents[to as usize].mine = None;
                    self.agents[to as usize].held = None;
                }
                Some((h, _, Ph::Capturing { .. } | Ph::Exchanging))
                    if h == g && g.initiator != to =>
                {
                    self.agents[to as usize].mine = None;
                    self.agents[to as usize].held = None;
                    if let Some(members) = self.live.get_mut(&g) {
                        members.remove(&to);
                        if members.is_empty() {
                            self.live.remove(&g);
                        }
                    }
                }
                _ => {}
            },
            // Served at once, whatever the server is doing.
            Msg::CaptureRequest(g) => self.send(to, from, Msg::Captured(g)),
            Msg::Captured(g) => {
                if let Some((h, p, Ph::Capturing { theirs })) = mine
                    && h == g
                {
                    self.exchange(to, g, p, theirs);
                }
            }
            Msg::Exchange(g) => match mine {
                Some((h, p, Ph::Capturing { .. })) if h == g => {
                    self.agents[to as usize].mine = Some((g, p, Ph::Capturing { theirs: true }));
                }
                Some((h, p, Ph::Exchanging)) if h == g => self.report(to, g, p),
                _ => {}
            },
            Msg::Arrived(g) => {
                if let Some((h, _, _)) = mine
                    && h == g
                {
                    self.agents[to as usize].mine = None;
                    self.agents[to as usize].held = None;
                    if let Some(members) = self.live.get_mut(&g) {
                        members.remove(&to);
                        if members.is_empty() {
                            self.live.remove(&g);
                        }
                    }
                }
            }
            Msg::Report(_) => unreachable!(),
        }
    }

    fn successors(&self) -> Vec<S> {
        let mut out = Vec::new();
        for (i, a) in self.agents.iter().enumerate() {
            if a.ticks_left > 0 {
                let mut s = self.clone();
                s.tick(i as u32);
                out.push(s);
            }
        }
        // A lock request's wait may expire at any moment (the agent's `peer_wait`): the
        // initiator lets go, and its grant may still come.
        for (i, a) in self.agents.iter().enumerate() {
            if self.expiry
                && let Some((_, _, Ph::AwaitGrant)) = a.mine
            {
                let mut s = self.clone();
                s.agents[i].mine = None;
                s.agents[i].held = None;
                out.push(s);
            }
        }
        for (&(from, to), q) in &self.queues {
            if let Some(&m) = q.front() {
                let mut s = self.clone();
                if let Some(q) = s.queues.get_mut(&(from, to)) {
                    q.pop_front();
                    if q.is_empty() {
                        s.queues.remove(&(from, to));
                    }
                }
                s.deliver(from, to, m);
                out.push(s);
            }
        }
        out
    }

    /// Mutual exclusion: no agent is a member of two live gossips.
    fn exclusive(&self) -> Result<(), String> {
        let mut seen = BTreeMap::new();
        for (g, members) in &self.live {
            for a in members {
                if let Some(other) = seen.insert(*a, *g) {
                    return Err(format!("agent {a} takes part in {other:?} and {g:?}"));
                }
            }
        }
        Ok(())
    }
}

/// Explores every interleaving of `followers` followers whose clocks tick `ticks` times
/// each; returns the number of states, or the first violated property with its state.
fn check(followers: u32, ticks: u8, expiry: bool) -> Result<usize, String> {
    let agents = (0..=followers)
        .map(|i| A {
            held: None,
            mine: None,
            counter: 0,
            ticks_left: if (1..followers).contains(&i) {
                ticks
            } else {
                0
            },
        })
        .collect();
    let start = S {
        agents,
        queues: BTreeMap::new(),
        reports: BTreeMap::new(),
        live: BTreeMap::new(),
        expiry,
    };
    let mut seen = HashSet::new();
    let mut stack = vec![start];
    let mut terminal = 0usize;
    while let Some(s) = stack.pop() {
        if !seen.insert(s.clone()) {
            continue;
        }
        s.exclusive().map_err(|e| format!("{e} in {s:?}"))?;
        let next = s.successors();
        if next.is_empty() {
            terminal += 1;
            // Nothing can happen any more: every request was answered (no queue holds
            // anything) and nobody is left waiting (no lock held, no gossip half done).
            if s.agents
                .iter()
                .any(|a| a.held.is_some() || a.mine.is_some())
                || !s.live.is_empty()
                || !s.reports.is_empty()
            {
                return Err(format!("deadlock: {s:?}"));
            }
        }
        stack.extend(next);
    }
    assert!(terminal > 0, "the exploration reached no end state");
    Ok(seen.len())
}

#[test]
fn the_lock_protocol_never_deadlocks_and_never_lets_an_agent_into_two_gossips() {
    for (followers, ticks) in [(2, 3), (3, 3), (4, 2)] {
        let states =
            check(followers, ticks, false).unwrap_or_else(|e| panic!("{followers} followers: {e}"));
        assert!(
            states > 10,
            "{followers} followers: only {states} states explored"
        );
        eprintln!("{followers} followers, {ticks} ticks each: {states} states, all safe");
    }
}

#[test]
fn a_grant_that_comes_after_its_request_expired_is_cancelled_and_nobody_waits() {
    // Across hosts a grant can take longer than the initiator's `peer_wait`; before the
    // cancel the partner went on alone and its report waited forever for the initiator's.
    for (followers, ticks) in [(2, 2), (3, 2)] {
        let states = check(followers, ticks, true)
            .unwrap_or_else(|e| panic!("{followers} followers with expiry: {e}"));
        assert!(states > 10, "{followers} followers: only {states} states");
        eprintln!(
            "{followers} followers, {ticks} ticks each, expiring waits: {states} states, all safe"
        );
    }
}
