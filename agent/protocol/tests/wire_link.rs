//! A malformed message of every type that crosses hosts, put on a real Zenoh link (two sessions
//! on loopback): the receiver reports it as `ReceiveError::Wire` naming the key and the sending
//! session, and goes on: the next valid message of the same type arrives whole.

use broker_free_ipc::zenoh::wire;
use broker_free_ipc::zenoh::{ZenohConfig, ZenohTransport};
use broker_free_ipc::{Message, Qos, ReceiveError, Receiver, RunId, Sender, Topic, Transport};
use std::time::{Duration, Instant};
use swarm_protocol::agent_to_agent::{FeatureChunk, GossipExchange};
use swarm_protocol::agent_to_orchestrator::{Hello, RoundReport};
use swarm_protocol::gossip::{AsyncReport, PeerMessage};
use swarm_protocol::orchestrator_to_agent::Command;
use zenoh::Wait;

const QOS: Qos = Qos {
    max_publishers: 1,
    max_subscribers: 1,
    max_nodes: 2,
    buffer: 1024,
};

/// A hang detector, not a speed assertion.
const LIMIT: Duration = Duration::from_secs(20);

/// Two sessions of `run` on loopback: `a` listens and signs as `host sender`, `b` connects.
fn two_sessions(run: &RunId) -> (ZenohTransport, ZenohTransport) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port");
    let a = ZenohTransport::open(
        run,
        &ZenohConfig {
            listen: vec![format!("tcp/127.0.0.1:{port}")],
            name: Some("host sender".to_owned()),
            ..ZenohConfig::default()
        },
    )
    .expect("listening session");
    let b = ZenohTransport::open(
        run,
        &ZenohConfig {
            connect: vec![format!("tcp/127.0.0.1:{port}")],
            ..ZenohConfig::default()
        },
    )
    .expect("connecting session");
    b.wait_for_peers(1, LIMIT).expect("the sessions connect");
    (a, b)
}

/// A valid `T`: the first body of `T`'s size, from a few byte patterns, that decodes.
fn valid<T: Message>() -> T {
    for fill in [0u8, 1, 2] {
        let mut bytes = wire::header_for::<T>().to_vec();
        bytes.extend(std::iter::repeat_n(fill, size_of::<T>()));
        if let Ok(v) = wire::decode::<T>(&bytes) {
            return v;
        }
    }
    panic!("no valid {} from the patterns", std::any::type_name::<T>())
}

/// Sends `T`'s malformed `body` (behind `T`'s header) from `a` to a subscriber on `b`: the
/// subscriber reports it naming the key and the sender, then receives the next valid message.
fn malformed_is_reported_and_the_next_arrives<T: Message>(topic: &str, body: Vec<u8>) {
    let run = RunId::unique("wire-link");
    let (a, b) = two_sessions(&run);
    let topic = Topic::new(topic).expect("topic");
    let sub = b.subscriber::<T>(&topic, QOS).expect("subscriber");
    let publisher = a.publisher::<T>(&topic, QOS).expect("publisher");
    let good = valid::<T>();
    let same = |x: &T| wire::encode(x) == wire::encode(&good);
    // The link carries this type: a valid message arrives (resent until the subscription is
    // known to the publisher's side), then the repeats are drained.
    let deadline = Instant::now() + LIMIT;
    loop {
        publisher.send(&good).expect("send");
        if sub
            .recv_timeout(Duration::from_millis(50))
            .expect("recv")
            .is_some()
        {
            break;
        }
        assert!(Instant::now() < deadline, "no message within {LIMIT:?}");
    }
    while sub
        .recv_timeout(Duration::from_millis(200))
        .expect("recv")
        .is_some()
    {}
    let key = a.key(&topic);
    let mut bytes = wire::header_for::<T>().to_vec();
    bytes.extend_from_slice(&body);
    a.session()
        .put(&key, bytes)
        .attachment("host sender")
        .wait()
        .expect("put");
    let err = sub
        .recv_timeout(LIMIT)
        .expect_err("a malformed message is an error");
    assert!(matches!(err, ReceiveError::Wire { .. }), "{err}");
    let text = err.to_string();
    assert!(
        text.contains(&key) && text.contains("from \"host sender\""),
        "names the key and the sender: {text}"
    );
    publisher.send(&good).expect("send");
    let next = sub
        .recv_timeout(LIMIT)
        .expect("recv")
        .expect("the next valid message arrives");
    assert!(same(&next), "the next message arrived whole");
}

/// Bytes no value of a type with an enum has (0xFF.. is no discriminant of its enums).
fn all_ones<T>() -> Vec<u8> {
    vec![0xFF; size_of::<T>()]
}

/// A body one byte short of `T`'s size (a cut message).
fn cut<T>() -> Vec<u8> {
    vec![0; size_of::<T>() - 1]
}

#[test]
fn a_malformed_command_is_reported_and_the_next_arrives() {
    malformed_is_reported_and_the_next_arrives::<Command>("fuzz/command", all_ones::<Command>());
}

#[test]
fn a_malformed_round_report_is_reported_and_the_next_arrives() {
    malformed_is_reported_and_the_next_arrives::<RoundReport>(
        "fuzz/report",
        all_ones::<RoundReport>(),
    );
}

#[test]
fn a_malformed_peer_message_is_reported_and_the_next_arrives() {
    malformed_is_reported_and_the_next_arrives::<PeerMessage>(
        "fuzz/peer",
        all_ones::<PeerMessage>(),
    );
}

#[test]
fn a_malformed_async_report_is_reported_and_the_next_arrives() {
    malformed_is_reported_and_the_next_arrives::<AsyncReport>(
        "fuzz/async",
        all_ones::<AsyncReport>(),
    );
}

#[test]
fn a_cut_hello_is_reported_and_the_next_arrives() {
    malformed_is_reported_and_the_next_arrives::<Hello>("fuzz/hello", cut::<Hello>());
}

#[test]
fn a_cut_gossip_exchange_is_reported_and_the_next_arrives() {
    malformed_is_reported_and_the_next_arrives::<GossipExchange>(
        "fuzz/exchange",
        cut::<GossipExchange>(),
    );
}

#[test]
fn a_cut_feature_chunk_is_reported_and_the_next_arrives() {
    malformed_is_reported_and_the_next_arrives::<FeatureChunk>("fuzz/chunk", cut::<FeatureChunk>());
}
