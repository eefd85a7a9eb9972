//! Helpers for the end-to-end tests: locate the real binaries built by cargo, give every test
//! its own temp dir and IPC names, run a binary under a watchdog, and inspect what a run left
//! behind (processes, shared-memory files, recordings).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Path of a binary of this workspace (`swarm`, `agent`, ...) in the cargo target directory
/// this test binary was built into.
///
/// The README's test command builds the binaries first (`cargo build --workspace --bins`).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target/<profile> directory");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "binary {} not found: run `cargo build --workspace --bins` first",
        path.display()
    );
    path
}

/// A run id unique to this test process and tag, safe to use as an IPC name.
pub fn unique_run_id(tag: &str) -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    format!("t{}{}{}", tag, std::process::id(), n)
}

/// What a finished process left: its status and output.
#[derive(Debug)]
pub struct Finished {
    /// Exit status.
    pub status: ExitStatus,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
}

/// Starts `program args` with piped output.
pub fn start(program: &Path, args: &[&str]) -> Child {
    Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", program.display()))
}

/// Waits for `child` under a watchdog: if it has not exited after `limit`, it is killed and the
/// test fails (the limit is a hang detector, not a speed assertion). Its output is drained while
/// it runs, so a child writing more than a pipe holds never blocks.
pub fn finish(mut child: Child, limit: Duration) -> Finished {
    fn drain(pipe: Option<impl std::io::Read + Send + 'static>) -> std::thread::JoinHandle<String> {
        std::thread::spawn(move || {
            let mut text = String::new();
            if let Some(mut p) = pipe {
                let mut bytes = Vec::new();
                let _ = p.read_to_end(&mut bytes);
                text = String::from_utf8_lossy(&bytes).into_owned();
            }
            text
        })
    }
    let out = drain(child.stdout.take());
    let err = drain(child.stderr.take());
    let deadline = Instant::now() + limit;
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
            Ok(None) => {
                let _ = child.kill();
                let _ = child.wait();
                panic!(
                    "watchdog: process still running after {limit:?}; stderr:\n{}",
                    err.join().unwrap_or_default()
                );
            }
            Err(e) => panic!("wait failed: {e}"),
        }
    };
    Finished {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
    }
}

/// Runs `program args` to the end under a watchdog.
pub fn run(program: &Path, args: &[&str], limit: Duration) -> Finished {
    finish(start(program, args), limit)
}

/// Whether process `pid` still exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // Field 3 (after the parenthesised command name) is the state.
        Ok(stat) => stat
            .rsplit_once(')')
            .map(|(_, rest)| !rest.trim_start().starts_with('Z'))
            .unwrap_or(false),
        Err(_) => false,
    }
}

/// Direct children of process `pid` (from `/proc/<pid>/task/*/children`).
pub fn children(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return out;
    };
    for t in tasks.flatten() {
        if let Ok(text) = std::fs::read_to_string(t.path().join("children")) {
            out.extend(
                text.split_whitespace()
                    .filter_map(|p| p.parse::<u32>().ok()),
            );
        }
    }
    out
}

/// Files in `/dev/shm` (and `/tmp/iceoryx2`) whose name carries the run's iceoryx2 prefix.
pub fn run_resources(run_id: &str) -> Vec<String> {
    let prefix = format!("sw_{run_id}_");
    let mut out = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        collect(Path::new(dir), &prefix, &mut out, 0);
    }
    out
}

fn collect(dir: &Path, needle: &str, out: &mut Vec<String>, depth: u32) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().contains(needle) {
            out.push(e.path().display().to_string());
        } else if depth < 4 && e.file_type().is_ok_and(|t| t.is_dir()) {
            collect(&e.path(), needle, out, depth + 1);
        }
    }
}

/// `summary.json` of a run folder.
pub fn summary(dir: &Path) -> serde_json::Value {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The lines of `rounds.jsonl` of a run folder, parsed.
pub fn rounds(dir: &Path) -> Vec<serde_json::Value> {
    let path = dir.join("rounds.jsonl");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{}: {e}: {l}", path.display())))
        .collect()
}

/// The process ids of a run's agents, from its `summary.json`.
pub fn agent_pids(summary: &serde_json::Value) -> Vec<u32> {
    summary["agents"]
        .as_array()
        .expect("agents array")
        .iter()
        .map(|a| a["pid"].as_u64().expect("pid") as u32)
        .collect()
}
