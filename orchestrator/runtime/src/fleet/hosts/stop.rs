//! Stopping a run over hosts: the stop request to every started host, how each ended, and the
//! files fetched from each.

use super::*;

impl RemoteRun {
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
                    agents.extend(self.lost_agents(h, &exits));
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
        self.stop_bridges();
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

    /// How the agents of host `h`, which is lost, ended: as it reported them before the stop
    /// (`exits`), else unknown.
    fn lost_agents(&self, h: usize, exits: &[Event]) -> Vec<AgentEnd> {
        let host = &self.plan.hosts[h];
        host.agents
            .iter()
            .map(|&a| {
                let exit = exits.iter().find(|e| e.agent == a);
                AgentEnd {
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
                }
            })
            .collect()
    }

    /// Stops the launch's bridges and records what each moved (and the commands it sent).
    fn stop_bridges(&mut self) {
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
    }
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
