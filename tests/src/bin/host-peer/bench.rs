//! `host-peer bench`: round trips between two network-namespace hosts, through our bridge
//! (iceoryx2 → bridge → Zenoh → bridge → iceoryx2 and back) against raw Zenoh pub/sub of the
//! same bytes between the same hosts, on a direct link and through the harness's delay relay.
//! Prints a Markdown table of medians over several runs.

use std::path::Path;
use std::time::Duration;

use swarm_e2e::netlab::{HostChild, Lab};

use broker_free_ipc::peer::{Args, BoxError};

const LIMIT: Duration = Duration::from_secs(120);

/// `--secure true`: the folder of the certificates every Zenoh session of the benchmark uses
/// (`quic/` links with mutual TLS); unset: `tcp/` links.
static SECURE: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();

/// The link protocol of the endpoints: `quic` with `--secure true`, else `tcp`.
fn protocol() -> &'static str {
    if SECURE.get().is_some() {
        "quic"
    } else {
        "tcp"
    }
}

/// [`Lab::spawn`] with `--tls-dir` added under `--secure true`.
fn spawn(hosts: &Lab, h: usize, me: &Path, args: &[&str]) -> HostChild {
    let mut all: Vec<&str> = args.to_vec();
    let dir = SECURE.get().map(|d| d.display().to_string());
    if let Some(d) = &dir {
        all.extend(["--tls-dir", d.as_str()]);
    }
    hosts.spawn(h, me, &all)
}

/// The paths `--only` may name, in the order they run.
const PATHS: [&str; 5] = ["iceoryx2", "raw", "transport", "bridge", "pumped"];

/// The median of `v`, `None` for a path that did not run.
fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

/// A cell of the table: `-` for a path that did not run.
fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}"))
}

fn ratio(a: Option<f64>, b: Option<f64>) -> String {
    cell(a.zip(b).map(|(a, b)| a / b), 2)
}

fn parse_median(line: &str) -> Result<f64, BoxError> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix("median="))
        .ok_or_else(|| format!("no median in {line:?}"))?
        .parse::<f64>()
        .map_err(|e| format!("median in {line:?}: {e}").into())
}

/// The endpoint host A connects to for host B's `port`: B itself, or a relay on A holding each
/// chunk `delay_ms`.
fn endpoint(hosts: &Lab, port: u16, delay_ms: u64) -> String {
    let b = std::net::SocketAddr::from((hosts.addr(1), port));
    if delay_ms == 0 {
        return format!("{}/{b}", protocol());
    }
    let listen = std::net::SocketAddr::from((hosts.addr(0), port + 1000));
    let relay = hosts.relay(0, listen, b, Duration::from_millis(delay_ms));
    format!("tcp/{relay}")
}

fn finish_rtt(mut pinger: HostChild, others: Vec<HostChild>) -> Result<f64, BoxError> {
    let line = pinger.wait_line("rtt_us", LIMIT);
    for mut o in others {
        let exit = o.stop(Duration::from_secs(20));
        if !exit.status.success() {
            return Err(format!("a peer failed ({}): {}", exit.status, exit.stderr).into());
        }
    }
    parse_median(&line)
}

fn raw_once(hosts: &Lab, me: &Path, port: u16, delay_ms: u64, count: u64) -> Result<f64, BoxError> {
    let listen = format!("{}/{}:{port}", protocol(), hosts.addr(1));
    let mut pong = spawn(
        hosts,
        1,
        me,
        &[
            "zecho", "--listen", &listen, "--in", "raw/ping", "--out", "raw/pong",
        ],
    );
    pong.wait_line("ready", LIMIT);
    let connect = endpoint(hosts, port, delay_ms);
    let n = count.to_string();
    let mut ping = spawn(
        hosts,
        0,
        me,
        &[
            "zping",
            "--connect",
            &connect,
            "--out",
            "raw/ping",
            "--in",
            "raw/pong",
            "--count",
            &n,
        ],
    );
    ping.wait_line("ready", LIMIT);
    finish_rtt(ping, vec![pong])
}

/// `ZenohTransport` used directly by the pinger and the echo: our transport without a bridge.
fn transport_once(
    hosts: &Lab,
    me: &Path,
    run: &str,
    port: u16,
    delay_ms: u64,
    count: u64,
) -> Result<f64, BoxError> {
    let listen = format!("{}/{}:{port}", protocol(), hosts.addr(1));
    let mut pong = spawn(
        hosts,
        1,
        me,
        &[
            "echo",
            "--run",
            run,
            "--listen",
            &listen,
            "--in",
            "bench/ping",
            "--out",
            "bench/pong",
        ],
    );
    pong.wait_line("ready", LIMIT);
    let connect = endpoint(hosts, port, delay_ms);
    let n = count.to_string();
    let mut ping = spawn(
        hosts,
        0,
        me,
        &[
            "ping",
            "--run",
            run,
            "--connect",
            &connect,
            "--out",
            "bench/ping",
            "--in",
            "bench/pong",
            "--count",
            &n,
        ],
    );
    ping.wait_line("ready", LIMIT);
    finish_rtt(ping, vec![pong])
}

/// The iceoryx2 round trip alone: `ping` and `echo` on one host, no Zenoh. The bridge path
/// has twice its hops (ping → bridge and bridge → echo, and back) on top of the Zenoh trip.
fn iceoryx2_once(hosts: &Lab, me: &Path, run: &str, count: u64) -> Result<f64, BoxError> {
    let mut echo = spawn(
        hosts,
        1,
        me,
        &[
            "echo",
            "--run",
            run,
            "--in",
            "local/ping",
            "--out",
            "local/pong",
        ],
    );
    echo.wait_line("ready", LIMIT);
    let n = count.to_string();
    let mut ping = spawn(
        hosts,
        1,
        me,
        &[
            "ping",
            "--run",
            run,
            "--out",
            "local/ping",
            "--in",
            "local/pong",
            "--count",
            &n,
        ],
    );
    ping.wait_line("ready", LIMIT);
    finish_rtt(ping, vec![echo])
}

/// The bridge path; `pump`: both bridges' imports pumped by a thread (`bridge --pump true`).
fn bridge_once(
    hosts: &Lab,
    me: &Path,
    run: &str,
    port: u16,
    delay_ms: u64,
    count: u64,
    pump: bool,
) -> Result<f64, BoxError> {
    let pump = if pump { "true" } else { "false" };
    let listen = format!("{}/{}:{port}", protocol(), hosts.addr(1));
    let mut bridge_b = spawn(
        hosts,
        1,
        me,
        &[
            "bridge",
            "--run",
            run,
            "--listen",
            &listen,
            "--import",
            "bench/ping",
            "--export",
            "bench/pong",
            "--pump",
            pump,
        ],
    );
    bridge_b.wait_line("ready", LIMIT);
    let mut echo = spawn(
        hosts,
        1,
        me,
        &[
            "echo",
            "--run",
            run,
            "--in",
            "bench/ping",
            "--out",
            "bench/pong",
        ],
    );
    echo.wait_line("ready", LIMIT);
    let connect = endpoint(hosts, port, delay_ms);
    let mut bridge_a = spawn(
        hosts,
        0,
        me,
        &[
            "bridge",
            "--run",
            run,
            "--connect",
            &connect,
            "--peers",
            "1",
            "--export",
            "bench/ping",
            "--import",
            "bench/pong",
            "--pump",
            pump,
        ],
    );
    bridge_a.wait_line("ready", LIMIT);
    let n = count.to_string();
    let mut ping = spawn(
        hosts,
        0,
        me,
        &[
            "ping",
            "--run",
            run,
            "--out",
            "bench/ping",
            "--in",
            "bench/pong",
            "--count",
            &n,
        ],
    );
    ping.wait_line("ready", LIMIT);
    finish_rtt(ping, vec![bridge_a, echo, bridge_b])
}

pub(crate) fn run(args: &Args) -> Result<(), BoxError> {
    let runs: usize = args.get("runs", Some(5))?;
    let count: u64 = args.get("count", Some(1000))?;
    let delays: Vec<u64> = args
        .get::<String>("delays-ms", Some("0,1,5".into()))?
        .split(',')
        .map(|d| {
            d.trim()
                .parse::<u64>()
                .map_err(|e| format!("--delays-ms {d:?}: {e}"))
        })
        .collect::<Result<_, _>>()?;
    if runs == 0 || count == 0 {
        return Err("--runs and --count must be at least 1".into());
    }
    let only: Vec<String> = match args.get::<String>("only", Some(String::new()))? {
        o if o.is_empty() => PATHS.iter().map(|p| (*p).to_owned()).collect(),
        o => o.split(',').map(|p| p.trim().to_owned()).collect(),
    };
    if let Some(bad) = only.iter().find(|p| !PATHS.contains(&p.as_str())) {
        return Err(format!("--only {bad:?}: expected a comma-separated list of {PATHS:?}").into());
    }
    let want = |path: &str| only.iter().any(|p| p == path);
    let secure: bool = args.get("secure", Some(false))?;
    if secure && delays.iter().any(|&d| d != 0) {
        return Err(
            "--secure true: the delay relay forwards TCP and QUIC runs over UDP; use --delays-ms 0"
                .into(),
        );
    }
    let hosts = Lab::new(2).map_err(|e| format!("cannot make two hosts: {e}"))?;
    if secure {
        let dir = hosts.path().join("certificates");
        std::fs::create_dir_all(&dir)?;
        let ca = swarm_e2e::tls::Authority::new(&dir, "bench");
        let peer = ca.issue(
            "peer",
            &[hosts.addr(0).to_string(), hosts.addr(1).to_string()],
        );
        std::fs::copy(ca.ca(), dir.join("ca.pem"))?;
        std::fs::copy(&peer.certificate, dir.join("peer.pem"))?;
        std::fs::copy(&peer.private_key, dir.join("peer.key"))?;
        let _ = SECURE.set(dir);
    }
    let me = std::env::current_exe()?;
    let mut port = 7400u16;
    let mut rows = Vec::new();
    for &delay in &delays {
        let (mut raw, mut direct, mut ours) = (Vec::new(), Vec::new(), Vec::new());
        let (mut local, mut pumped) = (Vec::new(), Vec::new());
        for r in 0..runs {
            if want("iceoryx2") {
                local.push(iceoryx2_once(
                    &hosts,
                    &me,
                    &format!("benchl-{delay}-{r}-{}", std::process::id()),
                    count,
                )?);
            }
            if want("raw") {
                raw.push(raw_once(&hosts, &me, port, delay, count)?);
            }
            if want("transport") {
                direct.push(transport_once(
                    &hosts,
                    &me,
                    &format!("benchz-{delay}-{r}-{}", std::process::id()),
                    port + 2,
                    delay,
                    count,
                )?);
            }
            if want("bridge") {
                ours.push(bridge_once(
                    &hosts,
                    &me,
                    &format!("bench-{delay}-{r}-{}", std::process::id()),
                    port + 1,
                    delay,
                    count,
                    false,
                )?);
            }
            if want("pumped") {
                pumped.push(bridge_once(
                    &hosts,
                    &me,
                    &format!("benchp-{delay}-{r}-{}", std::process::id()),
                    port + 3,
                    delay,
                    count,
                    true,
                )?);
            }
            port += 4;
            let last = |v: &Vec<f64>| cell(v.last().copied(), 1);
            eprintln!(
                "delay {delay} ms, run {}: raw {} µs, transport {} µs, bridge {} µs, bridge with \
                 pumped imports {} µs, iceoryx2 on one host {} µs",
                r + 1,
                last(&raw),
                last(&direct),
                last(&ours),
                last(&pumped),
                last(&local)
            );
        }
        rows.push((
            delay,
            median(raw),
            median(direct),
            median(ours),
            median(pumped),
            median(local),
        ));
    }
    println!(
        "round trip between two namespace hosts, 64-byte message ({} bytes on Zenoh), {} links, \
         median of {runs} runs x {count} round trips",
        64 + broker_free_ipc::zenoh::wire::HEADER_LEN,
        if secure { "QUIC (TLS 1.3)" } else { "TCP" }
    );
    println!();
    println!(
        "| link | raw Zenoh (µs) | ZenohTransport, no bridge (µs) | our bridge (µs) | \
         transport / raw | bridge / raw | bridge, imports pumped by a thread (µs) | pumped / raw \
         | iceoryx2 alone, one host (µs) |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (delay, raw, direct, ours, pumped, local) in rows {
        let link = if delay == 0 {
            "direct".to_owned()
        } else {
            format!("relay, {delay} ms each way")
        };
        println!(
            "| {link} | {} | {} | {} | {} | {} | {} | {} | {} |",
            cell(raw, 1),
            cell(direct, 1),
            cell(ours, 1),
            ratio(direct, raw),
            ratio(ours, raw),
            cell(pumped, 1),
            ratio(pumped, raw),
            cell(local, 1)
        );
    }
    Ok(())
}
