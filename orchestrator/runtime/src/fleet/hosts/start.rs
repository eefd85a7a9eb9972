//! Starting a run over hosts: the session, every host's answer, the clocks, the bridges, the
//! watchers of lost hosts and exits, and the launch request to every host.

use super::*;
use broker_free_ipc::RunId;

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
        let zenoh = connect(plan, opts)?;
        let session = zenoh.session().clone();
        wait_for_hosts(&session, plan, opts)?;
        let clocks = host_clocks(&session, plan);
        let (commands, sent, forwardings) = bridges(&zenoh, node, plan, config)?;
        let watch = watch(&session, &run)?;
        let mut remote = Self {
            plan: plan.clone(),
            session,
            run: run.as_str().to_owned(),
            forwardings,
            commands: Some(commands),
            sent,
            started: vec![false; plan.hosts.len()],
            pids: Vec::new(),
            lost: watch.lost,
            exits: watch.exits,
            exits_before_stop: Vec::new(),
            ends: Vec::new(),
            leftovers: Vec::new(),
            clocks,
            out_dir: opts.out_dir.clone(),
            relayed: Vec::new(),
            _token: watch.token,
            _watch: watch.subscribers,
        };
        remote.request_launch(plan, opts, config)?;
        Ok(remote)
    }

    /// Asks every host to start its agents; on a refusal (or no answer) every started host is
    /// stopped again.
    fn request_launch(
        &mut self,
        plan: &HostsPlan,
        opts: &LaunchOptions,
        config: &AgentConfig,
    ) -> Result<(), HostsError> {
        let run = &opts.run_id;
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
                    let session = self.session.clone();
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
                    self.started[h] = true;
                    self.pids.extend(pids);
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
            self.stop(opts.stop_grace);
            return Err(e);
        }
        Ok(())
    }
}

/// The launch's Zenoh session, connected to every host's endpoint with the deployment's
/// credential.
fn connect(plan: &HostsPlan, opts: &LaunchOptions) -> Result<ZenohTransport, HostsError> {
    let run = opts.run_id.clone();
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
        name: Some("launch".to_owned()),
    };
    let zenoh = ZenohTransport::open(&run, &zc);
    if let Some(d) = &dict {
        let _ = std::fs::remove_file(d);
    }
    Ok(zenoh?)
}

/// Waits until every host answers a ping (within the start-up timeout); a host busy with
/// another run is an error at once.
fn wait_for_hosts(
    session: &zenoh::Session,
    plan: &HostsPlan,
    opts: &LaunchOptions,
) -> Result<(), HostsError> {
    // Every host must answer before any is asked to start anything.
    let deadline = Instant::now() + opts.startup_timeout;
    let mut up = vec![false; plan.hosts.len()];
    loop {
        for (h, host) in plan.hosts.iter().enumerate() {
            if up[h] {
                continue;
            }
            if let Some(p) = get_json::<Pong>(
                session,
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
        refused_handshake(plan, &up)?;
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
    Ok(())
}

/// An error for the first host that has not answered yet and refused this launch's handshake
/// ([`handshake`]): its credential or its certificate.
fn refused_handshake(plan: &HostsPlan, up: &[bool]) -> Result<(), HostsError> {
    for (host, _) in plan.hosts.iter().zip(up).filter(|(_, u)| !**u) {
        let Some(why) = handshake::refused(&host.endpoint) else {
            continue;
        };
        let what = match why {
            handshake::Refusal::Credential => "it closed the Zenoh handshake, so it does not \
                accept this launch's credential (auth.user/password; or the hosts file has no \
                [auth])"
                .to_owned(),
            handshake::Refusal::Certificate(w) => format!(
                "the TLS handshake failed on a certificate ({w}): [tls] signed by another \
                 authority, or the host's certificate does not name its endpoint's address"
            ),
        };
        return Err(HostsError::HandshakeRefused {
            host: host.name.clone(),
            endpoint: host.endpoint.clone(),
            what,
            file: plan.path.display().to_string(),
        });
    }
    Ok(())
}

/// Each host's clock offset, estimated once at registration (and printed).
fn host_clocks(session: &zenoh::Session, plan: &HostsPlan) -> Vec<Option<ClockEstimate>> {
    let clocks: Vec<Option<ClockEstimate>> = plan
        .hosts
        .iter()
        .map(|host| {
            let c = estimate_clock(session, &host.name);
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
    clocks
}

/// The agents' command senders on Zenoh (counted), and the launch's bridges: the hellos and
/// reports into `node`'s iceoryx2 ports, and the relays of the topics that cross hosts.
#[allow(clippy::type_complexity)]
fn bridges(
    zenoh: &ZenohTransport,
    node: &Node,
    plan: &HostsPlan,
    config: &AgentConfig,
) -> Result<(Vec<CommandSender>, Arc<ForwardCounters>, Vec<Forwarding>), HostsError> {
    let n = config.followers;
    // Every agent's commands go onto Zenoh from the launch itself: an iceoryx2 topic and a
    // forwarding thread per agent would cost ~20 open files each (1,025 agents would not fit
    // a 20,000 limit).
    let sent = Arc::new(ForwardCounters::default());
    let commands = swarm_protocol::ports::command_senders(zenoh, n)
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
    >(zenoh, node, hellos.topic(), hellos.qos())?);
    let reports = topics::reports(n);
    forwardings.push(bridge::forward::<
        swarm_protocol::agent_to_orchestrator::RoundReport,
    >(zenoh, node, reports.topic(), reports.qos())?);
    let assignment: Vec<Vec<u32>> = plan.hosts.iter().map(|h| h.agents.clone()).collect();
    let owner = control::owners(&assignment, n);
    let asynchronous = config.asynchronous.is_some();
    if asynchronous {
        let reports = topics::async_reports(n);
        forwardings.push(bridge::forward::<AsyncReport>(
            zenoh,
            node,
            reports.topic(),
            reports.qos(),
        )?);
    }
    for a in control::boundary(&owner) {
        if asynchronous {
            let route = topics::peer(a);
            forwardings.push(bridge::forward_to::<PeerMessage>(
                zenoh,
                zenoh,
                route.topic(),
                &control::relay_of(route.topic()),
                route.qos(),
            )?);
        } else {
            let route = topics::gossip(a);
            forwardings.push(bridge::forward_to::<GossipExchange>(
                zenoh,
                zenoh,
                route.topic(),
                &control::relay(a),
                route.qos(),
            )?);
        }
    }
    // `vision`: the feature packets of each predecessor whose successor is on another host.
    if matches!(config.perception.model, crate::config::ModelSpec::Vision(_)) {
        for a in control::features_crossing(&owner) {
            let route = topics::features(a);
            forwardings.push(bridge::forward_to::<FeatureChunk>(
                zenoh,
                zenoh,
                route.topic(),
                &control::relay_features(a),
                route.qos(),
            )?);
        }
    }
    Ok((commands, sent, forwardings))
}

/// The launch's liveliness token, and the watchers of lost hosts and of agent exits.
struct Watch {
    token: zenoh::liveliness::LivelinessToken,
    lost: Arc<Mutex<Vec<String>>>,
    exits: Arc<Mutex<Vec<Event>>>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

/// Declares the launch's liveliness token and the watchers of the hosts' tokens and events.
fn watch(session: &zenoh::Session, run: &RunId) -> Result<Watch, HostsError> {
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
                    let alive =
                        get_json::<Pong>(&session, &control::ping_key(&name), None, LOST_CONFIRM)
                            .is_some();
                    if alive {
                        // A host drops its token at every normal end of a run, too.
                        tracing::debug!(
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
    Ok(Watch {
        token,
        lost,
        exits,
        subscribers: vec![watch_lost, watch_exits],
    })
}

/// Writes `text` to `path`, readable by this user only.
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
