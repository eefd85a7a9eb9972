//! Where the agents of a run run: the seam between the round driver and the machines.
//!
//! A [`Placement`] says where a launch puts its agents before any is started: on this machine,
//! or on the hosts of a hosts file (`swarm launch --hosts`). It knows each one's limits, opens
//! the launch's ports and starts a [`Fleet`]. The round driver only sees the fleet: it asks it
//! for faults between waits, and the launch stops it at the end. The two fleets are
//! [`local::LocalFleet`] (agent processes supervised here) and [`hosts::RemoteRun`] (each host
//! spawns and supervises its own agents; bridges carry the topics).

pub mod hosts;
pub mod local;

use crate::config::AgentConfig;
use crate::options::{LaunchError, LaunchOptions};
use crate::summary::AgentEnd;
use broker_free_ipc::Node;
use std::path::{Path, PathBuf};
use std::time::Duration;
use swarm_protocol::ports::OrchestratorPorts;
use swarm_protocol::topics::{MAX_AGENTS_PER_HOST, MAX_FOLLOWERS, MAX_FOLLOWERS_OVER_HOSTS};
use swarm_scenario::Scenario;
use swarm_scenario::hosts::HostsPlan;

/// A fault of the fleet that ends the run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Fault {
    /// An agent exited while the run went on.
    AgentExited {
        /// The agent.
        agent: u32,
        /// Its exit status, in words.
        status: String,
        /// Its host, for a launch over hosts (`None`: this machine; its log is here).
        host: Option<String>,
    },
    /// A host's liveliness token dropped (its agents and the reason go into the summary's
    /// message at the stop, [`Fleet::annotate`]).
    HostLost {
        /// The host.
        host: String,
    },
}

/// The agents of one run, wherever they run: what the round driver and the launch need of them.
pub trait Fleet {
    /// The first fault of the run so far, for the driver to end the run with at once (rather
    /// than at the round timeout).
    fn fault(&mut self) -> Option<Fault>;

    /// Stops every agent in stages and returns how each ended.
    fn stop(&mut self, ports: &OrchestratorPorts, grace: Duration) -> Vec<AgentEnd>;

    /// Resources of the run the fleet's machines still hold after the stop, beyond this
    /// machine's own (which the launch lists itself).
    fn leftovers(&self) -> Vec<String> {
        Vec::new()
    }

    /// The run's end message, with what the fleet learned at the stop (e.g. a lost host).
    fn annotate(&self, message: String) -> String {
        message
    }

    /// Merges the run's trace into `path`: the orchestrator's own events in `own`, the agents'
    /// events from where the fleet keeps them.
    fn merge_trace(&self, own: PathBuf, path: &Path) -> std::io::Result<()>;

    /// `summary.json`'s `hosts`: how each host's part ended (`None` on one machine).
    fn hosts_json(&self) -> Option<Vec<serde_json::Value>> {
        None
    }

    /// `summary.json`'s `bridges`: what each of the launch's bridges moved (`None` on one
    /// machine).
    fn bridges_json(&self) -> Option<Vec<serde_json::Value>> {
        None
    }
}

/// Where a launch puts its agents.
#[derive(Debug, Clone, Copy)]
pub enum Placement<'a> {
    /// Every agent is a child process of the launch, on this machine.
    ThisMachine,
    /// The hosts of a hosts file spawn the agents it assigns them.
    Hosts(&'a HostsPlan),
}

impl Placement<'_> {
    /// The follower count as `u32` (the wire's agent ids), refused above this placement's
    /// limit: [`MAX_FOLLOWERS`] on one machine, [`MAX_FOLLOWERS_OVER_HOSTS`] over hosts.
    pub fn followers(&self, s: &Scenario) -> Result<u32, LaunchError> {
        let max = match self {
            Placement::ThisMachine => MAX_FOLLOWERS,
            Placement::Hosts(_) => MAX_FOLLOWERS_OVER_HOSTS,
        };
        match u32::try_from(s.swarm.followers) {
            Ok(n) if (2..=max).contains(&s.swarm.followers) => Ok(n),
            _ => Err(LaunchError::Scenario {
                origin: s.origin.clone(),
                reason: match self {
                    Placement::Hosts(_) => format!(
                        "swarm.followers = {}: a swarm launched over hosts has 2..={max} followers \
                         (at most {MAX_AGENTS_PER_HOST} agents on each host)",
                        s.swarm.followers
                    ),
                    Placement::ThisMachine => format!(
                        "swarm.followers = {}: a launched swarm has 2..={max} followers on one host \
                         (over several hosts, `swarm launch --hosts`, up to {MAX_FOLLOWERS_OVER_HOSTS}; \
                         `swarm simulate` and `swarm bench --mode simulate` take up to {})",
                        s.swarm.followers,
                        Scenario::MAX_FOLLOWERS
                    ),
                },
            }),
        }
    }

    /// Checks what this machine must allow before anything is written: over hosts, the
    /// open-file limit the launch's bridges need for `agents` agents (raised when it can be).
    pub fn check_limits(&self, agents: u64) -> Result<(), LaunchError> {
        if let Placement::Hosts(_) = self {
            let needed = crate::limits::open_files_needed_over_hosts(agents);
            // A limit that cannot be read is not checked (iceoryx2 names what fails, if anything).
            match crate::limits::raise_open_files(needed) {
                Ok(limit) if limit < needed => {
                    return Err(LaunchError::OpenFiles {
                        agents,
                        needed,
                        limit,
                    });
                }
                Ok(_) => {}
                Err(e) => eprintln!("swarm launch: warning: cannot read the open-file limit: {e}"),
            }
        }
        Ok(())
    }

    /// Opens the launch's lock-step ports on `node`: over hosts without command senders (the
    /// fleet's Zenoh publishers take their place in [`Placement::start`]).
    pub fn open_ports(
        &self,
        node: &Node,
        n: u32,
    ) -> Result<OrchestratorPorts, broker_free_ipc::PortOpenError> {
        match self {
            Placement::ThisMachine => OrchestratorPorts::open(node, n),
            Placement::Hosts(_) => OrchestratorPorts::open_listening(node, n),
        }
    }

    /// Starts every agent (without waiting for their hellos): spawns them here, or asks every
    /// host to. On an error no agent of the run is left running.
    pub fn start(
        &self,
        opts: &LaunchOptions,
        config: &AgentConfig,
        files: &RunFiles,
        node: &Node,
        ports: &mut OrchestratorPorts,
    ) -> Result<Box<dyn Fleet>, LaunchError> {
        match self {
            Placement::ThisMachine => Ok(Box::new(local::LocalFleet::spawn(
                opts,
                config.followers,
                files,
                ports,
            )?)),
            Placement::Hosts(plan) => {
                let mut remote = hosts::RemoteRun::start(plan, opts, config, node)
                    .map_err(|e| LaunchError::Hosts(Box::new(e)))?;
                ports.commands = remote.take_commands();
                Ok(Box::new(remote))
            }
        }
    }
}

/// Where a run's files go on this machine.
#[derive(Debug, Clone)]
pub struct RunFiles {
    /// The agents' configuration, `<out>/agent-config.json`.
    pub config: PathBuf,
    /// The agents' logs, `<out>/logs/`.
    pub logs: PathBuf,
    /// The trace events, `<out>/trace/` (with `--trace`).
    pub trace: PathBuf,
}
