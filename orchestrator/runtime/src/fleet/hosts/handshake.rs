//! Refused Zenoh handshakes. Zenoh retries a configured endpoint in the background and says
//! why a link did not come up only in its log: a host that refuses this launch's credential
//! answers the handshake with a close message, and a TLS peer that refuses its certificate
//! fails the QUIC handshake. [`HandshakeWatch`], a `tracing` layer the `swarm` binary installs,
//! reads those events, so that a launch reports a refused credential or certificate at once
//! instead of waiting out its start-up timeout as for a host that is not there.

use std::sync::Mutex;
use tracing::field::{Field, Visit};
use tracing_subscriber::layer::{Context, Layer};

/// What a peer refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// The peer closed the link in response to this session's handshake (`OpenSyn`): with
    /// user/password authentication, it refused the credential.
    Credential,
    /// The TLS handshake failed on a certificate (this side's or the peer's).
    Certificate(String),
}

static REFUSED: Mutex<Vec<(String, Refusal)>> = Mutex::new(Vec::new());

/// The `tracing` layer that records refused handshakes (by the endpoint refused).
#[derive(Debug, Clone, Copy, Default)]
pub struct HandshakeWatch;

struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }

    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_owned();
        }
    }
}

/// The destination endpoint a zenoh link message names (`dst: tcp/10.0.0.2:7447`).
fn destination(message: &str) -> Option<String> {
    let rest = &message[message.find("dst: ")? + 5..];
    let end = rest.find([',', ' ', '}']).unwrap_or(rest.len());
    Some(rest[..end].to_owned())
}

/// What a zenoh log message says was refused, if anything, and where.
pub fn classify(message: &str) -> Option<(String, Refusal)> {
    if message.contains("Received a close message") && message.contains("OpenSyn") {
        return Some((destination(message)?, Refusal::Credential));
    }
    // zenoh's connection orchestrator: "Unable to connect to configured peer ENDPOINT! WHY".
    let rest = message
        .split_once("Unable to connect to configured peer ")?
        .1;
    let (endpoint, why) = rest.split_once('!')?;
    let lower = why.to_ascii_lowercase();
    if lower.contains("certificate") || lower.contains("unknownca") || lower.contains("alert") {
        let reason = why
            .split(" at /")
            .next()
            .unwrap_or(why)
            .rsplit(": ")
            .next()
            .unwrap_or("certificate refused")
            .trim()
            .to_owned();
        return Some((endpoint.trim().to_owned(), Refusal::Certificate(reason)));
    }
    None
}

impl<S: tracing::Subscriber> Layer<S> for HandshakeWatch {
    fn on_event(&self, event: &tracing::Event<'_>, _: Context<'_, S>) {
        if !event.metadata().target().starts_with("zenoh") {
            return;
        }
        let mut m = Message(String::new());
        event.record(&mut m);
        if let Some(found) = classify(&m.0)
            && let Ok(mut r) = REFUSED.lock()
            && !r.contains(&found)
        {
            r.push(found);
        }
    }
}

/// Why `endpoint` refused this process's handshake so far, if it did.
pub fn refused(endpoint: &str) -> Option<Refusal> {
    let r = REFUSED.lock().ok()?;
    r.iter()
        .find(|(e, _)| e == endpoint)
        .map(|(_, why)| why.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_close_in_response_to_the_handshake_is_a_refused_credential_at_its_endpoint() {
        let m = "Received a close message (reason GENERIC) in response to an OpenSyn on: \
                 TransportLinkUnicast { link: Link { src: tcp/127.0.0.1:46230, dst: \
                 tcp/127.0.0.1:17447, mtu: 6548 } }";
        assert_eq!(
            classify(m),
            Some(("tcp/127.0.0.1:17447".to_owned(), Refusal::Credential))
        );
        assert_eq!(
            classify("Unable to connect to tcp/10.0.0.9:7447: Connection refused"),
            None
        );
    }

    #[test]
    fn a_failed_tls_handshake_on_a_certificate_is_a_refused_certificate_at_its_endpoint() {
        let m = "Unable to connect to configured peer quic/127.0.0.1:17448! Cannot create a new \
                 QUIC client on 127.0.0.1:17448: Bad certificate/key: invalid peer certificate: \
                 UnknownIssuer at /root/.cargo/registry/src/x.rs:1.";
        assert_eq!(
            classify(m),
            Some((
                "quic/127.0.0.1:17448".to_owned(),
                Refusal::Certificate("UnknownIssuer".to_owned())
            ))
        );
        assert_eq!(
            classify("Unable to connect to configured peer tcp/10.0.0.9:7447! Connection refused"),
            None
        );
    }
}
