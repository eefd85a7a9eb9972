//! The agents of a launch on this machine: child processes of the launch, supervised here.

use super::{Fault, Fleet, RunFiles};
use crate::options::{LaunchError, LaunchOptions};
use crate::stop::stop_agents;
use crate::summary::AgentEnd;
use crate::supervise::{Supervisor, describe_status};
use std::path::{Path, PathBuf};
use std::time::Duration;
use swarm_protocol::ports::OrchestratorPorts;
use swarm_protocol::trace;

/// Agents `0..=N` as child processes ([`Supervisor`]), each with its log in `<out>/logs/`.
#[derive(Debug)]
pub struct LocalFleet {
    sup: Supervisor,
    followers: u32,
    trace_dir: PathBuf,
}

impl LocalFleet {
    /// Spawns every agent `0..=followers` (they start in parallel; no hello is awaited). An
    /// agent that cannot be spawned stops the ones started before it.
    pub fn spawn(
        opts: &LaunchOptions,
        followers: u32,
        files: &RunFiles,
        ports: &OrchestratorPorts,
    ) -> Result<Self, LaunchError> {
        let mut sup = Supervisor::new();
        let config_arg = files.config.display().to_string();
        for id in 0..=followers {
            let mut args = vec![
                "--config".to_owned(),
                config_arg.clone(),
                "--id".to_owned(),
                id.to_string(),
            ];
            if let Some((_, f)) = opts.faults.iter().find(|(a, _)| *a == id) {
                args.push(format!("--fault={}", f.to_arg()));
            }
            if opts.trace.is_some() {
                args.push(format!(
                    "--trace-out={}",
                    files.trace.join(format!("agent-{id}.json")).display()
                ));
            }
            let log_path = files.logs.join(format!("agent-{id}.log"));
            if let Err(e) = sup.spawn(id, &opts.agent_bin, &args, Some(&log_path)) {
                // The agents started so far must not outlive the error.
                let _ = stop_agents(ports, &mut sup, opts.stop_grace);
                return Err(e.into());
            }
        }
        Ok(Self {
            sup,
            followers,
            trace_dir: files.trace.clone(),
        })
    }
}

impl Fleet for LocalFleet {
    fn fault(&mut self) -> Option<Fault> {
        let (agent, status) = *self.sup.poll_exits().first()?;
        Some(Fault::AgentExited {
            agent,
            status: describe_status(status),
            host: None,
        })
    }

    fn stop(&mut self, ports: &OrchestratorPorts, grace: Duration) -> Vec<AgentEnd> {
        stop_agents(ports, &mut self.sup, grace)
    }

    fn merge_trace(&self, own: PathBuf, path: &Path) -> std::io::Result<()> {
        let mut inputs = vec![own];
        let mut names = vec![(0, "orchestrator".to_owned())];
        for id in 0..=self.followers {
            inputs.push(self.trace_dir.join(format!("agent-{id}.json")));
            let name = if id == 0 {
                "agent 0 (leader)".to_owned()
            } else {
                format!("agent {id}")
            };
            names.push((id + 1, name));
        }
        trace::merge(&inputs, &names, path).map(|_| ())
    }
}
