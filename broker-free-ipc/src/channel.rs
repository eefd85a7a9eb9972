//! Generic typed channels: [`Publisher<T>`] and [`Subscriber<T>`] for any [`Message`], with
//! blocking receives that sleep on an iceoryx2 event (no CPU while idle) or busy-poll.
//!
//! Every topic is two iceoryx2 services with the same name: a publish-subscribe service that
//! carries the data and an event service whose notification wakes the receivers. A publisher
//! sends the sample first and notifies afterwards; a receiver always looks for data before it
//! sleeps, so no wake-up is lost.

use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::{ZeroCopySend, ipc};
use iceoryx2::service::Service;

use crate::names::{self, RunId, Topic};

/// The iceoryx2 node a port is opened on.
pub(crate) type IoxNode = iceoryx2::node::Node<ipc::Service>;

/// A message type that can travel on a channel: fixed size, `#[repr(C)]`, no pointers.
///
/// Implement it with an empty `impl Message for MyType {}` after
/// `#[repr(C)] #[derive(Debug, Clone, Copy, ZeroCopySend, zerocopy::TryFromBytes)]`. Every
/// process of a run must be
/// built from the same definition: iceoryx2 checks the type's name, size and alignment when a
/// topic is opened, not its field layout, and an enum read from shared memory must carry a
/// discriminant its reader knows.
pub trait Message: ZeroCopySend + zerocopy::TryFromBytes + Copy + Debug + 'static {}

impl Message for u32 {}
impl Message for u64 {}

/// How a blocking receive waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitMode {
    /// Sleep on the topic's iceoryx2 event until a notification or the deadline (idle: no CPU).
    #[default]
    Event,
    /// Spin on the subscriber until data or the deadline (lowest latency, burns one core).
    BusyPoll,
}

/// Limits of a topic. Every process of a run must open a topic with the same limits (iceoryx2
/// refuses a service opened with other ones), so a protocol fixes them once per topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Publishers the topic admits at once.
    pub max_publishers: usize,
    /// Subscribers the topic admits at once.
    pub max_subscribers: usize,
    /// Processes (nodes) that may open the topic at once.
    pub max_nodes: usize,
    /// Messages a subscriber buffers; the oldest is dropped when a new one arrives.
    pub buffer: usize,
}

/// Opening a port (publisher or subscriber, frames or messages) failed.
#[derive(Debug, thiserror::Error)]
pub enum PortOpenError {
    /// The topic's service name is not valid for iceoryx2.
    #[error(transparent)]
    Name(#[from] crate::names::NameError),
    /// The publish-subscribe service could not be opened or created.
    #[error(
        "cannot open or create the data service {service:?} for {type_name} ({source:?}); \
         a process of the same run may use an incompatible type or limits for this topic"
    )]
    Service {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) that could not be opened.
        service: String,
        /// `std::any::type_name` of `T`, to compare with what the other processes were built
        /// with.
        type_name: &'static str,
        /// Why iceoryx2 refused to open or create the service (e.g. other limits or type).
        #[source]
        source: iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError,
    },
    /// The event service (wake-ups) could not be opened or created.
    #[error("cannot open or create the event service {service:?} ({source:?})")]
    Event {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) whose event service failed.
        service: String,
        /// Why iceoryx2 refused to open or create the event service.
        #[source]
        source: iceoryx2::service::builder::event::EventOpenOrCreateError,
    },
    /// The publisher could not be created (e.g. another live publisher holds the only slot).
    #[error("cannot create a publisher on {service:?} ({source:?})")]
    Publisher {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) the publisher was for.
        service: String,
        /// Why iceoryx2 refused to create the publisher.
        #[source]
        source: iceoryx2::port::publisher::PublisherCreateError,
    },
    /// The subscriber could not be created (e.g. too many subscribers on the topic).
    #[error("cannot create a subscriber on {service:?} ({source:?})")]
    Subscriber {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) the subscriber was for.
        service: String,
        /// Why iceoryx2 refused to create the subscriber.
        #[source]
        source: iceoryx2::port::subscriber::SubscriberCreateError,
    },
    /// The notifier, a publisher's wake-up side, could not be created.
    #[error("cannot create a notifier on {service:?} ({source:?})")]
    Notifier {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) the notifier was for.
        service: String,
        /// Why iceoryx2 refused to create the notifier.
        #[source]
        source: iceoryx2::port::notifier::NotifierCreateError,
    },
    /// The listener, a subscriber's wake-up side, could not be created.
    #[error("cannot create a listener on {service:?} ({source:?})")]
    Listener {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) the listener was for.
        service: String,
        /// Why iceoryx2 refused to create the listener.
        #[source]
        source: iceoryx2::port::listener::ListenerCreateError,
    },
    /// Zenoh could not declare the publisher or subscriber of a key expression.
    #[cfg(feature = "zenoh")]
    #[error("cannot declare a zenoh port on {key:?}: {source}")]
    Zenoh {
        /// The key expression (`swarm/<run>/<topic>`).
        key: String,
        /// Zenoh's reason.
        #[source]
        source: ::zenoh::Error,
    },
}

/// Sending a message failed.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    /// No sample could be loaned (all samples in flight).
    #[error("cannot loan a sample on {service:?} ({source:?})")]
    Loan {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) the message was for.
        service: String,
        /// Why iceoryx2 could not loan a sample.
        #[source]
        source: iceoryx2::port::LoanError,
    },
    /// A sample was loaned and written but iceoryx2 could not deliver it.
    #[error("cannot deliver a sample on {service:?} ({source:?})")]
    Deliver {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) the message was for.
        service: String,
        /// Why iceoryx2 could not deliver the sample.
        #[source]
        source: iceoryx2::port::SendError,
    },
    /// The data went out but the receivers could not be woken up: a receiver sleeping on the
    /// event sees it only at its deadline or on the next notification.
    #[error("sent on {service:?} but the wake-up notification failed ({source:?})")]
    Notify {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) whose receivers were not woken.
        service: String,
        /// Why iceoryx2 could not send the wake-up notification.
        #[source]
        source: iceoryx2::port::notifier::NotifierNotifyError,
    },
    /// Zenoh could not put the message.
    #[cfg(feature = "zenoh")]
    #[error("cannot put a message on zenoh key {key:?}: {source}")]
    Zenoh {
        /// The key expression (`swarm/<run>/<topic>`).
        key: String,
        /// Zenoh's reason.
        #[source]
        source: ::zenoh::Error,
    },
}

/// Receiving a message failed.
#[derive(Debug, thiserror::Error)]
pub enum ReceiveError {
    /// iceoryx2 could not receive.
    #[error("cannot receive on {service:?} ({source:?})")]
    Receive {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) being received from.
        service: String,
        /// Why iceoryx2 could not take a sample (or connect to a publisher).
        #[source]
        source: iceoryx2::port::ReceiveError,
    },
    /// Sleeping on the topic's event failed (e.g. interrupted by a signal).
    #[error("waiting for data on {service:?} failed ({source:?})")]
    Wait {
        /// The iceoryx2 service (`swarm/<run>/<topic>`) being waited on.
        service: String,
        /// Why iceoryx2's listener could not wait.
        #[source]
        source: iceoryx2::port::listener::ListenerWaitError,
    },
    /// Zenoh's receive channel failed (its subscriber is gone).
    #[cfg(feature = "zenoh")]
    #[error("cannot receive on zenoh key {key:?}: {source}")]
    Zenoh {
        /// The key expression (`swarm/<run>/<topic>`).
        key: String,
        /// Zenoh's reason.
        #[source]
        source: ::zenoh::Error,
    },
    /// A message arrived that is not of the subscriber's type (or is cut short); it is dropped.
    #[cfg(feature = "zenoh")]
    #[error("refused a message on zenoh key {key:?} from {from}: {source}")]
    Wire {
        /// The key expression (`swarm/<run>/<topic>`).
        key: String,
        /// Who sent it: the name the sending session signs with
        /// ([`ZenohConfig::name`](crate::zenoh::ZenohConfig::name)), quoted, or
        /// `an unsigned sender` when the message carries none.
        from: String,
        /// What is wrong with its header or length.
        #[source]
        source: crate::zenoh::wire::WireError,
    },
}

/// The wake-up side of a topic (an iceoryx2 listener), shared by message and frame subscribers.
/// Opaque; used by [`crate::wait::wait_any`].
#[derive(Debug)]
pub struct Wake {
    pub(crate) service: String,
    pub(crate) listener: Listener<ipc::Service>,
}

/// The notify side of a topic, shared by message and frame publishers (on an `ipc` node, or
/// an `ipc_threadsafe` one for a [`crate::node::SharedPublisher`]).
#[derive(Debug)]
pub(crate) struct Ring<S: Service = ipc::Service> {
    pub(crate) service: String,
    notifier: Notifier<S>,
}

impl<S: Service> Ring<S> {
    pub(crate) fn ring(&self) -> Result<(), SendError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|source| SendError::Notify {
                service: self.service.clone(),
                source,
            })
    }
}

impl Wake {
    /// Sleep until a notification arrives or `timeout` passes; drains pending notifications.
    pub(crate) fn sleep(&self, timeout: Duration) -> Result<(), ReceiveError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|_| ())
            .map_err(|source| ReceiveError::Wait {
                service: self.service.clone(),
                source,
            })
    }

    /// Drain pending notifications without sleeping.
    pub(crate) fn drain(&self) -> Result<(), ReceiveError> {
        self.listener
            .try_wait(|_| {})
            .map(|_| ())
            .map_err(|source| ReceiveError::Wait {
                service: self.service.clone(),
                source,
            })
    }
}

fn open_event<S: Service>(
    node: &iceoryx2::node::Node<S>,
    run: &RunId,
    topic: &Topic,
    qos: Qos,
) -> Result<
    (
        String,
        iceoryx2::service::port_factory::event::PortFactory<S>,
    ),
    PortOpenError,
> {
    let name = names::service_name(run, topic)?;
    let service = name.as_str().to_owned();
    let factory = node
        .service_builder(&name)
        .event()
        .max_notifiers(qos.max_publishers)
        .max_listeners(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .open_or_create()
        .map_err(|source| PortOpenError::Event {
            service: service.clone(),
            source,
        })?;
    Ok((service, factory))
}

pub(crate) fn open_ring<S: Service>(
    node: &iceoryx2::node::Node<S>,
    run: &RunId,
    topic: &Topic,
    qos: Qos,
) -> Result<Ring<S>, PortOpenError> {
    let (service, factory) = open_event(node, run, topic, qos)?;
    let notifier =
        factory
            .notifier_builder()
            .create()
            .map_err(|source| PortOpenError::Notifier {
                service: service.clone(),
                source,
            })?;
    Ok(Ring { service, notifier })
}

pub(crate) fn open_wake(
    node: &IoxNode,
    run: &RunId,
    topic: &Topic,
    qos: Qos,
) -> Result<Wake, PortOpenError> {
    let (service, factory) = open_event(node, run, topic, qos)?;
    let listener =
        factory
            .listener_builder()
            .create()
            .map_err(|source| PortOpenError::Listener {
                service: service.clone(),
                source,
            })?;
    Ok(Wake { service, listener })
}

type PubSubFactory<S, T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>;

fn open_pubsub<S: Service, T: Message>(
    node: &iceoryx2::node::Node<S>,
    run: &RunId,
    topic: &Topic,
    qos: Qos,
) -> Result<(String, PubSubFactory<S, T>), PortOpenError> {
    let name = names::service_name(run, topic)?;
    let service = name.as_str().to_owned();
    let factory = node
        .service_builder(&name)
        .publish_subscribe::<T>()
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .subscriber_max_buffer_size(qos.buffer)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|source| PortOpenError::Service {
            service: service.clone(),
            type_name: std::any::type_name::<T>(),
            source,
        })?;
    Ok((service, factory))
}

/// Sends messages of type `T` on one topic and wakes the subscribers. `S` is the iceoryx2
/// service kind: `ipc` (a [`crate::Node`]'s, bound to its thread) or `ipc_threadsafe` (a
/// [`crate::node::SharedPublisher`]'s); both reach the same subscribers.
#[derive(Debug)]
pub struct Publisher<T: Message, S: Service = ipc::Service> {
    service: String,
    publisher: iceoryx2::port::publisher::Publisher<S, T, ()>,
    ring: Ring<S>,
}

impl<T: Message, S: Service> Publisher<T, S> {
    pub(crate) fn open(
        node: &iceoryx2::node::Node<S>,
        run: &RunId,
        topic: &Topic,
        qos: Qos,
    ) -> Result<Self, PortOpenError> {
        let (service, factory) = open_pubsub::<S, T>(node, run, topic, qos)?;
        let publisher =
            factory
                .publisher_builder()
                .create()
                .map_err(|source| PortOpenError::Publisher {
                    service: service.clone(),
                    source,
                })?;
        let ring = open_ring(node, run, topic, qos)?;
        tracing::debug!(service = %service, "publisher opened");
        Ok(Self {
            service,
            publisher,
            ring,
        })
    }

    /// Sends a copy of `message` to every current subscriber and wakes them.
    /// Returns the number of subscribers it was delivered to.
    pub fn send(&self, message: &T) -> Result<usize, SendError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|source| SendError::Loan {
                service: self.service.clone(),
                source,
            })?;
        let delivered =
            sample
                .write_payload(*message)
                .send()
                .map_err(|source| SendError::Deliver {
                    service: self.service.clone(),
                    source,
                })?;
        self.ring.ring()?;
        Ok(delivered)
    }

    /// The full iceoryx2 service name, `swarm/<run>/<topic>`, as quoted in this port's errors.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Receives messages of type `T` from one topic.
#[derive(Debug)]
pub struct Subscriber<T: Message> {
    service: String,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    wake: Wake,
}

impl<T: Message> Subscriber<T> {
    pub(crate) fn open(
        node: &IoxNode,
        run: &RunId,
        topic: &Topic,
        qos: Qos,
    ) -> Result<Self, PortOpenError> {
        let (service, factory) = open_pubsub::<ipc::Service, T>(node, run, topic, qos)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(qos.buffer)
            .create()
            .map_err(|source| PortOpenError::Subscriber {
                service: service.clone(),
                source,
            })?;
        let wake = open_wake(node, run, topic, qos)?;
        tracing::debug!(service = %service, "subscriber opened");
        Ok(Self {
            service,
            subscriber,
            wake,
        })
    }

    /// The next message if one is waiting, without blocking.
    pub fn try_recv(&self) -> Result<Option<T>, ReceiveError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(source) => Err(ReceiveError::Receive {
                service: self.service.clone(),
                source,
            }),
        }
    }

    /// The next message, waiting at most `timeout` by sleeping on the topic's event.
    /// `Ok(None)` when the deadline passed without a message.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, ReceiveError> {
        self.recv(WaitMode::Event, timeout)
    }

    /// The next message, waiting at most `timeout` in the given [`WaitMode`].
    pub fn recv(&self, mode: WaitMode, timeout: Duration) -> Result<Option<T>, ReceiveError> {
        let deadline = Instant::now().checked_add(timeout);
        wait_for(&self.wake, mode, deadline, || self.try_recv(), |e| e)
    }

    /// The full iceoryx2 service name, `swarm/<run>/<topic>`, as quoted in this port's errors.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Connects to every publisher of the topic that exists now and tells whether data is
    /// waiting. iceoryx2 connects lazily, whenever a subscriber polls: a message whose publisher
    /// is gone before this subscriber ever polled while it was alive is lost, while one whose
    /// publisher this subscriber had already seen survives the publisher's exit. Poll once after
    /// the peers announced themselves (every receive call polls too).
    pub fn has_pending(&self) -> Result<bool, ReceiveError> {
        self.subscriber
            .has_samples()
            .map_err(|source| ReceiveError::Receive {
                service: self.service.clone(),
                source: iceoryx2::port::ReceiveError::ConnectionFailure(source),
            })
    }

    /// The topic's wake-up side (what [`crate::wait::wait_any`] sleeps on).
    pub(crate) fn wake(&self) -> &Wake {
        &self.wake
    }
}

/// The wait loop of every blocking receive: poll, then sleep (or spin) until data or deadline.
/// `deadline == None` means "no deadline" (a timeout too large to represent).
pub(crate) fn wait_for<R, E>(
    wake: &Wake,
    mode: WaitMode,
    deadline: Option<Instant>,
    mut poll: impl FnMut() -> Result<Option<R>, E>,
    wait_error: impl Fn(ReceiveError) -> E,
) -> Result<Option<R>, E> {
    loop {
        if let Some(r) = poll()? {
            return Ok(Some(r));
        }
        let now = Instant::now();
        let remaining = match deadline {
            Some(d) if d <= now => return Ok(None),
            Some(d) => d - now,
            None => Duration::from_secs(3600),
        };
        match mode {
            WaitMode::Event => wake.sleep(remaining).map_err(&wait_error)?,
            WaitMode::BusyPoll => std::hint::spin_loop(),
        }
    }
}
