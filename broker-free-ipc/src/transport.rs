//! The seam between a protocol and the wire: how a process opens typed ports on a run, and
//! what a port can do. [`Node`](crate::Node) implements it over iceoryx2 shared memory; a
//! transport between hosts implements the same traits, so a protocol written against them
//! runs on either.

use std::time::Duration;

use crate::channel::{Message, PortOpenError, Qos, ReceiveError, SendError};
use crate::names::Topic;

/// Opens typed publish/subscribe ports on one run.
pub trait Transport {
    /// The sending port of a topic carrying `T`.
    type Publisher<T: Message>: Sender<T>;
    /// The receiving port of a topic carrying `T`.
    type Subscriber<T: Message>: Receiver<T>;

    /// A publisher of `T` on `topic`, opened with the limits `qos`.
    fn publisher<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
    ) -> Result<Self::Publisher<T>, PortOpenError>;

    /// A subscriber of `T` on `topic`, opened with the limits `qos`.
    fn subscriber<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
    ) -> Result<Self::Subscriber<T>, PortOpenError>;
}

/// Sends messages of one topic.
pub trait Sender<T> {
    /// Sends a copy of `message` to every current subscriber; returns how many it reached.
    fn send(&self, message: &T) -> Result<usize, SendError>;
}

/// Receives messages of one topic. No history: only what is sent after the port exists.
pub trait Receiver<T> {
    /// The next message if one is waiting, without blocking.
    fn try_recv(&self) -> Result<Option<T>, ReceiveError>;

    /// The next message, waiting at most `timeout`; `Ok(None)` when none came.
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, ReceiveError>;
}
