//! `host-peer bench`: round trips between two network-namespace hosts, through our bridge
//! (iceoryx2 → bridge → Zenoh → bridge → iceoryx2 and back) against raw Zenoh pub/sub of the
//! same bytes between the same hosts, on a direct link and through the harness's delay relay.
//! Prints a Markdown table of medians over several runs.

use std::path::Path;
use std::time::Duration;

use swarm_e2e::hosts::{HostChild, Hosts};

use crate::{Args, BoxError};

const LIMIT: Duration = Duration::from_secs(120);

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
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
fn endpoint(hosts: &Hosts, port: u16, delay_ms: u64) -> String {
    let b = std::net::SocketAddr::from((hosts.addr(1), port));
    if delay_ms == 0 {
        return format!("tcp/{b}");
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

fn raw_once(
    hosts: &Hosts,
    me: &Path,
    port: u16,
    delay_ms: u64,
    count: u64,
) -> Result<f64, BoxError> {
    let listen = format!("tcp/{}:{port}", hosts.addr(1));
    let mut pong = hosts.spawn(
        1,
        me,
        &[
            "zecho", "--listen", &listen, "--in", "raw/ping", "--out", "raw/pong",
        ],
    );
    pong.wait_line("ready", LIMIT);
    let connect = endpoint(hosts, port, delay_ms);
    let n = count.to_string();
    let mut ping = hosts.spawn(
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
    hosts: &Hosts,
    me: &Path,
    run: &str,
    port: u16,
    delay_ms: u64,
    count: u64,
) -> Result<f64, BoxError> {
    let listen = format!("tcp/{}:{port}", hosts.addr(1));
    let mut pong = hosts.spawn(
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
    let mut ping = hosts.spawn(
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
fn iceoryx2_once(hosts: &Hosts, me: &Path, run: &str, count: u64) -> Result<f64, BoxError> {
    let mut echo = hosts.spawn(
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
    let mut ping = hosts.spawn(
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
    hosts: &Hosts,
    me: &Path,
    run: &str,
    port: u16,
    delay_ms: u64,
    count: u64,
    pump: bool,
) -> Result<f64, BoxError> {
    let pump = if pump { "true" } else { "false" };
    let listen = format!("tcp/{}:{port}", hosts.addr(1));
    let mut bridge_b = hosts.spawn(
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
    let mut echo = hosts.spawn(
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
    let mut bridge_a = hosts.spawn(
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
    let mut ping = hosts.spawn(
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
    let hosts = Hosts::new(2).map_err(|e| format!("cannot make two hosts: {e}"))?;
    let me = std::env::current_exe()?;
    let mut port = 7400u16;
    let mut rows = Vec::new();
    for &delay in &delays {
        let (mut raw, mut direct, mut ours) = (Vec::new(), Vec::new(), Vec::new());
        let (mut local, mut pumped) = (Vec::new(), Vec::new());
        for r in 0..runs {
            local.push(iceoryx2_once(
                &hosts,
                &me,
                &format!("benchl-{delay}-{r}-{}", std::process::id()),
                count,
            )?);
            raw.push(raw_once(&hosts, &me, port, delay, count)?);
            direct.push(transport_once(
                &hosts,
                &me,
                &format!("benchz-{delay}-{r}-{}", std::process::id()),
                port + 2,
                delay,
                count,
            )?);
            ours.push(bridge_once(
                &hosts,
                &me,
                &format!("bench-{delay}-{r}-{}", std::process::id()),
                port + 1,
                delay,
                count,
                false,
            )?);
            pumped.push(bridge_once(
                &hosts,
                &me,
                &format!("benchp-{delay}-{r}-{}", std::process::id()),
                port + 3,
                delay,
                count,
                true,
            )?);
            port += 4;
            eprintln!(
                "delay {delay} ms, run {}: raw {:.1} µs, transport {:.1} µs, bridge {:.1} µs, \
                 bridge with pumped imports {:.1} µs, iceoryx2 on one host {:.1} µs",
                r + 1,
                raw[r],
                direct[r],
                ours[r],
                pumped[r],
                local[r]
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
        "round trip between two namespace hosts, 64-byte message ({} bytes on Zenoh), median of \
         {runs} runs x {count} round trips",
        64 + broker_free_ipc::zenoh::wire::HEADER_LEN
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
            "| {link} | {raw:.1} | {direct:.1} | {ours:.1} | {:.2} | {:.2} | {pumped:.1} | {:.2} \
             | {local:.1} |",
            direct / raw,
            ours / raw,
            pumped / raw
        );
    }
    Ok(())
}
