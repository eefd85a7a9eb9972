//! The hosts file of a launch over several hosts (`swarm launch --hosts HOSTS.toml`): which
//! host runs which agents, at which endpoint, with which credential, Zenoh lease and TLS files.
//! [`read_hosts`] validates it; every error names the file, the key, the value and what was
//! expected.
//!
//! ```toml
//! [auth]
//! user = "swarm"
//! password_file = "swarm-password"   # or: password = "..."
//!
//! [zenoh]
//! lease_ms = 2000                     # optional: a cut host is lost after 2 s (default 10 s)
//!
//! [[hosts]]
//! name = "a"
//! endpoint = "tcp/10.0.0.1:7447"
//! agents = [0, 1, 2, 3, 4]            # optional: by default contiguous blocks
//! ```

use broker_free_ipc::zenoh::TlsFiles;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The hosts file, validated.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HostsPlan {
    /// The file it was read from.
    pub path: PathBuf,
    /// The hosts, each with its agents.
    pub hosts: Vec<HostSpec>,
    /// The deployment's credential (`[auth]`).
    pub auth: Option<(String, String)>,
    /// The Zenoh link lease of the launch's session, in ms (`[zenoh] lease_ms`): how soon a
    /// host whose link is cut is counted lost. `None`: Zenoh's 10,000 ms.
    pub lease_ms: Option<u64>,
    /// The launch's TLS files (`[tls]`, paths resolved against the hosts file's folder); every
    /// endpoint is then `quic/`. `None`: plain TCP.
    pub tls: Option<TlsFiles>,
}

/// One host of a [`HostsPlan`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HostSpec {
    /// Its `swarm host --name`.
    pub name: String,
    /// Its `swarm host --listen` endpoint.
    pub endpoint: String,
    /// The agents it runs.
    pub agents: Vec<u32>,
}

/// A hosts file is wrong: names the file, the key, the value and what was expected.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {key} = {value}: expected {expected}")]
pub struct HostsFileError {
    /// The hosts file.
    pub path: PathBuf,
    /// The key, e.g. `hosts[1].endpoint`.
    pub key: String,
    /// The value found.
    pub value: String,
    /// What was expected.
    pub expected: String,
}

#[derive(Debug, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "swarm hosts file")]
struct RawFile {
    /// The deployment's credential: every host and the launch log in with it.
    auth: Option<RawAuth>,
    /// The Zenoh links of the launch.
    zenoh: Option<RawZenoh>,
    /// Mutual TLS (QUIC) on every link: the launch's files; every endpoint is then `quic/...`.
    tls: Option<RawTls>,
    /// The hosts, each running a `swarm host --name NAME --listen ENDPOINT`.
    hosts: Option<Vec<RawHost>>,
}

#[derive(Debug, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct RawTls {
    /// The certificate authority's certificate (PEM), relative to the hosts file's folder.
    ca: Option<PathBuf>,
    /// The launch's certificate (PEM), signed by that authority.
    certificate: Option<PathBuf>,
    /// The launch certificate's private key (PEM).
    private_key: Option<PathBuf>,
}

#[derive(Debug, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct RawZenoh {
    /// How soon a host whose link is cut is counted lost, ms (default: Zenoh's 10,000).
    lease_ms: Option<i64>,
}

#[derive(Debug, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct RawAuth {
    /// The user name.
    user: Option<String>,
    /// The password (or `password_file`).
    password: Option<String>,
    /// A file holding the password, relative to the hosts file's folder.
    password_file: Option<PathBuf>,
}

#[derive(Debug, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct RawHost {
    /// Its `swarm host --name`.
    name: Option<String>,
    /// Its `swarm host --listen` endpoint, e.g. `tcp/10.0.0.1:7447` (`quic/...` with `[tls]`).
    endpoint: Option<String>,
    /// The agents it runs (by default the agents are split in contiguous blocks).
    agents: Option<Vec<i64>>,
}

/// The JSON Schema of the hosts file (`docs/schema/hosts.schema.json`), from the types it is
/// read into.
pub fn hosts_schema() -> serde_json::Value {
    serde_json::to_value(schemars::schema_for!(RawFile)).unwrap_or_default()
}

/// Reads and validates a hosts file for a swarm of `followers` followers (agents `0..=N`).
pub fn read_hosts(path: &Path, followers: u32) -> Result<HostsPlan, HostsFileError> {
    let cx = Context { path };
    let err = |key: &str, value: String, expected: &str| cx.err(key, value, expected);
    let text = std::fs::read_to_string(path).map_err(|e| {
        err(
            "(file)",
            format!("unreadable ({e})"),
            "a readable TOML file",
        )
    })?;
    let raw: RawFile = toml::from_str(&text).map_err(|e| {
        err(
            "(file)",
            e.message().to_owned(),
            "TOML with `[auth]` (user, password or password_file), `[zenoh]` (lease_ms), `[tls]` (ca, certificate, private_key) and `[[hosts]]` (name, endpoint, agents)",
        )
    })?;
    let auth = read_auth(&cx, raw.auth)?;
    let lease_ms = read_lease(&cx, raw.zenoh.and_then(|z| z.lease_ms))?;
    let tls = read_tls(&cx, raw.tls)?;
    let hosts = read_host_list(&cx, raw.hosts.unwrap_or_default(), followers, tls.is_some())?;
    Ok(HostsPlan {
        path: path.to_owned(),
        hosts,
        auth,
        lease_ms,
        tls,
    })
}

/// The hosts file being read: its path names every error, its folder resolves relative paths.
struct Context<'a> {
    path: &'a Path,
}

impl Context<'_> {
    fn err(&self, key: &str, value: String, expected: &str) -> HostsFileError {
        HostsFileError {
            path: self.path.to_owned(),
            key: key.to_owned(),
            value,
            expected: expected.to_owned(),
        }
    }

    fn relative(&self, f: PathBuf) -> PathBuf {
        if f.is_relative() {
            self.path.parent().unwrap_or(Path::new(".")).join(f)
        } else {
            f
        }
    }
}

/// `[auth]`: the user and the password (given, or read from `password_file`).
fn read_auth(
    cx: &Context<'_>,
    raw: Option<RawAuth>,
) -> Result<Option<(String, String)>, HostsFileError> {
    let auth = match raw {
        None => None,
        Some(a) => {
            let user = match a.user {
                Some(u) if !u.is_empty() && !u.contains(':') => u,
                other => {
                    return Err(cx.err(
                        "auth.user",
                        shown(other.as_deref()),
                        "a non-empty user name without `:`",
                    ));
                }
            };
            let password = match (a.password, a.password_file) {
                (Some(p), None) if !p.is_empty() => p,
                (None, Some(f)) => {
                    let f = cx.relative(f);
                    let p = std::fs::read_to_string(&f).map_err(|e| {
                        cx.err(
                            "auth.password_file",
                            format!("{} (unreadable: {e})", f.display()),
                            "a readable file holding the password",
                        )
                    })?;
                    let p = p.trim().to_owned();
                    if p.is_empty() {
                        return Err(cx.err(
                            "auth.password_file",
                            f.display().to_string(),
                            "a file holding a non-empty password",
                        ));
                    }
                    p
                }
                (Some(_), Some(_)) => {
                    return Err(cx.err(
                        "auth",
                        "both password and password_file".into(),
                        "one of password, password_file",
                    ));
                }
                _ => {
                    return Err(cx.err(
                        "auth.password",
                        "missing or empty".into(),
                        "a non-empty password, or password_file",
                    ));
                }
            };
            Some((user, password))
        }
    };
    Ok(auth)
}

/// `[zenoh] lease_ms`.
fn read_lease(cx: &Context<'_>, raw: Option<i64>) -> Result<Option<u64>, HostsFileError> {
    let lease_ms = match raw {
        None => None,
        Some(ms) => {
            let range = broker_free_ipc::zenoh::LEASE_MS;
            match u64::try_from(ms).ok().filter(|ms| range.contains(ms)) {
                Some(ms) => Some(ms),
                None => {
                    return Err(cx.err(
                        "zenoh.lease_ms",
                        ms.to_string(),
                        &format!(
                            "a link lease of {} to {} ms (each `swarm host --lease-ms` the same)",
                            range.start(),
                            range.end()
                        ),
                    ));
                }
            }
        }
    };
    Ok(lease_ms)
}

/// `[tls]`: the three PEM files, each checked.
fn read_tls(cx: &Context<'_>, raw: Option<RawTls>) -> Result<Option<TlsFiles>, HostsFileError> {
    let tls = match raw {
        None => None,
        Some(t) => {
            let file = |key: &str, f: Option<PathBuf>| match f {
                Some(f) if !f.as_os_str().is_empty() => Ok(cx.relative(f)),
                _ => Err(cx.err(
                    &format!("tls.{key}"),
                    "missing".into(),
                    "a PEM file (relative to the hosts file's folder)",
                )),
            };
            let files = TlsFiles {
                ca: file("ca", t.ca)?,
                certificate: file("certificate", t.certificate)?,
                private_key: file("private_key", t.private_key)?,
            };
            if let Err(e) = files.check() {
                let (key, value) = match &e {
                    broker_free_ipc::zenoh::ZenohConfigError::Tls { what, path, .. } => {
                        (format!("tls.{what}"), path.display().to_string())
                    }
                    _ => ("tls".to_owned(), String::new()),
                };
                return Err(cx.err(&key, value, &format!("a readable PEM file ({e})")));
            }
            Some(files)
        }
    };
    Ok(tls)
}

/// `[[hosts]]`: every host with its agents, each agent on exactly one host.
fn read_host_list(
    cx: &Context<'_>,
    raw: Vec<RawHost>,
    followers: u32,
    tls: bool,
) -> Result<Vec<HostSpec>, HostsFileError> {
    let raw_hosts = raw;
    if raw_hosts.is_empty() {
        return Err(cx.err("hosts", "[]".into(), "at least one [[hosts]] entry"));
    }
    let agents = followers as usize + 1;
    if raw_hosts.len() > agents {
        return Err(cx.err(
            "hosts",
            format!("{} hosts", raw_hosts.len()),
            &format!("at most one host per agent ({agents} agents)"),
        ));
    }
    let given = raw_hosts.iter().filter(|h| h.agents.is_some()).count();
    if given != 0 && given != raw_hosts.len() {
        return Err(cx.err(
            "hosts[].agents",
            format!("given for {given} of {} hosts", raw_hosts.len()),
            "agents for every host, or for none (contiguous blocks)",
        ));
    }
    let mut hosts = Vec::new();
    let mut owner = vec![None::<usize>; agents];
    let k = raw_hosts.len();
    for (h, raw) in raw_hosts.into_iter().enumerate() {
        let name = match raw.name {
            Some(n)
                if !n.is_empty()
                    && n.chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') =>
            {
                n
            }
            other => {
                return Err(cx.err(
                    &format!("hosts[{h}].name"),
                    shown(other.as_deref()),
                    "a non-empty name of letters, digits, `-` and `_` (the host's --name)",
                ));
            }
        };
        if hosts.iter().any(|x: &HostSpec| x.name == name) {
            return Err(cx.err(
                &format!("hosts[{h}].name"),
                format!("\"{name}\""),
                "a name no other host has",
            ));
        }
        let protocol = if tls { "quic" } else { "tcp" };
        let endpoint = match raw.endpoint {
            Some(e) if valid_endpoint(&e, protocol) => e,
            other => {
                let expected = if tls {
                    "a Zenoh QUIC endpoint `quic/ADDRESS:PORT`, e.g. \"quic/10.0.0.2:7447\" (with `[tls]` every link is QUIC, encrypted by TLS 1.3)".to_owned()
                } else {
                    "a Zenoh TCP endpoint `tcp/ADDRESS:PORT`, e.g. \"tcp/10.0.0.2:7447\" (a `quic/` endpoint needs `[tls]`)".to_owned()
                };
                return Err(cx.err(
                    &format!("hosts[{h}].endpoint"),
                    shown(other.as_deref()),
                    &expected,
                ));
            }
        };
        let list: Vec<u32> = match raw.agents {
            Some(list) => {
                let mut out = Vec::new();
                for a in list {
                    let Some(id) = u32::try_from(a).ok().filter(|&a| a <= followers) else {
                        return Err(cx.err(
                            &format!("hosts[{h}].agents"),
                            a.to_string(),
                            &format!("agent ids 0..={followers}"),
                        ));
                    };
                    if let Some(o) = owner[id as usize] {
                        return Err(cx.err(
                            &format!("hosts[{h}].agents"),
                            id.to_string(),
                            &format!("each agent on one host (agent {id} is on hosts[{o}] too)"),
                        ));
                    }
                    owner[id as usize] = Some(h);
                    out.push(id);
                }
                if out.is_empty() {
                    return Err(cx.err(
                        &format!("hosts[{h}].agents"),
                        "[]".into(),
                        "at least one agent",
                    ));
                }
                out
            }
            None => {
                // Contiguous blocks, the first `agents % k` hosts one agent more.
                let (base, extra) = (agents / k, agents % k);
                let start = h * base + h.min(extra);
                let len = base + usize::from(h < extra);
                (start..start + len).map(|a| a as u32).collect()
            }
        };
        let max = swarm_protocol::topics::MAX_AGENTS_PER_HOST;
        if list.len() > max {
            let (key, expected) = if given != 0 {
                (
                    format!("hosts[{h}].agents"),
                    format!("at most {max} agents on one host (move some to another host)"),
                )
            } else {
                (
                    "hosts".to_owned(),
                    format!(
                        "at most {max} agents on each host: {agents} agents need at least {} hosts",
                        agents.div_ceil(max)
                    ),
                )
            };
            return Err(cx.err(
                &key,
                format!("{} agents on hosts[{h}] ({name})", list.len()),
                &expected,
            ));
        }
        hosts.push(HostSpec {
            name,
            endpoint,
            agents: list,
        });
    }
    if given != 0
        && let Some(missing) = owner.iter().position(Option::is_none)
    {
        return Err(cx.err(
            "hosts[].agents",
            format!("no host runs agent {missing}"),
            &format!("every agent 0..={followers} on exactly one host"),
        ));
    }
    Ok(hosts)
}

/// A value as the hosts file wrote it, quoted, or `missing`.
fn shown(v: Option<&str>) -> String {
    v.map_or_else(|| "missing".to_owned(), |s| format!("\"{s}\""))
}

fn valid_endpoint(e: &str, protocol: &str) -> bool {
    let Some(rest) = e
        .strip_prefix(protocol)
        .and_then(|rest| rest.strip_prefix('/'))
    else {
        return false;
    };
    match rest.rsplit_once(':') {
        Some((host, port)) => !host.is_empty() && port.parse::<u16>().is_ok_and(|p| p > 0),
        None => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("hosts.toml");
        std::fs::write(&path, text).expect("write");
        (dir, path)
    }

    #[test]
    fn without_agents_the_hosts_get_contiguous_blocks() {
        let (_d, p) = file(
            "[[hosts]]\nname='a'\nendpoint='tcp/10.0.0.1:7447'\n[[hosts]]\nname='b'\nendpoint='tcp/10.0.0.2:7447'\n[[hosts]]\nname='c'\nendpoint='tcp/10.0.0.3:7447'\n",
        );
        let plan = read_hosts(&p, 7).expect("valid");
        let blocks: Vec<Vec<u32>> = plan.hosts.iter().map(|h| h.agents.clone()).collect();
        assert_eq!(blocks, vec![vec![0, 1, 2], vec![3, 4, 5], vec![6, 7]]);
    }

    #[test]
    fn a_bad_endpoint_is_refused_naming_file_key_value_and_expected() {
        let (_d, p) = file("[[hosts]]\nname='a'\nendpoint='10.0.0.1'\n");
        let e = read_hosts(&p, 3).expect_err("no tcp/ prefix").to_string();
        assert!(
            e.contains("hosts.toml")
                && e.contains("hosts[0].endpoint")
                && e.contains("10.0.0.1")
                && e.contains("tcp/ADDRESS:PORT"),
            "{e}"
        );
    }

    #[test]
    fn an_agent_on_no_host_or_two_hosts_is_refused() {
        let (_d, p) = file(
            "[[hosts]]\nname='a'\nendpoint='tcp/1.2.3.4:1'\nagents=[0,1]\n[[hosts]]\nname='b'\nendpoint='tcp/1.2.3.5:1'\nagents=[3]\n",
        );
        let e = read_hosts(&p, 3).expect_err("agent 2 nowhere").to_string();
        assert!(e.contains("no host runs agent 2"), "{e}");
        let (_d, p) = file(
            "[[hosts]]\nname='a'\nendpoint='tcp/1.2.3.4:1'\nagents=[0,1]\n[[hosts]]\nname='b'\nendpoint='tcp/1.2.3.5:1'\nagents=[1,2,3]\n",
        );
        let e = read_hosts(&p, 3).expect_err("agent 1 twice").to_string();
        assert!(
            e.contains("hosts[1].agents") && e.contains("agent 1 is on hosts[0]"),
            "{e}"
        );
    }

    #[test]
    fn more_agents_on_a_host_than_its_limit_are_refused_naming_the_host() {
        let max = swarm_protocol::topics::MAX_AGENTS_PER_HOST;
        let two = "[[hosts]]\nname='a'\nendpoint='tcp/1.2.3.4:1'\n[[hosts]]\nname='b'\nendpoint='tcp/1.2.3.5:1'\n";
        let (_d, p) = file(two);
        // 2 × max agents fit on two hosts, one more does not.
        read_hosts(&p, (2 * max - 1) as u32).expect("two full hosts");
        let e = read_hosts(&p, (2 * max) as u32)
            .expect_err("one agent too many")
            .to_string();
        assert!(
            e.contains(&format!("{} agents on hosts[0] (a)", max + 1))
                && e.contains(&format!("at most {max} agents on each host"))
                && e.contains("at least 3 hosts"),
            "{e}"
        );
        let list: Vec<String> = (0..=max).map(|a| a.to_string()).collect();
        let (_d, p) = file(&format!(
            "[[hosts]]\nname='a'\nendpoint='tcp/1.2.3.4:1'\nagents=[{}]\n[[hosts]]\nname='b'\nendpoint='tcp/1.2.3.5:1'\nagents=[{}]\n",
            list.join(","),
            max + 1
        ));
        let e = read_hosts(&p, (max + 1) as u32)
            .expect_err("hosts[0] too full")
            .to_string();
        assert!(
            e.contains("hosts[0].agents") && e.contains("move some"),
            "{e}"
        );
    }

    #[test]
    fn the_password_can_come_from_a_file_next_to_the_hosts_file() {
        let (d, p) = file(
            "[auth]\nuser='swarm'\npassword_file='secret'\n[[hosts]]\nname='a'\nendpoint='tcp/1.2.3.4:7447'\n",
        );
        std::fs::write(d.path().join("secret"), "s3cret\n").expect("write");
        let plan = read_hosts(&p, 2).expect("valid");
        assert_eq!(plan.auth, Some(("swarm".into(), "s3cret".into())));
        std::fs::remove_file(d.path().join("secret")).expect("rm");
        let e = read_hosts(&p, 2).expect_err("file gone").to_string();
        assert!(e.contains("auth.password_file"), "{e}");
    }

    #[test]
    fn a_tls_table_needs_its_three_pem_files_and_tls_endpoints_everywhere() {
        let tls = "[tls]\nca='ca.pem'\ncertificate='launch.pem'\nprivate_key='launch.key'\n";
        let host = |e: &str| format!("[[hosts]]\nname='a'\nendpoint='{e}'\n");
        let (d, p) = file(&format!("{tls}{}", host("quic/1.2.3.4:7447")));
        let pem = |label: &str| format!("-----BEGIN {label}-----\nAAAA\n-----END {label}-----\n");
        std::fs::write(d.path().join("ca.pem"), pem("CERTIFICATE")).expect("write");
        std::fs::write(d.path().join("launch.pem"), pem("CERTIFICATE")).expect("write");
        std::fs::write(d.path().join("launch.key"), pem("PRIVATE KEY")).expect("write");
        let plan = read_hosts(&p, 2).expect("valid");
        assert_eq!(
            plan.tls,
            Some(TlsFiles {
                ca: d.path().join("ca.pem"),
                certificate: d.path().join("launch.pem"),
                private_key: d.path().join("launch.key"),
            })
        );
        // With [tls] every endpoint is QUIC; a quic/ endpoint needs [tls].
        std::fs::write(&p, format!("{tls}{}", host("tcp/1.2.3.4:7447"))).expect("write");
        let e = read_hosts(&p, 2).expect_err("tcp with tls").to_string();
        assert!(
            e.contains("hosts[0].endpoint") && e.contains("quic/ADDRESS:PORT"),
            "{e}"
        );
        std::fs::write(&p, host("quic/1.2.3.4:7447")).expect("write");
        let e = read_hosts(&p, 2)
            .expect_err("tls without [tls]")
            .to_string();
        assert!(
            e.contains("hosts[0].endpoint") && e.contains("needs `[tls]`"),
            "{e}"
        );
        // A missing key, and a file that is not PEM, are named.
        std::fs::write(
            &p,
            format!(
                "[tls]\nca='ca.pem'\ncertificate='launch.pem'\n{}",
                host("quic/1.2.3.4:7447")
            ),
        )
        .expect("write");
        let e = read_hosts(&p, 2).expect_err("no key").to_string();
        assert!(
            e.contains("tls.private_key") && e.contains("missing"),
            "{e}"
        );
        std::fs::write(&p, format!("{tls}{}", host("quic/1.2.3.4:7447"))).expect("write");
        std::fs::write(d.path().join("ca.pem"), "not a certificate").expect("write");
        let e = read_hosts(&p, 2).expect_err("not PEM").to_string();
        assert!(
            e.contains("tls.ca") && e.contains("ca.pem") && e.contains("BEGIN"),
            "{e}"
        );
    }

    #[test]
    fn the_lease_is_read_from_the_zenoh_table_and_checked() {
        let one = "[[hosts]]\nname='a'\nendpoint='tcp/1.2.3.4:7447'\n";
        let (_d, p) = file(one);
        assert_eq!(read_hosts(&p, 2).expect("valid").lease_ms, None);
        let (_d, p) = file(&format!("[zenoh]\nlease_ms = 2000\n{one}"));
        assert_eq!(read_hosts(&p, 2).expect("valid").lease_ms, Some(2000));
        for bad in ["-5", "100", "4000000"] {
            let (_d, p) = file(&format!("[zenoh]\nlease_ms = {bad}\n{one}"));
            let e = read_hosts(&p, 2).expect_err("out of range").to_string();
            assert!(
                e.contains("hosts.toml")
                    && e.contains("zenoh.lease_ms")
                    && e.contains(bad)
                    && e.contains("200 to 3600000 ms"),
                "{e}"
            );
        }
        let (_d, p) = file(&format!("[zenoh]\nlease = 2000\n{one}"));
        let e = read_hosts(&p, 2).expect_err("unknown key").to_string();
        assert!(e.contains("lease"), "{e}");
    }
}
