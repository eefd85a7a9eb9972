//! Every message type that crosses hosts, decoded from arbitrary bytes behind a valid header
//! (what a corrupt or forged message from the network is): a value or a typed error, never a
//! panic or an invalid value; and every valid value's bytes decode to that value.

use broker_free_ipc::Message;
use broker_free_ipc::zenoh::wire::{self, WireError};
use proptest::prelude::*;
use swarm_protocol::agent_to_agent::{FeatureChunk, GossipExchange};
use swarm_protocol::agent_to_orchestrator::{Hello, RoundReport};
use swarm_protocol::gossip::{AsyncReport, PeerMessage};
use swarm_protocol::orchestrator_to_agent::Command;

/// Decodes `body` behind `T`'s header: a value or `Length` / `Invalid`, never another error and
/// never a panic. Returns whether a value came out.
fn decode_any<T: Message>(body: &[u8]) -> Result<bool, TestCaseError> {
    let mut bytes = wire::header_for::<T>().to_vec();
    bytes.extend_from_slice(body);
    match wire::decode::<T>(&bytes) {
        Ok(v) => {
            // A value that came out is a valid `T`: encoding it again decodes to it again.
            let again = wire::decode::<T>(&wire::encode(&v));
            prop_assert!(again.is_ok(), "{:?} does not decode again", v);
            prop_assert_eq!(body.len(), size_of::<T>());
            Ok(true)
        }
        Err(WireError::Length { .. }) => {
            prop_assert_ne!(body.len(), size_of::<T>());
            Ok(false)
        }
        Err(WireError::Invalid { .. }) => {
            prop_assert_eq!(body.len(), size_of::<T>());
            Ok(false)
        }
        Err(e) => Err(TestCaseError::fail(format!("unexpected {e}"))),
    }
}

/// A body of `T`'s size from `seed` bytes (repeated), so most cases reach the value checks.
fn sized<T>(seed: &[u8]) -> Vec<u8> {
    (0..size_of::<T>()).map(|i| seed[i % seed.len()]).collect()
}

macro_rules! fuzz {
    ($($name:ident: $t:ty),* $(,)?) => {
        proptest! {
            #![proptest_config(ProptestConfig::with_cases(256))]
            $(
                #[test]
                fn $name(seed in proptest::collection::vec(any::<u8>(), 1..64), cut in 0usize..8) {
                    let body = sized::<$t>(&seed);
                    decode_any::<$t>(&body)?;
                    // Cut short, or one byte long: refused by length.
                    let short = &body[..body.len().saturating_sub(cut + 1)];
                    prop_assert!(!decode_any::<$t>(short)?);
                    let mut long = body.clone();
                    long.push(0);
                    prop_assert!(!decode_any::<$t>(&long)?);
                }
            )*
        }
    };
}

fuzz! {
    command_bytes_never_become_an_invalid_command: Command,
    round_report_bytes_never_become_an_invalid_report: RoundReport,
    hello_bytes_never_become_an_invalid_hello: Hello,
    gossip_exchange_bytes_never_become_an_invalid_exchange: GossipExchange,
    feature_chunk_bytes_never_become_an_invalid_chunk: FeatureChunk,
    peer_message_bytes_never_become_an_invalid_peer_message: PeerMessage,
    async_report_bytes_never_become_an_invalid_async_report: AsyncReport,
}

#[test]
fn all_ones_is_refused_for_every_message_type_with_an_enum() {
    // 0xFF.. is no discriminant of any of these enums.
    for (name, invalid) in [
        (
            "Command",
            !decode_any::<Command>(&[0xFF; size_of::<Command>()]).unwrap_or(true),
        ),
        (
            "RoundReport",
            !decode_any::<RoundReport>(&[0xFF; size_of::<RoundReport>()]).unwrap_or(true),
        ),
        (
            "PeerMessage",
            !decode_any::<PeerMessage>(&[0xFF; size_of::<PeerMessage>()]).unwrap_or(true),
        ),
        (
            "AsyncReport",
            !decode_any::<AsyncReport>(&[0xFF; size_of::<AsyncReport>()]).unwrap_or(true),
        ),
    ] {
        assert!(invalid, "{name}: all-ones bytes decoded to a value");
    }
}
