//! `scale-hosts`: an `async` swarm of N followers over K network-namespace hosts (tests/src/
//! hosts.rs; `swarm host` on each, `swarm launch --hosts` on host 0) against a baseline on one
//! host measured in the same run (both `contract` perception, 5 ms capture delay, 40 m/s): start-up time (first spawn to last hello), memory per agent
//! process (RSS and PSS from /proc/PID/smaps_rollup, read while the gossips run) and updates
//! per second. Prints a Markdown table of medians over `--runs` runs.
//!
//! Usage: scale-hosts [--n 1024] [--hosts 4] [--base-n 256] [--updates 400] [--tick-hz 1]
//!                    [--runs 1]
//!        scale-hosts serve [--hosts 2] -- PROGRAM ARGS...   (`{hosts}` in ARGS: the hosts file)
//! Needs root (network namespaces). Runs the `swarm` and `agent` binaries next to it.

use serde_json::Value;
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};
use swarm_e2e::netlab::{HostExit, Lab};
use swarm_e2e::swarm_host::{SwarmHost, launch_on, write_hosts_file};
use swarm_e2e::{Scenario, write_file};

type BoxError = Box<dyn std::error::Error>;

/// A hang detector, not a speed assertion.
const LIMIT: Duration = Duration::from_secs(1800);

/// A debug build on a loaded machine starts hundreds of agents slowly (a hang detector too).
const STARTUP: &str = "--startup-timeout-ms=1200000";

struct Args {
    n: usize,
    hosts: usize,
    base_n: usize,
    updates: u64,
    tick_hz: f64,
    runs: usize,
}

fn parse() -> Result<Args, BoxError> {
    let mut a = Args {
        n: 1024,
        hosts: 4,
        base_n: 256,
        updates: 400,
        tick_hz: 1.0,
        runs: 1,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .ok_or_else(|| format!("{flag}: a value is missing"))
        };
        match flag.as_str() {
            "--n" => a.n = value()?.parse().map_err(|e| format!("--n: {e}"))?,
            "--hosts" => a.hosts = value()?.parse().map_err(|e| format!("--hosts: {e}"))?,
            "--base-n" => a.base_n = value()?.parse().map_err(|e| format!("--base-n: {e}"))?,
            "--updates" => a.updates = value()?.parse().map_err(|e| format!("--updates: {e}"))?,
            "--tick-hz" => a.tick_hz = value()?.parse().map_err(|e| format!("--tick-hz: {e}"))?,
            "--runs" => a.runs = value()?.parse().map_err(|e| format!("--runs: {e}"))?,
            other => return Err(format!("unknown argument {other:?}").into()),
        }
    }
    if a.runs == 0 || a.hosts == 0 {
        return Err("--runs and --hosts must be at least 1".into());
    }
    Ok(a)
}

fn scenario(n: usize, tick_hz: f64) -> String {
    Scenario::line(&format!("scale-hosts-{n}"), 5, n)
        .perception("model = \"contract\"\ndelay_ms = 5.0")
        .max_rounds(100_000_000)
        .round_timeout_ms(60_000)
        .extra(&format!("schedule = \"async\"\ntick_hz = {tick_hz}"))
        .speed_mps(40.0)
        .toml()
}

/// (RSS, PSS) in kB of every `agent` process whose command line names `marker`.
fn agents_memory(marker: &str) -> Vec<(u64, u64)> {
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let name = e.file_name();
        let Some(pid) = name.to_str().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&cmd);
        let mut parts = cmd.split('\0');
        let is_agent = parts
            .next()
            .is_some_and(|p| Path::new(p).file_name().is_some_and(|f| f == "agent"));
        if !is_agent || !cmd.contains(marker) {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")) else {
            continue;
        };
        let field = |key: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|v| v.split_whitespace().next())
                .and_then(|v| v.parse::<u64>().ok())
        };
        if let (Some(r), Some(p)) = (field("Rss:"), field("Pss:")) {
            out.push((r, p));
        }
    }
    out
}

/// How many files process `pid` has open now (0 if it is gone).
fn open_files(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count())
}

/// Waits until `rounds.jsonl` in `out` has a line (every agent has said hello), or `alive` is
/// false.
fn wait_first_update(out: &Path, mut alive: impl FnMut() -> bool) {
    let file = out.join("rounds.jsonl");
    let deadline = Instant::now() + LIMIT;
    while Instant::now() < deadline && alive() {
        if std::fs::metadata(&file).is_ok_and(|m| m.len() > 0) {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[derive(Debug, Clone)]
struct Row {
    startup_s: f64,
    rss_mb: f64,
    pss_mb: f64,
    sampled: usize,
    rate: f64,
    updates: u64,
    unsafe_updates: u64,
    outcome: String,
    /// Files the launch has open once every agent is up.
    launch_files: usize,
    /// The most files one `swarm host` has open then (0 on one host).
    host_files: usize,
}

fn row(s: &Value, mem: &[(u64, u64)], files: (usize, usize)) -> Row {
    let k = mem.len().max(1) as f64;
    Row {
        launch_files: files.0,
        host_files: files.1,
        startup_s: s["startup_seconds"].as_f64().unwrap_or(f64::NAN),
        rss_mb: mem.iter().map(|m| m.0).sum::<u64>() as f64 / k / 1024.0,
        pss_mb: mem.iter().map(|m| m.1).sum::<u64>() as f64 / k / 1024.0,
        sampled: mem.len(),
        rate: s["rounds_per_second"].as_f64().unwrap_or(f64::NAN),
        updates: s["rounds"].as_u64().unwrap_or(0),
        unsafe_updates: s["monitors"]["safety_violations"]
            .as_u64()
            .unwrap_or(u64::MAX),
        outcome: s["outcome"].as_str().unwrap_or("?").to_owned(),
    }
}

/// `summary.json` of a finished launch, or an error with the launch's exit status and stderr.
fn read_summary(out: &Path, what: &str, exit: &HostExit) -> Result<Value, BoxError> {
    let path = out.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        format!(
            "{what}: cannot read {}: {e}; the launch ended with {}: {}",
            path.display(),
            exit.status,
            exit.stderr
        )
    })?;
    Ok(serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?)
}

fn check(s: &Value, want: u64, what: &str, stderr: &str) -> Result<(), BoxError> {
    if s["rounds"].as_u64() != Some(want) {
        return Err(format!(
            "{what}: {} after {} updates: {stderr}",
            s["outcome"], s["rounds"]
        )
        .into());
    }
    Ok(())
}

/// The baseline: `n` followers on one host (host 0, no `swarm host`).
fn one_host(hosts: &Lab, dir: &Path, a: &Args, i: usize) -> Result<Row, BoxError> {
    let sc = write_file(
        dir,
        &format!("one-{i}.toml"),
        &scenario(a.base_n, a.tick_hz),
    );
    let out = dir.join(format!("one-{i}"));
    let updates = a.updates.to_string();
    let mut l = launch_on(hosts, 0, &sc, &out, &["--rounds", &updates, STARTUP]);
    wait_first_update(&out, || !l.exited());
    let marker = out.display().to_string();
    let mem = agents_memory(&marker);
    let files = (open_files(l.pid()), 0);
    let exit = l.wait(LIMIT);
    let s = read_summary(&out, "one host", &exit)?;
    check(&s, a.updates, "one host", &exit.stderr)?;
    Ok(row(&s, &mem, files))
}

/// `n` followers over `k` hosts.
fn over_hosts(hosts: &Lab, dir: &Path, creds: &Path, a: &Args, i: usize) -> Result<Row, BoxError> {
    let served: Vec<SwarmHost> = (0..a.hosts)
        .map(|h| SwarmHost::builder(hosts, h, creds).limit(LIMIT).start())
        .collect();
    let sc = write_file(dir, &format!("hosts-{i}.toml"), &scenario(a.n, a.tick_hz));
    let out = dir.join(format!("hosts-{i}"));
    let file = write_hosts_file(hosts, dir, a.hosts, "bench-password");
    let (file, updates) = (file.display().to_string(), a.updates.to_string());
    let mut l = launch_on(
        hosts,
        0,
        &sc,
        &out,
        &["--hosts", &file, "--rounds", &updates, STARTUP],
    );
    wait_first_update(&out, || !l.exited());
    // The hosts' agents read `<harness>/h<h>-runs/<run>/agent-config.json`.
    let marker = format!("{}/h", hosts.path().display());
    let mem = agents_memory(&marker);
    let host_files = served
        .iter()
        .map(|h| open_files(h.pid()))
        .max()
        .unwrap_or(0);
    let files = (open_files(l.pid()), host_files);
    let exit = l.wait(LIMIT);
    drop(served);
    let checked = read_summary(&out, "over hosts", &exit)
        .and_then(|s| check(&s, a.updates, "over hosts", &exit.stderr).map(|()| s));
    match checked {
        Ok(s) => Ok(row(&s, &mem, files)),
        // The harness's folder goes with it: keep the agents' logs of a failed run.
        Err(e) => Err(format!(
            "{e}\n(open files once every agent was up: the launch {}, the busiest swarm host {}; \
             logs kept in {})",
            files.0,
            files.1,
            keep_logs(hosts, a.hosts, &out)
        )
        .into()),
    }
}

/// Copies the launch's folder (`summary.json`, `rounds.jsonl`, its logs) and every host's
/// run folders (agent logs) to a folder outside the harness, and returns its path.
fn keep_logs(hosts: &Lab, k: usize, out: &Path) -> String {
    let keep = std::env::temp_dir().join(format!("scale-hosts-logs-{}", std::process::id()));
    if let Err(e) = std::fs::create_dir_all(&keep) {
        eprintln!("scale-hosts: cannot make {}: {e}", keep.display());
    }
    let mut copy = vec![(out.to_path_buf(), keep.join("launch"))];
    for h in 0..k {
        copy.push((
            hosts.path().join(format!("h{h}-runs")),
            keep.join(format!("h{h}-runs")),
        ));
    }
    for (from, to) in copy {
        if let Err(e) = std::process::Command::new("cp")
            .arg("-r")
            .arg(&from)
            .arg(&to)
            .status()
        {
            eprintln!("scale-hosts: cannot copy {}: {e}", from.display());
        }
    }
    keep.display().to_string()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn med(rows: &[Row]) -> Row {
    let m = |f: fn(&Row) -> f64| median(rows.iter().map(f).collect());
    Row {
        startup_s: m(|r| r.startup_s),
        rss_mb: m(|r| r.rss_mb),
        pss_mb: m(|r| r.pss_mb),
        sampled: rows.iter().map(|r| r.sampled).min().unwrap_or(0),
        rate: m(|r| r.rate),
        updates: rows[0].updates,
        unsafe_updates: rows.iter().map(|r| r.unsafe_updates).sum(),
        outcome: rows
            .iter()
            .map(|r| r.outcome.as_str())
            .collect::<Vec<_>>()
            .join(","),
        launch_files: rows.iter().map(|r| r.launch_files).max().unwrap_or(0),
        host_files: rows.iter().map(|r| r.host_files).max().unwrap_or(0),
    }
}

fn bench(a: &Args) -> Result<(), BoxError> {
    let hosts = Lab::new(a.hosts).map_err(|e| format!("cannot make {} hosts: {e}", a.hosts))?;
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", "swarm:bench-password\n");
    let (mut base, mut multi) = (Vec::new(), Vec::new());
    for i in 0..a.runs {
        base.push(one_host(&hosts, &dir, a, i)?);
        multi.push(over_hosts(&hosts, &dir, &creds, a, i)?);
    }
    let (b, m) = (med(&base), med(&multi));
    println!(
        "binaries: {}; async, contract perception (delay_ms = 5), 40 m/s, tick_hz = {}, {} updates per run, median of {} run(s)",
        swarm_e2e::bin("swarm")
            .parent()
            .map_or_else(String::new, |p| p.display().to_string()),
        a.tick_hz,
        a.updates,
        a.runs
    );
    println!(
        "| run | followers | agent processes (sampled) | start-up (s) | RSS per agent (MB) | PSS per agent (MB) | updates/s | safety violations | outcome | open files: launch / busiest `swarm host` |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---|---:|");
    println!(
        "| one host (baseline) | {} | {} ({}) | {:.2} | {:.1} | {:.2} | {:.1} | {} | {} | {} / – |",
        a.base_n,
        a.base_n + 1,
        b.sampled,
        b.startup_s,
        b.rss_mb,
        b.pss_mb,
        b.rate,
        b.unsafe_updates,
        b.outcome,
        b.launch_files
    );
    println!(
        "| {} hosts | {} | {} ({}) | {:.2} | {:.1} | {:.2} | {:.1} | {} | {} | {} / {} |",
        a.hosts,
        a.n,
        a.n + 1,
        m.sampled,
        m.startup_s,
        m.rss_mb,
        m.pss_mb,
        m.rate,
        m.unsafe_updates,
        m.outcome,
        m.launch_files,
        m.host_files
    );
    println!(
        "| ratio ({} hosts / one host) | {:.1}× | | {:.2}× | {:.2}× | {:.2}× | {:.2}× | | | |",
        a.hosts,
        a.n as f64 / a.base_n as f64,
        m.startup_s / b.startup_s,
        m.rss_mb / b.rss_mb,
        m.pss_mb / b.pss_mb,
        m.rate / b.rate
    );
    Ok(())
}

/// `scale-hosts serve --hosts K -- PROGRAM ARGS...`: makes K hosts, starts `swarm host` on
/// each, writes their hosts file and runs PROGRAM on host 0 with every `{hosts}` in ARGS
/// replaced by that file's path; returns PROGRAM's exit status.
fn serve(args: &[String]) -> Result<ExitCode, BoxError> {
    let split = args
        .iter()
        .position(|a| a == "--")
        .ok_or("serve: expected `--hosts K -- PROGRAM ARGS...`")?;
    let k: usize = match &args[..split] {
        [flag, k] if flag == "--hosts" => k.parse().map_err(|e| format!("--hosts: {e}"))?,
        [] => 2,
        other => return Err(format!("serve: unknown arguments {other:?}").into()),
    };
    let (program, rest) = args[split + 1..]
        .split_first()
        .ok_or("serve: no PROGRAM after --")?;
    let hosts = Lab::new(k).map_err(|e| format!("cannot make {k} hosts: {e}"))?;
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", "swarm:bench-password\n");
    let served: Vec<SwarmHost> = (0..k)
        .map(|h| SwarmHost::builder(&hosts, h, &creds).limit(LIMIT).start())
        .collect();
    let file = write_hosts_file(&hosts, &dir, k, "bench-password");
    let file = file.display().to_string();
    let rest: Vec<String> = rest.iter().map(|a| a.replace("{hosts}", &file)).collect();
    let status = hosts
        .command(0, Path::new(program))
        .args(&rest)
        .status()
        .map_err(|e| format!("{program}: {e}"))?;
    drop(served);
    Ok(if status.success() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().is_some_and(|a| a == "serve") {
        return serve(&args[1..]).unwrap_or_else(|e| {
            eprintln!("scale-hosts serve: {e}");
            ExitCode::FAILURE
        });
    }
    match parse().and_then(|a| bench(&a)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("scale-hosts: {e}");
            ExitCode::FAILURE
        }
    }
}
