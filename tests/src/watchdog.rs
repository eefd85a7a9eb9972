//! `swarm` processes under a watchdog, for the tests that drive several at once (a launch, a
//! viewer, a replay): started with piped output, waited for (a hang detector, not a speed
//! assertion), their lines read as they come ([`Watched`]), a launch stopped with Ctrl-C and
//! checked to have stopped as an interrupted run.

use serde_json::Value;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::bin;

/// How long any one process may run (a hang detector, not a speed assertion).
pub const WATCHDOG: Duration = Duration::from_secs(240);

/// Starts `swarm ARGS` with stdin closed and stdout and stderr piped.
pub fn spawn(args: &[&str]) -> Child {
    Command::new(bin("swarm"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start swarm")
}

/// Waits for `child` under the watchdog (a hang detector, not a speed assertion), reading its
/// output as it comes (a full pipe would block it).
pub fn wait(mut child: Child, what: &str) -> Output {
    use std::io::Read;
    let drain = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut buf);
            }
            buf
        })
    };
    let out = drain(
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let err = drain(
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let deadline = Instant::now() + WATCHDOG;
    let status = loop {
        if let Some(st) = child.try_wait().expect("try_wait") {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            let stderr = err.join().unwrap_or_default();
            panic!(
                "watchdog: {what} still running after {WATCHDOG:?}; stderr:\n{}",
                String::from_utf8_lossy(&stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Output {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
    }
}

/// Runs `swarm ARGS` under the watchdog and returns its output.
pub fn swarm(args: &[&str]) -> Output {
    wait(spawn(args), &format!("swarm {args:?}"))
}

/// Asserts `out` (of `what`) succeeded, showing its output if not; returns its stdout.
pub fn ok(out: &Output, what: &str) -> String {
    assert!(
        out.status.success(),
        "{what} failed with {}:\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `launch SCENARIO --out OUT --run-id RUN_ID --rounds ROUNDS --quiet`.
pub fn launch_args<'a>(
    scenario: &'a str,
    out: &'a str,
    run_id: &'a str,
    rounds: &'a str,
) -> Vec<&'a str> {
    vec![
        "launch", scenario, "--out", out, "--run-id", run_id, "--rounds", rounds, "--quiet",
    ]
}

/// Sends a signal with kill(1) (this test package has no signal library).
pub fn signal(sig: &str, pid: u32) {
    let st = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .expect("kill(1)");
    assert!(st.success(), "kill {sig} {pid} failed");
}

/// The number of lines of the file at `path` (0 if it cannot be read).
pub fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .map(|t| t.lines().count())
        .unwrap_or(0)
}

/// Polls until `rounds.jsonl` in `run_dir` has at least `n` lines (a handshake with the run,
/// under the watchdog).
pub fn wait_rounds(run_dir: &Path, n: usize, what: &str) {
    let jsonl = run_dir.join("rounds.jsonl");
    let deadline = Instant::now() + WATCHDOG;
    while lines(&jsonl) < n {
        assert!(
            Instant::now() < deadline,
            "{what}: the run never got to round {n}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// More rounds than any test lets a run get to: the run goes on until the test stops it
/// (Ctrl-C), so that it cannot end before the test has done what it is about.
pub const UNENDING: &str = "100000000";

/// A process whose stdout and stderr lines are read as they come, so that a test can wait for
/// a line (a handshake) and still get all the output at the end.
pub struct Watched {
    child: Child,
    what: String,
    lines: std::sync::mpsc::Receiver<String>,
    seen: Vec<String>,
    readers: Vec<std::thread::JoinHandle<String>>,
}

impl Watched {
    /// Starts `swarm ARGS`, its stdout and stderr read line by line as they come.
    pub fn start(args: &[&str]) -> Self {
        use std::io::BufRead;
        let mut child = spawn(args);
        let (tx, rx) = std::sync::mpsc::channel();
        let mut readers = Vec::new();
        let pipes: [Box<dyn std::io::Read + Send>; 2] = [
            Box::new(child.stdout.take().expect("stdout")),
            Box::new(child.stderr.take().expect("stderr")),
        ];
        for pipe in pipes {
            let tx = tx.clone();
            readers.push(std::thread::spawn(move || {
                let mut all = String::new();
                for line in std::io::BufReader::new(pipe).lines() {
                    let Ok(line) = line else { break };
                    all.push_str(&line);
                    all.push('\n');
                    let _ = tx.send(line);
                }
                all
            }));
        }
        Self {
            child,
            what: format!("swarm {args:?}"),
            lines: rx,
            seen: Vec::new(),
            readers,
        }
    }

    /// The first line (of stdout or stderr) `pick` accepts, waiting for it under the watchdog.
    pub fn wait_line<T>(&mut self, mut pick: impl FnMut(&str) -> Option<T>) -> T {
        let deadline = Instant::now() + WATCHDOG;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    let got = pick(&line);
                    self.seen.push(line);
                    if let Some(t) = got {
                        return t;
                    }
                }
                Err(e) => {
                    // Dropping `self` on the way out stops the process.
                    panic!(
                        "{}: the line waited for never came ({e:?}); it printed:\n{}",
                        self.what,
                        self.seen.join("\n")
                    );
                }
            }
        }
    }

    /// Its process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits for the process under the watchdog: its status, stdout and stderr.
    pub fn finish(mut self) -> (std::process::ExitStatus, String, String) {
        let deadline = Instant::now() + WATCHDOG;
        let status = loop {
            if let Some(st) = self.child.try_wait().expect("try_wait") {
                break st;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!("watchdog: {} still running after {WATCHDOG:?}", self.what);
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut out = self.readers.drain(..).map(|r| r.join().unwrap_or_default());
        let (stdout, stderr) = (
            out.next().unwrap_or_default(),
            out.next().unwrap_or_default(),
        );
        (status, stdout, stderr)
    }
}

impl Drop for Watched {
    /// A test that fails half-way must not leave a process (an unending launch and its agents)
    /// behind: Ctrl-C (a launch then stops its agents), then SIGKILL.
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = Command::new("kill")
                .args(["-INT", &self.child.id().to_string()])
                .status();
            let deadline = Instant::now() + Duration::from_secs(30);
            while matches!(self.child.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Stops a launch with Ctrl-C (SIGINT) and checks that it stopped as an interrupted run:
/// exit code 130, every agent stopped, a summary. Returns the rounds it ran.
pub fn interrupt_launch(launch: Watched, run_dir: &Path) -> u64 {
    signal("-INT", launch.pid());
    let (status, stdout, stderr) = launch.finish();
    assert_eq!(
        status.code(),
        Some(130),
        "an interrupted launch exits with 130:\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("summary.json")).expect("summary"),
    )
    .expect("json");
    assert_eq!(summary["outcome"], "interrupted", "{summary:#}");
    let rounds = summary["rounds"].as_u64().expect("rounds");
    assert_eq!(
        lines(&run_dir.join("rounds.jsonl")) as u64,
        rounds,
        "summary.json counts every line of rounds.jsonl"
    );
    rounds
}

/// The `swarm view` child of process `parent` (`nice` execs it, so it keeps the pid), waited
/// for under the watchdog.
pub fn view_child(parent: u32) -> u32 {
    let deadline = Instant::now() + WATCHDOG;
    loop {
        let found = std::fs::read_dir("/proc")
            .expect("/proc")
            .flatten()
            .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
            .find(|pid| {
                let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
                let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
                let ppid = stat
                    .rsplit_once(')')
                    .and_then(|(_, r)| r.split_whitespace().nth(1))
                    .and_then(|p| p.parse::<u32>().ok());
                ppid == Some(parent) && cmd.split(|b| *b == 0).any(|a| a == b"view")
            });
        if let Some(pid) = found {
            return pid;
        }
        assert!(
            Instant::now() < deadline,
            "no `swarm view` child of the launch {parent}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}
