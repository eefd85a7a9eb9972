//! A launch over several hosts (`swarm launch --hosts HOSTS.toml`): the hosts file, and the
//! launch's side of the run ([`RemoteRun`]): one Zenoh session connected to every host's
//! endpoint (no multicast), a ping to each host within the start-up timeout, the agents'
//! command publishers on Zenoh, the bridges of the hellos and reports from Zenoh into the
//! launch's iceoryx2 ports, the launch request to each host, and at the end the stop request.
//! The round driver is the one of a launch on one host: it sends on its command senders and
//! reads its iceoryx2 ports; the bridges carry the rest.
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

use super::clock::{self, ClockEstimate, Exchange};
use super::config::AgentConfig;
use super::options::LaunchOptions;
use super::summary::AgentEnd;
use crate::host::control::{self, Answer, ClockReply, Event, Files, LaunchRequest, Pong};
use broker_free_ipc::bridge::{self, ForwardCounters, Forwarding};
use broker_free_ipc::zenoh::TlsFiles;
use broker_free_ipc::zenoh::{ZenohConfig, ZenohTransport};
use broker_free_ipc::{Node, SendError, Sender};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use swarm_protocol::agent_to_agent::{FeatureChunk, GossipExchange};
use swarm_protocol::gossip::{AsyncReport, PeerMessage};
use swarm_protocol::orchestrator_to_agent::Command;
use swarm_protocol::ports::CommandSender;
use swarm_protocol::topics;
use swarm_protocol::trace::{MergeInput, now_us};
use zenoh::Wait;

/// How many clock exchanges the launch makes with each host at registration.
pub const CLOCK_EXCHANGES: usize = 8;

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

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    auth: Option<RawAuth>,
    zenoh: Option<RawZenoh>,
    tls: Option<RawTls>,
    hosts: Option<Vec<RawHost>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTls {
    ca: Option<PathBuf>,
    certificate: Option<PathBuf>,
    private_key: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawZenoh {
    lease_ms: Option<i64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAuth {
    user: Option<String>,
    password: Option<String>,
    password_file: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHost {
    name: Option<String>,
    endpoint: Option<String>,
    agents: Option<Vec<i64>>,
}

/// Reads and validates a hosts file for a swarm of `followers` followers (agents `0..=N`).
pub fn read_hosts(path: &Path, followers: u32) -> Result<HostsPlan, HostsFileError> {
    let err = |key: &str, value: String, expected: &str| HostsFileError {
        path: path.to_owned(),
        key: key.to_owned(),
        value,
        expected: expected.to_owned(),
    };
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
    let relative = |f: PathBuf| {
        if f.is_relative() {
            path.parent().unwrap_or(Path::new(".")).join(f)
        } else {
            f
        }
    };
    let auth = match raw.auth {
        None => None,
        Some(a) => {
            let user = match a.user {
                Some(u) if !u.is_empty() && !u.contains(':') => u,
                other => {
                    return Err(err(
                        "auth.user",
                        format!("{other:?}"),
                        "a non-empty user name without `:`",
                    ));
                }
            };
            let password = match (a.password, a.password_file) {
                (Some(p), None) if !p.is_empty() => p,
                (None, Some(f)) => {
                    let f = relative(f);
                    let p = std::fs::read_to_string(&f).map_err(|e| {
                        err(
                            "auth.password_file",
                            format!("{} (unreadable: {e})", f.display()),
                            "a readable file holding the password",
                        )
                    })?;
                    let p = p.trim().to_owned();
                    if p.is_empty() {
                        return Err(err(
                            "auth.password_file",
                            f.display().to_string(),
                            "a file holding a non-empty password",
                        ));
                    }
                    p
                }
                (Some(_), Some(_)) => {
                    return Err(err(
                        "auth",
                        "both password and password_file".into(),
                        "one of password, password_file",
                    ));
                }
                _ => {
                    return Err(err(
                        "auth.password",
                        "missing or empty".into(),
                        "a non-empty password, or password_file",
                    ));
                }
            };
            Some((user, password))
        }
    };
    let lease_ms = match raw.zenoh.and_then(|z| z.lease_ms) {
        None => None,
        Some(ms) => {
            let range = broker_free_ipc::zenoh::LEASE_MS;
            match u64::try_from(ms).ok().filter(|ms| range.contains(ms)) {
                Some(ms) => Some(ms),
                None => {
                    return Err(err(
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
    let tls = match raw.tls {
        None => None,
        Some(t) => {
            let file = |key: &str, f: Option<PathBuf>| match f {
                Some(f) if !f.as_os_str().is_empty() => Ok(relative(f)),
                _ => Err(err(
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
                return Err(err(&key, value, &format!("a readable PEM file ({e})")));
            }
            Some(files)
        }
    };
    let raw_hosts = raw.hosts.unwrap_or_default();
    if raw_hosts.is_empty() {
        return Err(err("hosts", "[]".into(), "at least one [[hosts]] entry"));
    }
    let agents = followers as usize + 1;
    if raw_hosts.len() > agents {
        return Err(err(
            "hosts",
            format!("{} hosts", raw_hosts.len()),
            &format!("at most one host per agent ({agents} agents)"),
        ));
    }
    let given = raw_hosts.iter().filter(|h| h.agents.is_some()).count();
    if given != 0 && given != raw_hosts.len() {
        return Err(err(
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
                return Err(err(
                    &format!("hosts[{h}].name"),
                    format!("{other:?}"),
                    "a non-empty name of letters, digits, `-` and `_` (the host's --name)",
                ));
            }
        };
        if hosts.iter().any(|x: &HostSpec| x.name == name) {
            return Err(err(
                &format!("hosts[{h}].name"),
                format!("{name:?}"),
                "a name no other host has",
            ));
        }
        let protocol = if tls.is_some() { "quic" } else { "tcp" };
        let endpoint = match raw.endpoint {
            Some(e) if valid_endpoint(&e, protocol) => e,
            other => {
                let expected = if tls.is_some() {
                    "a Zenoh QUIC endpoint `quic/ADDRESS:PORT`, e.g. \"quic/10.0.0.2:7447\" (with `[tls]` every link is QUIC, encrypted by TLS 1.3)".to_owned()
                } else {
                    "a Zenoh TCP endpoint `tcp/ADDRESS:PORT`, e.g. \"tcp/10.0.0.2:7447\" (a `quic/` endpoint needs `[tls]`)".to_owned()
                };
                return Err(err(
                    &format!("hosts[{h}].endpoint"),
                    format!("{other:?}"),
                    &expected,
                ));
            }
        };
        let list: Vec<u32> = match raw.agents {
            Some(list) => {
                let mut out = Vec::new();
                for a in list {
                    let Some(id) = u32::try_from(a).ok().filter(|&a| a <= followers) else {
                        return Err(err(
                            &format!("hosts[{h}].agents"),
                            a.to_string(),
                            &format!("agent ids 0..={followers}"),
                        ));
                    };
                    if let Some(o) = owner[id as usize] {
                        return Err(err(
                            &format!("hosts[{h}].agents"),
                            id.to_string(),
                            &format!("each agent on one host (agent {id} is on hosts[{o}] too)"),
                        ));
                    }
                    owner[id as usize] = Some(h);
                    out.push(id);
                }
                if out.is_empty() {
                    return Err(err(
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
            return Err(err(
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
        return Err(err(
            "hosts[].agents",
            format!("no host runs agent {missing}"),
            &format!("every agent 0..={followers} on exactly one host"),
        ));
    }
    Ok(HostsPlan {
        path: path.to_owned(),
        hosts,
        auth,
        lease_ms,
        tls,
    })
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

/// How one host's part of a run ended, as `summary.json` lists it (`hosts`).
#[derive(Debug, Clone, Serialize)]
pub struct HostEnd {
    /// The host's name.
    pub name: String,
    /// Its endpoint.
    pub endpoint: String,
    /// Its agents.
    pub agents: Vec<u32>,
    /// `stopped` (it stopped its agents when asked) or `lost` (its liveliness token went away,
    /// or it did not answer the stop request).
    pub ended: String,
    /// Why, in words.
    pub reason: String,
    /// Agent exits it reported while the run went on (before the stop).
    pub exits: Vec<Event>,
    /// Its clock minus the launch's, microseconds, estimated at registration (absent when the
    /// host answered no clock query); its trace events are shifted by minus this.
    pub offset_us: Option<f64>,
    /// The round trip of the clock exchange the offset comes from, microseconds: the true
    /// offset lies within `rtt_us / 2` of `offset_us`.
    pub rtt_us: Option<f64>,
    /// Where its agents' logs (and trace events, with `--trace`) were fetched to:
    /// `<out>/hosts/<name>`.
    pub files: Option<PathBuf>,
    /// Files of the host that could not be fetched, in words.
    pub fetch_problems: Vec<String>,
}

/// A launch over hosts failed before the rounds.
#[derive(Debug, thiserror::Error)]
pub enum HostsError {
    /// The Zenoh session could not be opened.
    #[error(transparent)]
    Open(#[from] broker_free_ipc::zenoh::ZenohOpenError),
    /// The credential could not be written for Zenoh.
    #[error("cannot write the zenoh credential file {path}: {source}")]
    Credential {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Some hosts did not answer within the start-up timeout; nothing was started anywhere.
    #[error(
        "hosts {hosts} did not answer within {waited:?} (from {file}): not running, not reachable, \
         or they refused this launch's credential (auth.user/password) or TLS certificate ([tls]: \
         signed by another authority, or a host's certificate does not name its endpoint's address); \
         nothing was started on any host"
    )]
    Unreachable {
        /// `name (endpoint)` of each.
        hosts: String,
        /// How long the launch waited.
        waited: Duration,
        /// The hosts file.
        file: String,
    },
    /// A host is serving another run.
    #[error("host {host} is busy with run {run}; nothing was started on any host")]
    Busy {
        /// The host.
        host: String,
        /// Its run.
        run: String,
    },
    /// A host refused or did not answer the launch request; the hosts started so far were
    /// stopped.
    #[error("host {host} did not start its agents: {reason}")]
    Refused {
        /// The host.
        host: String,
        /// Why.
        reason: String,
    },
    /// A bridge of the launch could not be set up.
    #[error(transparent)]
    Bridge(#[from] bridge::ForwardError),
    /// The launch's command publishers could not be declared on Zenoh.
    #[error("zenoh: cannot declare the agents' command publishers: {source}")]
    Commands {
        /// Why.
        #[source]
        source: broker_free_ipc::PortOpenError,
    },
    /// A thread of the launch could not be started.
    #[error("cannot start the launch's {what} thread: {source}")]
    Thread {
        /// What the thread does.
        what: &'static str,
        /// The operating system's reason.
        #[source]
        source: std::io::Error,
    },
    /// A Zenoh declaration failed.
    #[error("zenoh: cannot declare {what}: {source}")]
    Declare {
        /// What.
        what: String,
        /// Zenoh's reason.
        #[source]
        source: zenoh::Error,
    },
}

/// What one of the launch's bridges moved in a run (its [`bridge::ForwardStats`]).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Relayed {
    /// The source topic (without `swarm/<run>/`).
    pub topic: String,
    /// Messages moved.
    pub messages: u64,
    /// Their payload bytes (`messages` × the message size; Zenoh adds 24 bytes of header each).
    pub bytes: u64,
    /// Messages refused (of another type).
    pub refused: u64,
    /// Messages not sent on.
    pub send_failures: u64,
}

impl Relayed {
    fn new(topic: String, st: bridge::ForwardStats) -> Self {
        Self {
            topic,
            messages: st.messages,
            bytes: st.bytes,
            refused: st.refused,
            send_failures: st.send_failures,
        }
    }
}

/// A command sender that counts what it sent, for `summary.json`'s `bridges`.
struct Counted {
    inner: CommandSender,
    sent: Arc<ForwardCounters>,
}

impl Sender<Command> for Counted {
    fn send(&self, message: &Command) -> Result<usize, SendError> {
        let r = self.inner.send(message);
        self.sent.sent::<Command>(&r);
        r
    }
}

/// A fault on a host that ends the run ([`RemoteRun::fault`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RemoteFault {
    /// An agent exited while the run went on.
    AgentExited {
        /// Its host.
        host: String,
        /// The agent.
        agent: u32,
        /// Its exit status, described by its host.
        status: String,
    },
    /// A host's liveliness token dropped (its agents and the reason go into the summary's
    /// message at the stop, [`RemoteRun::annotate`]).
    HostLost {
        /// The host.
        host: String,
    },
}

/// The launch's side of a run over hosts.
pub struct RemoteRun {
    plan: HostsPlan,
    session: zenoh::Session,
    run: String,
    forwardings: Vec<Forwarding>,
    commands: Option<Vec<CommandSender>>,
    sent: Arc<ForwardCounters>,
    started: Vec<bool>,
    pids: Vec<(u32, u32)>,
    lost: Arc<Mutex<Vec<String>>>,
    exits: Arc<Mutex<Vec<Event>>>,
    exits_before_stop: Vec<Event>,
    ends: Vec<HostEnd>,
    leftovers: Vec<String>,
    clocks: Vec<Option<ClockEstimate>>,
    out_dir: PathBuf,
    relayed: Vec<Relayed>,
    _token: zenoh::liveliness::LivelinessToken,
    _watch: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl std::fmt::Debug for RemoteRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RemoteRun")
            .field("run", &self.run)
            .field("hosts", &self.plan.hosts)
            .finish()
    }
}

/// How long a host whose liveliness token dropped has to answer a ping to count as alive.
const LOST_CONFIRM: Duration = Duration::from_millis(500);

fn get_json<T: serde::de::DeserializeOwned>(
    session: &zenoh::Session,
    key: &str,
    body: Option<Vec<u8>>,
    timeout: Duration,
) -> Option<T> {
    let mut q = session.get(key).timeout(timeout);
    if let Some(b) = body {
        q = q.payload(b);
    }
    let replies = q.wait().ok()?;
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result()
            && let Ok(v) = serde_json::from_slice::<T>(&sample.payload().to_bytes())
        {
            return Some(v);
        }
    }
    None
}

impl RemoteRun {
    /// Connects to every host, sets up the launch's bridges on `node`'s run and starts every
    /// host's agents. On an error nothing of the run is left running on any host.
    pub fn start(
        plan: &HostsPlan,
        opts: &LaunchOptions,
        config: &AgentConfig,
        node: &Node,
    ) -> Result<Self, HostsError> {
        let run = opts.run_id.clone();
        let n = config.followers;
        let (user, password) = match &plan.auth {
            Some((u, p)) => (Some(u.clone()), Some(p.clone())),
            None => (None, None),
        };
        // Zenoh reads the dictionary (the users this session accepts) from a file: the launch's
        // own credential, in a file only this user can read, removed once the session is open.
        let dict = match &plan.auth {
            Some((u, p)) => {
                let path = opts.out_dir.join(".zenoh-users");
                write_private(&path, &format!("{u}:{p}\n")).map_err(|source| {
                    HostsError::Credential {
                        path: path.clone(),
                        source,
                    }
                })?;
                Some(path)
            }
            None => None,
        };
        let zc = ZenohConfig {
            listen: Vec::new(),
            connect: plan.hosts.iter().map(|h| h.endpoint.clone()).collect(),
            user,
            password,
            dictionary_file: dict.clone(),
            multicast: false,
            lease_ms: plan.lease_ms,
            tls: plan.tls.clone(),
        };
        let zenoh = ZenohTransport::open(&run, &zc);
        if let Some(d) = &dict {
            let _ = std::fs::remove_file(d);
        }
        let zenoh = zenoh?;
        let session = zenoh.session().clone();
        // Every host must answer before any is asked to start anything.
        let deadline = Instant::now() + opts.startup_timeout;
        let mut up = vec![false; plan.hosts.len()];
        loop {
            for (h, host) in plan.hosts.iter().enumerate() {
                if up[h] {
                    continue;
                }
                if let Some(p) = get_json::<Pong>(
                    &session,
                    &control::ping_key(&host.name),
                    None,
                    Duration::from_millis(500),
                ) {
                    if let Some(other) = p.busy_with {
                        return Err(HostsError::Busy {
                            host: host.name.clone(),
                            run: other,
                        });
                    }
                    up[h] = true;
                }
            }
            if up.iter().all(|u| *u) {
                break;
            }
            if Instant::now() >= deadline {
                let hosts: Vec<String> = plan
                    .hosts
                    .iter()
                    .zip(&up)
                    .filter(|(_, u)| !**u)
                    .map(|(h, _)| format!("{} ({})", h.name, h.endpoint))
                    .collect();
                return Err(HostsError::Unreachable {
                    hosts: hosts.join(", "),
                    waited: opts.startup_timeout,
                    file: plan.path.display().to_string(),
                });
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let clocks: Vec<Option<ClockEstimate>> = plan
            .hosts
            .iter()
            .map(|host| {
                let c = estimate_clock(&session, &host.name);
                match &c {
                    Some(c) => println!(
                        "host {}: clock offset {:+.3} ms (round trip {:.3} ms, best of {} exchanges)",
                        host.name,
                        c.offset_us / 1000.0,
                        c.rtt_us / 1000.0,
                        c.exchanges
                    ),
                    None => println!(
                        "host {}: clock offset unknown (no answer to {CLOCK_EXCHANGES} clock queries); its trace events are not shifted",
                        host.name
                    ),
                }
                c
            })
            .collect();
        // Every agent's commands go onto Zenoh from the launch itself: an iceoryx2 topic and a
        // forwarding thread per agent would cost ~20 open files each (1,025 agents would not fit
        // a 20,000 limit).
        let sent = Arc::new(ForwardCounters::default());
        let commands = swarm_protocol::ports::command_senders(&zenoh, n)
            .map_err(|source| HostsError::Commands { source })?
            .into_iter()
            .map(|inner| {
                Box::new(Counted {
                    inner,
                    sent: sent.clone(),
                }) as CommandSender
            })
            .collect();
        let mut forwardings = Vec::new();
        let hellos = topics::hellos(n);
        forwardings.push(bridge::forward::<
            swarm_protocol::agent_to_orchestrator::Hello,
        >(&zenoh, node, hellos.topic(), hellos.qos())?);
        let reports = topics::reports(n);
        forwardings.push(bridge::forward::<
            swarm_protocol::agent_to_orchestrator::RoundReport,
        >(&zenoh, node, reports.topic(), reports.qos())?);
        let assignment: Vec<Vec<u32>> = plan.hosts.iter().map(|h| h.agents.clone()).collect();
        let owner = control::owners(&assignment, n);
        let asynchronous = config.asynchronous.is_some();
        if asynchronous {
            let reports = topics::async_reports(n);
            forwardings.push(bridge::forward::<AsyncReport>(
                &zenoh,
                node,
                reports.topic(),
                reports.qos(),
            )?);
        }
        for a in control::boundary(&owner) {
            if asynchronous {
                let route = topics::peer(a);
                forwardings.push(bridge::forward_to::<PeerMessage>(
                    &zenoh,
                    &zenoh,
                    route.topic(),
                    &control::relay_of(route.topic()),
                    route.qos(),
                )?);
            } else {
                let route = topics::gossip(a);
                forwardings.push(bridge::forward_to::<GossipExchange>(
                    &zenoh,
                    &zenoh,
                    route.topic(),
                    &control::relay(a),
                    route.qos(),
                )?);
            }
        }
        // `vision`: the feature packets of each predecessor whose successor is on another host.
        if matches!(config.perception.model, super::config::ModelSpec::Vision(_)) {
            for a in control::features_crossing(&owner) {
                let route = topics::features(a);
                forwardings.push(bridge::forward_to::<FeatureChunk>(
                    &zenoh,
                    &zenoh,
                    route.topic(),
                    &control::relay_features(a),
                    route.qos(),
                )?);
            }
        }
        let declare = |what: &str| {
            let what = what.to_owned();
            move |source| HostsError::Declare { what, source }
        };
        let token = session
            .liveliness()
            .declare_token(control::orchestrator_token(run.as_str()))
            .wait()
            .map_err(declare("the launch's liveliness token"))?;
        let lost = Arc::new(Mutex::new(Vec::<String>::new()));
        let exits = Arc::new(Mutex::new(Vec::<Event>::new()));
        // A dropped token is confirmed before the host counts as lost: a host also drops it
        // when it ends the run after the stop request, and that Delete can overtake its answer
        // to the stop (the stop below then took a host that stopped for lost: the flaky
        // multi_host_faults run of b38b31a). A host that still answers a ping is not lost. The
        // confirmation thread ends when the subscriber's callback (the sender) is dropped.
        let (dropped, confirm) = std::sync::mpsc::channel::<String>();
        {
            let lost = lost.clone();
            let session = session.clone();
            std::thread::Builder::new()
                .name("host-lost".into())
                .spawn(move || {
                    while let Ok(name) = confirm.recv() {
                        let alive = get_json::<Pong>(
                            &session,
                            &control::ping_key(&name),
                            None,
                            LOST_CONFIRM,
                        )
                        .is_some();
                        if alive {
                            tracing::warn!(
                                host = %name,
                                "the host's liveliness token dropped but it still answers: not lost"
                            );
                            continue;
                        }
                        tracing::warn!(host = %name, "host lost");
                        if let Ok(mut l) = lost.lock() {
                            l.push(name);
                        }
                    }
                })
                .map_err(|source| HostsError::Thread {
                    what: "host-lost confirmation",
                    source,
                })?;
        }
        let watch_lost = session
            .liveliness()
            .declare_subscriber(control::host_tokens(run.as_str()))
            .callback(move |sample| {
                if sample.kind() == zenoh::sample::SampleKind::Delete {
                    let name = sample
                        .key_expr()
                        .as_str()
                        .rsplit('/')
                        .next()
                        .unwrap_or("")
                        .to_owned();
                    let _ = dropped.send(name);
                }
            })
            .wait()
            .map_err(declare("the hosts' liveliness subscriber"))?;
        let watch_exits = {
            let exits = exits.clone();
            session
                .declare_subscriber(control::events_key(run.as_str()))
                .callback(move |sample| {
                    if let Ok(e) = serde_json::from_slice::<Event>(&sample.payload().to_bytes())
                        && let Ok(mut x) = exits.lock()
                    {
                        x.push(e);
                    }
                })
                .wait()
                .map_err(declare("the hosts' event subscriber"))?
        };
        let mut remote = Self {
            plan: plan.clone(),
            session,
            run: run.as_str().to_owned(),
            forwardings,
            commands: Some(commands),
            sent,
            started: vec![false; plan.hosts.len()],
            pids: Vec::new(),
            lost,
            exits,
            exits_before_stop: Vec::new(),
            ends: Vec::new(),
            leftovers: Vec::new(),
            clocks,
            out_dir: opts.out_dir.clone(),
            relayed: Vec::new(),
            _token: token,
            _watch: vec![watch_lost, watch_exits],
        };
        // Every host is asked at once: each sets up its bridges and spawns its agents in
        // parallel, so the agents of the first host do not wait for the others' set-up (an
        // agent with no command for `silence_ms` exits).
        let mut requests = Vec::new();
        for (h, host) in plan.hosts.iter().enumerate() {
            let faults = opts
                .faults
                .iter()
                .filter(|(a, _)| host.agents.contains(a))
                .map(|(a, f)| (*a, f.to_arg()))
                .collect();
            let request = LaunchRequest {
                run: run.as_str().to_owned(),
                host_index: h as u32,
                agents: host.agents.clone(),
                config: config.clone(),
                faults,
                stop_grace_ms: u64::try_from(opts.stop_grace.as_millis()).unwrap_or(u64::MAX),
                trace: opts.trace.is_some(),
            };
            requests.push((
                control::launch_key(&host.name),
                serde_json::to_vec(&request).ok(),
            ));
        }
        let answers: Vec<Option<Answer>> = std::thread::scope(|scope| {
            let asked: Vec<_> = requests
                .into_iter()
                .map(|(key, body)| {
                    let session = remote.session.clone();
                    let timeout = opts.startup_timeout;
                    scope.spawn(move || get_json::<Answer>(&session, &key, body, timeout))
                })
                .collect();
            asked
                .into_iter()
                .map(|t| t.join().unwrap_or(None))
                .collect()
        });
        let mut refused = None;
        for ((h, host), answer) in plan.hosts.iter().enumerate().zip(answers) {
            match answer {
                Some(Answer::Started { pids, .. }) => {
                    remote.started[h] = true;
                    remote.pids.extend(pids);
                }
                other => {
                    let reason = match other {
                        Some(Answer::Refused { reason }) => reason,
                        _ => format!("no answer within {:?}", opts.startup_timeout),
                    };
                    refused.get_or_insert(HostsError::Refused {
                        host: host.name.clone(),
                        reason,
                    });
                }
            }
        }
        if let Some(e) = refused {
            remote.stop(opts.stop_grace);
            return Err(e);
        }
        Ok(remote)
    }

    /// The first fault of the run so far, for the round driver to end the run with at once
    /// (rather than at the round timeout): an agent that exited on its host (the host reported
    /// it), or a host whose liveliness token dropped (its process died, or its link is down for
    /// longer than the Zenoh lease).
    pub fn fault(&self) -> Option<RemoteFault> {
        if let Some(e) = self.exits.lock().ok().and_then(|x| x.first().cloned()) {
            return Some(RemoteFault::AgentExited {
                host: e.host,
                agent: e.agent,
                status: e.status,
            });
        }
        let host = self.lost.lock().ok().and_then(|l| l.first().cloned())?;
        Some(RemoteFault::HostLost { host })
    }

    /// The agents' command senders (Zenoh publishers, counted), once: the launch's
    /// [`OrchestratorPorts::commands`](swarm_protocol::ports::OrchestratorPorts::commands).
    pub fn take_commands(&mut self) -> Vec<CommandSender> {
        self.commands.take().unwrap_or_default()
    }

    /// Asks every started host at once to stop its agents (each runs the staged stop), stops
    /// the launch's bridges and returns how every agent ended. A host that is lost (its
    /// liveliness token dropped, before or while the launch waits) is not waited for, nor one
    /// that does not answer within the staged stop's time: its agents are listed as `lost`.
    pub fn stop(&mut self, grace: Duration) -> Vec<AgentEnd> {
        self.exits_before_stop = self.exits.lock().map(|e| e.clone()).unwrap_or_default();
        let is_lost = |name: &str| {
            self.lost
                .lock()
                .map(|l| l.iter().any(|x| x == name))
                .unwrap_or(false)
        };
        let body = serde_json::to_vec(&serde_json::json!({ "run": self.run })).ok();
        let wait = 3 * grace + Duration::from_secs(5);
        // Every host is asked before any answer is awaited: the stops run in parallel.
        let mut asked = Vec::new();
        for (h, host) in self.plan.hosts.iter().enumerate() {
            if !self.started[h] {
                continue;
            }
            self.started[h] = false;
            let replies = if is_lost(&host.name) {
                None
            } else {
                let mut q = self
                    .session
                    .get(control::stop_key(&host.name))
                    .timeout(wait);
                if let Some(b) = &body {
                    q = q.payload(b.clone());
                }
                q.wait().ok()
            };
            asked.push((h, replies, None::<Answer>, false));
        }
        let deadline = Instant::now() + wait;
        loop {
            let mut pending = false;
            for (h, replies, answer, done) in &mut asked {
                if *done {
                    continue;
                }
                let Some(r) = replies else {
                    *done = true;
                    continue;
                };
                match r.try_recv() {
                    Ok(Some(reply)) => {
                        if let Ok(sample) = reply.result()
                            && let Ok(a) =
                                serde_json::from_slice::<Answer>(&sample.payload().to_bytes())
                        {
                            *answer = Some(a);
                            *done = true;
                        }
                    }
                    // The query ended (answered, or timed out) with no answer.
                    Err(_) => *done = true,
                    Ok(None) if is_lost(&self.plan.hosts[*h].name) => *done = true,
                    Ok(None) => {}
                }
                pending |= !*done;
            }
            if !pending || Instant::now() >= deadline {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let mut agents = Vec::new();
        for (h, _, answer, _) in asked {
            let host = &self.plan.hosts[h];
            let exits: Vec<Event> = self
                .exits_before_stop
                .iter()
                .filter(|e| e.host == host.name)
                .cloned()
                .collect();
            let mut files = None;
            let mut fetch_problems = Vec::new();
            let (ended, reason) = match answer {
                Some(Answer::Stopped {
                    agents: a,
                    leftovers,
                }) => {
                    agents.extend(a);
                    self.leftovers
                        .extend(leftovers.into_iter().map(|l| format!("{}:{l}", host.name)));
                    let dir = self.out_dir.join("hosts").join(&host.name);
                    fetch_problems = fetch_files(&self.session, &host.name, &self.run, &dir);
                    files = Some(dir);
                    ("stopped", "stopped its agents when asked".to_owned())
                }
                _ => {
                    let why = if is_lost(&host.name) {
                        "its liveliness token was dropped: the host process died or its network link is down".to_owned()
                    } else {
                        format!(
                            "it did not answer the stop request within {wait:?}: its network link may be down or the host hung"
                        )
                    };
                    for &a in &host.agents {
                        let exit = exits.iter().find(|e| e.agent == a);
                        agents.push(AgentEnd {
                            agent: a,
                            pid: self
                                .pids
                                .iter()
                                .find(|(id, _)| *id == a)
                                .map_or(0, |(_, p)| *p),
                            stage: "lost".into(),
                            status: exit.map_or_else(
                                || format!("unknown: host {} lost", host.name),
                                |e| e.status.clone(),
                            ),
                        });
                    }
                    ("lost", why)
                }
            };
            self.ends.push(HostEnd {
                name: host.name.clone(),
                endpoint: host.endpoint.clone(),
                agents: host.agents.clone(),
                ended: ended.into(),
                reason,
                exits,
                offset_us: self.clocks[h].map(|c| c.offset_us),
                rtt_us: self.clocks[h].map(|c| c.rtt_us),
                files,
                fetch_problems,
            });
        }
        self.relayed.push(Relayed::new(
            "o2a/command/agent-* (sent on zenoh by the launch)".into(),
            self.sent.snapshot(),
        ));
        for f in self.forwardings.drain(..) {
            let topic = f.topic().to_owned();
            match f.stop() {
                Ok(st) => self.relayed.push(Relayed::new(topic, st)),
                Err(e) => tracing::warn!(error = %e, "a bridge of the launch did not stop"),
            }
        }
        if self.ends.iter().any(|e| e.ended == "lost") {
            // Closing a session with a peer whose link is down waits for Zenoh's close timeout
            // (10 s): the session is closed on a thread of its own, so the launch ends now (the
            // session is not used after the stop; its last drop finds it closed).
            let session = self.session.clone();
            std::thread::spawn(move || {
                if let Err(e) = session.close().wait() {
                    tracing::debug!(error = %e, "zenoh session close");
                }
            });
        }
        agents.sort_by_key(|a| a.agent);
        agents
    }

    /// What each of the launch's bridges moved (after [`RemoteRun::stop`]), as `summary.json`
    /// holds them (`bridges`): the relays between hosts (`a2a/gossip/...`,
    /// `a2a/features/...`) are the bytes that crossed hosts between agents.
    pub fn bridges_json(&self) -> Vec<serde_json::Value> {
        self.relayed
            .iter()
            .map(|r| {
                serde_json::to_value(r).unwrap_or_else(
                    |e| serde_json::json!({ "topic": r.topic, "error": e.to_string() }),
                )
            })
            .collect()
    }

    /// How each host's part ended (after [`RemoteRun::stop`]), as `summary.json` holds them.
    pub fn host_ends_json(&self) -> Vec<serde_json::Value> {
        self.ends
            .iter()
            .map(|h| {
                serde_json::to_value(h).unwrap_or_else(
                    |e| serde_json::json!({ "name": h.name, "error": e.to_string() }),
                )
            })
            .collect()
    }

    /// The trace inputs of the hosts' agents (after [`RemoteRun::stop`]): each host's agent
    /// event files fetched to `<out>/hosts/<name>/trace/`, shifted by minus the host's clock
    /// offset, in trace process `2 + host index`; with the names of the processes
    /// (`host <name> ...`) and of the agents' tracks (`agent <id> (pid <pid>)`).
    pub fn trace_inputs(&self) -> TraceInputs {
        let mut t = TraceInputs::default();
        for (h, host) in self.plan.hosts.iter().enumerate() {
            let pid = 2 + h as u32;
            let dir = self.out_dir.join("hosts").join(&host.name).join("trace");
            let clock = self.clocks[h];
            let name = match clock {
                Some(c) => format!(
                    "host {} ({}; clock offset {:+.3} ms ± {:.3} ms, corrected)",
                    host.name,
                    host.endpoint,
                    c.offset_us / 1000.0,
                    c.rtt_us / 2000.0
                ),
                None => format!(
                    "host {} ({}; clock offset unknown, not corrected)",
                    host.name, host.endpoint
                ),
            };
            t.processes.push((pid, name));
            for &a in &host.agents {
                t.inputs.push(MergeInput {
                    path: dir.join(format!("agent-{a}.json")),
                    pid,
                    shift_us: -clock.map_or(0.0, |c| c.offset_us),
                });
                let os_pid = self
                    .pids
                    .iter()
                    .find(|(id, _)| *id == a)
                    .map_or(0, |(_, p)| *p);
                let role = if a == 0 { " (leader)" } else { "" };
                t.tracks
                    .push((pid, a + 1, format!("agent {a}{role} (pid {os_pid})")));
            }
        }
        t
    }

    /// Shared-memory files of the run the hosts found after their clean-up (`host:path`).
    pub fn leftovers(&self) -> Vec<String> {
        self.leftovers.clone()
    }

    /// The run's end message, with the lost hosts and their agents, and the exits the hosts
    /// reported during the run.
    pub fn annotate(&self, message: String) -> String {
        let mut out = message;
        for e in &self.ends {
            if e.ended == "lost" {
                out.push_str(&format!(
                    "; host {} (agents {:?}) lost: {}",
                    e.name, e.agents, e.reason
                ));
            }
            for x in &e.exits {
                out.push_str(&format!(
                    "; host {}: agent {} exited with {}",
                    e.name, x.agent, x.status
                ));
            }
        }
        out
    }
}

impl Drop for RemoteRun {
    fn drop(&mut self) {
        if self.started.iter().any(|s| *s) {
            self.stop(Duration::from_secs(2));
        }
    }
}

/// The trace inputs of a run over hosts ([`RemoteRun::trace_inputs`]), for
/// `swarm_protocol::trace::merge_from`.
#[derive(Debug, Default)]
pub struct TraceInputs {
    /// The event files.
    pub inputs: Vec<MergeInput>,
    /// `(pid, name)` of each host.
    pub processes: Vec<(u32, String)>,
    /// `(pid, tid, name)` of each agent.
    pub tracks: Vec<(u32, u32, String)>,
}

/// [`CLOCK_EXCHANGES`] clock queries to `host`, one after another; the estimate from the
/// fastest ([`clock::estimate`]).
fn estimate_clock(session: &zenoh::Session, host: &str) -> Option<ClockEstimate> {
    let key = control::clock_key(host);
    let mut exchanges = Vec::with_capacity(CLOCK_EXCHANGES);
    for _ in 0..CLOCK_EXCHANGES {
        let t0 = now_us();
        let reply = get_json::<ClockReply>(session, &key, None, Duration::from_secs(1));
        let t3 = now_us();
        if let Some(r) = reply {
            exchanges.push(Exchange {
                t0,
                t1: r.received_us,
                t2: r.replied_us,
                t3,
            });
        }
    }
    clock::estimate(&exchanges)
}

/// Asks `host` for the files of `run` ([`Files`]) and writes them under `dir`; returns what
/// could not be fetched or written.
fn fetch_files(session: &zenoh::Session, host: &str, run: &str, dir: &Path) -> Vec<String> {
    let body = serde_json::to_vec(&serde_json::json!({ "run": run })).ok();
    let Some(answer) = get_json::<Files>(
        session,
        &control::files_key(host),
        body,
        Duration::from_secs(30),
    ) else {
        return vec![format!(
            "host {host} did not answer the files query: its logs and trace events stay on it"
        )];
    };
    let mut problems = answer.problems;
    for (name, text) in answer.files {
        // Only `trace/<file>` and `logs/<file>`: nothing the host names can land elsewhere.
        let mut parts = name.split('/');
        let (Some(sub), Some(file), None) = (parts.next(), parts.next(), parts.next()) else {
            problems.push(format!("host {host}: file {name:?} refused: not SUB/FILE"));
            continue;
        };
        if !matches!(sub, "trace" | "logs") || file.is_empty() || file.starts_with('.') {
            problems.push(format!(
                "host {host}: file {name:?} refused: expected trace/FILE or logs/FILE"
            ));
            continue;
        }
        let target = dir.join(sub);
        let written = std::fs::create_dir_all(&target)
            .and_then(|()| std::fs::write(target.join(file), text.as_bytes()));
        if let Err(e) = written {
            problems.push(format!("{}: {e}", target.join(file).display()));
        }
    }
    problems
}

fn write_private(path: &Path, text: &str) -> std::io::Result<()> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)?;
    f.write_all(text.as_bytes())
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
