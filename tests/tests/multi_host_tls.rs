//! Encrypted links between hosts: `swarm host --listen quic/... --tls-*` and a hosts file with
//! `[tls]` (QUIC, whose TLS 1.3 encrypts every link; both ends show a certificate of the
//! deployment's authority). A launch over QUIC records the same rounds as on one host, and a
//! wiretap on the link between the hosts sees none of the run in plain text (while the same
//! kind of tap on a `tcp/` link does). A launch whose certificate another authority signed is
//! refused with nothing spawned, and `swarm host` refuses half a TLS setup. Real processes in
//! network-namespace hosts (tests/src/netlab), real certificates (tests/src/tls.rs); skipped
//! outside root unless CI=true.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;
use swarm_e2e::netlab::{Lab, Tap};
use swarm_e2e::swarm_host::{
    SwarmHost, assert_launch_refused, launch_on, launch_one_host, write_hosts_toml,
};
use swarm_e2e::tls::{self, Authority};
use swarm_e2e::{Scenario, bin, run, seeded_rounds, summary, write_file};

/// A hang detector, not a speed assertion.
const LIMIT: Duration = Duration::from_secs(240);

const CREDENTIAL: &str = "swarm:right-password\n";

/// What a tap must not see on a QUIC link and does see on a TCP one: the key expression of the
/// launch's requests to host 1, which Zenoh sends as text.
const MARKER: &[u8] = b"swarm-ctl/host/h1";

fn scenario(tag: &str) -> Scenario {
    Scenario::line(tag, 21, 4)
        .perception("model = \"exact\"")
        .max_rounds(30)
}

fn contains(haystack: &[u8], needle: &[u8]) -> bool {
    haystack.windows(needle.len()).any(|w| w == needle)
}

/// The scenario's rounds on one host (the reference).
fn one_host(dir: &Path, scenario: &Path, tag: &str) -> Vec<serde_json::Value> {
    let out = dir.join("one-host");
    launch_one_host(scenario, &out, tag, LIMIT);
    seeded_rounds(&out)
}

/// Two hosts, QUIC with the authority's certificates or plain TCP; the launch on host 0 reaches
/// host 1 through a tap on host 0. Returns the launch's output folder, the tap and the hosts.
fn launch_over_two(
    hosts: &Lab,
    scenario: &Path,
    tls: Option<&Authority>,
) -> (PathBuf, Tap, Vec<SwarmHost>) {
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    let tap_at = SocketAddr::from((hosts.addr(0), 7600));
    let mut served: Vec<SwarmHost> = (0..2)
        .map(|h| match tls {
            None => SwarmHost::builder(hosts, h, &creds).limit(LIMIT).start(),
            Some(ca) => {
                // Host 1 is reached through the tap's address too, so its certificate names both.
                let mut names = vec![hosts.addr(h).to_string()];
                if h == 1 {
                    names.push(tap_at.ip().to_string());
                }
                let issued = ca.issue(&format!("h{h}"), &names);
                SwarmHost::builder(hosts, h, &creds)
                    .limit(LIMIT)
                    .tls(&tls::host_args(ca.ca(), &issued))
                    .start()
            }
        })
        .collect();
    // QUIC runs over UDP, TCP over TCP: the tap relays whichever the link uses.
    let to = SocketAddr::from((hosts.addr(1), 7447));
    let (tapped, tap) = match tls {
        Some(_) => hosts.tap_udp(0, tap_at, to),
        None => hosts.tap(0, tap_at, to),
    };
    let protocol = if tls.is_some() { "quic" } else { "tcp" };
    let endpoints = vec![
        format!("{protocol}/{}:7447", hosts.addr(0)),
        format!("{protocol}/{tapped}"),
    ];
    let file = write_hosts_toml(&dir, &endpoints, Some("right-password"));
    if let Some(ca) = tls {
        tls::append_hosts_table(&file, ca.ca(), &ca.issue("launch", &[]));
    }
    let out = dir.join("two-hosts");
    let file_arg = file.display().to_string();
    let mut launch = launch_on(hosts, 0, scenario, &out, &["--hosts", &file_arg]);
    let exit = launch.wait(LIMIT);
    if !exit.status.success() {
        // What the hosts logged says why (a host that is lost, a link that closed).
        let logs: Vec<String> = served
            .iter_mut()
            .enumerate()
            .map(|(h, c)| format!("h{h}: {}", c.wait(Duration::from_millis(200)).stderr))
            .collect();
        panic!("launch: {}\n{}", exit.stderr, logs.join("\n"));
    }
    (out, tap, served)
}

#[test]
fn a_launch_over_quic_records_the_same_rounds_and_a_tap_between_the_hosts_reads_none_of_it() {
    let Some(hosts) = Lab::or_skip("multi_host_tls", 2) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let scenario = write_file(&dir, "scenario.toml", &scenario("tls-rounds").toml());
    let reference = one_host(&dir, &scenario, "tlsr");
    let ca = Authority::new(&dir, "deployment");
    let (out, tap, _served) = launch_over_two(&hosts, &scenario, Some(&ca));
    let s = summary(&out);
    let ended: Vec<&serde_json::Value> = s["hosts"]
        .as_array()
        .expect("summary names the hosts")
        .iter()
        .map(|h| &h["ended"])
        .collect();
    assert!(ended.iter().all(|e| *e == "stopped"), "{s:#}");
    let rounds = seeded_rounds(&out);
    assert!(!reference.is_empty());
    assert_eq!(
        rounds, reference,
        "the rounds over QUIC differ from those on one host"
    );
    // The tap carried the whole run of host 1 (its agents' reports and commands), encrypted.
    let bytes = tap.bytes();
    assert!(
        bytes.len() > 10_000,
        "only {} bytes passed the tap",
        bytes.len()
    );
    for needle in [MARKER, b"right-password".as_slice(), b"swarm/".as_slice()] {
        assert!(
            !contains(&bytes, needle),
            "{:?} crossed the QUIC link in plain text",
            String::from_utf8_lossy(needle)
        );
    }
}

#[test]
fn without_tls_the_same_tap_reads_the_run_in_plain_text() {
    let Some(hosts) = Lab::or_skip("multi_host_tls", 2) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let scenario = write_file(&dir, "scenario.toml", &scenario("tcp-rounds").toml());
    let (out, tap, _served) = launch_over_two(&hosts, &scenario, None);
    assert!(!seeded_rounds(&out).is_empty());
    assert!(
        contains(&tap.bytes(), MARKER),
        "a tcp/ link should carry {:?} as text: the QUIC test's check would prove nothing",
        String::from_utf8_lossy(MARKER)
    );
}

#[test]
fn a_launch_whose_certificate_another_authority_signed_is_refused_and_nothing_is_spawned() {
    let Some(hosts) = Lab::or_skip("multi_host_tls", 2) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    let scenario = write_file(&dir, "scenario.toml", &scenario("tls-rogue").toml());
    let ca = Authority::new(&dir, "deployment");
    let rogue = Authority::new(&dir, "rogue");
    let mut served: Vec<SwarmHost> = (0..2)
        .map(|h| {
            let issued = ca.issue(&format!("h{h}"), &[hosts.addr(h).to_string()]);
            SwarmHost::builder(&hosts, h, &creds)
                .limit(LIMIT)
                .tls(&tls::host_args(ca.ca(), &issued))
                .start()
        })
        .collect();
    // The right CA (so the launch trusts the hosts) but a certificate the rogue CA signed.
    let launch = rogue.issue("launch", &[]);
    let endpoints: Vec<String> = (0..2)
        .map(|h| format!("quic/{}:7447", hosts.addr(h)))
        .collect();
    let file = write_hosts_toml(&dir, &endpoints, Some("right-password"));
    tls::append_hosts_table(&file, ca.ca(), &launch);
    assert_launch_refused(
        &hosts,
        &scenario,
        &file,
        &mut served,
        &["refused this launch", "certificate"],
        LIMIT,
    );
}

#[test]
fn swarm_host_refuses_half_a_tls_setup_naming_what_is_missing_or_wrong() {
    let dir = tempfile::tempdir().expect("temp dir");
    let ca = Authority::new(dir.path(), "deployment");
    let me = ca.issue("me", &["127.0.0.1".to_owned()]);
    let ca_path = ca.ca().display().to_string();
    let folder = dir.path().join("runs").display().to_string();
    let host = |args: &[&str]| {
        let mut all = vec!["host", "--name", "h", "--folder", &folder];
        all.extend_from_slice(args);
        run(&bin("swarm"), &all, LIMIT)
    };
    let r = host(&["--listen", "quic/127.0.0.1:0", "--tls-ca", &ca_path]);
    assert!(!r.status.success(), "{}", r.stderr);
    assert!(
        r.stderr.contains("missing --tls-cert, --tls-key"),
        "{}",
        r.stderr
    );
    let mut args = vec!["--listen", "tcp/127.0.0.1:0"];
    let tls = tls::host_args(ca.ca(), &me);
    args.extend(tls.iter().map(String::as_str));
    let r = host(&args);
    assert!(!r.status.success(), "{}", r.stderr);
    assert!(
        r.stderr.contains("tcp/127.0.0.1:0") && r.stderr.contains("quic/ADDRESS:PORT"),
        "{}",
        r.stderr
    );
    let r = host(&["--listen", "quic/127.0.0.1:0"]);
    assert!(!r.status.success(), "{}", r.stderr);
    assert!(r.stderr.contains("TLS files"), "{}", r.stderr);
}
