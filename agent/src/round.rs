//! The agent's part of one round (docs/model.md §3). A round for the pair `(i, i+1)` addresses
//! only agents `i-1`, `i` and `i+1`, each through its own command topic:
//!
//! 1. `i-1` and `i` capture a frame at the true position the command gives and publish it for
//!    their successor (`vision` only; [`Perception::capture`](crate::perception::Perception::capture));
//! 2. `i` and `i+1` perceive `ŷ` ([`Perception::perceive`](crate::perception::Perception::perceive)) and quantize it, `Q(ŷ)`;
//! 3. they swap `Q(ŷ)` and their target cells ([`GossipExchange`](swarm_protocol::agent_to_agent::GossipExchange));
//! 4. each applies eq. 4 ([`GossipLaw::one`](controller::GossipLaw::one)) and computes its displacement
//!    `δ = value(new) - start` along the run's path, `start` being `Q(ŷ)` or `ŷ`;
//! 5. each reports its estimate, its cell and what it did; the orchestrator's world moves the
//!    true positions.
//!
//! If either of the pair has no estimate, neither moves (and both say why).

use crate::error::AgentError;
use crate::perception::Perception;
use broker_free_ipc::Node;
use controller::{Cell, GossipLaw, LogPolarQuantizer, Omega};
use std::time::{Duration, Instant};
use swarm_protocol::agent_to_agent::GossipExchange;
use swarm_protocol::agent_to_orchestrator::{Action, Estimate, RoundReport, Stay};
use swarm_protocol::config::{AgentConfig, MoveFrom};
use swarm_protocol::motion::{PathKind, Vec2};
use swarm_protocol::orchestrator_to_agent::RoundCommand;
use swarm_protocol::ports::AgentPorts;

/// One agent's part in the gossip protocol: the gossip law and the targets, its perception and
/// its ports. It keeps no cell between rounds: each round starts from what it perceives.
pub struct Participant {
    pub(crate) id: u32,
    pub(crate) law: GossipLaw,
    pub(crate) targets: Vec<Cell>,
    path: PathKind,
    move_from: MoveFrom,
    pub(crate) peer_wait: Duration,
    pub(crate) perception: Perception,
    /// Its ports on the run.
    pub ports: AgentPorts,
}

impl std::fmt::Debug for Participant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Participant")
            .field("id", &self.id)
            .finish_non_exhaustive()
    }
}

impl Participant {
    /// Agent `id` of the run configured by `config`, with its ports opened on `node`.
    pub fn new(config: &AgentConfig, id: u32, node: &Node) -> Result<Self, AgentError> {
        let quantizer = LogPolarQuantizer::new(config.step_radius, config.sectors)
            .map_err(|e| AgentError::Config(e.to_string()))?;
        let omega = Omega::new(config.omega).map_err(|e| AgentError::Config(e.to_string()))?;
        let perception = Perception::new(config, quantizer, id, node)?;
        let ports = AgentPorts::open(node, id, config.followers)?;
        Ok(Self {
            id,
            law: GossipLaw::new(quantizer, omega, config.angle_update),
            targets: config.targets.clone(),
            path: config.path,
            move_from: config.move_from,
            peer_wait: Duration::from_millis(config.waits.peer_ms),
            perception,
            ports,
        })
    }

    /// Takes part in the round `cmd` (see the module documentation).
    pub fn round(&mut self, cmd: &RoundCommand) -> Result<(), AgentError> {
        let (id, round) = (self.id, cmd.round);
        let [lo, hi] = cmd.pair;
        let own_rendered = self.perception.capture(id, cmd)?;
        if id != lo && id != hi {
            return Ok(());
        }
        let partner = if id == lo { hi } else { lo };
        let truth = cmd.truth.get().map(Vec2::from).ok_or_else(|| {
            AgentError::Config(format!(
                "round {round}: agent {id} of the pair got no truth"
            ))
        })?;
        let deadline = Instant::now() + self.peer_wait;
        let perceived = {
            let _s = tracing::info_span!("perceive", agent = id, round).entered();
            self.perception
                .perceive(id, cmd, truth, deadline, own_rendered)?
        };
        let q = &self.law.quantizer;
        let seen = perceived.ok().and_then(|e| {
            let cell = q.cell_of_cartesian(e.x, e.y).ok()?;
            Some((e, cell))
        });
        let target = self.targets[(id - 1) as usize];
        let theirs = {
            let _s = tracing::info_span!("exchange", agent = id, round, partner).entered();
            self.ports.gossip_out.send(&GossipExchange {
                round,
                sender: id,
                cell: seen.map(|(_, c)| c).into(),
                target: target.into(),
            })?;
            self.receive_gossip(partner, round, deadline)?
        };
        let action = match (seen, theirs) {
            (_, None) => Action::Stayed(Stay::GossipTimeout),
            (None, Some(_)) => Action::Stayed(Stay::NoEstimate),
            (Some((estimate, mine)), Some(g)) => match g.cell.cell() {
                None => Action::Stayed(Stay::PartnerHasNoEstimate),
                Some(their_cell) => {
                    let new = {
                        let _s = tracing::info_span!("update", agent = id, round).entered();
                        self.law.one(mine, their_cell, target, g.target.into())
                    };
                    let _s = tracing::info_span!("move", agent = id, round).entered();
                    let by = self.displacement(round, mine, estimate, new)?;
                    Action::Moved {
                        to: new.into(),
                        by: by.into(),
                    }
                }
            },
        };
        let estimate = match (perceived, seen) {
            (_, Some((e, _))) => Estimate::Seen(e.into()),
            (Err(miss), None) => Estimate::Missed(miss.wire()),
            // An estimate whose cell is undefined (at the origin, not finite).
            (Ok(_), None) => Estimate::Missed(crate::noise::Miss::Failed.wire()),
        };
        self.ports.reports.send(&RoundReport {
            round,
            agent: id,
            estimate,
            cell: seen.map(|(_, c)| c).into(),
            action,
        })?;
        Ok(())
    }

    /// The displacement that makes the relative position believed to be `start` (the value of
    /// `mine`, or the estimate) the value of `new`, along the run's path.
    pub(crate) fn displacement(
        &self,
        round: u64,
        mine: Cell,
        estimate: Vec2,
        new: Cell,
    ) -> Result<Vec2, AgentError> {
        let value = |c: Cell| {
            let (x, y) = self.law.quantizer.cartesian(c);
            Vec2::new(x, y)
        };
        let start = match self.move_from {
            MoveFrom::Cell => value(mine),
            MoveFrom::Estimate => estimate,
        };
        let by = self.path.displacement(start, value(new), 1.0);
        if !(by.x.is_finite() && by.y.is_finite()) {
            return Err(AgentError::Move {
                round,
                dx: by.x,
                dy: by.y,
            });
        }
        Ok(by)
    }

    fn receive_gossip(
        &self,
        partner: u32,
        round: u64,
        deadline: Instant,
    ) -> Result<Option<GossipExchange>, AgentError> {
        let port = if partner + 1 == self.id {
            &self.ports.gossip_from_prev
        } else {
            &self.ports.gossip_from_next
        };
        let Some(port) = port else {
            return Err(AgentError::Config(format!(
                "agent {} has no gossip port for partner {partner}",
                self.id
            )));
        };
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match port.recv_timeout(left)? {
                Some(g) if g.round == round => return Ok(Some(g)),
                Some(_) => continue,
                None => return Ok(None),
            }
        }
    }

    /// Writes what the perception still has queued (frames) before the process ends.
    pub fn finish(&mut self) {
        self.perception.finish(self.id);
    }
}
