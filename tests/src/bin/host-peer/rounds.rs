//! `host-peer rounds`: rounds per second of one swarm (8 followers, exact perception) over two
//! network-namespace hosts (`swarm host` on each, `swarm launch --hosts` on host 0) with 0, 1
//! and 5 ms added to every link from the launch to a host (the harness's relay; gossip between
//! hosts goes through the launch), against the same swarm launched on one host in the same run.
//! Prints a Markdown table of medians over several runs.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde_json::Value;
use swarm_e2e::Scenario;
use swarm_e2e::netlab::Lab;
use swarm_e2e::swarm_host::{SwarmHost, write_hosts_toml};

use broker_free_ipc::peer::{Args, BoxError};

/// A hang detector, not a speed assertion.
const LIMIT: Duration = Duration::from_secs(600);

const PASSWORD: &str = "bench-password";

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The directory holding `swarm` and `agent`: `--bin-dir`, else this binary's own directory
/// when they are there, else `target/debug` beside it.
fn bin_dir(args: &Args) -> Result<PathBuf, BoxError> {
    let dir = match args.last("bin-dir") {
        Some(d) => PathBuf::from(d),
        None => {
            let me = std::env::current_exe()?;
            let own = me
                .parent()
                .ok_or("host-peer has no directory")?
                .to_path_buf();
            if own.join("swarm").exists() {
                own
            } else {
                own.parent()
                    .ok_or("host-peer's directory has no parent")?
                    .join("debug")
            }
        }
    };
    for b in ["swarm", "agent"] {
        if !dir.join(b).exists() {
            return Err(format!(
                "{} not found: build it (`cargo build -p orchestrator --bin swarm -p agent`) or \
                 give --bin-dir",
                dir.join(b).display()
            )
            .into());
        }
    }
    Ok(std::fs::canonicalize(&dir)?)
}

/// One `swarm launch` on host 0 of `rounds` rounds; its rounds per second, after checking it
/// ran all of them.
fn launch(
    hosts: &Lab,
    swarm: &Path,
    scenario: &Path,
    out: &Path,
    rounds: u64,
    extra: &[&str],
) -> Result<f64, BoxError> {
    let run_id = swarm_e2e::unique_run_id("hr");
    let (sc, o, n) = (
        scenario.display().to_string(),
        out.display().to_string(),
        rounds.to_string(),
    );
    let mut args = vec![
        "launch", &sc, "--out", &o, "--run-id", &run_id, "--quiet", "--rounds", &n,
    ];
    args.extend_from_slice(extra);
    let mut child = hosts.spawn(0, swarm, &args);
    let exit = child.wait(LIMIT);
    let text = std::fs::read_to_string(out.join("summary.json")).map_err(|e| {
        format!(
            "{}: no summary ({e}); launch {}: {}",
            out.display(),
            exit.status,
            exit.stderr
        )
    })?;
    let s: Value = serde_json::from_str(&text)?;
    if s["rounds"].as_u64() != Some(rounds) {
        return Err(format!(
            "{}: {} after {} of {rounds} rounds: {}",
            out.display(),
            s["outcome"],
            s["rounds"],
            exit.stderr
        )
        .into());
    }
    s["rounds_per_second"]
        .as_f64()
        .ok_or_else(|| format!("{}: no rounds_per_second", out.display()).into())
}

pub(crate) fn run(args: &Args) -> Result<(), BoxError> {
    let runs: usize = args.get("runs", Some(3))?;
    let rounds: u64 = args.get("rounds", Some(600))?;
    let followers: usize = args.get("followers", Some(8))?;
    let delays: Vec<u64> = args
        .get::<String>("delays-ms", Some("0,1,5".into()))?
        .split(',')
        .map(|d| {
            d.trim()
                .parse::<u64>()
                .map_err(|e| format!("--delays-ms {d:?}: {e}"))
        })
        .collect::<Result<_, _>>()?;
    if runs == 0 || rounds == 0 || followers == 0 {
        return Err("--runs, --rounds and --followers must be at least 1".into());
    }
    let bins = bin_dir(args)?;
    let swarm = bins.join("swarm");
    let hosts = Lab::new(2).map_err(|e| format!("cannot make two hosts: {e}"))?;
    let dir = hosts.path().to_path_buf();
    let creds = swarm_e2e::write_file(&dir, "credentials", &format!("swarm:{PASSWORD}\n"));
    let scenario = swarm_e2e::write_file(
        &dir,
        "scenario.toml",
        &Scenario::endless("hosts-rounds", followers, "exact").toml(),
    );
    let mut served: Vec<SwarmHost> = (0..2)
        .map(|h| {
            SwarmHost::builder(&hosts, h, &creds)
                .swarm_bin(&swarm)
                .limit(LIMIT)
                .start()
        })
        .collect();
    let mut rows = Vec::new();
    for (i, &delay) in delays.iter().enumerate() {
        let endpoints: Vec<String> = (0..2)
            .map(|h| {
                let to = SocketAddr::from((hosts.addr(h), 7447));
                if delay == 0 {
                    format!("tcp/{to}")
                } else {
                    let listen = SocketAddr::from((hosts.addr(0), 7600 + (10 * i + h) as u16));
                    format!(
                        "tcp/{}",
                        hosts.relay(0, listen, to, Duration::from_millis(delay))
                    )
                }
            })
            .collect();
        let file = write_hosts_toml(&dir, &endpoints, Some(PASSWORD));
        let file_arg = file.display().to_string();
        let (mut one, mut two) = (Vec::new(), Vec::new());
        for r in 0..runs {
            let base = dir.join(format!("d{delay}-r{r}"));
            one.push(launch(
                &hosts,
                &swarm,
                &scenario,
                &base.join("one-host"),
                rounds,
                &[],
            )?);
            two.push(launch(
                &hosts,
                &swarm,
                &scenario,
                &base.join("two-hosts"),
                rounds,
                &["--hosts", &file_arg],
            )?);
            eprintln!(
                "delay {delay} ms, run {}: one host {:.1} rounds/s, two hosts {:.1} rounds/s",
                r + 1,
                one[r],
                two[r]
            );
        }
        rows.push((delay, median(one), median(two)));
    }
    // `swarm host` serves until killed (its HostChild's drop); one that ended early failed.
    for (h, s) in served.iter_mut().enumerate() {
        if s.exited() {
            let exit = s.wait(Duration::from_secs(5));
            return Err(format!("swarm host h{h} ended {}: {}", exit.status, exit.stderr).into());
        }
    }
    drop(served);
    println!(
        "rounds per second, {followers} followers (exact perception), {rounds} rounds a run, \
         median of {runs} runs; binaries {}",
        bins.display()
    );
    println!();
    println!(
        "| link from the launch to each host | one host (rounds/s) | two hosts (rounds/s) | two / one |"
    );
    println!("|---|---:|---:|---:|");
    for (delay, one, two) in rows {
        let link = if delay == 0 {
            "direct".to_owned()
        } else {
            format!("relay, {delay} ms each way")
        };
        println!("| {link} | {one:.1} | {two:.1} | {:.2} |", two / one);
    }
    Ok(())
}
