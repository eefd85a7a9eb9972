//! Helpers for the end-to-end tests: locate the real binaries built by cargo, give every test
//! its own temp dir and IPC names, write scenarios, run a binary under a watchdog (`swarm
//! launch`, `swarm simulate` and any other), and inspect what a run left behind (processes,
//! shared-memory files, `summary.json`, `rounds.jsonl`, the Chrome trace, CSV files).
//!
//! A test launches a swarm and checks its recording like this (it needs the binaries:
//! `cargo build --workspace --bins`):
//!
//! ```no_run
//! use std::time::Duration;
//! use swarm_e2e::{Launched, Scenario};
//!
//! let text = Scenario::line("e2e", 11, 3).perception("model = \"exact\"").toml();
//! let run = Launched::run("doc", Some(&text), &["--rounds", "5"], Duration::from_secs(60));
//! assert!(run.out.status.success(), "{}", run.out.stderr);
//! assert_eq!(run.summary()["rounds"], 5);
//! assert_eq!(run.rounds().len(), 5);
//! ```
//!
//! Scenario texts are plain TOML; the builder only spares each test the sections they share:
//!
//! ```
//! let text = swarm_e2e::Scenario::line("e2e", 11, 4).max_rounds(400).toml();
//! assert!(text.contains("followers = 4") && text.contains("max_rounds = 400"));
//! ```

/// `swarm check`, `verify` and `simulate` run to their end, and their output read back.
pub mod cli;
/// The falsification campaign: random scenarios, and every guaranteed one flown for real.
pub mod falsify;
/// The golden seeded runs: their cases, launching one, reading and recording its file.
pub mod golden;
/// A network lab on this machine: K network-namespace hosts on a bridge, relays and taps.
pub mod netlab;
/// `swarm host` and `swarm launch --hosts` on a [`netlab::Lab`]: the swarm-host builder.
pub mod swarm_host;
pub mod tls;
/// `swarm` processes under a watchdog: started, waited for, read line by line, interrupted.
pub mod watchdog;

use serde_json::Value;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Path of a binary of this workspace (`swarm`, `agent`, ...) in the cargo target directory
/// this test binary was built into.
///
/// The README's test command builds the binaries first (`cargo build --workspace --bins`).
pub fn bin(name: &str) -> PathBuf {
    let path = profile_dir().join(name);
    assert!(
        path.exists(),
        "binary {} not found: run `cargo build --workspace --bins` first",
        path.display()
    );
    path
}

/// The folder where skipped tests leave their reason: `target/test-skips/` (beside
/// `target/<profile>/`). `scripts/test.sh` empties it before the tests and lists it after
/// them, so a green run that skipped tests says how many and why.
pub fn skips_dir() -> PathBuf {
    let mut dir = profile_dir();
    dir.pop();
    dir.join("test-skips")
}

/// `target/<profile>/`: from a test (`target/<profile>/deps/<test>`) or from a binary of this
/// crate (`target/<profile>/<bin>`, e.g. a benchmark).
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    let parent = exe.parent().expect("target/<profile> directory");
    if parent.file_name().is_some_and(|n| n == "deps") {
        parent
            .parent()
            .expect("target/<profile> directory")
            .to_path_buf()
    } else {
        parent.to_path_buf()
    }
}

/// Records that `test` skipped and why (one file per test under [`skips_dir`]), and says it
/// on stderr.
pub fn record_skip(test: &str, why: &str) {
    // cargo's test harness names each test's thread after the test.
    let test = match std::thread::current().name() {
        Some(name) if name != "main" => format!("{test}::{name}"),
        _ => test.to_owned(),
    };
    eprintln!("{test}: skipped: {why}");
    let dir = skips_dir();
    let written = std::fs::create_dir_all(&dir)
        .and_then(|()| std::fs::write(dir.join(format!("{test}.txt")), format!("{test}: {why}\n")));
    if let Err(e) = written {
        eprintln!("{test}: cannot record the skip in {}: {e}", dir.display());
    }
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
    /// How the process exited on its own (a watchdog kill panics instead of returning).
    pub status: ExitStatus,
    /// Everything it wrote to stdout, lossily decoded as UTF-8.
    pub stdout: String,
    /// Everything it wrote to stderr, lossily decoded as UTF-8.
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

/// Appends to `out` the paths under `dir` (up to 4 levels down) whose file name contains
/// `needle`; a folder that matches is listed, not entered.
pub fn files_with(dir: &Path, needle: &str, out: &mut Vec<String>) {
    collect(dir, needle, out, 0);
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

/// A JSON file, parsed (the test fails naming the file if it cannot be read or parsed).
pub fn json_file(path: &Path) -> Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `summary.json` of a run folder.
/// The exit code `swarm launch` documents for an outcome whose own code is `code`: 4 when the
/// run broke safety (`summary.json` `"safe": false`) and the outcome's code is 0 or 1.
pub fn exit_code_for(summary: &Value, code: i32) -> i32 {
    if summary["safe"] == Value::Bool(false) && matches!(code, 0 | 1) {
        4
    } else {
        code
    }
}

/// `summary.json` of the run folder `dir`.
pub fn summary(dir: &Path) -> Value {
    json_file(&dir.join("summary.json"))
}

/// The lines of `rounds.jsonl` of a run folder, parsed.
pub fn rounds(dir: &Path) -> Vec<Value> {
    let path = dir.join("rounds.jsonl");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{}: {e}: {l}", path.display())))
        .collect()
}

/// The keys of a `rounds.jsonl` line that hold wall-clock time, so differ between two runs of
/// the same scenario and seed.
pub const WALL_CLOCK_KEYS: [&str; 2] = ["wall_time_s", "round_ms"];

/// The lines of `rounds.jsonl` without their [`WALL_CLOCK_KEYS`]: what a seeded run determines.
pub fn seeded_rounds(dir: &Path) -> Vec<Value> {
    let mut lines = rounds(dir);
    for line in &mut lines {
        if let Some(fields) = line.as_object_mut() {
            for key in WALL_CLOCK_KEYS {
                fields.remove(key);
            }
        }
    }
    lines
}

/// How many lines `rounds.jsonl` of a run folder has now (0 while it does not exist).
pub fn rounds_recorded(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("rounds.jsonl"))
        .map(|t| t.lines().count())
        .unwrap_or(0)
}

/// Waits until a running swarm has recorded at least `k` rounds in `dir`; fails the test if
/// that has not happened within `limit` (a hang detector, not a speed assertion).
pub fn wait_for_rounds(dir: &Path, k: usize, limit: Duration) {
    let deadline = Instant::now() + limit;
    loop {
        let n = rounds_recorded(dir);
        if n >= k {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "watchdog: only {n} rounds recorded"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The events (`traceEvents`) of a Chrome trace written by `swarm launch --trace`.
pub fn trace_events(path: &Path) -> Vec<Value> {
    match json_file(path) {
        Value::Object(mut doc) => match doc.remove("traceEvents") {
            Some(Value::Array(events)) => events,
            other => panic!("{}: traceEvents is not an array: {other:?}", path.display()),
        },
        other => panic!("{}: not a JSON object: {other}", path.display()),
    }
}

/// The process ids of a run's agents, from its `summary.json`.
pub fn agent_pids(summary: &Value) -> Vec<u32> {
    summary["agents"]
        .as_array()
        .expect("agents array")
        .iter()
        .map(|a| a["pid"].as_u64().expect("pid") as u32)
        .collect()
}

/// A benchmark's whole-number setting from the environment variable `name`: `default` when it
/// is unset; a value that is not a whole number stops the benchmark with a message naming it.
pub fn env_u64(name: &str, default: u64) -> u64 {
    match std::env::var(name) {
        Err(_) => default,
        Ok(v) => v.trim().parse().unwrap_or_else(|_| {
            panic!("{name} = {v:?}: expected a whole number (default {default})")
        }),
    }
}

/// The median of `v` (the mean of the middle two for an even count); NaN for none.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        (v[m - 1] + v[m]) / 2.0
    }
}

/// Splits one CSV line into its fields (RFC 4180 quoting: a field may be quoted, `""` in a
/// quoted field is one quote; no embedded newlines).
pub fn csv_fields(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// A CSV file's header and rows as column -> value maps; the test fails if the file cannot be
/// read, has no header, or a row has another number of fields than the header.
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<HashMap<String, String>>) {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let mut lines = text.lines();
    let header = csv_fields(lines.next().expect("a header line"));
    let rows = lines
        .map(|l| {
            let f = csv_fields(l);
            assert_eq!(
                f.len(),
                header.len(),
                "row {l:?} has the wrong number of fields"
            );
            header.iter().cloned().zip(f).collect()
        })
        .collect();
    (header, rows)
}

/// A scenario file's text: a line formation (5 m apart, heading 180°, `a = 1.25`, `ω = 0.6`,
/// `d_min = 2`, `d_max = 20`, 12 m altitude, 5 m/s) with the parts the tests vary.
#[derive(Debug, Clone)]
pub struct Scenario {
    name: String,
    seed: u64,
    followers: usize,
    speed_mps: f64,
    sectors: u32,
    angle_update: String,
    initial: Option<String>,
    perception: String,
    environment: Option<String>,
    max_rounds: u64,
    round_timeout_ms: u64,
    extra: String,
}

impl Scenario {
    /// `followers` followers in a line, named `name`, seeded with `seed`; 16 sectors,
    /// shortest-arc angle updates, the scenario format's default initial state and
    /// environment, `contract` perception, 20,000 rounds at most, 5 s round timeout.
    pub fn line(name: &str, seed: u64, followers: usize) -> Self {
        Self {
            name: name.to_owned(),
            seed,
            followers,
            speed_mps: 5.0,
            sectors: 16,
            angle_update: "shortest-arc".to_owned(),
            initial: None,
            perception: "model = \"contract\"".to_owned(),
            environment: None,
            max_rounds: 20_000,
            round_timeout_ms: 5000,
            extra: String::new(),
        }
    }

    /// A benchmark's scenario: `followers` followers in a line with `model` perception in the
    /// neighborhood environment, with no practical round limit (the launch's `--rounds` ends
    /// it) and a 20 s round timeout (vision rounds in a debug build are slow).
    pub fn endless(name: &str, followers: usize, model: &str) -> Self {
        Self::line(name, 5, followers)
            .perception(&format!("model = \"{model}\""))
            .environment("neighborhood")
            .max_rounds(100_000_000)
            .round_timeout_ms(20_000)
    }

    /// The paper's angular counterexample (docs/model.md §2): 2 followers, M = 8, ω = 0.6,
    /// `z_θ = (1, 7)`, exact perception, with `update` (`paper` or `shortest-arc`) angle updates.
    pub fn angular_counterexample(update: &str, max_rounds: u64) -> Self {
        Self::line("angular-counterexample", 3, 2)
            .sectors(8)
            .angle_update(update)
            .initial("kind = \"explicit\"\nz_radial = [0, 0]\nz_angular = [1, 7]")
            .perception("model = \"exact\"")
            .max_rounds(max_rounds)
    }

    /// `[swarm] speed_mps` (5 m/s unless given).
    pub fn speed_mps(mut self, v: f64) -> Self {
        self.speed_mps = v;
        self
    }

    /// `[quantizer] sectors` (M).
    pub fn sectors(mut self, m: u32) -> Self {
        self.sectors = m;
        self
    }

    /// `[quantizer] angle_update` (`paper` or `shortest-arc`).
    pub fn angle_update(mut self, update: &str) -> Self {
        self.angle_update = update.to_owned();
        self
    }

    /// The lines of the `[initial]` table (none: the scenario's default initial state).
    pub fn initial(mut self, lines: &str) -> Self {
        self.initial = Some(lines.to_owned());
        self
    }

    /// The lines of the `[perception]` table.
    pub fn perception(mut self, lines: &str) -> Self {
        self.perception = lines.to_owned();
        self
    }

    /// `[environment] kind` (none: the scenario's default environment).
    pub fn environment(mut self, kind: &str) -> Self {
        self.environment = Some(kind.to_owned());
        self
    }

    /// `[run] max_rounds`.
    pub fn max_rounds(mut self, rounds: u64) -> Self {
        self.max_rounds = rounds;
        self
    }

    /// `[run] round_timeout_ms`.
    pub fn round_timeout_ms(mut self, ms: u64) -> Self {
        self.round_timeout_ms = ms;
        self
    }

    /// TOML appended after the `[run]` table (further keys of `[run]`, or further tables).
    pub fn extra(mut self, toml: &str) -> Self {
        self.extra = toml.to_owned();
        self
    }

    /// The scenario file's text.
    pub fn toml(&self) -> String {
        let mut t = format!(
            r#"name = "{name}"
seed = {seed}

[swarm]
followers = {followers}
altitude_m = 12.0
speed_mps = {speed:?}

[quantizer]
step_radius = 1.25
sectors = {sectors}
omega = 0.6
angle_update = "{update}"

[safety]
d_min = 2.0
d_max = 20.0

[formation]
shape = "line"
spacing_m = 5.0
heading_deg = 180.0
"#,
            name = self.name,
            seed = self.seed,
            followers = self.followers,
            speed = self.speed_mps,
            sectors = self.sectors,
            update = self.angle_update,
        );
        if let Some(initial) = &self.initial {
            let _ = write!(t, "\n[initial]\n{initial}\n");
        }
        let _ = write!(t, "\n[perception]\n{}\n", self.perception);
        if let Some(kind) = &self.environment {
            let _ = write!(t, "\n[environment]\nkind = \"{kind}\"\n");
        }
        let _ = write!(
            t,
            "\n[run]\nmax_rounds = {}\nround_timeout_ms = {}\n{}\n",
            self.max_rounds, self.round_timeout_ms, self.extra
        );
        t
    }
}

/// Writes `text` to `dir/name` and returns that path.
pub fn write_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
    path
}

/// A test's own temp dir and run id (its iceoryx2 prefix), so tests can run in parallel.
#[derive(Debug)]
pub struct Sandbox {
    dir: tempfile::TempDir,
    run_id: String,
}

impl Sandbox {
    /// A fresh temp dir and a run id unique to this process and `tag`.
    pub fn new(tag: &str) -> Self {
        Self {
            dir: tempfile::tempdir().expect("tempdir"),
            run_id: unique_run_id(tag),
        }
    }

    /// The temp dir (removed when the sandbox is dropped).
    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    /// The run id to pass as `--run-id`.
    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    /// The run folder to pass as `--out`: `out` in the temp dir.
    pub fn out_dir(&self) -> PathBuf {
        self.path().join("out")
    }

    /// Writes `text` to `name` in the temp dir and returns its path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        write_file(self.path(), name, text)
    }
}

/// The arguments of `swarm launch [scenario] --out <out> --run-id <run_id> --quiet <extra>...`.
pub fn launch_args(
    scenario: Option<&Path>,
    out: &Path,
    run_id: &str,
    extra: &[&str],
) -> Vec<String> {
    let mut args: Vec<String> = vec!["launch".into()];
    args.extend(scenario.map(|p| p.display().to_string()));
    args.extend([
        "--out".into(),
        out.display().to_string(),
        "--run-id".into(),
        run_id.to_owned(),
        "--quiet".into(),
    ]);
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// Starts `swarm launch` (see [`launch_args`]) with piped output, without waiting for it.
pub fn start_launch(scenario: Option<&Path>, out: &Path, run_id: &str, extra: &[&str]) -> Child {
    let args = launch_args(scenario, out, run_id, extra);
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    start(&bin("swarm"), &refs)
}

/// Runs `swarm launch` (see [`launch_args`]) to the end under a watchdog of `limit`.
pub fn run_launch(
    scenario: Option<&Path>,
    out: &Path,
    run_id: &str,
    extra: &[&str],
    limit: Duration,
) -> Finished {
    finish(start_launch(scenario, out, run_id, extra), limit)
}

/// A finished `swarm launch` in its own [`Sandbox`].
#[derive(Debug)]
pub struct Launched {
    /// The temp dir (holding `scenario.toml` if one was given, and the run folder `out`) and
    /// the run id.
    pub sandbox: Sandbox,
    /// The exit status and output of `swarm launch`.
    pub out: Finished,
}

impl Launched {
    /// Runs `swarm launch` in a new sandbox on `scenario` (its text, written to
    /// `scenario.toml`; `None`: the embedded default) with `extra` arguments, under a watchdog
    /// of `limit`.
    pub fn run(tag: &str, scenario: Option<&str>, extra: &[&str], limit: Duration) -> Self {
        let sandbox = Sandbox::new(tag);
        let path = scenario.map(|text| sandbox.write("scenario.toml", text));
        let out = run_launch(
            path.as_deref(),
            &sandbox.out_dir(),
            sandbox.run_id(),
            extra,
            limit,
        );
        Self { sandbox, out }
    }

    /// The run folder the launch wrote (`out` in the sandbox), where `summary.json` and
    /// `rounds.jsonl` are.
    pub fn out_dir(&self) -> PathBuf {
        self.sandbox.out_dir()
    }

    /// The run id the launch ran under (the sandbox's, unique per test).
    pub fn run_id(&self) -> &str {
        self.sandbox.run_id()
    }

    /// The run's `summary.json`.
    pub fn summary(&self) -> Value {
        summary(&self.out_dir())
    }

    /// The run's `rounds.jsonl`, parsed.
    pub fn rounds(&self) -> Vec<Value> {
        rounds(&self.out_dir())
    }
}

/// Runs `swarm simulate <scenario> <extra>... --json` under a watchdog of `limit` and returns
/// its JSON report; the test fails if it exits unsuccessfully or prints no JSON.
pub fn simulate_json(scenario: &Path, extra: &[&str], limit: Duration) -> Value {
    let sc = scenario.display().to_string();
    let mut args = vec!["simulate", sc.as_str()];
    args.extend_from_slice(extra);
    args.push("--json");
    let f = run(&bin("swarm"), &args, limit);
    assert!(f.status.success(), "swarm simulate failed: {}", f.stderr);
    serde_json::from_str(&f.stdout).expect("simulate --json")
}
