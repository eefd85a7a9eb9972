//! The end of a run: the staged stop of the agents and the removal of the run's resources.

use super::summary::AgentEnd;
use super::supervise::{Supervisor, describe_status};
use broker_free_ipc::RunId;
use std::path::Path;
use std::time::{Duration, Instant};
use swarm_protocol::orchestrator_to_agent::Command;
use swarm_protocol::ports::OrchestratorPorts;

/// Stops every agent in stages: ask (a [`Command::Stop`] to each agent, which writes what it
/// has queued and exits), wait `grace`; SIGTERM, wait `grace`; SIGKILL. Returns how each agent
/// process ended.
pub(super) fn stop_agents(
    ports: &OrchestratorPorts,
    sup: &mut Supervisor,
    grace: Duration,
) -> Vec<AgentEnd> {
    let ask = || {
        for (id, c) in ports.commands.iter().enumerate() {
            if let Err(e) = c.send(&Command::Stop) {
                tracing::debug!(agent = id, error = %e, "stop request not sent");
            }
        }
    };
    sup.stop(ask, grace)
        .into_iter()
        .map(|(agent, pid, e)| AgentEnd {
            agent,
            pid,
            stage: e.stage().to_owned(),
            status: describe_status(e.status()),
        })
        .collect()
}

/// Once every process of the run has exited: removes the resources of dead nodes (agents that
/// were killed cannot clean up after themselves) and the run's leftover files. Agents that exit
/// at the same moment clean up too, so this retries for a moment while nodes are still listed.
pub(crate) fn clean_up_run(run: &RunId) {
    use broker_free_ipc::liveness::{LeftoverError, remove_dead_nodes, remove_run_leftovers};
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        if let Err(e) = remove_dead_nodes(run) {
            tracing::debug!(error = %e, "dead-node cleanup");
        }
        match remove_run_leftovers(run) {
            Ok(_) => return,
            Err(LeftoverError::StillInUse { .. }) if Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => {
                tracing::warn!(run = %run, error = %e, "run leftovers not removed");
                return;
            }
        }
    }
}

/// Files under /dev/shm and the iceoryx2 folders that carry the run's prefix.
pub fn leftovers(run: &RunId) -> Vec<String> {
    let prefix = run.iceoryx_prefix();
    let mut out = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        collect_matching(Path::new(dir), &prefix, &mut out, 0);
    }
    out
}

fn collect_matching(dir: &Path, needle: &str, out: &mut Vec<String>, depth: u32) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        if e.file_name().to_string_lossy().contains(needle) {
            out.push(path.display().to_string());
        } else if depth < 4 && e.file_type().is_ok_and(|t| t.is_dir()) {
            collect_matching(&path, needle, out, depth + 1);
        }
    }
}
