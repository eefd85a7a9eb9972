//! `swarm host`: the process on every machine of a multi-host swarm. It opens one Zenoh session
//! (listening on its endpoint, multicast off, the deployment's user/password when given), answers
//! the launches addressed to its name ([`control`]), and for each run: writes the agents'
//! configuration to its own run folder with its own iceoryx2 run id, bridges the run's topics that
//! cross hosts between its iceoryx2 and Zenoh, spawns its agents and supervises them (the
//! launch's [`Supervisor`] and its staged stop), publishes their exits, and when the run ends
//! (the launch asks, the launch's liveliness token goes away, or Ctrl-C) stops them, removes the
//! run's iceoryx2 resources and waits for the next launch.

use crate::config::{Fault, ModelSpec, VisionSpec};
use crate::control::{self, Answer, ClockReply, Event, Files, LaunchRequest, Pong};
use crate::record::write_json_atomic;
use crate::stop::{clean_up_run, leftovers};
use crate::summary::AgentEnd;
use crate::supervise::{Supervisor, describe_status};
use broker_free_ipc::bridge::{self, Forwarding};
use broker_free_ipc::zenoh::{ZenohConfig, ZenohTransport};
use broker_free_ipc::{Node, RunId, Transport};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use swarm_protocol::agent_to_agent::{FeatureChunk, GossipExchange};
use swarm_protocol::gossip::{AsyncReport, PeerMessage};
use swarm_protocol::orchestrator_to_agent::Command;
use swarm_protocol::topics;
use zenoh::Wait;

/// How `swarm host` was started.
#[derive(Debug, Clone)]
pub struct HostOptions {
    /// The Zenoh endpoint to listen on, e.g. `tcp/10.0.0.2:7447`.
    pub listen: String,
    /// The name launches address this host by.
    pub name: String,
    /// The deployment's credential: `user:password` lines; the first is this host's own.
    pub credentials: Option<PathBuf>,
    /// The `agent` binary.
    pub agent_bin: PathBuf,
    /// Where each run's folder is made (`<folder>/<run>/`).
    pub folder: PathBuf,
    /// The Zenoh link lease this host announces ([`ZenohConfig::lease_ms`]).
    pub lease_ms: Option<u64>,
    /// Encrypted (QUIC) links with these TLS files ([`ZenohConfig::tls`]); `None`: plain TCP.
    pub tls: Option<broker_free_ipc::zenoh::TlsFiles>,
}

/// `swarm host` could not serve.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    /// The credentials file cannot be read or has no `user:password` line.
    #[error("--credentials {path}: {reason}")]
    Credentials {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The Zenoh session could not be opened.
    #[error(transparent)]
    Open(#[from] broker_free_ipc::zenoh::ZenohOpenError),
    /// A Zenoh declaration failed.
    #[error("zenoh: cannot declare {what}: {source}")]
    Declare {
        /// What was declared.
        what: String,
        /// Zenoh's reason.
        #[source]
        source: zenoh::Error,
    },
}

/// Reads a credentials file: the first `user:password` line.
pub fn read_credentials(path: &Path) -> Result<(String, String), HostError> {
    let bad = |reason: String| HostError::Credentials {
        path: path.to_owned(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read it: {e}")))?;
    let line = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .ok_or_else(|| bad("empty; expected a `user:password` line".into()))?;
    match line.split_once(':') {
        Some((u, p)) if !u.trim().is_empty() && !p.trim().is_empty() => {
            Ok((u.trim().to_owned(), p.trim().to_owned()))
        }
        _ => Err(bad(
            "the first line is not `user:password` with both parts non-empty".into(),
        )),
    }
}

/// Serves launches until `interrupt` is set.
pub fn serve(opts: &HostOptions, interrupt: &AtomicBool) -> Result<(), HostError> {
    let (user, password) = match &opts.credentials {
        Some(p) => {
            let (u, pw) = read_credentials(p)?;
            (Some(u), Some(pw))
        }
        None => (None, None),
    };
    let config = ZenohConfig {
        listen: vec![opts.listen.clone()],
        connect: Vec::new(),
        user,
        password,
        dictionary_file: opts.credentials.clone(),
        multicast: false,
        lease_ms: opts.lease_ms,
        tls: opts.tls.clone(),
        name: Some(format!("host {}", opts.name)),
    };
    let idle_run = RunId::new("swarm-host").unwrap_or_else(|_| RunId::unique("host"));
    let zenoh = ZenohTransport::open(&idle_run, &config)?;
    let key = format!("swarm-ctl/host/{}/*", opts.name);
    let queries = zenoh
        .session()
        .declare_queryable(key.clone())
        .wait()
        .map_err(|source| HostError::Declare { what: key, source })?;
    println!(
        "listening name={} endpoint={} pid={}",
        opts.name,
        opts.listen,
        std::process::id()
    );
    while !interrupt.load(Ordering::Relaxed) {
        let Ok(Some(query)) = queries.recv_timeout(Duration::from_millis(100)) else {
            continue;
        };
        match verb(&query) {
            "ping" => reply(
                &query,
                &Pong {
                    name: opts.name.clone(),
                    busy_with: None,
                },
            ),
            "clock" => reply_clock(&query),
            "files" => {
                let files = payload::<RunName>(&query).map_or_else(
                    |reason| Files {
                        files: Vec::new(),
                        problems: vec![reason],
                    },
                    |r| run_files(&opts.folder, &r.run),
                );
                reply(&query, &files);
            }
            "launch" => {
                let request: Result<LaunchRequest, String> = payload(&query);
                let started = request.and_then(|r| ActiveRun::start(opts, &zenoh, r));
                match started {
                    Ok((mut run, answer)) => {
                        reply(&query, &answer);
                        drop(query);
                        println!("run {} started local={}", run.run, run.local);
                        let why = run.serve(opts, &queries, interrupt);
                        println!("run {} ended: {why}", run.run);
                    }
                    Err(reason) => {
                        eprintln!("swarm host: launch refused: {reason}");
                        reply(&query, &Answer::Refused { reason });
                    }
                }
            }
            other => reply(
                &query,
                &Answer::Refused {
                    reason: format!("{other}: no run is going on here"),
                },
            ),
        }
    }
    println!("stopped");
    Ok(())
}

/// Answers a clock query at once: the host's clock when it came and when the reply leaves.
fn reply_clock(query: &zenoh::query::Query) {
    let received_us = swarm_protocol::trace::now_us();
    reply(
        query,
        &ClockReply {
            received_us,
            replied_us: swarm_protocol::trace::now_us(),
        },
    );
}

#[derive(serde::Deserialize)]
struct RunName {
    run: String,
}

/// The most bytes of files one `files` answer carries.
const MAX_FILES_BYTES: u64 = 256 << 20;

/// The trace events and logs of `run` in its folder under `folder`.
fn run_files(folder: &Path, run: &str) -> Files {
    let mut out = Files::default();
    // A valid run id names no other folder (no `/`, no `..`).
    let run = match RunId::new(run) {
        Ok(r) => r,
        Err(e) => {
            out.problems.push(format!("run {run:?}: {e}"));
            return out;
        }
    };
    let dir = folder.join(run.as_str());
    let mut total = 0u64;
    for (sub, ext) in [("trace", "json"), ("logs", "log")] {
        let Ok(entries) = std::fs::read_dir(dir.join(sub)) else {
            continue;
        };
        let mut paths: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == ext))
            .collect();
        paths.sort();
        for p in paths {
            let name = format!(
                "{sub}/{}",
                p.file_name().unwrap_or_default().to_string_lossy()
            );
            let size = std::fs::metadata(&p).map_or(0, |m| m.len());
            if total + size > MAX_FILES_BYTES {
                out.problems.push(format!(
                    "{}: {size} bytes would pass the {MAX_FILES_BYTES} bytes one answer carries; left on the host",
                    p.display()
                ));
                continue;
            }
            match std::fs::read(&p) {
                Ok(bytes) => {
                    total += size;
                    out.files
                        .push((name, String::from_utf8_lossy(&bytes).into_owned()));
                }
                Err(e) => out.problems.push(format!("{}: {e}", p.display())),
            }
        }
    }
    out
}

fn verb(query: &zenoh::query::Query) -> &str {
    query.key_expr().as_str().rsplit('/').next().unwrap_or("")
}

fn payload<T: serde::de::DeserializeOwned>(query: &zenoh::query::Query) -> Result<T, String> {
    let bytes = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    serde_json::from_slice(&bytes).map_err(|e| format!("not a valid request: {e}"))
}

fn reply(query: &zenoh::query::Query, value: &impl serde::Serialize) {
    let text = serde_json::to_vec(value).unwrap_or_default();
    if let Err(e) = query.reply(query.key_expr().clone(), text).wait() {
        tracing::warn!(error = %e, "reply not sent");
    }
}

/// One run's part on this host.
struct ActiveRun {
    run: RunId,
    local: RunId,
    name: String,
    grace: Duration,
    session: zenoh::Session,
    sup: Supervisor,
    forwardings: Vec<Forwarding>,
    stops: Vec<(u32, <Node as Transport>::Publisher<Command>)>,
    node: Option<Node>,
    launcher: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    _token: zenoh::liveliness::LivelinessToken,
}

impl ActiveRun {
    fn start(
        opts: &HostOptions,
        zenoh: &ZenohTransport,
        req: LaunchRequest,
    ) -> Result<(Self, Answer), String> {
        let run = RunId::new(&req.run).map_err(|e| format!("run {:?}: {e}", req.run))?;
        let n = req.config.followers;
        if req.agents.is_empty() {
            return Err("no agents assigned to this host".into());
        }
        if let Some(a) = req.agents.iter().find(|&&a| a > n) {
            return Err(format!(
                "agent {a} assigned, but the run has agents 0..={n}"
            ));
        }
        let vision = match &req.config.perception.model {
            ModelSpec::Vision(spec) => Some(spec.clone()),
            _ => None,
        };
        let max = swarm_protocol::topics::MAX_AGENTS_PER_HOST;
        if req.agents.len() > max {
            return Err(format!(
                "{} agents assigned to host {}: a host runs at most {max}",
                req.agents.len(),
                opts.name
            ));
        }
        let local = control::local_run(&run, req.host_index);
        let folder = opts.folder.join(run.as_str());
        let logs = folder.join("logs");
        std::fs::create_dir_all(&logs).map_err(|e| format!("{}: {e}", logs.display()))?;
        let trace_dir = folder.join("trace");
        if req.trace {
            std::fs::create_dir_all(&trace_dir)
                .map_err(|e| format!("{}: {e}", trace_dir.display()))?;
        }
        let mut config = req.config.clone();
        config.run_id = local.as_str().to_owned();
        config.frames = None;
        config.hosted = Some(req.agents.clone());
        let config_path = folder.join("agent-config.json");
        write_json_atomic(&config_path, &config).map_err(|e| format!("{e:#}"))?;
        let node = Node::open(&local, "host").map_err(|e| format!("iceoryx2: {e}"))?;
        let mut stops = Vec::new();
        for &a in &req.agents {
            let route = topics::command(a);
            let p = node
                .publisher::<Command>(route.topic(), route.qos())
                .map_err(|e| format!("iceoryx2: {e}"))?;
            stops.push((a, p));
        }
        let forwardings = host_bridges(&zenoh.with_run(&run), &node, &req, vision.as_ref())?;
        let session = zenoh.session().clone();
        let token = session
            .liveliness()
            .declare_token(control::host_token(run.as_str(), &opts.name))
            .wait()
            .map_err(|e| format!("zenoh liveliness token: {e}"))?;
        let launcher = session
            .liveliness()
            .declare_subscriber(control::orchestrator_token(run.as_str()))
            .history(true)
            .wait()
            .map_err(|e| format!("zenoh liveliness subscriber: {e}"))?;
        let mut active = Self {
            run: run.clone(),
            local: local.clone(),
            name: opts.name.clone(),
            grace: Duration::from_millis(req.stop_grace_ms),
            session,
            sup: Supervisor::new(),
            forwardings,
            stops,
            node: Some(node),
            launcher,
            _token: token,
        };
        let pids = active.spawn_agents(opts, &req, &config_path, &logs, &trace_dir)?;
        let answer = Answer::Started {
            local_run: local.as_str().to_owned(),
            folder: folder.display().to_string(),
            pids,
        };
        Ok((active, answer))
    }

    /// Spawns the host's agents of the run; on an error the ones started so far are stopped.
    fn spawn_agents(
        &mut self,
        opts: &HostOptions,
        req: &LaunchRequest,
        config_path: &Path,
        logs: &Path,
        trace_dir: &Path,
    ) -> Result<Vec<(u32, u32)>, String> {
        let config_arg = config_path.display().to_string();
        let mut pids = Vec::new();
        for &id in &req.agents {
            let mut args = vec![
                "--config".to_owned(),
                config_arg.clone(),
                "--id".to_owned(),
                id.to_string(),
            ];
            if let Some((_, f)) = req.faults.iter().find(|(a, _)| *a == id) {
                let f = Fault::parse(f).map_err(|e| format!("fault of agent {id}: {e}"))?;
                args.push(format!("--fault={}", f.to_arg()));
            }
            if req.trace {
                args.push(format!(
                    "--trace-out={}",
                    trace_dir.join(format!("agent-{id}.json")).display()
                ));
            }
            let log = logs.join(format!("agent-{id}.log"));
            match self.sup.spawn(id, &opts.agent_bin, &args, Some(&log)) {
                Ok(pid) => pids.push((id, pid)),
                Err(e) => {
                    self.stop();
                    return Err(format!("{e}"));
                }
            }
        }
        Ok(pids)
    }

    /// Serves the run until it ends; returns why it ended.
    fn serve(
        &mut self,
        opts: &HostOptions,
        queries: &zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
        interrupt: &AtomicBool,
    ) -> String {
        loop {
            if interrupt.load(Ordering::Relaxed) {
                self.stop();
                return "interrupted (Ctrl-C): agents stopped".into();
            }
            for (agent, status) in self.sup.poll_exits() {
                let event = Event {
                    host: self.name.clone(),
                    agent,
                    status: describe_status(status),
                };
                tracing::warn!(agent, status = %event.status, "agent exited");
                let text = serde_json::to_vec(&event).unwrap_or_default();
                let _ = self
                    .session
                    .put(control::events_key(self.run.as_str()), text)
                    .wait();
            }
            while let Ok(Some(sample)) = self.launcher.try_recv() {
                match sample.kind() {
                    zenoh::sample::SampleKind::Put => {}
                    zenoh::sample::SampleKind::Delete => {
                        self.stop();
                        // A launch on this machine that died (SIGKILL) left its own iceoryx2
                        // files of the run: only dead nodes are removed, so a launch that is
                        // alive (its link to this host is down) keeps its own.
                        clean_up_launch(&self.run);
                        return "the launch is gone (its liveliness token was dropped): agents stopped"
                            .into();
                    }
                }
            }
            let Ok(Some(query)) = queries.recv_timeout(Duration::from_millis(50)) else {
                continue;
            };
            match verb(&query) {
                "ping" => reply(
                    &query,
                    &Pong {
                        name: opts.name.clone(),
                        busy_with: Some(self.run.as_str().to_owned()),
                    },
                ),
                "clock" => reply_clock(&query),
                "stop" => {
                    let answer = self.stop();
                    reply(&query, &answer);
                    return "stopped by the launch".into();
                }
                other => reply(
                    &query,
                    &Answer::Refused {
                        reason: format!(
                            "{other}: host {} is busy with run {}",
                            opts.name, self.run
                        ),
                    },
                ),
            }
        }
    }

    /// The staged stop of this host's agents, then the removal of the run's resources.
    fn stop(&mut self) -> Answer {
        let stops = &self.stops;
        let ask = || {
            for (id, p) in stops {
                if let Err(e) = p.send(&Command::Stop) {
                    tracing::debug!(agent = id, error = %e, "stop request not sent");
                }
            }
        };
        let agents: Vec<AgentEnd> = self
            .sup
            .stop(ask, self.grace)
            .into_iter()
            .map(|(agent, pid, e)| AgentEnd {
                agent,
                pid,
                stage: e.stage().to_owned(),
                status: describe_status(e.status()),
            })
            .collect();
        self.forwardings.clear();
        self.stops.clear();
        self.node.take();
        clean_up_run(&self.local);
        Answer::Stopped {
            agents,
            leftovers: leftovers(&self.local),
        }
    }
}

/// Removes the dead nodes of the launch's own iceoryx2 run `run` on this machine and, when no
/// process of the run is left, its files. Does nothing when the launch runs elsewhere, and
/// leaves a live launch's files alone.
fn clean_up_launch(run: &RunId) {
    use broker_free_ipc::liveness::{remove_dead_nodes, remove_run_leftovers};
    if let Err(e) = remove_dead_nodes(run) {
        tracing::debug!(error = %e, "dead-node cleanup of the launch's run");
    }
    // Refuses (StillInUse) while a node of the run lives.
    if let Err(e) = remove_run_leftovers(run) {
        tracing::debug!(error = %e, "leftovers of the launch's run");
    }
}

/// The host's bridges of one run: the commands of its agents from Zenoh, their hellos and
/// reports onto Zenoh, and the topics that cross to and from the other hosts.
fn host_bridges(
    zr: &ZenohTransport,
    node: &Node,
    req: &LaunchRequest,
    vision: Option<&VisionSpec>,
) -> Result<Vec<Forwarding>, String> {
    let n = req.config.followers;
    let asynchronous = req.config.asynchronous.is_some();
    let mut forwardings = Vec::new();
    let fwd_err = |e: bridge::ForwardError| format!("bridge: {e}");
    for &a in &req.agents {
        let route = topics::command(a);
        forwardings.push(
            bridge::forward::<Command>(zr, node, route.topic(), route.qos()).map_err(fwd_err)?,
        );
    }
    let hellos = topics::hellos(n);
    forwardings.push(
        bridge::forward::<swarm_protocol::agent_to_orchestrator::Hello>(
            node,
            zr,
            hellos.topic(),
            hellos.qos(),
        )
        .map_err(fwd_err)?,
    );
    let reports = topics::reports(n);
    forwardings.push(
        bridge::forward::<swarm_protocol::agent_to_orchestrator::RoundReport>(
            node,
            zr,
            reports.topic(),
            reports.qos(),
        )
        .map_err(fwd_err)?,
    );
    // Every agent not listed here is on another host: the owner table needs only "here or
    // not", so the others are put on a host index of their own.
    let h = req.host_index as usize;
    let owner: Vec<usize> = (0..=n)
        .map(|a| if req.agents.contains(&a) { h } else { h + 1 })
        .collect();
    // `vision`: a predecessor whose successor is on another host sends its frames' feature
    // packets, relayed by the launch; frames between agents of this host stay zero-copy.
    if let Some(spec) = vision {
        let crossing = control::features_crossing(&owner);
        if spec.pipeline.subpixel && !crossing.is_empty() {
            return Err(format!(
                "`vision` with `subpixel = true`: the pairs ({}) straddle hosts, and sub-pixel refinement needs the predecessor's pixels, which do not cross hosts; set `subpixel = false` or put each pair on one host",
                crossing
                    .iter()
                    .map(|a| format!("{a}, {}", a + 1))
                    .collect::<Vec<_>>()
                    .join("; ")
            ));
        }
        for a in crossing {
            let route = topics::features(a);
            if owner[a as usize] == h {
                forwardings.push(
                    bridge::forward::<FeatureChunk>(node, zr, route.topic(), route.qos())
                        .map_err(fwd_err)?,
                );
            } else {
                forwardings.push(
                    bridge::forward_to::<FeatureChunk>(
                        zr,
                        node,
                        &control::relay_features(a),
                        route.topic(),
                        route.qos(),
                    )
                    .map_err(fwd_err)?,
                );
            }
        }
    }
    if asynchronous {
        let reports = topics::async_reports(n);
        forwardings.push(
            bridge::forward::<AsyncReport>(node, zr, reports.topic(), reports.qos())
                .map_err(fwd_err)?,
        );
    }
    for a in control::boundary(&owner) {
        if owner[a as usize] != h {
            continue;
        }
        let f = if asynchronous {
            let route = topics::peer(a);
            bridge::forward::<PeerMessage>(node, zr, route.topic(), route.qos())
        } else {
            let route = topics::gossip(a);
            bridge::forward::<GossipExchange>(node, zr, route.topic(), route.qos())
        };
        forwardings.push(f.map_err(fwd_err)?);
    }
    for a in control::gossip_in(&owner, h) {
        let f = if asynchronous {
            let route = topics::peer(a);
            bridge::forward_to::<PeerMessage>(
                zr,
                node,
                &control::relay_of(route.topic()),
                route.topic(),
                route.qos(),
            )
        } else {
            let route = topics::gossip(a);
            bridge::forward_to::<GossipExchange>(
                zr,
                node,
                &control::relay(a),
                route.topic(),
                route.qos(),
            )
        };
        forwardings.push(f.map_err(fwd_err)?);
    }
    Ok(forwardings)
}
