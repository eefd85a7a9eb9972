//! The fleet of a launch over several hosts (`swarm launch --hosts HOSTS.toml`): the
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

mod clock;
pub mod handshake;
mod start;
mod stop;

use clock::estimate_clock;
pub use clock::{CLOCK_EXCHANGES, TraceInputs};

use super::{Fault, Fleet};
use crate::clock::{ClockEstimate, Exchange};
use crate::config::AgentConfig;
use crate::control::{self, Answer, ClockReply, Event, Files, LaunchRequest, Pong};
use crate::options::LaunchOptions;
use crate::summary::AgentEnd;
use broker_free_ipc::bridge::{self, ForwardCounters, Forwarding};
use broker_free_ipc::zenoh::{ZenohConfig, ZenohTransport};
use broker_free_ipc::{Node, SendError, Sender};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use swarm_protocol::agent_to_agent::{FeatureChunk, GossipExchange};
use swarm_protocol::gossip::{AsyncReport, PeerMessage};
use swarm_protocol::orchestrator_to_agent::Command;
use swarm_protocol::ports::CommandSender;
use swarm_protocol::ports::OrchestratorPorts;
use swarm_protocol::topics;
use swarm_protocol::trace::{MergeInput, now_us};
pub use swarm_scenario::hosts::{HostSpec, HostsPlan};
use zenoh::Wait;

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
    /// A host closed the Zenoh handshake: it refused this launch's credential or certificate.
    #[error(
        "host {host} ({endpoint}) refused this launch: {what} (from {file}); nothing was started \
         on any host"
    )]
    HandshakeRefused {
        /// The host.
        host: String,
        /// Its endpoint.
        endpoint: String,
        /// What it refused, in words.
        what: String,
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
    /// The first fault of the run so far, for the round driver to end the run with at once
    /// (rather than at the round timeout): an agent that exited on its host (the host reported
    /// it), or a host whose liveliness token dropped (its process died, or its link is down for
    /// longer than the Zenoh lease).
    pub fn fault(&self) -> Option<Fault> {
        if let Some(e) = self.exits.lock().ok().and_then(|x| x.first().cloned()) {
            return Some(Fault::AgentExited {
                agent: e.agent,
                status: e.status,
                host: Some(e.host),
            });
        }
        let host = self.lost.lock().ok().and_then(|l| l.first().cloned())?;
        Some(Fault::HostLost { host })
    }

    /// The agents' command senders (Zenoh publishers, counted), once: the launch's
    /// [`OrchestratorPorts::commands`](swarm_protocol::ports::OrchestratorPorts::commands).
    pub fn take_commands(&mut self) -> Vec<CommandSender> {
        self.commands.take().unwrap_or_default()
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

impl Fleet for RemoteRun {
    fn fault(&mut self) -> Option<Fault> {
        RemoteRun::fault(self)
    }

    fn stop(&mut self, _ports: &OrchestratorPorts, grace: Duration) -> Vec<AgentEnd> {
        RemoteRun::stop(self, grace)
    }

    fn leftovers(&self) -> Vec<String> {
        RemoteRun::leftovers(self)
    }

    fn annotate(&self, message: String) -> String {
        RemoteRun::annotate(self, message)
    }

    fn merge_trace(&self, own: PathBuf, path: &Path) -> std::io::Result<()> {
        // The hosts' agents, each host's events shifted onto this machine's clock.
        let hosts = self.trace_inputs();
        let mut inputs = vec![MergeInput {
            path: own,
            pid: 1,
            shift_us: 0.0,
        }];
        inputs.extend(hosts.inputs);
        let mut processes = vec![(1, "swarm launch (this machine)".to_owned())];
        processes.extend(hosts.processes);
        let mut tracks = vec![(1, 0, "orchestrator".to_owned())];
        tracks.extend(hosts.tracks);
        swarm_protocol::trace::merge_from(&inputs, &processes, &tracks, path).map(|_| ())
    }

    fn hosts_json(&self) -> Option<Vec<serde_json::Value>> {
        Some(self.host_ends_json())
    }

    fn bridges_json(&self) -> Option<Vec<serde_json::Value>> {
        Some(RemoteRun::bridges_json(self))
    }
}

impl Drop for RemoteRun {
    fn drop(&mut self) {
        if self.started.iter().any(|s| *s) {
            self.stop(Duration::from_secs(2));
        }
    }
}
