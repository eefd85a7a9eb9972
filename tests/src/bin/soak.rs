//! `soak`: a swarm over three network-namespace hosts (tests/src/netlab; `swarm host` on each,
//! `swarm launch --hosts` on host 0) for a long time, one run after another, with a fault in
//! every run: an agent on host 2 killed, host 1's link flapped (down for `--flap-ms`, then up),
//! or no fault in the run and host 2's `swarm host` restarted after it. For each run it
//! reports the fault, the updates, the outcome and what the fault ended; for the two
//! `swarm host` processes that live through the whole soak (hosts 0 and 1) the resident memory
//! and open files at the start and the end (growth per hour); and at the end the processes,
//! namespaces and shared-memory files left (there must be none). Prints a Markdown report and
//! exits 1 if anything was left or a run ended in a way its fault does not explain.
//!
//! Usage: soak [--minutes 30] [--run-s 150] [--fault-at-s 60] [--flap-ms 1000]
//!             [--followers 6] [--tick-hz 2] [--out REPORT.md]
//! Needs root (network namespaces). Runs the `swarm` and `agent` binaries next to it.

use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};
use swarm_e2e::netlab::{HostChild, Lab, netns_list};
use swarm_e2e::swarm_host::{SwarmHost, write_hosts_file};
use swarm_e2e::{Scenario, children, files_with, write_file};

type BoxError = Box<dyn std::error::Error>;

const HOSTS: usize = 3;
const CREDENTIAL: &str = "swarm:soak-password\n";
/// The Zenoh link lease of the launch and of every host (as in the fault tests): a lost host
/// is noticed within it.
const LEASE_MS: &str = "2000";
/// A hang detector for one step (a start, a stop), not a speed assertion.
const STEP_LIMIT: Duration = Duration::from_secs(300);
/// The run ids start with this and the process id, so their shared-memory files are found.
const RUN_PREFIX: &str = "soak";

struct Args {
    minutes: f64,
    run_s: u64,
    fault_at_s: u64,
    flap_ms: u64,
    followers: usize,
    tick_hz: f64,
    out: Option<PathBuf>,
}

fn parse() -> Result<Args, BoxError> {
    let mut a = Args {
        minutes: 30.0,
        run_s: 150,
        fault_at_s: 60,
        flap_ms: 1000,
        followers: 6,
        tick_hz: 2.0,
        out: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .ok_or_else(|| format!("{flag}: a value is missing"))
        };
        let bad = |e: &dyn std::fmt::Display| format!("{flag}: {e}");
        match flag.as_str() {
            "--minutes" => a.minutes = value()?.parse().map_err(|e| bad(&e))?,
            "--run-s" => a.run_s = value()?.parse().map_err(|e| bad(&e))?,
            "--fault-at-s" => a.fault_at_s = value()?.parse().map_err(|e| bad(&e))?,
            "--flap-ms" => a.flap_ms = value()?.parse().map_err(|e| bad(&e))?,
            "--followers" => a.followers = value()?.parse().map_err(|e| bad(&e))?,
            "--tick-hz" => a.tick_hz = value()?.parse().map_err(|e| bad(&e))?,
            "--out" => a.out = Some(value()?.into()),
            other => return Err(format!("unknown argument {other:?}").into()),
        }
    }
    let positive = |x: f64| x > 0.0 && x.is_finite();
    if !positive(a.minutes) || a.fault_at_s >= a.run_s || a.followers < 2 || !positive(a.tick_hz) {
        return Err(
            "--minutes and --tick-hz must be > 0, --fault-at-s < --run-s, --followers >= 2".into(),
        );
    }
    Ok(a)
}

/// The fault of a run, in turn.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    /// An agent process on host 2 gets SIGKILL mid-run.
    KillAgent,
    /// Host 1's cable is pulled for `--flap-ms`, then plugged back in.
    FlapLink,
    /// The run is stopped (Ctrl-C) and host 2's `swarm host` restarted before the next run.
    RestartHost,
}

impl Fault {
    fn nth(i: usize) -> Self {
        [Fault::KillAgent, Fault::FlapLink, Fault::RestartHost][i % 3]
    }

    fn name(self, flap_ms: u64) -> String {
        match self {
            Fault::KillAgent => "agent on h2 killed (SIGKILL)".into(),
            Fault::FlapLink => format!("h1's link down {flap_ms} ms"),
            Fault::RestartHost => "h2's `swarm host` restarted after the run".into(),
        }
    }

    /// The outcomes a run with this fault may end with: a killed agent ends its run; a flap
    /// shorter than the lease is ridden out (the run is then stopped with Ctrl-C) or, if the
    /// link is noticed lost, ends the run naming the host; the restart comes after a Ctrl-C.
    fn explains(self, outcome: &str) -> bool {
        match self {
            Fault::KillAgent => outcome == "agent-crashed",
            Fault::FlapLink => matches!(
                outcome,
                "interrupted" | "agent-crashed" | "agent-hung" | "error"
            ),
            Fault::RestartHost => outcome == "interrupted",
        }
    }
}

/// Resident memory (kB) and open files of process `pid`.
fn usage(pid: u32) -> (u64, usize) {
    let rss = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0);
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|d| d.count())
        .unwrap_or(0);
    (rss, fds)
}

/// One run's line of the report.
struct RunReport {
    fault: Fault,
    seconds: f64,
    updates: u64,
    outcome: String,
    ended: String,
    leftovers: usize,
    /// Resident memory (kB) of the long-lived `swarm host`s (h0, h1) after the run.
    rss_after: Vec<u64>,
}

struct Soak {
    args: Args,
    lab: Lab,
    credentials: PathBuf,
    scenario: PathBuf,
    hosts_file: PathBuf,
    served: Vec<SwarmHost>,
    marker: String,
}

impl Soak {
    fn new(args: Args) -> Result<Self, BoxError> {
        let lab = Lab::new(HOSTS).map_err(|e| format!("cannot make {HOSTS} hosts: {e}"))?;
        let dir = lab.path().to_path_buf();
        let credentials = write_file(&dir, "credentials", CREDENTIAL);
        let scenario = Scenario::line("soak", 11, args.followers)
            .perception("model = \"contract\"")
            .max_rounds(1_000_000_000)
            .round_timeout_ms(5000)
            .extra(&format!("schedule = \"async\"\ntick_hz = {}", args.tick_hz))
            .toml();
        let scenario = write_file(&dir, "scenario.toml", &scenario);
        let hosts_file = write_hosts_file(&lab, &dir, HOSTS, "soak-password");
        let mut text = std::fs::read_to_string(&hosts_file)?;
        text.push_str(&format!("\n[zenoh]\nlease_ms = {LEASE_MS}\n"));
        std::fs::write(&hosts_file, text)?;
        let mut soak = Self {
            args,
            lab,
            credentials,
            scenario,
            hosts_file,
            served: Vec::new(),
            marker: format!("sw_{RUN_PREFIX}{}", std::process::id()),
        };
        for h in 0..HOSTS {
            let host = soak.serve(h);
            soak.served.push(host);
        }
        Ok(soak)
    }

    fn serve(&self, h: usize) -> SwarmHost {
        SwarmHost::builder(&self.lab, h, &self.credentials)
            .limit(STEP_LIMIT)
            .args(&["--lease-ms", LEASE_MS])
            .start()
    }

    fn launch(&self, i: usize, out: &Path) -> HostChild {
        let run_id = format!("{RUN_PREFIX}{}r{i}", std::process::id());
        let (scenario, out, hosts) = (
            self.scenario.display().to_string(),
            out.display().to_string(),
            self.hosts_file.display().to_string(),
        );
        let args = [
            "launch",
            &scenario,
            "--out",
            &out,
            "--run-id",
            &run_id,
            "--quiet",
            "--hosts",
            &hosts,
            "--rounds",
            "1000000000",
            "--stop-grace-ms",
            "1000",
        ];
        self.lab.spawn(0, &swarm_e2e::bin("swarm"), &args)
    }

    /// Files of this soak's runs in every host's private `/dev/shm` and `/tmp/iceoryx2`.
    fn run_files(&self) -> Vec<String> {
        let mut out = Vec::new();
        for h in 0..HOSTS {
            let host = self.lab.host(h);
            for dir in [&host.shm, &host.iox] {
                files_with(dir, &self.marker, &mut out);
            }
        }
        out
    }

    /// Run `i`: launch, fly until `--fault-at-s`, inject the fault, fly to `--run-s` (unless
    /// the fault ended the run), stop with Ctrl-C, and read what the run recorded.
    fn run(&mut self, i: usize) -> Result<RunReport, BoxError> {
        let fault = Fault::nth(i);
        let out = self.lab.path().join(format!("run-{i}"));
        let started = Instant::now();
        let mut launch = self.launch(i, &out);
        let at = Duration::from_secs(self.args.fault_at_s);
        std::thread::sleep(at);
        // The fault is injected into a running launch only; what stood in its way is noted.
        let mut note = None;
        match fault {
            _ if launch.exited() => note = Some(format!("the launch had ended before {at:?}")),
            Fault::KillAgent => match children(self.served[2].pid()).first() {
                Some(&pid) => nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(pid as i32),
                    nix::sys::signal::Signal::SIGKILL,
                )?,
                None => note = Some(format!("h2 ran no agent at {at:?}")),
            },
            Fault::FlapLink => {
                self.lab.cut(1);
                std::thread::sleep(Duration::from_millis(self.args.flap_ms));
                self.lab.restore(1);
            }
            Fault::RestartHost => {}
        }
        let end = started + Duration::from_secs(self.args.run_s);
        while Instant::now() < end && !launch.exited() {
            std::thread::sleep(Duration::from_millis(100));
        }
        if !launch.exited() {
            nix::sys::signal::kill(
                nix::unistd::Pid::from_raw(launch.pid() as i32),
                nix::sys::signal::Signal::SIGINT,
            )?;
        }
        let exit = launch.wait(STEP_LIMIT);
        let seconds = started.elapsed().as_secs_f64();
        let summary: Value = std::fs::read_to_string(out.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_else(|| {
                // No summary: the launch failed before its run (exit 2); its error says why.
                let why = exit.stderr.lines().last().unwrap_or("").to_owned();
                serde_json::json!({
                    "rounds": 0,
                    "outcome": format!("no summary ({})", exit.status),
                    "message": why,
                })
            });
        if let Some(n) = &note {
            eprintln!("soak: run {i}: {n}; the launch's stderr:\n{}", exit.stderr);
        }
        if fault == Fault::RestartHost {
            let mut old = self.served.remove(2);
            stop_host(&mut old)?;
            self.served.insert(2, self.serve(2));
        }
        // The run's hosts clean up after the launch's stop; give them the stop grace and more.
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut left = self.run_files();
        while !left.is_empty() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(200));
            left = self.run_files();
        }
        let text = |k: &str| summary[k].as_str().unwrap_or("").to_owned();
        Ok(RunReport {
            fault,
            seconds,
            updates: summary["rounds"].as_u64().unwrap_or(0),
            outcome: text("outcome"),
            ended: match note {
                Some(n) => format!("(fault not injected: {n}) {}", text("message")),
                None => text("message"),
            },
            leftovers: left.len(),
            rss_after: self.served[..2].iter().map(|h| usage(h.pid()).0).collect(),
        })
    }
}

/// Stops a `swarm host` as its operator would (Ctrl-C) and waits for it.
fn stop_host(host: &mut SwarmHost) -> Result<(), BoxError> {
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(host.pid() as i32),
        nix::sys::signal::Signal::SIGINT,
    )?;
    let exit = host.wait(STEP_LIMIT);
    if !exit.status.success() {
        return Err(format!("`swarm host` ended with {}: {}", exit.status, exit.stderr).into());
    }
    Ok(())
}

/// Resident memory and open files of a long-lived process: just started, after the first run,
/// at the end.
struct Usage {
    name: String,
    cold: (u64, usize),
    warm: (u64, usize),
    end: (u64, usize),
}

/// The Markdown report; `hours` is the soak's length and the time from the first run's end.
fn report(
    args: &Args,
    runs: &[RunReport],
    memory: &[Usage],
    hours: (f64, f64),
    end: &EndState,
) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "## Soak: {} followers (`async`, {} Hz) over {HOSTS} namespace hosts, {:.1} min\n",
        args.followers,
        args.tick_hz,
        hours.0 * 60.0
    );
    let _ = writeln!(
        t,
        "| run | fault | s | updates | outcome | what the fault ended | files left | RSS kB after (h0, h1) |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|---|---|");
    for (i, r) in runs.iter().enumerate() {
        let ended: String = r.ended.replace('|', "/").chars().take(140).collect();
        let _ = writeln!(
            t,
            "| {i} | {} | {:.0} | {} | {} | {ended} | {} | {:?} |",
            r.fault.name(args.flap_ms),
            r.seconds,
            r.updates,
            r.outcome,
            r.leftovers,
            r.rss_after
        );
    }
    let total: u64 = runs.iter().map(|r| r.updates).sum();
    let _ = writeln!(
        t,
        "\n{} runs, {} faults, {total} updates in all.\n",
        runs.len(),
        runs.len()
    );
    let _ = writeln!(
        t,
        "| process | RSS kB: started / after run 0 / end | growth kB/h | open files: started / after run 0 / end | growth /h |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|");
    for u in memory {
        let per_hour = |a: usize, b: usize| (b as f64 - a as f64) / hours.1.max(1e-9);
        let _ = writeln!(
            t,
            "| {} | {} / {} / {} | {:+.0} | {} / {} / {} | {:+.1} |",
            u.name,
            u.cold.0,
            u.warm.0,
            u.end.0,
            per_hour(u.warm.0 as usize, u.end.0 as usize),
            u.cold.1,
            u.warm.1,
            u.end.1,
            per_hour(u.warm.1, u.end.1)
        );
    }
    let _ = writeln!(
        t,
        "\nLeft at the end: {} processes in the hosts' namespaces after every `swarm host` stopped, \
         {} of this soak's namespaces after the lab was removed, {} shared-memory files.",
        end.processes, end.namespaces, end.files
    );
    t
}

struct EndState {
    processes: usize,
    namespaces: usize,
    files: usize,
}

fn main() -> ExitCode {
    match soak() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("soak: {e}");
            ExitCode::FAILURE
        }
    }
}

fn soak() -> Result<bool, BoxError> {
    let args = parse()?;
    let mut s = Soak::new(args)?;
    let long_lived: Vec<(String, u32)> = (0..2)
        .map(|h| (format!("`swarm host` h{h}"), s.served[h].pid()))
        .collect();
    let cold: Vec<(u64, usize)> = long_lived.iter().map(|(_, p)| usage(*p)).collect();
    let started = Instant::now();
    let budget = Duration::from_secs_f64(s.args.minutes * 60.0);
    let mut runs = Vec::new();
    // Growth is measured from the end of the first run (the hosts have then served a run:
    // their first run's allocations are not growth) to the end of the last.
    let mut warm = (Instant::now(), Vec::new());
    while started.elapsed() < budget {
        let i = runs.len();
        let r = s.run(i)?;
        if i == 0 {
            warm = (
                Instant::now(),
                long_lived.iter().map(|(_, p)| usage(*p)).collect(),
            );
        }
        eprintln!(
            "soak: run {i} ({}): {} updates, {}: {}",
            r.fault.name(s.args.flap_ms),
            r.updates,
            r.outcome,
            r.ended
        );
        runs.push(r);
    }
    let hours = started.elapsed().as_secs_f64() / 3600.0;
    let warm_hours = warm.0.elapsed().as_secs_f64() / 3600.0;
    let memory: Vec<_> = long_lived
        .iter()
        .zip(cold.iter().zip(&warm.1))
        .map(|((name, pid), (cold, warm))| Usage {
            name: name.clone(),
            cold: *cold,
            warm: *warm,
            end: usage(*pid),
        })
        .collect();
    for host in &mut s.served {
        stop_host(host)?;
    }
    let processes: usize = (0..HOSTS).map(|h| s.lab.processes(h).len()).sum();
    let files = s.run_files().len();
    let names = s.lab.namespaces();
    let Soak { args, lab, .. } = s;
    drop(lab);
    let namespaces = netns_list().iter().filter(|n| names.contains(n)).count();
    let end = EndState {
        processes,
        namespaces,
        files,
    };
    let text = report(&args, &runs, &memory, (hours, warm_hours), &end);
    println!("{text}");
    if let Some(path) = &args.out {
        std::fs::write(path, &text).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let explained = runs.iter().all(|r| r.fault.explains(&r.outcome));
    let clean =
        end.processes + end.namespaces + end.files == 0 && runs.iter().all(|r| r.leftovers == 0);
    if !explained {
        eprintln!("soak: a run ended in a way its fault does not explain (see the table)");
    }
    Ok(explained && clean)
}
