//! The same typed topics between hosts, over Zenoh (feature `zenoh`).
//!
//! [`ZenohTransport`] implements [`Transport`] over one `zenoh::Session`: a topic is the key
//! expression `swarm/<run>/<topic>` (the iceoryx2 service name), so two runs on the same hosts
//! never see each other's messages. Delivery is reliable with congestion control *Block* (a
//! slow link slows the sender down; nothing is dropped on the way), express (no batching, for
//! latency); a subscriber buffers in a FIFO of [`Qos::buffer`] messages. A message travels as
//! its `#[repr(C)]` bytes behind a header naming its type ([`wire`]); a receiver refuses a
//! message of another type with [`ReceiveError::Wire`].
//!
//! Everything is synchronous (`zenoh::Wait`): callers need no async runtime (Zenoh runs its own
//! threads). Multicast scouting is off unless [`ZenohConfig::multicast`] asks for it, so a
//! session talks only to the endpoints it is given; with a user and password Zenoh's own
//! user/password authentication refuses a peer that does not present a pair from the
//! dictionary file.
//!
//! ```no_run
//! use std::time::Duration;
//! use broker_free_ipc::zenoh::{ZenohConfig, ZenohTransport};
//! use broker_free_ipc::{Qos, Receiver, RunId, Sender, Topic, Transport};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let config = ZenohConfig {
//!     listen: vec!["tcp/10.213.0.1:7447".into()],
//!     ..ZenohConfig::default()
//! };
//! let zenoh = ZenohTransport::open(&RunId::new("demo-run")?, &config)?;
//! let qos = Qos { max_publishers: 1, max_subscribers: 1, max_nodes: 2, buffer: 16 };
//! let counters = zenoh.subscriber::<u64>(&Topic::new("test/counter")?, qos)?;
//! if let Some(n) = counters.recv_timeout(Duration::from_secs(1))? {
//!     println!("counter {n}");
//! }
//! # Ok(())
//! # }
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ::zenoh::Wait;
use ::zenoh::handlers::{FifoChannel, FifoChannelHandler};
use ::zenoh::qos::CongestionControl;
use ::zenoh::sample::Sample;

use crate::channel::{Message, PortOpenError, Qos, ReceiveError, SendError};
use crate::names::{self, RunId, Topic};
use crate::transport::{Receiver, Sender, Transport};

/// The header and the bytes of a message on Zenoh.
pub mod wire;

/// How a [`ZenohTransport`] reaches the other hosts.
mod config;

pub use config::{LEASE_MS, TlsFiles, ZenohConfig, ZenohConfigError};

/// Opening a [`ZenohTransport`] failed.
#[derive(Debug, thiserror::Error)]
pub enum ZenohOpenError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ZenohConfigError),
    /// Zenoh could not open the session (e.g. a listen endpoint is taken or not on this host).
    #[error(
        "cannot open a zenoh session for run {run} (listen {listen:?}, connect {connect:?}): {source}"
    )]
    Session {
        /// The run the session was for.
        run: RunId,
        /// The listen endpoints asked for.
        listen: Vec<String>,
        /// The connect endpoints asked for.
        connect: Vec<String>,
        /// Zenoh's reason.
        #[source]
        source: ::zenoh::Error,
    },
}

/// No Zenoh peer came up in time ([`ZenohTransport::wait_for_peers`]).
#[derive(Debug, thiserror::Error)]
#[error(
    "{connected} of {wanted} zenoh peers connected within {waited:?} (connect {connect:?}, \
     listen {listen:?}): a peer is not running or not reachable, or refused this session's \
     user/password (or this session refused its)"
)]
pub struct PeersError {
    /// Peers connected at the deadline.
    pub connected: usize,
    /// Peers waited for.
    pub wanted: usize,
    /// How long it waited.
    pub waited: Duration,
    /// This session's connect endpoints.
    pub connect: Vec<String>,
    /// This session's listen endpoints.
    pub listen: Vec<String>,
}

/// One process's handle on one run over Zenoh: a [`Transport`] between hosts. Cheap to clone
/// (the session is shared).
#[derive(Debug, Clone)]
pub struct ZenohTransport {
    run: RunId,
    config: ZenohConfig,
    session: ::zenoh::Session,
}

impl ZenohTransport {
    /// Opens a Zenoh session for run `run` as `config` says. Connections to
    /// [`ZenohConfig::connect`] are retried in the background; see
    /// [`ZenohTransport::wait_for_peers`].
    pub fn open(run: &RunId, config: &ZenohConfig) -> Result<Self, ZenohOpenError> {
        let zc = config.to_zenoh()?;
        let session = ::zenoh::open(zc)
            .wait()
            .map_err(|source| ZenohOpenError::Session {
                run: run.clone(),
                listen: config.listen.clone(),
                connect: config.connect.clone(),
                source,
            })?;
        tracing::debug!(run = %run, zid = %session.zid(), "zenoh session opened");
        Ok(Self {
            run: run.clone(),
            config: config.clone(),
            session,
        })
    }

    /// The same session for another run: its key expressions are `swarm/<run>/<topic>`. A
    /// long-lived process (`swarm host`) opens one session and serves one run after another.
    pub fn with_run(&self, run: &RunId) -> Self {
        Self {
            run: run.clone(),
            config: self.config.clone(),
            session: self.session.clone(),
        }
    }

    /// The run this session's key expressions belong to.
    pub fn run_id(&self) -> &RunId {
        &self.run
    }

    /// The Zenoh session, for what this crate does not wrap (e.g. a raw baseline in a benchmark).
    pub fn session(&self) -> &::zenoh::Session {
        &self.session
    }

    /// The key expression of `topic` in this run: `swarm/<run>/<topic>`.
    pub fn key(&self, topic: &Topic) -> String {
        names::service_name_string(&self.run, topic)
    }

    /// How many Zenoh peers this session is connected to now.
    pub fn peers(&self) -> usize {
        self.session.info().peers_zid().wait().count()
    }

    /// Waits until at least `n` peers are connected, polling every 20 ms up to `timeout`.
    pub fn wait_for_peers(&self, n: usize, timeout: Duration) -> Result<usize, PeersError> {
        let start = Instant::now();
        loop {
            let connected = self.peers();
            if connected >= n {
                return Ok(connected);
            }
            if start.elapsed() >= timeout {
                return Err(PeersError {
                    connected,
                    wanted: n,
                    waited: start.elapsed(),
                    connect: self.config.connect.clone(),
                    listen: self.config.listen.clone(),
                });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Sends messages of type `T` on one key expression.
#[derive(Debug)]
pub struct ZenohPublisher<T: Message> {
    key: String,
    publisher: ::zenoh::pubsub::Publisher<'static>,
    /// The session's [`ZenohConfig::name`], attached to every message.
    signature: Option<Vec<u8>>,
    /// Whether a subscriber matches now, kept by a matching listener: asking Zenoh on every
    /// send cost a routing-table walk per message.
    matching: Arc<AtomicBool>,
    _type: std::marker::PhantomData<fn(T)>,
}

/// Receives messages of type `T` from one key expression.
#[derive(Debug)]
pub struct ZenohSubscriber<T: Message> {
    key: String,
    subscriber: ::zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    _type: std::marker::PhantomData<fn() -> T>,
}

impl<T: Message> ZenohPublisher<T> {
    /// The key expression, `swarm/<run>/<topic>`, as quoted in this port's errors.
    pub fn key(&self) -> &str {
        &self.key
    }
}

impl<T: Message> ZenohSubscriber<T> {
    /// The key expression, `swarm/<run>/<topic>`, as quoted in this port's errors.
    pub fn key(&self) -> &str {
        &self.key
    }

    fn decode(&self, sample: Option<Sample>) -> Result<Option<T>, ReceiveError> {
        let Some(sample) = sample else {
            return Ok(None);
        };
        wire::decode::<T>(&sample.payload().to_bytes())
            .map(Some)
            .map_err(|source| ReceiveError::Wire {
                key: self.key.clone(),
                from: sender(&sample),
                source,
            })
    }
}

/// Who sent `sample`: the name its session signs with (its attachment), quoted and cut to 64
/// characters, or `an unsigned sender`.
fn sender(sample: &Sample) -> String {
    match sample.attachment() {
        Some(a) => {
            let name = String::from_utf8_lossy(&a.to_bytes()).into_owned();
            format!("{:?}", name.chars().take(64).collect::<String>())
        }
        None => "an unsigned sender".to_owned(),
    }
}

/// A subscriber that hands each message to a callback on Zenoh's own receiving thread
/// ([`ZenohTransport::callback_subscriber`]); undeclared when dropped.
#[derive(Debug)]
pub struct CallbackSubscriber {
    key: String,
    _subscriber: ::zenoh::pubsub::Subscriber<()>,
}

impl CallbackSubscriber {
    /// The key expression, `swarm/<run>/<topic>`.
    pub fn key(&self) -> &str {
        &self.key
    }
}

impl ZenohTransport {
    /// A subscriber of `T` on `topic` that calls `deliver` with every message (or the reason it
    /// was refused, [`ReceiveError::Wire`]) on the Zenoh thread that received it, in the order
    /// a peer sent them: no channel and no thread hop between Zenoh and `deliver`, which
    /// therefore must not block. The bridge sends on from there.
    pub fn callback_subscriber<T: Message>(
        &self,
        topic: &Topic,
        deliver: impl Fn(Result<T, ReceiveError>) + Send + Sync + 'static,
    ) -> Result<CallbackSubscriber, PortOpenError> {
        let key = self.key(topic);
        let inner = key.clone();
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .callback(move |sample: Sample| {
                let decoded = wire::decode::<T>(&sample.payload().to_bytes());
                deliver(decoded.map_err(|source| ReceiveError::Wire {
                    key: inner.clone(),
                    from: sender(&sample),
                    source,
                }));
            })
            .wait()
            .map_err(|source| PortOpenError::Zenoh {
                key: key.clone(),
                source,
            })?;
        Ok(CallbackSubscriber {
            key,
            _subscriber: subscriber,
        })
    }
}

impl Transport for ZenohTransport {
    type Publisher<T: Message> = ZenohPublisher<T>;
    type Subscriber<T: Message> = ZenohSubscriber<T>;

    fn publisher<T: Message>(
        &self,
        topic: &Topic,
        _qos: Qos,
    ) -> Result<ZenohPublisher<T>, PortOpenError> {
        let key = self.key(topic);
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|source| PortOpenError::Zenoh {
                key: key.clone(),
                source,
            })?;
        let matching = Arc::new(AtomicBool::new(false));
        let flag = matching.clone();
        publisher
            .matching_listener()
            .callback(move |status| flag.store(status.matching(), Ordering::Relaxed))
            .background()
            .wait()
            .map_err(|source| PortOpenError::Zenoh {
                key: key.clone(),
                source,
            })?;
        if publisher
            .matching_status()
            .wait()
            .is_ok_and(|s| s.matching())
        {
            matching.store(true, Ordering::Relaxed);
        }
        Ok(ZenohPublisher {
            key,
            publisher,
            signature: self.config.name.as_ref().map(|n| n.as_bytes().to_vec()),
            matching,
            _type: std::marker::PhantomData,
        })
    }

    fn subscriber<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
    ) -> Result<ZenohSubscriber<T>, PortOpenError> {
        let key = self.key(topic);
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .with(FifoChannel::new(qos.buffer.max(1)))
            .wait()
            .map_err(|source| PortOpenError::Zenoh {
                key: key.clone(),
                source,
            })?;
        Ok(ZenohSubscriber {
            key,
            subscriber,
            _type: std::marker::PhantomData,
        })
    }
}

impl<T: Message> Sender<T> for ZenohPublisher<T> {
    /// Zenoh does not count the subscribers a message reaches: this returns 1 when a subscriber
    /// matches the key expression (on this host or another) as Zenoh's matching listener last
    /// reported it, else 0.
    fn send(&self, message: &T) -> Result<usize, SendError> {
        let put = self.publisher.put(wire::encode(message));
        let put = match &self.signature {
            Some(name) => put.attachment(name.clone()),
            None => put,
        };
        put.wait().map_err(|source| SendError::Zenoh {
            key: self.key.clone(),
            source,
        })?;
        Ok(usize::from(self.matching.load(Ordering::Relaxed)))
    }
}

impl<T: Message> Receiver<T> for ZenohSubscriber<T> {
    fn try_recv(&self) -> Result<Option<T>, ReceiveError> {
        let sample = self
            .subscriber
            .try_recv()
            .map_err(|source| ReceiveError::Zenoh {
                key: self.key.clone(),
                source,
            })?;
        self.decode(sample)
    }

    fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, ReceiveError> {
        let sample =
            self.subscriber
                .recv_timeout(timeout)
                .map_err(|source| ReceiveError::Zenoh {
                    key: self.key.clone(),
                    source,
                })?;
        self.decode(sample)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_credentials_are_refused_naming_the_missing_half() {
        let c = ZenohConfig {
            user: Some("a".into()),
            ..ZenohConfig::default()
        };
        let err = c.to_zenoh().expect_err("user without password");
        assert!(err.to_string().contains("without a password"), "{err}");
    }

    #[test]
    fn a_bad_endpoint_is_refused_naming_the_key() {
        let c = ZenohConfig {
            listen: vec!["nonsense".into()],
            ..ZenohConfig::default()
        };
        let err = c.to_zenoh().expect_err("not an endpoint");
        assert!(err.to_string().contains("listen/endpoints"), "{err}");
    }

    #[test]
    fn a_dictionary_line_without_a_colon_is_refused_naming_the_line() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("dict");
        std::fs::write(&path, "a:b\n\nbroken\n").expect("write");
        let c = ZenohConfig {
            dictionary_file: Some(path),
            ..ZenohConfig::default()
        };
        let err = c.to_zenoh().expect_err("line 3 is broken");
        assert!(err.to_string().contains("line 3"), "{err}");
    }

    #[test]
    fn tls_files_are_checked_and_every_endpoint_must_match_them() {
        let dir = tempfile::tempdir().expect("temp dir");
        let pem = |name: &str, label: &str| {
            let path = dir.path().join(name);
            std::fs::write(
                &path,
                format!("-----BEGIN {label}-----\nAAAA\n-----END {label}-----\n"),
            )
            .expect("write");
            path
        };
        let files = TlsFiles {
            ca: pem("ca.pem", "CERTIFICATE"),
            certificate: pem("me.pem", "CERTIFICATE"),
            private_key: pem("me.key", "PRIVATE KEY"),
        };
        let config = ZenohConfig {
            listen: vec!["quic/127.0.0.1:7447".into()],
            tls: Some(files.clone()),
            ..ZenohConfig::default()
        }
        .to_zenoh()
        .expect("valid");
        assert_eq!(
            config
                .get_json("transport/link/tls/enable_mtls")
                .ok()
                .as_deref(),
            Some("true")
        );
        let err = ZenohConfig {
            connect: vec!["tcp/127.0.0.1:7447".into()],
            tls: Some(files.clone()),
            ..ZenohConfig::default()
        }
        .to_zenoh()
        .expect_err("tcp with TLS files");
        assert!(err.to_string().contains("tcp/127.0.0.1:7447"), "{err}");
        let err = ZenohConfig {
            listen: vec!["quic/127.0.0.1:7447".into()],
            ..ZenohConfig::default()
        }
        .to_zenoh()
        .expect_err("quic without files");
        assert!(err.to_string().contains("TLS files"), "{err}");
        let missing = TlsFiles {
            private_key: dir.path().join("gone.key"),
            ..files
        };
        let err = ZenohConfig {
            tls: Some(missing),
            ..ZenohConfig::default()
        }
        .to_zenoh()
        .expect_err("no key file");
        assert!(
            err.to_string().contains("private_key") && err.to_string().contains("gone.key"),
            "{err}"
        );
    }

    #[test]
    fn the_lease_is_zenohs_default_unless_given_and_is_checked() {
        let default = ZenohConfig::default().to_zenoh().expect("valid");
        assert_eq!(
            default.get_json("transport/link/tx/lease").ok().as_deref(),
            Some("10000")
        );
        let short = ZenohConfig {
            lease_ms: Some(1500),
            ..ZenohConfig::default()
        };
        assert_eq!(
            short
                .to_zenoh()
                .expect("valid")
                .get_json("transport/link/tx/lease")
                .ok()
                .as_deref(),
            Some("1500")
        );
        for ms in [0, 199, 3_600_001] {
            let err = ZenohConfig {
                lease_ms: Some(ms),
                ..ZenohConfig::default()
            }
            .to_zenoh()
            .expect_err("out of range");
            assert!(err.to_string().contains(&format!("lease {ms} ms")), "{err}");
        }
    }

    #[test]
    fn multicast_scouting_is_off_unless_asked_for() {
        let off = ZenohConfig::default().to_zenoh().expect("valid");
        let on = ZenohConfig {
            multicast: true,
            ..ZenohConfig::default()
        }
        .to_zenoh()
        .expect("valid");
        assert_eq!(
            off.get_json("scouting/multicast/enabled").ok().as_deref(),
            Some("false")
        );
        assert_eq!(
            on.get_json("scouting/multicast/enabled").ok().as_deref(),
            Some("true")
        );
    }

    #[test]
    fn a_message_crosses_two_sessions_on_loopback_and_a_wrong_type_is_refused() {
        let run = RunId::unique("zenoh-unit");
        let (a, b) = two_sessions(&run);
        let qos = Qos {
            max_publishers: 1,
            max_subscribers: 1,
            max_nodes: 2,
            buffer: 64,
        };
        let topic = Topic::new("test/counter").expect("valid");
        let sub = b.subscriber::<u64>(&topic, qos).expect("subscriber");
        // `wrong` is read only at the end, so it must hold every message sent: a full FIFO
        // blocks the session's delivery to `sub` as well (under load the first loop below may
        // send 1 up to 400 times; with a buffer of 64 that stalled the test in CI).
        let hold_all = Qos {
            buffer: 1024,
            ..qos
        };
        let wrong = b.subscriber::<u32>(&topic, hold_all).expect("subscriber");
        let publisher = a.publisher::<u64>(&topic, qos).expect("publisher");
        // The subscription travels to `a` asynchronously: send until the first one arrives.
        let deadline = Instant::now() + Duration::from_secs(20);
        let first = loop {
            publisher.send(&1).expect("send");
            if let Some(v) = sub.recv_timeout(Duration::from_millis(50)).expect("recv") {
                break v;
            }
            assert!(Instant::now() < deadline, "no message within 20 s");
        };
        assert_eq!(first, 1);
        for v in 2..=50u64 {
            publisher.send(&v).expect("send");
        }
        let mut last = 1;
        while last < 50 {
            match sub.recv_timeout(Duration::from_secs(10)).expect("recv") {
                Some(1) => {}
                Some(v) => {
                    assert_eq!(v, last + 1, "reliable and in order");
                    last = v;
                }
                None => panic!("message {} did not arrive", last + 1),
            }
        }
        let err = wrong
            .recv_timeout(Duration::from_secs(10))
            .expect_err("a u64 is not a u32");
        assert!(
            matches!(
                &err,
                ReceiveError::Wire {
                    source: wire::WireError::Type { .. },
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains(&a.key(&topic)), "{err}");
        assert!(
            err.to_string().contains("from \"host test-a\""),
            "the error names the sending session: {err}"
        );
    }

    use iceoryx2::prelude::ZeroCopySend;

    /// A message whose type has an enum and a bool: what a forged or corrupt message can break.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
    #[type_name("zenoh-test/Tagged")]
    struct Tagged {
        kind: Kind,
        flag: bool,
        value: u32,
    }

    #[repr(C)]
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
    #[type_name("zenoh-test/Kind")]
    enum Kind {
        A = 0,
        B = 1,
    }

    impl Message for Tagged {}

    #[test]
    fn a_forged_message_across_a_real_link_is_a_wire_error_naming_the_topic_and_sender_and_the_next_one_arrives()
     {
        let run = RunId::unique("zenoh-forged");
        let (a, b) = two_sessions(&run);
        let qos = Qos {
            max_publishers: 1,
            max_subscribers: 1,
            max_nodes: 2,
            buffer: 1024,
        };
        let topic = Topic::new("test/tagged").expect("valid");
        let sub = b.subscriber::<Tagged>(&topic, qos).expect("subscriber");
        let publisher = a.publisher::<Tagged>(&topic, qos).expect("publisher");
        let good = |value| Tagged {
            kind: Kind::B,
            flag: true,
            value,
        };
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            publisher.send(&good(0)).expect("send");
            if sub
                .recv_timeout(Duration::from_millis(50))
                .expect("recv")
                .is_some()
            {
                break;
            }
            assert!(Instant::now() < deadline, "no message within 20 s");
        }
        // Drain the repeats of the first message.
        while sub
            .recv_timeout(Duration::from_millis(200))
            .expect("recv")
            .is_some()
        {}
        // A valid header in front of a discriminant `Kind` does not have, then a `bool` of 2.
        let key = a.key(&topic);
        let mut bad_kind = wire::encode(&good(1));
        bad_kind[wire::HEADER_LEN..wire::HEADER_LEN + 4].copy_from_slice(&7u32.to_ne_bytes());
        let mut bad_flag = wire::encode(&good(2));
        bad_flag[wire::HEADER_LEN + 4] = 2;
        // One signed as another host would be, one unsigned (a raw put).
        for (bytes, from) in [
            (bad_kind, "from \"host forger\""),
            (bad_flag, "from an unsigned sender"),
        ] {
            let put = a.session().put(&key, bytes);
            let put = if from.contains("forger") {
                put.attachment("host forger")
            } else {
                put
            };
            put.wait().expect("put");
            let err = sub
                .recv_timeout(Duration::from_secs(10))
                .expect_err("a forged message is an error");
            assert!(
                matches!(
                    &err,
                    ReceiveError::Wire {
                        source: wire::WireError::Invalid { .. },
                        ..
                    }
                ),
                "{err}"
            );
            assert!(err.to_string().contains(&key), "{err}");
            assert!(err.to_string().contains(from), "names the sender: {err}");
        }
        // The receiver goes on: the next valid message arrives whole.
        let next_one = Tagged {
            kind: Kind::A,
            flag: false,
            value: 3,
        };
        publisher.send(&next_one).expect("send");
        let next = sub
            .recv_timeout(Duration::from_secs(10))
            .expect("recv")
            .expect("the next message arrives");
        assert_eq!(next, next_one);
    }

    /// Two sessions of `run` on loopback, `a` listening and `b` connected to it.
    fn two_sessions(run: &RunId) -> (ZenohTransport, ZenohTransport) {
        let port = free_port();
        let listen = ZenohConfig {
            listen: vec![format!("tcp/127.0.0.1:{port}")],
            name: Some("host test-a".to_owned()),
            ..ZenohConfig::default()
        };
        let connect = ZenohConfig {
            connect: vec![format!("tcp/127.0.0.1:{port}")],
            ..ZenohConfig::default()
        };
        let a = ZenohTransport::open(run, &listen).expect("listening session");
        let b = ZenohTransport::open(run, &connect).expect("connecting session");
        b.wait_for_peers(1, Duration::from_secs(20))
            .expect("the sessions connect");
        (a, b)
    }

    fn free_port() -> u16 {
        std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("a free port")
    }
}
