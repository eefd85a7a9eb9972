//! `swarm host` on K network-namespace hosts and `swarm launch --hosts`: the same rounds as on
//! one host (for `exact`, `contract` and `lognormal` perception, and with 5 ms added between the
//! hosts), and a wrong or missing credential refused with nothing spawned. Real processes in
//! real namespaces (tests/src/netlab, tests/src/swarm_host.rs); skipped outside root unless CI=true.

use serde_json::Value;
use std::net::SocketAddr;
use std::path::Path;
use std::time::Duration;
use swarm_e2e::netlab::Lab;
use swarm_e2e::swarm_host::{
    SwarmHost, assert_launch_refused, launch_on, launch_one_host, write_hosts_file,
    write_hosts_toml,
};
use swarm_e2e::{Scenario, seeded_rounds, summary, write_file};

/// A hang detector, not a speed assertion.
const LIMIT: Duration = Duration::from_secs(240);

const CREDENTIAL: &str = "swarm:right-password\n";

/// Runs `scenario` on one host (the reference) and over three namespace hosts (the launch on
/// host 0 beside its `swarm host`), each link from the launch to a host through a relay that
/// holds every chunk `delay` when one is given (gossip between hosts goes through the launch,
/// so that is every link between hosts). Asserts both runs end alike, every host ended the run
/// and left no file of it, and returns the seeded rounds of both.
fn one_host_and_three(
    tag: &str,
    scenario: Scenario,
    delay: Option<Duration>,
) -> Option<(Vec<Value>, Vec<Value>)> {
    let hosts = Lab::or_skip("multi_host", 3)?;
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    let scenario = write_file(&dir, "scenario.toml", &scenario.toml());
    let one = dir.join("one-host");
    launch_one_host(&scenario, &one, tag, LIMIT);
    let mut served: Vec<SwarmHost> = (0..3)
        .map(|h| SwarmHost::builder(&hosts, h, &creds).limit(LIMIT).start())
        .collect();
    let file = match delay {
        None => write_hosts_file(&hosts, &dir, 3, "right-password"),
        Some(d) => {
            let endpoints: Vec<String> = (0..3)
                .map(|h| {
                    let listen = SocketAddr::from((hosts.addr(0), 7500 + h as u16));
                    let to = SocketAddr::from((hosts.addr(h), 7447));
                    format!("tcp/{}", hosts.relay(0, listen, to, d))
                })
                .collect();
            write_hosts_toml(&dir, &endpoints, Some("right-password"))
        }
    };
    let three = dir.join("three-hosts");
    let file_arg = file.display().to_string();
    let mut launch = launch_on(&hosts, 0, &scenario, &three, &["--hosts", &file_arg]);
    let exit = launch.wait(LIMIT);
    let s = summary(&three);
    assert_eq!(
        s["outcome"],
        summary(&one)["outcome"],
        "{s:#}\nlaunch stderr: {}",
        exit.stderr
    );
    let hosts_part = s["hosts"].as_array().expect("summary names the hosts");
    assert_eq!(hosts_part.len(), 3, "{s:#}");
    // Every host drops its liveliness token at the normal end of a run: not a warning.
    assert!(
        !exit.stderr.contains("not lost") && !exit.stderr.contains("liveliness token"),
        "a normal end warned of a host's dropped token: {}",
        exit.stderr
    );
    assert!(
        hosts_part.iter().all(|h| h["ended"] == "stopped"),
        "{hosts_part:?}"
    );
    // Every host ended the run and is waiting again; none left a file of the run.
    for (h, child) in served.iter_mut().enumerate() {
        child.wait_line("run ", LIMIT);
        let ended = child.wait_line("run ", LIMIT);
        assert!(ended.contains("stopped by the launch"), "host {h}: {ended}");
        assert_no_run_files(&hosts.host(h).shm, h);
    }
    Some((seeded_rounds(&one), seeded_rounds(&three)))
}

fn assert_no_run_files(shm: &Path, h: usize) {
    let left: Vec<_> = std::fs::read_dir(shm)
        .expect("shm")
        .flatten()
        .map(|e| e.file_name())
        .filter(|n| n.to_string_lossy().contains("-h"))
        .collect();
    assert!(left.is_empty(), "host {h} left {left:?}");
}

fn assert_same(a: &[Value], b: &[Value]) {
    assert!(!a.is_empty());
    assert_eq!(a.len(), b.len(), "round counts differ");
    assert_eq!(
        a, b,
        "the rounds over three hosts differ from those on one host"
    );
}

#[test]
fn three_hosts_record_the_same_rounds_as_one_host_for_exact_perception() {
    let scenario = Scenario::line("multi-host-exact", 11, 5)
        .perception("model = \"exact\"")
        .max_rounds(60);
    if let Some((a, b)) = one_host_and_three("mhx", scenario, None) {
        assert_same(&a, &b);
    }
}

#[test]
fn three_hosts_record_the_same_rounds_as_one_host_for_contract_perception() {
    let scenario = Scenario::line("multi-host-contract", 12, 5)
        .perception("model = \"contract\"")
        .max_rounds(60);
    if let Some((a, b)) = one_host_and_three("mhc", scenario, None) {
        assert_same(&a, &b);
    }
}

#[test]
fn three_hosts_record_the_same_rounds_as_one_host_for_lognormal_perception() {
    let scenario = Scenario::line("multi-host-lognormal", 13, 5)
        .perception(
            "model = \"lognormal\"\nsigma_r0 = 0.1\nsigma_r_slope = 0.0\nsigma_theta_deg = 3.0",
        )
        .max_rounds(60);
    if let Some((a, b)) = one_host_and_three("mhl", scenario, None) {
        assert_same(&a, &b);
    }
}

#[test]
fn with_5_ms_added_between_hosts_the_run_converges_to_the_same_rounds() {
    let scenario = Scenario::line("multi-host-delay", 14, 4)
        .perception("model = \"contract\"")
        .max_rounds(40);
    if let Some((a, b)) = one_host_and_three("mhd", scenario, Some(Duration::from_millis(5))) {
        assert_same(&a, &b);
    }
}

/// Starts two hosts with the deployment credential and launches with `auth` (None: a hosts
/// file without `[auth]`); asserts the launch is refused naming the credential and that no host
/// started a run or made a run folder.
fn refused(tag: &str, password: Option<&str>) {
    let Some(hosts) = Lab::or_skip("multi_host", 2) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    let scenario = Scenario::line(tag, 3, 3).perception("model = \"exact\"");
    let scenario = write_file(&dir, "scenario.toml", &scenario.toml());
    let mut served: Vec<SwarmHost> = (0..2)
        .map(|h| SwarmHost::builder(&hosts, h, &creds).limit(LIMIT).start())
        .collect();
    let file = match password {
        Some(p) => write_hosts_file(&hosts, &dir, 2, p),
        None => {
            let endpoints: Vec<String> = (0..2)
                .map(|h| format!("tcp/{}:7447", hosts.addr(h)))
                .collect();
            write_hosts_toml(&dir, &endpoints, None)
        }
    };
    assert_launch_refused(
        &hosts,
        &scenario,
        &file,
        &mut served,
        &["refused this launch", "credential"],
        LIMIT,
    );
}

#[test]
fn a_launch_with_a_wrong_credential_is_refused_and_nothing_is_spawned() {
    refused("multi-host-auth", Some("wrong-password"));
}

#[test]
fn a_launch_with_no_credential_is_refused_and_nothing_is_spawned() {
    refused("multi-host-noauth", None);
}
