//! The bridge between hosts: [`forward`] moves every message of one topic from one transport to
//! another, counting what it moved, until the [`Forwarding`] is stopped or dropped: from Zenoh
//! into iceoryx2 inside Zenoh's receive callback (no thread hop), otherwise on a thread of its
//! own. On each host one process forwards the iceoryx2 topics another host needs onto
//! Zenoh, and the Zenoh topics this host needs onto iceoryx2; the agents only ever see iceoryx2.
//!
//! iceoryx2 ports may not leave the thread that opened them, so a transport gives the
//! forwarding thread a handle of its own ([`ThreadTransport`]): a [`Node`] opens another node
//! on the same run, a Zenoh transport shares its session.
//!
//! ```no_run
//! use broker_free_ipc::{Node, Qos, RunId, Topic, bridge};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let run = RunId::new("demo-run")?;
//! let (a, b) = (Node::open(&run, "bridge-a")?, Node::open(&run, "bridge-b")?);
//! let qos = Qos { max_publishers: 2, max_subscribers: 2, max_nodes: 4, buffer: 16 };
//! let topic = Topic::new("test/counter")?;
//! let forwarding = bridge::forward::<u64>(&a, &b, &topic, qos)?;
//! // ... every u64 sent on test/counter by a's side is sent again by b ...
//! let stats = forwarding.stop()?;
//! println!("{} messages, {} bytes", stats.messages, stats.bytes);
//! # Ok(())
//! # }
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::channel::{Message, PortOpenError, Qos, ReceiveError, SendError};
use crate::names::Topic;
use crate::node::{Node, NodeOpenError, SharedPublisherError};
use crate::transport::{Receiver, Sender, Transport};

/// How often a forwarding thread looks at its stop flag while no message comes: the bound on
/// how long [`Forwarding::stop`] waits.
pub const STOP_POLL: Duration = Duration::from_millis(50);

/// A transport that can give another thread a handle of its own on the same run.
pub trait ThreadTransport: Transport {
    /// The handle the thread opens its ports on.
    type Handle: Transport + Send + 'static;
    /// Why no handle could be made.
    type Error: std::error::Error + Send + Sync + 'static;

    /// A handle for a thread that forwards `topic` (named in its node, where it has one).
    fn thread_handle(&self, topic: &Topic) -> Result<Self::Handle, Self::Error>;

    /// Whether this transport, as a source, calls a forwarding's sender from its own receiving
    /// thread ([`ThreadTransport::push_subscriber`]) instead of being pumped by a thread.
    const PUSHES: bool = false;

    /// A sender on `topic` that any thread may call, for a source that
    /// [`ThreadTransport::PUSHES`]; `None` (the default) when this transport has none, and the
    /// forwarding pumps on a thread of its own. `name` is the forwarding's topic, for errors.
    fn shared_sender<T: Message>(
        &self,
        _topic: &Topic,
        _qos: Qos,
        _name: &str,
    ) -> Option<Result<Box<dyn Sender<T> + Send>, ForwardError>> {
        None
    }

    /// A subscriber on `topic` that calls `deliver` with every message on the transport's own
    /// receiving thread, kept until the returned guard is dropped; `None` (the default) when
    /// this transport does not push ([`ThreadTransport::PUSHES`] is false).
    #[allow(clippy::type_complexity)]
    fn push_subscriber<T: Message>(
        &self,
        _topic: &Topic,
        _qos: Qos,
        _deliver: Box<dyn Fn(Result<T, ReceiveError>) + Send + Sync>,
    ) -> Option<Result<Box<dyn Send>, PortOpenError>> {
        None
    }
}

impl ThreadTransport for Node {
    type Handle = Node;
    type Error = NodeOpenError;

    fn thread_handle(&self, topic: &Topic) -> Result<Node, NodeOpenError> {
        use std::sync::atomic::AtomicUsize;
        static N: AtomicUsize = AtomicUsize::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let _ = topic;
        Node::open(self.run_id(), &format!("{}-fwd{n}", self.role()))
    }

    fn shared_sender<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
        name: &str,
    ) -> Option<Result<Box<dyn Sender<T> + Send>, ForwardError>> {
        use std::sync::atomic::AtomicUsize;
        static N: AtomicUsize = AtomicUsize::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        Some(
            self.shared_publisher::<T>(topic, qos, &format!("push{n}"))
                .map(|p| Box::new(p) as Box<dyn Sender<T> + Send>)
                .map_err(|e| match e {
                    SharedPublisherError::Port(source) => ForwardError::Port {
                        topic: name.to_owned(),
                        side: "destination",
                        source,
                    },
                    SharedPublisherError::Node(e) => ForwardError::Handle {
                        topic: name.to_owned(),
                        side: "destination",
                        source: Box::new(e),
                    },
                }),
        )
    }
}

#[cfg(feature = "zenoh")]
impl ThreadTransport for crate::zenoh::ZenohTransport {
    type Handle = crate::zenoh::ZenohTransport;
    type Error = std::convert::Infallible;

    fn thread_handle(&self, _topic: &Topic) -> Result<Self::Handle, Self::Error> {
        Ok(self.clone())
    }

    const PUSHES: bool = true;

    fn push_subscriber<T: Message>(
        &self,
        topic: &Topic,
        _qos: Qos,
        deliver: Box<dyn Fn(Result<T, ReceiveError>) + Send + Sync>,
    ) -> Option<Result<Box<dyn Send>, PortOpenError>> {
        Some(
            self.callback_subscriber::<T>(topic, deliver)
                .map(|s| Box::new(s) as Box<dyn Send>),
        )
    }
}

/// Starting a forwarding failed.
#[derive(Debug, thiserror::Error)]
pub enum ForwardError {
    /// The source or destination transport gave no handle for the thread.
    #[error("forwarding {topic}: cannot make a {side} handle for the forwarding thread")]
    Handle {
        /// The topic (on the source side).
        topic: String,
        /// `source` or `destination`.
        side: &'static str,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A port could not be opened.
    #[error("forwarding {topic}: cannot open the {side} port")]
    Port {
        /// The topic (on the source side).
        topic: String,
        /// `source` or `destination`.
        side: &'static str,
        /// Why.
        #[source]
        source: PortOpenError,
    },
    /// The thread could not be started, or it panicked.
    #[error("forwarding {topic}: the forwarding thread {what}")]
    Thread {
        /// The topic (on the source side).
        topic: String,
        /// What went wrong with it.
        what: String,
    },
}

/// What a forwarding moved.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ForwardStats {
    /// Messages received and sent on.
    pub messages: u64,
    /// Their payload bytes (`messages * size_of::<T>()`).
    pub bytes: u64,
    /// Messages the source refused (e.g. of another type on Zenoh); not sent on.
    pub refused: u64,
    /// Messages received but not sent on because the destination failed.
    pub send_failures: u64,
}

/// What a forwarding counts as it goes, shared between threads; also for a process that sends
/// on another transport itself and reports it as a forwarding would ([`ForwardStats`]).
#[derive(Debug, Default)]
pub struct ForwardCounters {
    messages: AtomicU64,
    bytes: AtomicU64,
    refused: AtomicU64,
    send_failures: AtomicU64,
}

impl ForwardCounters {
    /// Counts the outcome of sending one `T` on: a message and its bytes, or a send failure.
    pub fn sent<T>(&self, outcome: &Result<usize, SendError>) {
        match outcome {
            Ok(_) => {
                self.messages.fetch_add(1, Ordering::Relaxed);
                self.bytes
                    .fetch_add(size_of::<T>() as u64, Ordering::Relaxed);
            }
            Err(_) => {
                self.send_failures.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Counts a message the source refused.
    pub fn refused(&self) {
        self.refused.fetch_add(1, Ordering::Relaxed);
    }

    /// What has been counted so far.
    pub fn snapshot(&self) -> ForwardStats {
        ForwardStats {
            messages: self.messages.load(Ordering::Relaxed),
            bytes: self.bytes.load(Ordering::Relaxed),
            refused: self.refused.load(Ordering::Relaxed),
            send_failures: self.send_failures.load(Ordering::Relaxed),
        }
    }
}

/// What ends a pushed forwarding: undeclares its source subscriber, then closes its sender.
struct Closer(Box<dyn FnOnce() + Send>);

impl std::fmt::Debug for Closer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Closer")
    }
}

/// One topic being forwarded; stops (within [`STOP_POLL`] plus one send) when dropped.
///
/// A source that pushes ([`ThreadTransport::PUSHES`], Zenoh) into a destination with a
/// [`ThreadTransport::shared_sender`] (iceoryx2) is forwarded from the source's own receiving
/// thread, with no thread of the forwarding's and no hop between threads; any other pair is
/// pumped by a thread of its own.
#[derive(Debug)]
pub struct Forwarding {
    topic: String,
    stop: Arc<AtomicBool>,
    counters: Arc<ForwardCounters>,
    thread: Option<JoinHandle<()>>,
    closer: std::sync::Mutex<Option<Closer>>,
}

impl Forwarding {
    /// What it moved so far.
    pub fn stats(&self) -> ForwardStats {
        self.counters.snapshot()
    }

    /// The source topic.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Stops the thread, waits for it, and says what it moved.
    pub fn stop(mut self) -> Result<ForwardStats, ForwardError> {
        self.halt()?;
        Ok(self.counters.snapshot())
    }

    fn halt(&mut self) -> Result<(), ForwardError> {
        self.stop.store(true, Ordering::Relaxed);
        let closer = self
            .closer
            .get_mut()
            .unwrap_or_else(|e| e.into_inner())
            .take();
        if let Some(Closer(close)) = closer {
            close();
        }
        if let Some(thread) = self.thread.take() {
            thread.join().map_err(|_| ForwardError::Thread {
                topic: self.topic.clone(),
                what: "panicked".into(),
            })?;
        }
        Ok(())
    }
}

impl Drop for Forwarding {
    fn drop(&mut self) {
        if let Err(e) = self.halt() {
            tracing::error!(error = %e, "forwarding thread");
        }
    }
}

/// Forwards every message of type `T` received on `topic` of `from` to the same topic of `to`,
/// on a thread of its own, until the returned [`Forwarding`] is stopped or dropped. Returns once
/// both ports are open (or with the reason one is not).
pub fn forward<T: Message>(
    from: &impl ThreadTransport,
    to: &impl ThreadTransport,
    topic: &Topic,
    qos: Qos,
) -> Result<Forwarding, ForwardError> {
    forward_to::<T>(from, to, topic, topic, qos)
}

/// [`forward`] onto another topic, `to_topic` (e.g. between two topics of one transport).
pub fn forward_to<T: Message>(
    from: &impl ThreadTransport,
    to: &impl ThreadTransport,
    topic: &Topic,
    to_topic: &Topic,
    qos: Qos,
) -> Result<Forwarding, ForwardError> {
    let name = topic.as_str().to_owned();
    let handle_err = |side: &'static str| {
        let name = name.clone();
        move |e: Box<dyn std::error::Error + Send + Sync>| ForwardError::Handle {
            topic: name,
            side,
            source: e,
        }
    };
    if let Some(forwarding) = push_forward::<T>(from, to, topic, to_topic, qos, &name)? {
        return Ok(forwarding);
    }
    let source = from
        .thread_handle(topic)
        .map_err(|e| handle_err("source")(Box::new(e)))?;
    let destination = to
        .thread_handle(to_topic)
        .map_err(|e| handle_err("destination")(Box::new(e)))?;
    let stop = Arc::new(AtomicBool::new(false));
    let counters = Arc::new(ForwardCounters::default());
    let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel::<Result<(), ForwardError>>(1);
    let thread = {
        let (topic, to_topic, inner) = (topic.clone(), to_topic.clone(), name.clone());
        let (stop, counters) = (stop.clone(), counters.clone());
        std::thread::Builder::new()
            .name(format!("fwd {name}"))
            .spawn(move || {
                let port_err = |side| {
                    let name = inner.clone();
                    move |source| ForwardError::Port {
                        topic: name,
                        side,
                        source,
                    }
                };
                let ports = source
                    .subscriber::<T>(&topic, qos)
                    .map_err(port_err("source"))
                    .and_then(|sub| {
                        destination
                            .publisher::<T>(&to_topic, qos)
                            .map_err(port_err("destination"))
                            .map(|publisher| (sub, publisher))
                    });
                let (sub, publisher) = match ports {
                    Ok(p) => {
                        let _ = ready_tx.send(Ok(()));
                        p
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                pump::<T, _, _>(&sub, &publisher, &stop, &counters, &inner);
            })
            .map_err(|e| ForwardError::Thread {
                topic: name.clone(),
                what: format!("could not be started: {e}"),
            })?
    };
    let mut forwarding = Forwarding {
        topic: name.clone(),
        stop,
        counters,
        thread: Some(thread),
        closer: std::sync::Mutex::new(None),
    };
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(forwarding),
        Ok(Err(e)) => {
            let _ = forwarding.halt();
            Err(e)
        }
        Err(_) => {
            let _ = forwarding.halt();
            Err(ForwardError::Thread {
                topic: name,
                what: "ended before its ports were open".into(),
            })
        }
    }
}

type SharedSink<T> = Arc<std::sync::Mutex<Option<Box<dyn Sender<T> + Send>>>>;

/// The forwarding without a thread, where `from` pushes and `to` has a shared sender: the
/// sender is opened first, then the source's subscriber, whose callback sends every message on.
/// `Ok(None)` when the pair does not support it.
fn push_forward<T: Message>(
    from: &impl ThreadTransport,
    to: &impl ThreadTransport,
    topic: &Topic,
    to_topic: &Topic,
    qos: Qos,
    name: &str,
) -> Result<Option<Forwarding>, ForwardError> {
    if !has_pushes(from) {
        return Ok(None);
    }
    let Some(sender) = to.shared_sender::<T>(to_topic, qos, name) else {
        return Ok(None);
    };
    let sink: SharedSink<T> = Arc::new(std::sync::Mutex::new(Some(sender?)));
    let counters = Arc::new(ForwardCounters::default());
    let deliver = {
        let (sink, counters, topic) = (sink.clone(), counters.clone(), name.to_owned());
        move |received: Result<T, ReceiveError>| match received {
            Ok(message) => {
                let guard = sink.lock().unwrap_or_else(|e| e.into_inner());
                let Some(sender) = guard.as_ref() else {
                    return; // stopped
                };
                let outcome = sender.send(&message);
                counters.sent::<T>(&outcome);
                if let Err(e) = outcome {
                    log_send(&topic, &e);
                }
            }
            Err(e) => {
                counters.refused();
                log_receive(&topic, &e);
            }
        }
    };
    let guard = match from.push_subscriber::<T>(topic, qos, Box::new(deliver)) {
        Some(Ok(guard)) => guard,
        Some(Err(source)) => {
            return Err(ForwardError::Port {
                topic: name.to_owned(),
                side: "source",
                source,
            });
        }
        None => return Ok(None),
    };
    let close = move || {
        drop(guard);
        // A callback still running holds the lock; the next one finds no sender.
        let sender = sink.lock().unwrap_or_else(|e| e.into_inner()).take();
        drop(sender);
    };
    Ok(Some(Forwarding {
        topic: name.to_owned(),
        stop: Arc::new(AtomicBool::new(false)),
        counters,
        thread: None,
        closer: std::sync::Mutex::new(Some(Closer(Box::new(close)))),
    }))
}

fn has_pushes<S: ThreadTransport>(_: &S) -> bool {
    S::PUSHES
}

fn pump<T: Message, S: Receiver<T>, P: Sender<T>>(
    sub: &S,
    publisher: &P,
    stop: &AtomicBool,
    counters: &ForwardCounters,
    topic: &str,
) {
    while !stop.load(Ordering::Relaxed) {
        match sub.recv_timeout(STOP_POLL) {
            Ok(Some(message)) => {
                let outcome = publisher.send(&message);
                counters.sent::<T>(&outcome);
                if let Err(e) = outcome {
                    log_send(topic, &e);
                }
            }
            Ok(None) => {}
            Err(e) => {
                counters.refused();
                log_receive(topic, &e);
                // A transport whose receive fails at once (not a bad message) would spin.
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }
}

fn log_send(topic: &str, e: &SendError) {
    tracing::warn!(topic, error = %e, "forwarding: message not sent on");
}

fn log_receive(topic: &str, e: &ReceiveError) {
    tracing::warn!(topic, error = %e, "forwarding: message refused");
}

#[cfg(test)]
mod tests {
    use super::*;

    const QOS: Qos = Qos {
        max_publishers: 2,
        max_subscribers: 2,
        max_nodes: 6,
        buffer: 64,
    };

    #[test]
    fn every_message_is_forwarded_in_order_and_counted() {
        let run = crate::RunId::unique("fwd-unit");
        let a = Node::open(&run, "a").expect("node");
        let from = Topic::new("test/in").expect("valid");
        let to = Topic::new("test/out").expect("valid");
        let out = a.subscriber::<u64>(&to, QOS).expect("subscriber");
        let input = a.publisher::<u64>(&from, QOS).expect("publisher");
        let fwd = forward_to::<u64>(&a, &a, &from, &to, QOS).expect("forwarding");
        // The forwarder's subscriber exists before `forward` returns, but iceoryx2 connects
        // lazily: send probes until one comes out, then 1..=40. Every message that comes out is
        // counted, so the forwarder's count can be checked against what arrived.
        const PROBE: u64 = u64::MAX;
        let mut arrived = 0u64;
        let deadline = std::time::Instant::now() + Duration::from_secs(20);
        loop {
            input.send(&PROBE).expect("send");
            if out.recv_timeout(Duration::from_millis(20)).expect("recv") == Some(PROBE) {
                arrived += 1;
                break;
            }
            assert!(std::time::Instant::now() < deadline, "nothing forwarded");
        }
        for v in 1..=40u64 {
            input.send(&v).expect("send");
            loop {
                match out.recv_timeout(Duration::from_secs(10)).expect("recv") {
                    Some(PROBE) => arrived += 1,
                    Some(got) => {
                        assert_eq!(got, v, "in order");
                        arrived += 1;
                        break;
                    }
                    None => panic!("{v} was not forwarded"),
                }
            }
        }
        let stats = fwd.stop().expect("stops");
        while let Some(late) = out.try_recv().expect("recv") {
            assert_eq!(late, PROBE, "only late probes can still be waiting");
            arrived += 1;
        }
        assert_eq!(stats.messages, arrived, "counted what it forwarded");
        assert_eq!(stats.bytes, stats.messages * 8);
        assert_eq!((stats.refused, stats.send_failures), (0, 0));
        // The stopped thread closed its node: with the test's own closed too, the run's
        // leftovers can be removed (refused while any node of the run is registered).
        drop((out, input));
        drop(a);
        crate::liveness::remove_run_leftovers(&run).expect("every node of the run is closed");
    }

    #[test]
    fn a_port_that_cannot_be_opened_is_reported_by_forward() {
        let run = crate::RunId::unique("fwd-unit");
        let a = Node::open(&run, "a").expect("node");
        let from = Topic::new("test/in").expect("valid");
        let to = Topic::new("test/out").expect("valid");
        // The destination topic exists with u32: a u64 publisher cannot open it.
        let _other = a.subscriber::<u32>(&to, QOS).expect("subscriber");
        let err = forward_to::<u64>(&a, &a, &from, &to, QOS).expect_err("wrong type");
        assert!(
            matches!(
                err,
                ForwardError::Port {
                    side: "destination",
                    ..
                }
            ),
            "{err}"
        );
        drop(_other);
        drop(a);
        crate::liveness::remove_run_leftovers(&run).expect("every node of the run is closed");
    }

    /// Zenoh into iceoryx2 is forwarded from Zenoh's callback (no thread of the forwarding's):
    /// every message arrives in order and is counted, one of another type is refused and
    /// counted, and once stopped the forwarding's node is closed.
    #[cfg(feature = "zenoh")]
    #[test]
    fn zenoh_into_iceoryx2_is_pushed_in_order_counted_and_closed_on_stop() {
        use crate::zenoh::{ZenohConfig, ZenohTransport};
        let run = crate::RunId::unique("fwd-push");
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("a free port");
        let za = ZenohTransport::open(
            &run,
            &ZenohConfig {
                listen: vec![format!("tcp/127.0.0.1:{port}")],
                ..ZenohConfig::default()
            },
        )
        .expect("listening session");
        let zb = ZenohTransport::open(
            &run,
            &ZenohConfig {
                connect: vec![format!("tcp/127.0.0.1:{port}")],
                ..ZenohConfig::default()
            },
        )
        .expect("connecting session");
        zb.wait_for_peers(1, Duration::from_secs(20))
            .expect("the sessions connect");
        let node = Node::open(&run, "b").expect("node");
        let topic = Topic::new("test/in").expect("valid");
        let out = node.subscriber::<u64>(&topic, QOS).expect("subscriber");
        let fwd = forward::<u64>(&zb, &node, &topic, QOS).expect("forwarding");
        assert!(fwd.thread.is_none(), "pushed from Zenoh's thread");
        let input = za.publisher::<u64>(&topic, QOS).expect("publisher");
        const PROBE: u64 = u64::MAX;
        let deadline = std::time::Instant::now() + Duration::from_secs(20);
        let mut arrived = 0u64;
        loop {
            input.send(&PROBE).expect("send");
            if out.recv_timeout(Duration::from_millis(20)).expect("recv") == Some(PROBE) {
                arrived += 1;
                break;
            }
            assert!(std::time::Instant::now() < deadline, "nothing forwarded");
        }
        for v in 1..=40u64 {
            input.send(&v).expect("send");
        }
        let mut last = 0;
        while last < 40 {
            match out.recv_timeout(Duration::from_secs(10)).expect("recv") {
                Some(PROBE) => arrived += 1,
                Some(v) => {
                    assert_eq!(v, last + 1, "in order");
                    last = v;
                    arrived += 1;
                }
                None => panic!("{} was not forwarded", last + 1),
            }
        }
        let wrong = za.publisher::<u32>(&topic, QOS).expect("publisher");
        let deadline = std::time::Instant::now() + Duration::from_secs(20);
        while fwd.stats().refused == 0 {
            wrong.send(&7).expect("send");
            std::thread::sleep(Duration::from_millis(20));
            assert!(
                std::time::Instant::now() < deadline,
                "the u32 was not refused"
            );
        }
        let stats = fwd.stop().expect("stops");
        while let Some(late) = out.try_recv().expect("recv") {
            assert_eq!(late, PROBE, "only late probes can still be waiting");
            arrived += 1;
        }
        assert_eq!(stats.messages, arrived, "counted what it forwarded");
        assert_eq!(stats.bytes, stats.messages * 8);
        assert_eq!(stats.send_failures, 0);
        drop(out);
        drop(node);
        crate::liveness::remove_run_leftovers(&run).expect("every node of the run is closed");
    }
}
