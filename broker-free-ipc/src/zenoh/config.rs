//! How a [`ZenohTransport`](super::ZenohTransport) reaches the other hosts: [`ZenohConfig`],
//! its checks and its translation into a `zenoh::Config`.

use std::path::PathBuf;

/// How a [`ZenohTransport`] reaches the other hosts. Turned into a `zenoh::Config` by
/// [`ZenohConfig::to_zenoh`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ZenohConfig {
    /// Endpoints to listen on, e.g. `tcp/10.213.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints of other hosts to connect to (retried in the background until they answer).
    pub connect: Vec<String>,
    /// The user this session authenticates as (needs [`ZenohConfig::password`]).
    pub user: Option<String>,
    /// The password of [`ZenohConfig::user`].
    pub password: Option<String>,
    /// The `user:password` lines (one a line) a peer must present one of; without it this
    /// session accepts any peer.
    pub dictionary_file: Option<PathBuf>,
    /// Find peers by UDP multicast scouting too (off: only the endpoints above).
    pub multicast: bool,
    /// The link lease this session announces, in milliseconds: a peer that hears nothing from
    /// it for this long (keep-alives go out four times a lease) drops the link and its
    /// liveliness tokens. `None`: Zenoh's default, 10,000 ms. Shorter notices a cut link
    /// sooner; too short drops a link whose process is starved of CPU for a moment.
    pub lease_ms: Option<u64>,
    /// Encrypted links: every endpoint is `quic/ADDRESS:PORT` (QUIC, whose TLS 1.3 encrypts
    /// the link), with mutual certificates; `None`: plain TCP, not encrypted. Zenoh's `tls/`
    /// link is not offered: zenoh 1.10's TLS link reads and writes one rustls connection from
    /// two threads at once (eclipse-zenoh/zenoh#2557), and here it broke a link in 5 of 10
    /// two-host runs ("TX task failed: handshake not complete").
    pub tls: Option<TlsFiles>,
    /// The name this session signs every message it publishes with (a Zenoh attachment), e.g.
    /// `host drone-a` or `launch`: a receiver that refuses a message quotes it
    /// ([`ReceiveError::Wire`](crate::ReceiveError::Wire)'s `from`). `None`: unsigned.
    pub name: Option<String>,
}

/// The PEM files of a session's encrypted (QUIC) links. Every link is encrypted by TLS 1.3,
/// and both ends must show a certificate that the deployment's certificate authority signed
/// (mutual TLS): a listener refuses a peer without one, and a connecting side refuses a
/// listener whose certificate does not name the address it connected to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    /// The certificate authority's certificate, which both ends' certificates must chain to.
    pub ca: PathBuf,
    /// This session's certificate (for a listener: with the host's address or name in it).
    pub certificate: PathBuf,
    /// This certificate's private key.
    pub private_key: PathBuf,
}

impl TlsFiles {
    /// Checks that each file is readable and holds a PEM block of the expected kind, so a wrong
    /// path is named before Zenoh opens (it says only that the TLS configuration failed).
    pub fn check(&self) -> Result<(), ZenohConfigError> {
        for (what, path, label) in [
            ("ca", &self.ca, "CERTIFICATE"),
            ("certificate", &self.certificate, "CERTIFICATE"),
            ("private_key", &self.private_key, "PRIVATE KEY"),
        ] {
            let bad = |reason: String| ZenohConfigError::Tls {
                what,
                path: path.clone(),
                reason,
            };
            let text =
                std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read it: {e}")))?;
            let begins = text.lines().any(|l| {
                let l = l.trim();
                l.starts_with("-----BEGIN ") && l.ends_with(&format!("{label}-----"))
            });
            if !begins {
                return Err(bad(format!(
                    "no PEM block `-----BEGIN ...{label}-----` in it"
                )));
            }
        }
        Ok(())
    }
}

/// The shortest and longest [`ZenohConfig::lease_ms`] accepted.
pub const LEASE_MS: std::ops::RangeInclusive<u64> = 200..=3_600_000;

/// A [`ZenohConfig`] cannot be turned into a Zenoh configuration.
#[derive(Debug, thiserror::Error)]
pub enum ZenohConfigError {
    /// A user without a password, or a password without a user.
    #[error("zenoh credentials: a {given} is given without a {missing}; give both or neither")]
    HalfCredential {
        /// The half that is given (`user` or `password`).
        given: &'static str,
        /// The half that is missing.
        missing: &'static str,
    },
    /// The dictionary file cannot be read or has a line that is not `user:password`.
    #[error("zenoh dictionary file {path}: {reason}")]
    Dictionary {
        /// The file as given.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A TLS file is unreadable or not PEM of the expected kind.
    #[error("zenoh TLS {what} file {path}: {reason}")]
    Tls {
        /// Which file (`ca`, `certificate`, `private_key`).
        what: &'static str,
        /// The file as given.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An endpoint whose protocol does not match the session's TLS setting.
    #[error("zenoh endpoint {endpoint:?}: {expected}")]
    Endpoint {
        /// The endpoint.
        endpoint: String,
        /// What was expected of it.
        expected: &'static str,
    },
    /// A lease outside [`LEASE_MS`].
    #[error(
        "zenoh lease {ms} ms: expected {} to {} ms (a link silent that long is dropped)",
        LEASE_MS.start(),
        LEASE_MS.end()
    )]
    Lease {
        /// The lease given.
        ms: u64,
    },
    /// Zenoh refused a value (e.g. an endpoint it cannot parse).
    #[error("zenoh config key {key:?} = {value}: {source}")]
    Value {
        /// The configuration key, e.g. `listen/endpoints`.
        key: &'static str,
        /// The JSON value given to it.
        value: String,
        /// Zenoh's reason.
        #[source]
        source: ::zenoh::Error,
    },
}

/// A JSON string literal (the values here are endpoints, users, passwords and paths).
fn json_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn json_list(items: &[String]) -> String {
    let parts: Vec<String> = items.iter().map(|s| json_string(s)).collect();
    format!("[{}]", parts.join(","))
}

impl ZenohConfig {
    /// The Zenoh configuration: peer mode, the endpoints as given, multicast scouting as
    /// [`ZenohConfig::multicast`] says, user/password authentication when credentials are
    /// given, mutual TLS when [`ZenohConfig::tls`] is, no timestamps.
    pub fn to_zenoh(&self) -> Result<::zenoh::Config, ZenohConfigError> {
        match (&self.user, &self.password) {
            (Some(_), None) => {
                return Err(ZenohConfigError::HalfCredential {
                    given: "user",
                    missing: "password",
                });
            }
            (None, Some(_)) => {
                return Err(ZenohConfigError::HalfCredential {
                    given: "password",
                    missing: "user",
                });
            }
            _ => {}
        }
        if let Some(path) = &self.dictionary_file {
            check_dictionary(path)?;
        }
        if let Some(tls) = &self.tls {
            tls.check()?;
        }
        for e in self.listen.iter().chain(&self.connect) {
            match (&self.tls, e.starts_with("quic/")) {
                (Some(_), false) => {
                    return Err(ZenohConfigError::Endpoint {
                        endpoint: e.clone(),
                        expected: "a `quic/ADDRESS:PORT` endpoint: with TLS files every link is QUIC (TLS 1.3)",
                    });
                }
                (None, true) => {
                    return Err(ZenohConfigError::Endpoint {
                        endpoint: e.clone(),
                        expected: "TLS files (CA, certificate, private key) for a `quic/` endpoint",
                    });
                }
                _ => {}
            }
        }
        if let Some(ms) = self.lease_ms
            && !LEASE_MS.contains(&ms)
        {
            return Err(ZenohConfigError::Lease { ms });
        }
        let mut config = ::zenoh::Config::default();
        let mut set = |key: &'static str, value: String| {
            config
                .insert_json5(key, &value)
                .map_err(|source| ZenohConfigError::Value { key, value, source })
        };
        set("mode", json_string("peer"))?;
        set("listen/endpoints", json_list(&self.listen))?;
        set("connect/endpoints", json_list(&self.connect))?;
        set("scouting/multicast/enabled", self.multicast.to_string())?;
        set("timestamping/enabled", "false".into())?;
        if let Some(ms) = self.lease_ms {
            set("transport/link/tx/lease", ms.to_string())?;
        }
        if let (Some(user), Some(password)) = (&self.user, &self.password) {
            set("transport/auth/usrpwd/user", json_string(user))?;
            set("transport/auth/usrpwd/password", json_string(password))?;
        }
        if let Some(path) = &self.dictionary_file {
            set(
                "transport/auth/usrpwd/dictionary_file",
                json_string(&path.to_string_lossy()),
            )?;
        }
        if let Some(tls) = &self.tls {
            let path = |p: &PathBuf| json_string(&p.to_string_lossy());
            set("transport/link/tls/root_ca_certificate", path(&tls.ca))?;
            set(
                "transport/link/tls/listen_certificate",
                path(&tls.certificate),
            )?;
            set(
                "transport/link/tls/listen_private_key",
                path(&tls.private_key),
            )?;
            set(
                "transport/link/tls/connect_certificate",
                path(&tls.certificate),
            )?;
            set(
                "transport/link/tls/connect_private_key",
                path(&tls.private_key),
            )?;
            set("transport/link/tls/enable_mtls", "true".into())?;
        }
        Ok(config)
    }
}

/// Zenoh reads the dictionary only when the session opens and then says "invalid format";
/// this names the file and the line first.
fn check_dictionary(path: &std::path::Path) -> Result<(), ZenohConfigError> {
    let bad = |reason: String| ZenohConfigError::Dictionary {
        path: path.to_owned(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read it: {e}")))?;
    let mut entries = 0;
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        match line.split_once(':') {
            Some((u, p)) if !u.trim().is_empty() && !p.trim().is_empty() => entries += 1,
            _ => {
                return Err(bad(format!(
                    "line {} is not `user:password` with both parts non-empty",
                    i + 1
                )));
            }
        }
    }
    if entries == 0 {
        return Err(bad("no `user:password` line".into()));
    }
    Ok(())
}
