//! Processes started on a host of a [`Lab`]: [`HostChild`], read line by line as it prints.

use std::io::{BufRead, Read};
use std::path::Path;
use std::process::Stdio;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::Lab;

impl Lab {
    /// Starts `program args` on host `h` with piped stdin, stdout and stderr (see [`HostChild`]).
    pub fn spawn(&self, h: usize, program: &Path, args: &[&str]) -> HostChild {
        self.spawn_env(h, program, args, &[])
    }

    /// [`Lab::spawn`] with the environment variables `env` set for the program.
    pub fn spawn_env(
        &self,
        h: usize,
        program: &Path,
        args: &[&str],
        env: &[(&str, &str)],
    ) -> HostChild {
        let mut c = self.command(h, program);
        c.envs(env.iter().copied());
        c.args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let mut child = c
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {} on host {h}: {e}", program.display()));
        let (tx, rx) = std::sync::mpsc::channel();
        let stdout = child.stdout.take().map(|out| {
            std::thread::spawn(move || {
                for line in std::io::BufReader::new(out).lines() {
                    let Ok(line) = line else { break };
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            })
        });
        let stderr = child.stderr.take().map(|mut err| {
            std::thread::spawn(move || {
                let mut text = String::new();
                let _ = err.read_to_string(&mut text);
                text
            })
        });
        HostChild {
            name: format!("{} {} on host {h}", program.display(), args.join(" ")),
            stdin: child.stdin.take(),
            child,
            lines: rx,
            seen: Vec::new(),
            stdout,
            stderr,
        }
    }
}

/// A process started by [`Lab::spawn`]: its stdout is read line by line as it comes; closing
/// its stdin is the way to ask it to stop. Dropping it kills it.
#[derive(Debug)]
pub struct HostChild {
    name: String,
    child: std::process::Child,
    stdin: Option<std::process::ChildStdin>,
    lines: std::sync::mpsc::Receiver<String>,
    seen: Vec<String>,
    stdout: Option<JoinHandle<()>>,
    stderr: Option<JoinHandle<String>>,
}

/// How a [`HostChild`] ended.
#[derive(Debug)]
pub struct HostExit {
    /// Its exit status.
    pub status: std::process::ExitStatus,
    /// Every stdout line it printed.
    pub stdout: Vec<String>,
    /// Its stderr.
    pub stderr: String,
}

impl HostChild {
    /// Waits (up to `limit`, a hang detector) for a stdout line starting with `prefix` and
    /// returns it; panics with what the process said if it exits or the limit passes first.
    pub fn wait_line(&mut self, prefix: &str, limit: Duration) -> String {
        let deadline = Instant::now() + limit;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self
                .lines
                .recv_timeout(left.min(Duration::from_millis(100)))
            {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.starts_with(prefix) {
                        return line;
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    let exit = self.wait(Duration::from_secs(10));
                    panic!(
                        "{} exited ({}) before printing {prefix:?}; stdout {:?}; stderr:\n{}",
                        self.name, exit.status, exit.stdout, exit.stderr
                    );
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) if left.is_zero() => {
                    let _ = self.child.kill();
                    let exit = self.wait(Duration::from_secs(10));
                    panic!(
                        "{}: no line {prefix:?} within {limit:?}; stdout {:?}; stderr:\n{}",
                        self.name, exit.stdout, exit.stderr
                    );
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            }
        }
    }

    /// Its process id (the program's own: the namespace wrappers exec it).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Kills it with SIGKILL (no clean-up of its own: the fault a test injects).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
    }

    /// Whether it has exited (without waiting).
    pub fn exited(&mut self) -> bool {
        !matches!(self.child.try_wait(), Ok(None))
    }

    /// Closes its stdin (the request to stop).
    pub fn close_stdin(&mut self) {
        self.stdin.take();
    }

    /// Waits for it to exit (killing it after `limit`, a hang detector) and returns its output.
    pub fn wait(&mut self, limit: Duration) -> HostExit {
        let deadline = Instant::now() + limit;
        let status = loop {
            match self.child.try_wait() {
                Ok(Some(status)) => break status,
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                Ok(None) => {
                    let _ = self.child.kill();
                    match self.child.wait() {
                        Ok(s) => break s,
                        Err(e) => panic!("{}: wait failed: {e}", self.name),
                    }
                }
                Err(e) => panic!("{}: wait failed: {e}", self.name),
            }
        };
        if let Some(t) = self.stdout.take() {
            let _ = t.join();
        }
        self.seen.extend(self.lines.try_iter());
        HostExit {
            status,
            stdout: self.seen.clone(),
            stderr: self
                .stderr
                .take()
                .and_then(|t| t.join().ok())
                .unwrap_or_default(),
        }
    }

    /// Closes its stdin and waits for it (see [`HostChild::wait`]).
    pub fn stop(&mut self, limit: Duration) -> HostExit {
        self.close_stdin();
        self.wait(limit)
    }
}

impl Drop for HostChild {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
