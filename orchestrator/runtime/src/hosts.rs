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
use crate::control::{self, Answer, ClockReply, Event, Files, LaunchRequest, Pong};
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
use swarm_protocol::topics;
use swarm_protocol::trace::{MergeInput, now_us};
pub use swarm_scenario::hosts::{HostSpec, HostsPlan};
use zenoh::Wait;

/// How many clock exchanges the launch makes with each host at registration.
pub const CLOCK_EXCHANGES: usize = 8;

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
