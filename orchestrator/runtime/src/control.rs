//! What a launch and a `swarm host` say to each other over Zenoh, and which of a run's topics
//! cross hosts.
//!
//! Control messages are JSON on key expressions under `swarm-ctl/` (apart from the run's
//! topics, `swarm/<run>/...`): a launch asks a host with a Zenoh query
//! (`swarm-ctl/host/<name>/{ping,clock,launch,stop,files}`) and the host replies; the host publishes its
//! agents' exits on `swarm-ctl/run/<run>/event`. Each side holds a liveliness token of the run
//! (`swarm-ctl/run/<run>/orchestrator`, `swarm-ctl/run/<run>/host/<name>`): Zenoh drops it when
//! the process dies or its link goes down, and the other side ends its part of the run.
//!
//! The topics: agents on one host talk iceoryx2 only; the run's commands, hellos and reports
//! cross between each host and the launch, and a gossip exchange whose pair straddles two hosts
//! goes through the launch's session ([`relay`]): every host talks only to the launch, the one
//! session it is sure to be connected to. In `async` runs the same holds for the peer messages
//! (lock protocol, captures, exchanges) of the agents at a block edge ([`relay_of`]), and the
//! agents' async reports cross from each host to the launch.

use crate::config::AgentConfig;
use crate::summary::AgentEnd;
use broker_free_ipc::{RunId, Topic};
use serde::{Deserialize, Serialize};

/// The query a launch sends to learn that a host is up and who it is.
pub fn ping_key(host: &str) -> String {
    format!("swarm-ctl/host/{host}/ping")
}

/// The query that asks a host to start its agents of a run.
pub fn launch_key(host: &str) -> String {
    format!("swarm-ctl/host/{host}/launch")
}

/// The query that asks a host to stop its agents of a run.
pub fn stop_key(host: &str) -> String {
    format!("swarm-ctl/host/{host}/stop")
}

/// The query a launch sends several times at registration to estimate the host's clock offset
/// (the host answers a [`ClockReply`]).
pub fn clock_key(host: &str) -> String {
    format!("swarm-ctl/host/{host}/clock")
}

/// The query that asks a host for the trace events and logs of a run it ended ([`Files`]).
pub fn files_key(host: &str) -> String {
    format!("swarm-ctl/host/{host}/files")
}

/// Where a host publishes what happens to its agents of `run`.
pub fn events_key(run: &str) -> String {
    format!("swarm-ctl/run/{run}/event")
}

/// The launch's liveliness token of `run`.
pub fn orchestrator_token(run: &str) -> String {
    format!("swarm-ctl/run/{run}/orchestrator")
}

/// Host `host`'s liveliness token of `run`.
pub fn host_token(run: &str, host: &str) -> String {
    format!("swarm-ctl/run/{run}/host/{host}")
}

/// Every host's liveliness token of `run`.
pub fn host_tokens(run: &str) -> String {
    format!("swarm-ctl/run/{run}/host/*")
}

/// A host's answer to a ping.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Pong {
    /// The host's `--name`.
    pub name: String,
    /// The run it serves now, if any.
    pub busy_with: Option<String>,
}

/// A host's answer to a clock query: its clock (`swarm_protocol::trace::now_us`) when the
/// query came and when it replied, microseconds since the Unix epoch.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct ClockReply {
    /// The query came.
    pub received_us: f64,
    /// The reply left.
    pub replied_us: f64,
}

/// The files of a run a host sends back (`files` query, body `{"run": ...}`): its agents'
/// trace events (`trace/agent-<id>.json`) and logs (`logs/agent-<id>.log`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Files {
    /// (path relative to the host's run folder, content).
    pub files: Vec<(String, String)>,
    /// Files that could not be read, in words.
    pub problems: Vec<String>,
}

/// What a host is asked to run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LaunchRequest {
    /// The run id (the Zenoh key prefix every host shares).
    pub run: String,
    /// The index of this host in the hosts file (names its local iceoryx2 run id).
    pub host_index: u32,
    /// The agents this host runs.
    pub agents: Vec<u32>,
    /// The run's agent configuration (the host writes it to its own run folder with its local
    /// run id).
    pub config: AgentConfig,
    /// `--fault` arguments of this host's agents (agent, `Fault::to_arg`).
    pub faults: Vec<(u32, String)>,
    /// Each stage of the staged stop, milliseconds.
    pub stop_grace_ms: u64,
    /// Whether the agents record trace events (`--trace-out`), fetched with the `files` query.
    #[serde(default)]
    pub trace: bool,
}

/// A host's answer to a launch or stop request.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "answer", rename_all = "kebab-case")]
pub enum Answer {
    /// The agents are started (their bridges first).
    Started {
        /// The host's iceoryx2 run id for this run.
        local_run: String,
        /// The host's run folder (agent configuration, logs).
        folder: String,
        /// (agent, process id).
        pids: Vec<(u32, u32)>,
    },
    /// The agents are stopped and the run's resources removed.
    Stopped {
        /// How each agent ended.
        agents: Vec<AgentEnd>,
        /// Shared-memory files of the run still there after the clean-up.
        leftovers: Vec<String>,
    },
    /// The request was refused; nothing was started.
    Refused {
        /// Why, in words.
        reason: String,
    },
}

/// What a host tells the launch while a run goes on.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Event {
    /// The host.
    pub host: String,
    /// The agent that exited.
    pub agent: u32,
    /// Its exit status, described.
    pub status: String,
}

/// The iceoryx2 run id of `run` on host `index`: another id than the launch's, so a host on
/// the launch's own machine shares no topic with it (its bridges would otherwise forward the
/// launch's messages back to it).
pub fn local_run(run: &RunId, index: u32) -> RunId {
    let hash = run
        .as_str()
        .bytes()
        .fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
    let head: String = run.as_str().chars().take(24).collect();
    let head = head.trim_end_matches('-');
    RunId::new(&format!("{head}-{:08x}-h{index}", hash as u32))
        .unwrap_or_else(|_| RunId::unique("host"))
}

/// The Zenoh topic on which the launch relays agent `sender`'s gossip to the other hosts.
pub fn relay(sender: u32) -> Topic {
    relay_of(swarm_protocol::topics::gossip(sender).topic())
}

/// The Zenoh topic on which the launch relays agent `sender`'s feature packets (`vision`) to
/// its successor's host.
pub fn relay_features(sender: u32) -> Topic {
    relay_of(swarm_protocol::topics::features(sender).topic())
}

/// The Zenoh topic on which the launch relays `topic` (an agent's gossip, or in `async` runs
/// its peer messages: lock protocol, captures, exchanges) to the other hosts.
pub fn relay_of(topic: &Topic) -> Topic {
    Topic::new(&format!("relay/{}", topic.as_str())).unwrap_or_else(|_| topic.clone())
}

/// The agents whose successor is on another host: their frames cross hosts as feature
/// packets (`vision`).
pub fn features_crossing(owner: &[usize]) -> Vec<u32> {
    (0..owner.len().saturating_sub(1))
        .filter(|&a| owner[a] != owner[a + 1])
        .map(|a| a as u32)
        .collect()
}

/// Which host runs each agent (`owner[agent]` = host index).
pub fn owners(assignment: &[Vec<u32>], followers: u32) -> Vec<usize> {
    let mut owner = vec![0; followers as usize + 1];
    for (h, agents) in assignment.iter().enumerate() {
        for &a in agents {
            if let Some(o) = owner.get_mut(a as usize) {
                *o = h;
            }
        }
    }
    owner
}

/// The agents whose gossip crosses hosts: those with a neighbour on another host.
pub fn boundary(owner: &[usize]) -> Vec<u32> {
    (0..owner.len())
        .filter(|&a| {
            (a > 0 && owner[a - 1] != owner[a]) || (a + 1 < owner.len() && owner[a + 1] != owner[a])
        })
        .map(|a| a as u32)
        .collect()
}

/// The gossip host `h` must receive from other hosts: senders on other hosts with a neighbour
/// on `h`.
pub fn gossip_in(owner: &[usize], h: usize) -> Vec<u32> {
    (0..owner.len())
        .filter(|&a| {
            owner[a] != h
                && ((a > 0 && owner[a - 1] == h) || (a + 1 < owner.len() && owner[a + 1] == h))
        })
        .map(|a| a as u32)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_agents_at_a_block_edge_gossip_across_hosts() {
        // 0 1 2 | 3 4 5 | 6 7 8
        let a = vec![vec![0, 1, 2], vec![3, 4, 5], vec![6, 7, 8]];
        let owner = owners(&a, 8);
        assert_eq!(boundary(&owner), vec![2, 3, 5, 6]);
        assert_eq!(gossip_in(&owner, 0), vec![3]);
        assert_eq!(gossip_in(&owner, 1), vec![2, 6]);
        assert_eq!(gossip_in(&owner, 2), vec![5]);
    }

    #[test]
    fn only_the_last_agent_of_a_block_sends_features_across() {
        let a = vec![vec![0, 1, 2], vec![3, 4, 5], vec![6, 7, 8]];
        assert_eq!(features_crossing(&owners(&a, 8)), vec![2, 5]);
        let one = vec![vec![0, 1, 2, 3]];
        assert!(features_crossing(&owners(&one, 3)).is_empty());
        assert_ne!(relay_features(2), relay(2));
    }

    #[test]
    fn a_hosts_local_run_id_differs_from_the_runs_and_from_other_hosts() {
        let run = RunId::new("a-run-id-that-is-quite-long-for-a-run-0123456789").expect("id");
        let (a, b) = (local_run(&run, 0), local_run(&run, 1));
        assert_ne!(a, b);
        assert_ne!(a, run);
        assert!(a.as_str().ends_with("-h0"), "{a}");
    }
}
