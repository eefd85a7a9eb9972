//! Supervising agent processes: spawn, notice exits, stop in stages (ask, wait, SIGTERM, wait,
//! SIGKILL), and wait for every child so none is left behind as a zombie.

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Spawning an agent failed.
#[derive(Debug, thiserror::Error)]
pub enum SpawnError {
    /// The OS could not start the agent binary (e.g. missing or not executable).
    #[error("cannot start agent {id} ({program})")]
    Start {
        /// Id of the agent that was to be started.
        id: u32,
        /// The agent binary as given (`--agent-bin` or the one next to `swarm`).
        program: PathBuf,
        /// Why the OS could not spawn it.
        #[source]
        source: std::io::Error,
    },
}

/// How an agent's process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// It exited on its own (or after the stop request).
    Exited(ExitStatus),
    /// It exited after SIGTERM.
    Terminated(ExitStatus),
    /// It had to be killed (SIGKILL).
    Killed(ExitStatus),
}

impl Ending {
    /// The process's exit status, whichever stage it ended at.
    pub fn status(self) -> ExitStatus {
        match self {
            Self::Exited(s) | Self::Terminated(s) | Self::Killed(s) => s,
        }
    }

    /// `"exited"`, `"terminated"` or `"killed"`.
    pub fn stage(self) -> &'static str {
        match self {
            Self::Exited(_) => "exited",
            Self::Terminated(_) => "terminated",
            Self::Killed(_) => "killed",
        }
    }
}

/// `"exit status 3"` or `"killed by signal 6 (SIGABRT)"`.
pub fn describe_status(status: ExitStatus) -> String {
    if let Some(code) = status.code() {
        format!("exit status {code}")
    } else if let Some(sig) = status.signal() {
        let name = Signal::try_from(sig).map(|s| s.as_str()).unwrap_or("?");
        format!("killed by signal {sig} ({name})")
    } else {
        format!("{status}")
    }
}

/// One supervised agent.
#[derive(Debug)]
struct Supervised {
    id: u32,
    child: Child,
    ending: Option<Ending>,
}

/// The agent processes of one run: it spawns them, notices exits and stops them in stages;
/// every child it spawned is waited for.
#[derive(Debug, Default)]
pub struct Supervisor {
    agents: Vec<Supervised>,
}

impl Supervisor {
    /// An empty supervisor.
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts agent `id` as `program args...` in its own process group (so a Ctrl-C at the
    /// terminal reaches only the orchestrator, which then stops the agents in stages).
    /// Its stderr is appended to `log` (or inherited when `None`).
    pub fn spawn(
        &mut self,
        id: u32,
        program: &Path,
        args: &[String],
        log: Option<&Path>,
    ) -> Result<u32, SpawnError> {
        let start = |source| SpawnError::Start {
            id,
            program: program.to_path_buf(),
            source,
        };
        let mut cmd = Command::new(program);
        cmd.args(args).stdin(Stdio::null()).stdout(Stdio::null());
        if let Some(log) = log {
            let file = std::fs::File::create(log).map_err(start)?;
            cmd.stderr(file);
        }
        cmd.process_group(0);
        let child = cmd.spawn().map_err(start)?;
        let pid = child.id();
        tracing::debug!(agent = id, pid, "agent spawned");
        self.agents.push(Supervised {
            id,
            child,
            ending: None,
        });
        Ok(pid)
    }

    /// Agents that have exited since the last call (reaped without blocking).
    pub fn poll_exits(&mut self) -> Vec<(u32, ExitStatus)> {
        let mut out = Vec::new();
        for a in &mut self.agents {
            if a.ending.is_none()
                && let Ok(Some(status)) = a.child.try_wait()
            {
                a.ending = Some(Ending::Exited(status));
                out.push((a.id, status));
            }
        }
        out
    }

    /// Whether every agent has exited (and been reaped).
    pub fn all_exited(&mut self) -> bool {
        self.poll_exits();
        self.agents.iter().all(|a| a.ending.is_some())
    }

    /// Stops every agent still running: `ask()` (the stop request), wait until no agent has
    /// exited for `grace`; SIGTERM, wait the same way; SIGKILL and wait. Returns how each agent (id, process id) ended.
    pub fn stop(&mut self, ask: impl FnOnce(), grace: Duration) -> Vec<(u32, u32, Ending)> {
        self.poll_exits();
        if self.agents.iter().any(|a| a.ending.is_none()) {
            ask();
            self.wait_all(grace, Ending::Exited);
        }
        if self.agents.iter().any(|a| a.ending.is_none()) {
            self.signal_all(Signal::SIGTERM);
            self.wait_all(grace, Ending::Terminated);
        }
        if self.agents.iter().any(|a| a.ending.is_none()) {
            for a in &mut self.agents {
                if a.ending.is_none() {
                    tracing::warn!(agent = a.id, "agent did not stop: SIGKILL");
                    // Killing an exited-but-unreaped child is harmless.
                    let _ = a.child.kill();
                    match a.child.wait() {
                        Ok(status) => a.ending = Some(Ending::Killed(status)),
                        Err(e) => tracing::error!(agent = a.id, error = %e, "wait failed"),
                    }
                }
            }
        }
        self.agents
            .iter()
            .filter_map(|a| a.ending.map(|e| (a.id, a.child.id(), e)))
            .collect()
    }

    fn signal_all(&mut self, signal: Signal) {
        for a in &mut self.agents {
            if a.ending.is_none() {
                let pid = i32::try_from(a.child.id()).unwrap_or(i32::MAX);
                if let Err(e) = kill(Pid::from_raw(pid), signal) {
                    tracing::debug!(agent = a.id, error = %e, ?signal, "signal failed");
                }
            }
        }
    }

    /// Waits until every agent has exited, or until none has exited for `grace`: a stage ends
    /// when the agents stop making progress, not at a fixed time, so hundreds of agents that
    /// exit one after the other on two cores (each closing its ports on the shared topics) are
    /// not signalled while they are still exiting, and a hung agent costs `grace` after the last
    /// exit.
    fn wait_all(&mut self, grace: Duration, stage: fn(ExitStatus) -> Ending) {
        let mut deadline = Instant::now() + grace;
        loop {
            let mut running = false;
            for a in &mut self.agents {
                if a.ending.is_none() {
                    match a.child.try_wait() {
                        Ok(Some(status)) => {
                            a.ending = Some(stage(status));
                            deadline = Instant::now() + grace;
                        }
                        Ok(None) => running = true,
                        Err(_) => running = true,
                    }
                }
            }
            if !running || Instant::now() >= deadline {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for Supervisor {
    /// Never leave a child behind: kill and reap whatever still runs.
    fn drop(&mut self) {
        for a in &mut self.agents {
            if a.ending.is_none() {
                let _ = a.child.kill();
                let _ = a.child.wait();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sh(script: &str) -> Vec<String> {
        vec!["-c".to_owned(), script.to_owned()]
    }

    #[test]
    fn a_crashed_child_is_reported_with_its_exit_status() {
        let mut s = Supervisor::new();
        s.spawn(4, Path::new("/bin/sh"), &sh("exit 3"), None)
            .expect("spawn");
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut exits = Vec::new();
        while exits.is_empty() && Instant::now() < deadline {
            exits = s.poll_exits();
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(exits.len(), 1);
        assert_eq!(exits[0].0, 4);
        assert_eq!(describe_status(exits[0].1), "exit status 3");
    }

    #[test]
    fn a_child_ignoring_the_request_and_sigterm_is_killed_in_the_last_stage() {
        let dir = tempfile::tempdir().expect("tempdir");
        let ready = dir.path().join("trap-installed");
        let mut s = Supervisor::new();
        // The shell says when its trap is in place (it writes `ready`): a SIGTERM before that
        // would end it at the TERM stage, not the KILL stage this test is about.
        s.spawn(
            1,
            Path::new("/bin/sh"),
            &sh(&format!(
                "trap '' TERM; : > '{}'; while true; do sleep 0.05; done",
                ready.display()
            )),
            None,
        )
        .expect("spawn");
        s.spawn(2, Path::new("/bin/sh"), &sh("exec sleep 30"), None)
            .expect("spawn");
        // A hang detector, not a speed assertion.
        let deadline = Instant::now() + Duration::from_secs(60);
        while !ready.exists() {
            assert!(
                Instant::now() < deadline,
                "the shell never installed its trap"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        let mut asked = false;
        let endings = s.stop(|| asked = true, Duration::from_millis(300));
        assert!(asked);
        let by_id = |id| {
            endings
                .iter()
                .find(|(i, _, _)| *i == id)
                .map(|(_, _, e)| *e)
        };
        assert!(endings.iter().all(|(_, pid, _)| *pid > 0), "{endings:?}");
        assert!(matches!(by_id(1), Some(Ending::Killed(_))), "{endings:?}");
        assert!(
            matches!(by_id(2), Some(Ending::Terminated(_))),
            "{endings:?}"
        );
        assert!(s.all_exited());
        let status = by_id(1).expect("ended").status();
        assert_eq!(describe_status(status), "killed by signal 9 (SIGKILL)");
    }
}
