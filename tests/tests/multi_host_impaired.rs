//! Links between hosts that lose, delay and reorder datagrams (a userspace impairment relay; the
//! kernel has no `netem`): a seeded run over QUIC through a link with 2 % loss and 10 ± 5 ms of
//! delay records the same rounds as on one host, because Zenoh's links are reliable.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;
use swarm_e2e::netlab::{ImpairStats, Impairment, Lab};
use swarm_e2e::swarm_host::{SwarmHost, launch_on, launch_one_host, write_hosts_toml};
use swarm_e2e::tls::{self, Authority};
use swarm_e2e::{Scenario, seeded_rounds, summary, write_file};

const LIMIT: Duration = Duration::from_secs(300);

const CREDENTIAL: &str = "swarm:right-password\n";

/// 2 % loss and 10 ± 5 ms of delay each way, seeded.
const IMPAIRMENT: Impairment = Impairment {
    loss: 0.02,
    delay: Duration::from_millis(10),
    jitter: Duration::from_millis(5),
    seed: 2026,
};

/// Launches `scenario` over two QUIC hosts of `hosts`, host 1 reached only through the
/// impaired link; returns the run folder, the launch's stderr and what the link did.
fn launch_impaired(
    hosts: &Lab,
    scenario: &Path,
    tag: &str,
) -> (PathBuf, String, Arc<ImpairStats>, Vec<SwarmHost>) {
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, &format!("credentials-{tag}"), CREDENTIAL);
    let ca = Authority::new(&dir, &format!("deployment-{tag}"));
    let relay_at = SocketAddr::from((hosts.addr(0), 7601));
    let served: Vec<SwarmHost> = (0..2)
        .map(|h| {
            // Host 1 is reached through the relay's address too, so its certificate names both.
            let mut names = vec![hosts.addr(h).to_string()];
            if h == 1 {
                names.push(relay_at.ip().to_string());
            }
            let issued = ca.issue(&format!("h{h}"), &names);
            SwarmHost::builder(hosts, h, &creds)
                .limit(LIMIT)
                .tls(&tls::host_args(ca.ca(), &issued))
                .start()
        })
        .collect();
    let (relayed, stats) = hosts.impaired_udp(
        0,
        relay_at,
        SocketAddr::from((hosts.addr(1), 7447)),
        IMPAIRMENT,
    );
    let endpoints = vec![
        format!("quic/{}:7447", hosts.addr(0)),
        format!("quic/{relayed}"),
    ];
    let file = write_hosts_toml(&dir, &endpoints, Some("right-password"));
    tls::append_hosts_table(&file, ca.ca(), &ca.issue("launch", &[]));
    let out = dir.join(format!("two-hosts-{tag}"));
    let file_arg = file.display().to_string();
    let mut launch = launch_on(hosts, 0, scenario, &out, &["--hosts", &file_arg]);
    let exit = launch.wait(LIMIT);
    (out, exit.stderr, stats, served)
}

/// Asserts the link was impaired: datagrams crossed it, some were dropped (about 2 %) and some
/// reordered.
fn assert_impaired(stats: &ImpairStats) {
    let (forwarded, dropped, reordered) = (
        stats.forwarded.load(Ordering::Relaxed),
        stats.dropped.load(Ordering::Relaxed),
        stats.reordered.load(Ordering::Relaxed),
    );
    eprintln!("impaired link: {forwarded} forwarded, {dropped} dropped, {reordered} reordered");
    assert!(
        forwarded > 300,
        "only {forwarded} datagrams crossed the link"
    );
    assert!(
        dropped > 0,
        "no datagram was dropped ({forwarded} forwarded)"
    );
    assert!(
        reordered > 0,
        "no datagram was reordered ({forwarded} forwarded)"
    );
    let share = dropped as f64 / (dropped + forwarded) as f64;
    assert!(
        share < 0.06,
        "{share:.3} of the datagrams dropped, 2 % asked"
    );
}

#[test]
fn a_run_over_a_lossy_jittery_quic_link_records_the_same_rounds_as_one_host() {
    let Some(hosts) = Lab::or_skip("multi_host_impaired", 2) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let scenario = Scenario::line("impaired", 23, 8)
        .perception("model = \"exact\"")
        .max_rounds(150);
    let scenario = write_file(&dir, "scenario.toml", &scenario.toml());
    let one = dir.join("one-host");
    launch_one_host(&scenario, &one, "imp1", LIMIT);
    let reference = seeded_rounds(&one);
    assert!(!reference.is_empty());
    let (out, stderr, stats, _served) = launch_impaired(&hosts, &scenario, "rounds");
    let s = summary(&out);
    assert_eq!(
        s["outcome"],
        summary(&one)["outcome"],
        "{s:#}\nlaunch: {stderr}"
    );
    assert!(
        s["hosts"]
            .as_array()
            .expect("hosts")
            .iter()
            .all(|h| h["ended"] == "stopped"),
        "{s:#}"
    );
    assert_eq!(
        seeded_rounds(&out),
        reference,
        "the rounds over the impaired link differ"
    );
    assert_impaired(&stats);
}

#[test]
fn an_async_run_check_guarantees_keeps_the_contract_and_the_safe_set_over_the_impaired_link() {
    let Some(hosts) = Lab::or_skip("multi_host_impaired", 2) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let scenario = Scenario::line("impaired-async", 29, 4)
        .perception("model = \"contract\"\ndelay_ms = 5.0")
        .extra("schedule = \"async\"\ntick_hz = 8.0\nmax_skew_ms = 50.0");
    let scenario = write_file(&dir, "scenario.toml", &scenario.toml());
    // `check` guarantees it (with the capture skew bounded by max_skew_ms) ...
    let check = swarm_e2e::cli::swarm(&["check", &scenario.display().to_string(), "--json"]);
    let v = swarm_e2e::cli::json(&check);
    assert_eq!(v["verdict"], "guaranteed", "{v:#}");
    // ... and over the lossy, jittery link the run keeps the contract and the safe set (a
    // delayed capture beyond the bound is discarded, not used).
    let (out, stderr, stats, _served) = launch_impaired(&hosts, &scenario, "async");
    let s = summary(&out);
    assert_eq!(s["outcome"], "converged", "{s:#}\nlaunch: {stderr}");
    assert_eq!(s["monitors"]["contract_violations"], 0, "{s:#}");
    assert_eq!(s["monitors"]["safety_violations"], 0, "{s:#}");
    assert_eq!(s["safe"], true);
    assert!(
        s["asynchronous"]["updates"].as_u64().expect("updates") > 0,
        "{s:#}"
    );
    let forwarded = stats.forwarded.load(Ordering::Relaxed);
    assert!(forwarded > 0, "nothing crossed the impaired link");
}

#[test]
fn vision_over_a_50_kb_per_second_link_keeps_up_or_ends_with_a_clear_outcome() {
    let Some(hosts) = Lab::or_skip("multi_host_impaired", 2) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    // Five agents in blocks [0, 1, 2] [3, 4]: the pair (2, 3) straddles the hosts, so its
    // feature packets cross the capped link.
    let text = Scenario::line("impaired-vision", 21, 4)
        .perception("model = \"vision\"")
        .environment("neighborhood")
        .max_rounds(12)
        .round_timeout_ms(30_000)
        .toml();
    let scenario = write_file(&dir, "scenario.toml", &text);
    let one = dir.join("one-host");
    launch_one_host(&scenario, &one, "impv1", LIMIT);
    let _served: Vec<SwarmHost> = (0..2)
        .map(|h| SwarmHost::builder(&hosts, h, &creds).limit(LIMIT).start())
        .collect();
    const CAP: u64 = 50_000;
    let (capped, tap) = hosts.relay_capped(
        0,
        SocketAddr::from((hosts.addr(0), 7602)),
        SocketAddr::from((hosts.addr(1), 7447)),
        CAP,
    );
    let endpoints = vec![
        format!("tcp/{}:7447", hosts.addr(0)),
        format!("tcp/{capped}"),
    ];
    let file = write_hosts_toml(&dir, &endpoints, Some("right-password"));
    let out = dir.join("two-hosts");
    let file_arg = file.display().to_string();
    let started = std::time::Instant::now();
    let mut launch = launch_on(&hosts, 0, &scenario, &out, &["--hosts", &file_arg]);
    let exit = launch.wait(LIMIT);
    let elapsed = started.elapsed().as_secs_f64();
    let s = summary(&out);
    let reference = summary(&one);
    if s["outcome"] == reference["outcome"] {
        // It kept up: the same rounds as on one host.
        assert_eq!(seeded_rounds(&out), seeded_rounds(&one), "{s:#}");
    } else {
        // It did not: a clear outcome, named in the summary and in the exit code.
        assert_ne!(s["exit_code"], 0, "{s:#}");
        assert!(
            s["message"].as_str().is_some_and(|m| m.contains("round")),
            "{s:#}\nlaunch: {}",
            exit.stderr
        );
    }
    // The cap held: never more than CAP bytes per second each way.
    let bytes = tap.bytes().len() as f64;
    assert!(
        bytes > 10_000.0,
        "only {bytes} bytes crossed the capped link"
    );
    assert!(
        bytes <= 2.0 * CAP as f64 * (elapsed + 1.0),
        "{bytes} bytes in {elapsed:.1} s through a {CAP} B/s link"
    );
    eprintln!(
        "capped link: {bytes} bytes in {elapsed:.1} s, outcome {} (one host: {})",
        s["outcome"], reference["outcome"]
    );
}
