//! The ports each process of a run opens, from the routes of [`crate::topics`]: the agent's and
//! the orchestrator's. Generic over the [`Transport`](broker_free_ipc::Transport), so a second transport (between hosts)
//! carries the same protocol.

use crate::agent_to_agent::GossipExchange;
use crate::agent_to_orchestrator::{Hello, RoundReport};
use crate::gossip::{AsyncReport, PeerMessage};
use crate::orchestrator_to_agent::Command;
use crate::topics::{self, Route};
use broker_free_ipc::{Message, Node, PortOpenError, Sender, Transport};

fn publisher<X: Transport, T: Message>(
    x: &X,
    route: &Route<T>,
) -> Result<X::Publisher<T>, PortOpenError> {
    x.publisher(route.topic(), route.qos())
}

fn subscriber<X: Transport, T: Message>(
    x: &X,
    route: &Route<T>,
) -> Result<X::Subscriber<T>, PortOpenError> {
    x.subscriber(route.topic(), route.qos())
}

/// The message ports of agent `id` of a run of `followers` followers.
pub struct AgentPorts<X: Transport = Node> {
    /// Its commands.
    pub commands: X::Subscriber<Command>,
    /// Its gossip, read by its partner of the round.
    pub gossip_out: X::Publisher<GossipExchange>,
    /// The gossip of its predecessor (followers `2..=N`).
    pub gossip_from_prev: Option<X::Subscriber<GossipExchange>>,
    /// The gossip of its successor (followers `1..N`).
    pub gossip_from_next: Option<X::Subscriber<GossipExchange>>,
    /// Its round reports.
    pub reports: X::Publisher<RoundReport>,
    /// Its hello (kept open for the whole run: a subscriber loses the messages of a closed
    /// publisher).
    pub hello: X::Publisher<Hello>,
}

impl<X: Transport> AgentPorts<X> {
    /// Opens the ports of agent `id`.
    pub fn open(x: &X, id: u32, followers: u32) -> Result<Self, PortOpenError> {
        let gossip_from = |k: u32| subscriber(x, &topics::gossip(k));
        Ok(Self {
            commands: subscriber(x, &topics::command(id))?,
            gossip_out: publisher(x, &topics::gossip(id))?,
            gossip_from_prev: (id >= 2).then(|| gossip_from(id - 1)).transpose()?,
            gossip_from_next: (id >= 1 && id < followers)
                .then(|| gossip_from(id + 1))
                .transpose()?,
            reports: publisher(x, &topics::reports(followers))?,
            hello: publisher(x, &topics::hellos(followers))?,
        })
    }
}

/// A sender of one agent's commands, on any transport: on one host an iceoryx2 publisher, over
/// hosts a Zenoh publisher (the launch sends every command onto the network itself, with no
/// iceoryx2 topic and forwarding thread per agent in between).
pub type CommandSender = Box<dyn Sender<Command>>;

/// The orchestrator's message ports for a run of `followers` followers.
pub struct OrchestratorPorts<X: Transport = Node> {
    /// One command sender per agent `0..=N`.
    pub commands: Vec<CommandSender>,
    /// Every mover's reports.
    pub reports: X::Subscriber<RoundReport>,
    /// Every agent's hello.
    pub hellos: X::Subscriber<Hello>,
}

impl<X: Transport> OrchestratorPorts<X> {
    /// Opens the ports; subscribers first, so no hello or report is sent before anyone listens.
    pub fn open(x: &X, followers: u32) -> Result<Self, PortOpenError>
    where
        X::Publisher<Command>: 'static,
    {
        let mut ports = Self::open_listening(x, followers)?;
        ports.commands = command_senders(x, followers)?;
        Ok(ports)
    }

    /// The reports' and hellos' subscribers only, with no command sender yet: for a launch that
    /// sends its commands on another transport ([`command_senders`]), which it sets in
    /// [`OrchestratorPorts::commands`] before the first command.
    pub fn open_listening(x: &X, followers: u32) -> Result<Self, PortOpenError> {
        let reports = subscriber(x, &topics::reports(followers))?;
        let hellos = subscriber(x, &topics::hellos(followers))?;
        Ok(Self {
            commands: Vec::new(),
            reports,
            hellos,
        })
    }
}

/// One command sender per agent `0..=followers`, on `x`.
pub fn command_senders<X: Transport>(
    x: &X,
    followers: u32,
) -> Result<Vec<CommandSender>, PortOpenError>
where
    X::Publisher<Command>: 'static,
{
    (0..=followers)
        .map(|id| publisher(x, &topics::command(id)).map(|p| Box::new(p) as CommandSender))
        .collect()
}

/// The ports agent `id` opens in addition to [`AgentPorts`] in an `async` run.
pub struct AsyncAgentPorts<X: Transport = Node> {
    /// Its messages to its neighbours.
    pub peer_out: X::Publisher<PeerMessage>,
    /// Its predecessor's messages (followers `1..=N`).
    pub peer_from_prev: Option<X::Subscriber<PeerMessage>>,
    /// Its successor's messages (agents `0..N`).
    pub peer_from_next: Option<X::Subscriber<PeerMessage>>,
    /// Its queries, dropped ticks and gossip reports.
    pub to_orchestrator: X::Publisher<AsyncReport>,
}

impl<X: Transport> AsyncAgentPorts<X> {
    /// Opens the `async` ports of agent `id`.
    pub fn open(x: &X, id: u32, followers: u32) -> Result<Self, PortOpenError> {
        let from = |k: u32| subscriber(x, &topics::peer(k));
        Ok(Self {
            peer_out: publisher(x, &topics::peer(id))?,
            peer_from_prev: (id >= 1).then(|| from(id - 1)).transpose()?,
            peer_from_next: (id < followers).then(|| from(id + 1)).transpose()?,
            to_orchestrator: publisher(x, &topics::async_reports(followers))?,
        })
    }
}

/// The orchestrator's `async` port: every agent's queries and reports.
pub struct AsyncOrchestratorPorts<X: Transport = Node> {
    /// Every agent's queries, dropped ticks and gossip reports.
    pub reports: X::Subscriber<AsyncReport>,
}

impl<X: Transport> AsyncOrchestratorPorts<X> {
    /// Opens the port (before any agent starts).
    pub fn open(x: &X, followers: u32) -> Result<Self, PortOpenError> {
        Ok(Self {
            reports: subscriber(x, &topics::async_reports(followers))?,
        })
    }
}
