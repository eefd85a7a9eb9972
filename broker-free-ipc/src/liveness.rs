//! Liveness: which processes of a run are alive, which died, and removal of the stale
//! resources a dead process left behind (iceoryx2's dead-node view).
//!
//! These functions need no open [`Node`](crate::Node): the orchestrator can call them for a
//! run id after a child exited.

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::{CallbackProgression, ipc};

use crate::names::{self, RunId};

/// What iceoryx2 knows about a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Liveness {
    /// Its process is alive.
    Alive,
    /// Its process died without cleaning up.
    Dead,
    /// No permission to tell.
    Inaccessible,
    /// Its resources are inconsistent.
    Undefined,
}

/// One node of a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// iceoryx2's unique node id (decimal).
    pub id: String,
    /// The node name (e.g. `agent-3`), empty if unknown.
    pub name: String,
    /// The owning process, if known.
    pub pid: Option<i32>,
    /// Alive or dead.
    pub liveness: Liveness,
}

/// What a removal of dead nodes did: every dead node found is in exactly one of the two lists.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub removed: Vec<NodeInfo>,
    /// Dead nodes that could not be removed, with iceoryx2's reason.
    pub failed: Vec<(NodeInfo, String)>,
}

/// Listing or cleaning nodes failed.
#[derive(Debug, thiserror::Error)]
pub enum LivenessError {
    /// A derived name is invalid.
    #[error(transparent)]
    Name(#[from] names::NameError),
    /// iceoryx2 could not list the nodes.
    #[error("cannot list the nodes of run {run} ({source:?})")]
    List {
        /// The run whose nodes were to be listed.
        run: RunId,
        /// Why iceoryx2 could not list them.
        #[source]
        source: iceoryx2::node::NodeListFailure,
    },
}

fn info<V: NodeView>(view: &V, liveness: Liveness) -> NodeInfo {
    let (name, pid) = match view.details() {
        Some(d) => (d.name().as_str().to_owned(), Some(d.process_id().value())),
        None => (String::new(), None),
    };
    NodeInfo {
        id: view.id().to_string(),
        name,
        pid,
        liveness,
    }
}

fn state_info(state: &NodeState<ipc::Service>) -> NodeInfo {
    match state {
        NodeState::Alive(v) => info(v, Liveness::Alive),
        NodeState::Dead(v) => info(v, Liveness::Dead),
        NodeState::Inaccessible(id) => NodeInfo {
            id: id.to_string(),
            name: String::new(),
            pid: None,
            liveness: Liveness::Inaccessible,
        },
        NodeState::Undefined(id) => NodeInfo {
            id: id.to_string(),
            name: String::new(),
            pid: None,
            liveness: Liveness::Undefined,
        },
    }
}

/// Every node of run `run`.
pub fn list_nodes(run: &RunId) -> Result<Vec<NodeInfo>, LivenessError> {
    list_nodes_with(&names::iceoryx_config(run)?, run)
}

/// The dead nodes of run `run`, without removing them.
pub fn dead_nodes(run: &RunId) -> Result<Vec<NodeInfo>, LivenessError> {
    Ok(list_nodes(run)?
        .into_iter()
        .filter(|n| n.liveness == Liveness::Dead)
        .collect())
}

/// Removes the stale resources of every dead node of run `run`.
pub fn remove_dead_nodes(run: &RunId) -> Result<CleanupReport, LivenessError> {
    remove_dead_nodes_with(&names::iceoryx_config(run)?, run)
}

pub(crate) fn list_nodes_with(
    config: &Config,
    run: &RunId,
) -> Result<Vec<NodeInfo>, LivenessError> {
    let mut out = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        out.push(state_info(&state));
        CallbackProgression::Continue
    })
    .map_err(|source| LivenessError::List {
        run: run.clone(),
        source,
    })?;
    Ok(out)
}

pub(crate) fn remove_dead_nodes_with(
    config: &Config,
    run: &RunId,
) -> Result<CleanupReport, LivenessError> {
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(|source| LivenessError::List {
        run: run.clone(),
        source,
    })?;
    let mut report = CleanupReport::default();
    for view in dead {
        let node = info(&view, Liveness::Dead);
        match view.blocking_remove_stale_resources(std::time::Duration::from_secs(1)) {
            Ok(()) => {
                tracing::info!(run = %run, node = %node.name, pid = ?node.pid, "removed stale resources of dead node");
                report.removed.push(node);
            }
            Err(e) => {
                tracing::warn!(run = %run, node = %node.name, pid = ?node.pid, error = ?e, "cannot remove dead node");
                report.failed.push((node, format!("{e:?}")));
            }
        }
    }
    Ok(report)
}

/// End-of-run housekeeping failed.
#[derive(Debug, thiserror::Error)]
pub enum LeftoverError {
    /// Listing the run's nodes failed.
    #[error(transparent)]
    Liveness(#[from] LivenessError),
    /// Processes of the run are still registered; nothing was removed.
    #[error(
        "run {run} still has {nodes} node(s) ({names}); leftovers are only removed once every process has exited"
    )]
    StillInUse {
        /// The run whose leftovers were to be removed.
        run: RunId,
        /// How many nodes of the run, alive or dead, are still registered.
        nodes: usize,
        /// Their node names, comma-separated, for the message.
        names: String,
    },
    /// A file could not be removed.
    #[error("cannot remove {path}")]
    Remove {
        /// The run's `/dev/shm` node-counter segment that could not be removed.
        path: std::path::PathBuf,
        /// Why the OS refused to remove it.
        #[source]
        source: std::io::Error,
    },
}

/// Removes what iceoryx2 deliberately keeps after the last process of a run is gone: its
/// 16-byte node-counter segment in `/dev/shm` (`<prefix>…node….global_mgmt`). Call it when every
/// process of the run has exited (the orchestrator at the end of a run, tests at their end).
/// Refuses, with [`LeftoverError::StillInUse`], while any node of the run is registered.
/// Returns the number of files removed.
pub fn remove_run_leftovers(run: &RunId) -> Result<usize, LeftoverError> {
    let nodes = list_nodes(run)?;
    if !nodes.is_empty() {
        return Err(LeftoverError::StillInUse {
            run: run.clone(),
            nodes: nodes.len(),
            names: nodes
                .iter()
                .map(|n| n.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    let prefix = run.iceoryx_prefix();
    let mut removed = 0;
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return Ok(0);
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(&prefix) && name.ends_with(".global_mgmt") {
            let path = entry.path();
            match std::fs::remove_file(&path) {
                Ok(()) => removed += 1,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => return Err(LeftoverError::Remove { path, source }),
            }
        }
    }
    tracing::debug!(run = %run, removed, "removed run leftovers");
    Ok(removed)
}
