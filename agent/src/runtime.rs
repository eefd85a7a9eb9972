//! The agent process: it joins the run, serves commands until it is stopped, notices a dead
//! orchestrator or a silent one, injects the faults the supervision tests ask for, and leaves
//! the run clean. The round itself is [`crate::round`].

use crate::asynchronous::{AsyncExit, AsyncRun};
use crate::error::AgentError;
use crate::round::Participant;
use broker_free_ipc::{Node, RunId};
use std::time::{Duration, Instant};
use swarm_protocol::agent_to_orchestrator::Hello;
use swarm_protocol::config::{AgentConfig, Fault};
use swarm_protocol::orchestrator_to_agent::Command;
use swarm_protocol::ports::AsyncAgentPorts;
use swarm_protocol::topics;

/// How the agent's run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// It received [`Command::Stop`] (the binary exits with status 0).
    Stopped,
    /// Its orchestrator (parent process) is gone.
    OrchestratorGone,
    /// No command for longer than the silence deadline.
    Silence,
}

/// How the agent was started (its command line).
#[derive(Debug, Clone)]
pub struct Options {
    /// The run configuration, read from the `--config` JSON `swarm launch` wrote.
    pub config: AgentConfig,
    /// This agent's id (0 = leader).
    pub id: u32,
    /// A fault to inject.
    pub fault: Option<Fault>,
}

/// One agent on one run.
pub struct Agent {
    id: u32,
    config: AgentConfig,
    fault: Option<Fault>,
    participant: Participant,
    /// The `async` schedule's ports (`None` in lock-step runs).
    async_ports: Option<AsyncAgentPorts>,
    /// Declared last: dropped after every port opened on it.
    node: Node,
}

impl std::fmt::Debug for Agent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Agent")
            .field("id", &self.id)
            .field("run", &self.node.run_id())
            .finish_non_exhaustive()
    }
}

impl Agent {
    /// Validates the configuration, joins the run and opens every port, then says hello.
    pub fn start(opts: Options) -> Result<Self, AgentError> {
        let c = &opts.config;
        let n = c.followers;
        if opts.id > n {
            return Err(AgentError::Config(format!(
                "agent id {} is larger than the number of followers {n}",
                opts.id
            )));
        }
        if c.targets.len() != n as usize {
            return Err(AgentError::Config(format!(
                "{} target cells for {n} followers",
                c.targets.len()
            )));
        }
        let run = RunId::new(&c.run_id).map_err(|e| AgentError::Config(e.to_string()))?;
        let id = opts.id;
        let node = Node::open(&run, &topics::agent_node(id))?;
        let participant = Participant::new(c, id, &node)?;
        let async_ports = match c.asynchronous {
            Some(spec) if spec.tick_hz.is_finite() && spec.tick_hz > 0.0 => {
                Some(AsyncAgentPorts::open(&node, id, n)?)
            }
            Some(spec) => {
                return Err(AgentError::Config(format!(
                    "asynchronous.tick_hz = {}: expected a finite rate > 0",
                    spec.tick_hz
                )));
            }
            None => None,
        };
        let agent = Self {
            id,
            config: opts.config,
            fault: opts.fault,
            participant,
            async_ports,
            node,
        };
        match agent.fault {
            Some(Fault::ExitBeforeHello) => {
                eprintln!("agent {id}: fault: exiting before the hello");
                std::process::exit(3);
            }
            Some(Fault::NoHello) => {
                eprintln!("agent {id}: fault: joined the run, never saying hello");
                loop {
                    std::thread::sleep(Duration::from_secs(3600));
                }
            }
            _ => {}
        }
        agent.hello()?;
        tracing::info!(agent = id, run = %run, "agent ready");
        Ok(agent)
    }

    fn hello(&self) -> Result<(), AgentError> {
        self.participant.ports.hello.send(&Hello {
            agent: self.id,
            pid: std::process::id(),
        })?;
        Ok(())
    }

    /// Serves commands until stopped, orphaned or silenced.
    pub fn serve(&mut self) -> Result<Exit, AgentError> {
        let parent = std::os::unix::process::parent_id();
        let poll = Duration::from_millis(self.config.waits.liveness_poll_ms.max(1));
        let silence = Duration::from_millis(self.config.waits.silence_ms);
        let mut last_command = Instant::now();
        let mut commanded = false;
        loop {
            let Some(command) = self.participant.ports.commands.recv_timeout(poll)? else {
                if !commanded {
                    // Until the first command, say hello again each poll period: a hello lost
                    // in a full buffer (many agents starting at once) must not stall the start.
                    self.hello()?;
                }
                if std::os::unix::process::parent_id() != parent {
                    tracing::warn!(agent = self.id, parent, "orchestrator gone: exiting");
                    return Ok(Exit::OrchestratorGone);
                }
                if last_command.elapsed() >= silence {
                    tracing::warn!(agent = self.id, "no command for too long: exiting");
                    return Ok(Exit::Silence);
                }
                continue;
            };
            last_command = Instant::now();
            commanded = true;
            match command {
                Command::Round(cmd) => {
                    if self.injected_fault(cmd.round) {
                        continue;
                    }
                    let _s = tracing::info_span!("command", agent = self.id, round = cmd.round)
                        .entered();
                    self.participant.round(&cmd)?;
                }
                Command::Stop if self.fault == Some(Fault::IgnoreStop) => {
                    tracing::warn!(agent = self.id, "fault: ignoring the stop request");
                }
                Command::Stop => return Ok(Exit::Stopped),
                Command::Start => {
                    if let (Some(spec), Some(ports)) =
                        (self.config.asynchronous, self.async_ports.as_ref())
                    {
                        let mut run = AsyncRun::new(
                            &mut self.participant,
                            ports,
                            spec,
                            self.config.seed,
                            self.config.followers,
                            self.fault,
                        );
                        return Ok(match run.run(poll, silence)? {
                            AsyncExit::Stopped => Exit::Stopped,
                            AsyncExit::OrchestratorGone => Exit::OrchestratorGone,
                            AsyncExit::Silence => Exit::Silence,
                        });
                    }
                }
                Command::Position(_) | Command::Arrived(_) | Command::Heartbeat => {}
            }
        }
    }

    /// Applies an injected fault; `true` means "do nothing for this command".
    fn injected_fault(&self, round: u64) -> bool {
        match self.fault {
            Some(Fault::CrashAfterRound(k)) if round > k => {
                eprintln!("agent {}: fault: crashing at round {round}", self.id);
                std::process::exit(3);
            }
            Some(Fault::AbortAfterRound(k)) if round > k => {
                eprintln!("agent {}: fault: aborting at round {round}", self.id);
                std::process::abort();
            }
            Some(Fault::SilentAfterRound(k)) if round > k => true,
            _ => false,
        }
    }

    /// Leaves the run: writes the frames still queued, closes this agent's ports, then removes
    /// the resources of dead processes of the run (for example an orchestrator that was killed)
    /// and, if this was the last process of the run, the run's leftover files.
    ///
    /// With `orchestrator_cleans_up` (the agent was asked to stop, so the orchestrator is alive
    /// and removes the run's resources once every agent has exited) the clean-up is left to it:
    /// listing and checking every node of the run in every agent costs O(N²) at the end of a
    /// large run (81 debug-build agents: seconds, past the stop's grace).
    pub fn leave(mut self, orchestrator_cleans_up: bool) {
        let id = self.id;
        let run = self.node.run_id().clone();
        self.participant.finish();
        drop(self);
        if orchestrator_cleans_up {
            return;
        }
        match broker_free_ipc::liveness::remove_dead_nodes(&run) {
            Ok(r) if !r.removed.is_empty() => {
                tracing::info!(agent = id, removed = r.removed.len(), "cleaned dead nodes");
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(agent = id, error = %e, "dead-node cleanup failed"),
        }
        // Refused (harmlessly) while other processes of the run are alive.
        let _ = broker_free_ipc::liveness::remove_run_leftovers(&run);
    }
}
