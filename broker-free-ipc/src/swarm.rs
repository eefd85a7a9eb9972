//! The [`Swarm`] handle: one iceoryx2 node of one run, and the factory of every port.

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::prelude::{ServiceName, SignalHandlingMode, ipc};

use crate::agent_to_agent::{Displacement, GossipExchange};
use crate::agent_to_orchestrator::{Exiting, Hello, Report};
use crate::channel::{Message, PortOpenError, Publisher, Qos, Subscriber};
use crate::frame::{FramePublisher, FramePublisherOpenError, FrameSubscriber};
use crate::liveness::{self, CleanupReport, LivenessError, NodeInfo};
use crate::names::{self, NameError, RunId, Topic};
use crate::orchestrator_to_agent::RoundCommand;

/// The largest number of agents a run supports (leader included).
pub const MAX_AGENTS: usize = 64;

/// Processes besides the agents that may join a run (orchestrator, viewers, tools).
const EXTRA_PROCESSES: usize = 4;

/// Message limits for topics every agent may publish to (reports, displacements, ...).
const MANY_TO_MANY: Qos = Qos {
    max_publishers: MAX_AGENTS + EXTRA_PROCESSES,
    max_subscribers: MAX_AGENTS + EXTRA_PROCESSES,
    max_nodes: MAX_AGENTS + EXTRA_PROCESSES,
    buffer: 64,
};

/// Message limits for a topic with one sender (gossip of one agent).
const ONE_TO_FEW: Qos = Qos {
    max_publishers: 2,
    max_subscribers: 8,
    max_nodes: 10,
    buffer: 16,
};

/// Opening a [`Swarm`] failed.
#[derive(Debug, thiserror::Error)]
pub enum SwarmOpenError {
    /// The run id is invalid.
    #[error("invalid run id")]
    RunId(#[from] names::RunIdError),
    /// A derived name is invalid (e.g. the node name is too long).
    #[error(transparent)]
    Name(#[from] NameError),
    /// iceoryx2 could not create the node.
    #[error("cannot create iceoryx2 node {node:?} for run {run} ({source:?})")]
    Node {
        /// The run.
        run: RunId,
        /// The node name.
        node: String,
        /// The iceoryx2 error.
        #[source]
        source: iceoryx2::node::NodeCreationFailure,
    },
    /// Listing or cleaning up dead nodes of the run failed.
    #[error("run {run}: cleaning up dead processes failed")]
    Cleanup {
        /// The run.
        run: RunId,
        /// What failed.
        #[source]
        source: LivenessError,
    },
}

/// One process's membership in one run: an iceoryx2 node whose resources all carry the run's
/// prefix. Opening it first removes the stale resources of dead processes of the same run, so a
/// process started after a crash works without manual cleanup.
///
/// iceoryx2 signal handling is disabled: the crate never swallows `SIGINT`/`SIGTERM`; the
/// process installs its own handlers.
#[derive(Debug)]
pub struct Swarm {
    run: RunId,
    role: String,
    config: Config,
    node: Node<ipc::Service>,
    cleaned_on_open: CleanupReport,
}

impl Swarm {
    /// Opens run `run` as the process `role` (its node name, e.g. `agent-3`, `orchestrator`).
    pub fn open(run: &RunId, role: &str) -> Result<Self, SwarmOpenError> {
        let config = names::iceoryx_config(run)?;
        // Clean first, with our own report, so the caller learns what was removed.
        let cleaned_on_open = liveness::remove_dead_nodes_with(&config, run).map_err(|source| {
            SwarmOpenError::Cleanup {
                run: run.clone(),
                source,
            }
        })?;
        let node = NodeBuilder::new()
            .name(&names::node_name(role)?)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|source| SwarmOpenError::Node {
                run: run.clone(),
                node: role.to_owned(),
                source,
            })?;
        tracing::debug!(run = %run, role, removed_dead = cleaned_on_open.removed.len(), "swarm opened");
        Ok(Self {
            run: run.clone(),
            role: role.to_owned(),
            config,
            node,
            cleaned_on_open,
        })
    }

    /// Opens run `run` from a string, validating it.
    pub fn open_str(run: &str, role: &str) -> Result<Self, SwarmOpenError> {
        Self::open(&RunId::new(run)?, role)
    }

    /// The run id.
    pub fn run_id(&self) -> &RunId {
        &self.run
    }

    /// This process's node name.
    pub fn role(&self) -> &str {
        &self.role
    }

    /// The dead nodes removed when this handle was opened.
    pub fn cleaned_on_open(&self) -> &CleanupReport {
        &self.cleaned_on_open
    }

    /// The iceoryx2 configuration of the run (its prefix isolates it).
    pub fn iceoryx_config(&self) -> &Config {
        &self.config
    }

    /// The underlying iceoryx2 node, for services this crate does not wrap (e.g. benchmarks).
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    pub(crate) fn service_name(&self, topic: &Topic) -> Result<ServiceName, NameError> {
        names::service_name(&self.run, topic)
    }

    /// A publisher of the frames of agent `agent`, for frames of at most `max_frame_bytes`.
    pub fn frame_publisher(
        &self,
        agent: u32,
        max_frame_bytes: usize,
    ) -> Result<FramePublisher, FramePublisherOpenError> {
        FramePublisher::open(self, agent, max_frame_bytes)
    }

    /// A subscriber to the frames of agent `agent`.
    pub fn frame_subscriber(&self, agent: u32) -> Result<FrameSubscriber, PortOpenError> {
        FrameSubscriber::open(self, agent)
    }

    /// A publisher of `T` on any topic (generic: new message types need no new code here).
    /// Many-to-many limits; every process must use the same `T` for a topic.
    pub fn publisher<T: Message>(&self, topic: &Topic) -> Result<Publisher<T>, PortOpenError> {
        Publisher::open(self, topic, MANY_TO_MANY)
    }

    /// A subscriber of `T` on any topic (see [`Swarm::publisher`]).
    pub fn subscriber<T: Message>(&self, topic: &Topic) -> Result<Subscriber<T>, PortOpenError> {
        Subscriber::open(self, topic, MANY_TO_MANY)
    }

    /// Orchestrator: publishes round commands to all agents.
    pub fn round_command_publisher(&self) -> Result<Publisher<RoundCommand>, PortOpenError> {
        self.publisher(&names::round_commands())
    }

    /// Agent: receives the round commands.
    pub fn round_command_subscriber(&self) -> Result<Subscriber<RoundCommand>, PortOpenError> {
        self.subscriber(&names::round_commands())
    }

    /// Agent `sender`: publishes its gossip to its partner.
    pub fn gossip_publisher(
        &self,
        sender: u32,
    ) -> Result<Publisher<GossipExchange>, PortOpenError> {
        Publisher::open(self, &names::gossip_from(sender), ONE_TO_FEW)
    }

    /// Receives the gossip sent by agent `sender`.
    pub fn gossip_subscriber(
        &self,
        sender: u32,
    ) -> Result<Subscriber<GossipExchange>, PortOpenError> {
        Subscriber::open(self, &names::gossip_from(sender), ONE_TO_FEW)
    }

    /// Publishes displacements (one shared topic for all agents).
    pub fn displacement_publisher(&self) -> Result<Publisher<Displacement>, PortOpenError> {
        self.publisher(&names::displacements())
    }

    /// Receives every agent's displacements.
    pub fn displacement_subscriber(&self) -> Result<Subscriber<Displacement>, PortOpenError> {
        self.subscriber(&names::displacements())
    }

    /// Agent: publishes its reports.
    pub fn report_publisher(&self) -> Result<Publisher<Report>, PortOpenError> {
        self.publisher(&names::reports())
    }

    /// Orchestrator: receives every agent's reports.
    pub fn report_subscriber(&self) -> Result<Subscriber<Report>, PortOpenError> {
        self.subscriber(&names::reports())
    }

    /// Agent: publishes hello / ready.
    pub fn hello_publisher(&self) -> Result<Publisher<Hello>, PortOpenError> {
        self.publisher(&names::hellos())
    }

    /// Orchestrator: receives hello / ready.
    pub fn hello_subscriber(&self) -> Result<Subscriber<Hello>, PortOpenError> {
        self.subscriber(&names::hellos())
    }

    /// Agent: announces its exit.
    pub fn exiting_publisher(&self) -> Result<Publisher<Exiting>, PortOpenError> {
        self.publisher(&names::exits())
    }

    /// Orchestrator: receives exit announcements.
    pub fn exiting_subscriber(&self) -> Result<Subscriber<Exiting>, PortOpenError> {
        self.subscriber(&names::exits())
    }

    /// Every node of this run (this process's included), alive or dead.
    pub fn nodes(&self) -> Result<Vec<NodeInfo>, LivenessError> {
        liveness::list_nodes_with(&self.config, &self.run)
    }

    /// Removes the stale resources of every dead node of this run.
    pub fn remove_dead_nodes(&self) -> Result<CleanupReport, LivenessError> {
        liveness::remove_dead_nodes_with(&self.config, &self.run)
    }
}
