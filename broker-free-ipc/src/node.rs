//! [`Node`]: one process's iceoryx2 node on one run, and the factory of its ports.

use iceoryx2::config::Config;
use iceoryx2::prelude::{SignalHandlingMode, ipc, ipc_threadsafe};
use std::time::Duration;

use crate::channel::{Message, PortOpenError, Publisher, Qos, ReceiveError, SendError, Subscriber};
use crate::frame::{FramePublisher, FramePublisherOpenError, FrameSubscriber};
use crate::liveness::{self, CleanupReport, LivenessError, NodeInfo};
use crate::names::{self, NameError, RunId, Topic};
use crate::transport::{Receiver, Sender, Transport};

/// Opening a [`Node`] failed.
#[derive(Debug, thiserror::Error)]
pub enum NodeOpenError {
    /// The run id given to [`Node::open_str`] is invalid.
    #[error("invalid run id")]
    RunId(#[from] names::RunIdError),
    /// A derived name is invalid (e.g. the node name is too long).
    #[error(transparent)]
    Name(#[from] NameError),
    /// iceoryx2 could not create the node.
    #[error("cannot create iceoryx2 node {node:?} for run {run} ({source:?})")]
    Node {
        /// The run the node was to join.
        run: RunId,
        /// The node name asked for.
        node: String,
        /// Why iceoryx2 refused to create the node.
        #[source]
        source: iceoryx2::node::NodeCreationFailure,
    },
    /// Listing or cleaning up dead nodes of the run failed.
    #[error("run {run}: cleaning up dead processes failed")]
    Cleanup {
        /// The run whose dead nodes were to be removed.
        run: RunId,
        /// Why the run's nodes could not be listed; nothing was removed.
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
pub struct Node {
    run: RunId,
    role: String,
    config: Config,
    node: iceoryx2::node::Node<ipc::Service>,
    cleaned_on_open: CleanupReport,
}

impl Node {
    /// Opens run `run` as the process `role` (its node name, e.g. `agent-3`, `orchestrator`).
    pub fn open(run: &RunId, role: &str) -> Result<Self, NodeOpenError> {
        let config = names::iceoryx_config(run)?;
        // Clean first, with our own report, so the caller learns what was removed.
        let cleaned_on_open = liveness::remove_dead_nodes_with(&config, run).map_err(|source| {
            NodeOpenError::Cleanup {
                run: run.clone(),
                source,
            }
        })?;
        let node = iceoryx2::node::NodeBuilder::new()
            .name(&names::node_name(role)?)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|source| NodeOpenError::Node {
                run: run.clone(),
                node: role.to_owned(),
                source,
            })?;
        tracing::debug!(run = %run, role, removed_dead = cleaned_on_open.removed.len(), "node opened");
        Ok(Self {
            run: run.clone(),
            role: role.to_owned(),
            config,
            node,
            cleaned_on_open,
        })
    }

    /// Opens run `run` from a string, validating it.
    pub fn open_str(run: &str, role: &str) -> Result<Self, NodeOpenError> {
        Self::open(&RunId::new(run)?, role)
    }

    /// The run this node belongs to (every resource it opens carries its prefix).
    pub fn run_id(&self) -> &RunId {
        &self.run
    }

    /// This process's node name, as given to [`Node::open`] (e.g. `agent-3`).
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
    pub fn iceoryx_node(&self) -> &iceoryx2::node::Node<ipc::Service> {
        &self.node
    }

    /// A publisher of camera `camera`'s frames on `topic`, for frames of at most
    /// `max_frame_bytes`.
    pub fn frame_publisher(
        &self,
        topic: &Topic,
        camera: u32,
        max_frame_bytes: usize,
    ) -> Result<FramePublisher, FramePublisherOpenError> {
        FramePublisher::open(&self.node, &self.run, topic, camera, max_frame_bytes)
    }

    /// A subscriber to camera `camera`'s frames on `topic`.
    pub fn frame_subscriber(
        &self,
        topic: &Topic,
        camera: u32,
    ) -> Result<FrameSubscriber, PortOpenError> {
        FrameSubscriber::open(&self.node, &self.run, topic, camera)
    }

    /// A publisher of `T` on `topic` with the limits `qos` (every process must open a topic
    /// with the same `T` and `qos`).
    pub fn publisher<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
    ) -> Result<Publisher<T>, PortOpenError> {
        Publisher::open(&self.node, &self.run, topic, qos)
    }

    /// A publisher of `T` on `topic` that any thread may use (and move), on a thread-safe
    /// iceoryx2 node of its own named `<role>-<suffix>` in this run: what the bridge sends on
    /// from inside a Zenoh callback, without a thread hop. Its subscribers are the same as a
    /// [`Node::publisher`]'s.
    pub fn shared_publisher<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
        suffix: &str,
    ) -> Result<SharedPublisher<T>, SharedPublisherError> {
        let role = format!("{}-{suffix}", self.role);
        let node = iceoryx2::node::NodeBuilder::new()
            .name(&names::node_name(&role)?)
            .config(&self.config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc_threadsafe::Service>()
            .map_err(|source| NodeOpenError::Node {
                run: self.run.clone(),
                node: role.clone(),
                source,
            })?;
        let publisher = Publisher::open(&node, &self.run, topic, qos)?;
        Ok(SharedPublisher {
            publisher,
            _node: node,
        })
    }

    /// A subscriber of `T` on `topic` (see [`Node::publisher`]).
    pub fn subscriber<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
    ) -> Result<Subscriber<T>, PortOpenError> {
        Subscriber::open(&self.node, &self.run, topic, qos)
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

/// A [`Node::shared_publisher`] could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum SharedPublisherError {
    /// Its node could not be created.
    #[error(transparent)]
    Node(#[from] NodeOpenError),
    /// Its port could not be opened.
    #[error(transparent)]
    Port(#[from] PortOpenError),
}

impl From<NameError> for SharedPublisherError {
    fn from(e: NameError) -> Self {
        Self::Node(NodeOpenError::from(e))
    }
}

/// A publisher of `T` that may be used from any thread ([`Node::shared_publisher`]); closes its
/// own node when dropped.
#[derive(Debug)]
pub struct SharedPublisher<T: Message> {
    // Declared first: dropped before its node.
    publisher: Publisher<T, ipc_threadsafe::Service>,
    _node: iceoryx2::node::Node<ipc_threadsafe::Service>,
}

impl<T: Message> SharedPublisher<T> {
    /// The full iceoryx2 service name, `swarm/<run>/<topic>`, as quoted in this port's errors.
    pub fn service(&self) -> &str {
        self.publisher.service()
    }
}

impl<T: Message> Sender<T> for SharedPublisher<T> {
    fn send(&self, message: &T) -> Result<usize, SendError> {
        self.publisher.send(message)
    }
}

impl Transport for Node {
    type Publisher<T: Message> = Publisher<T>;
    type Subscriber<T: Message> = Subscriber<T>;

    fn publisher<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
    ) -> Result<Publisher<T>, PortOpenError> {
        Node::publisher(self, topic, qos)
    }

    fn subscriber<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
    ) -> Result<Subscriber<T>, PortOpenError> {
        Node::subscriber(self, topic, qos)
    }
}

impl<T: Message> Sender<T> for Publisher<T> {
    fn send(&self, message: &T) -> Result<usize, SendError> {
        Publisher::send(self, message)
    }
}

impl<T: Message> Receiver<T> for Subscriber<T> {
    fn try_recv(&self) -> Result<Option<T>, ReceiveError> {
        Subscriber::try_recv(self)
    }

    fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, ReceiveError> {
        Subscriber::recv_timeout(self, timeout)
    }
}
