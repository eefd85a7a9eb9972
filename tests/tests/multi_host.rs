//! `swarm host` on K network-namespace hosts and `swarm launch --hosts`: the same rounds as on
//! one host, and a wrong credential refused with nothing spawned. Real processes in real
//! namespaces (tests/src/hosts.rs); skipped outside root unless CI=true.

use std::path::{Path, PathBuf};
use std::time::Duration;
use swarm_e2e::hosts::{HostChild, Hosts};
use swarm_e2e::{Scenario, bin, run, seeded_rounds, summary, unique_run_id, write_file};

/// A hang detector, not a speed assertion.
const LIMIT: Duration = Duration::from_secs(240);

const CREDENTIAL: &str = "swarm:right-password\n";

fn start_host(hosts: &Hosts, h: usize, credentials: &Path) -> HostChild {
    let folder = hosts.path().join(format!("h{h}-runs"));
    let listen = format!("tcp/{}:7447", hosts.addr(h));
    let name = format!("h{h}");
    let creds = credentials.display().to_string();
    let folder = folder.display().to_string();
    let mut child = hosts.spawn(
        h,
        &bin("swarm"),
        &[
            "host",
            "--listen",
            &listen,
            "--name",
            &name,
            "--credentials",
            &creds,
            "--folder",
            &folder,
        ],
    );
    child.wait_line("listening", LIMIT);
    child
}

fn hosts_file(hosts: &Hosts, dir: &Path, k: usize, password: &str) -> PathBuf {
    let mut text = format!("[auth]\nuser = \"swarm\"\npassword = \"{password}\"\n");
    for h in 0..k {
        text.push_str(&format!(
            "[[hosts]]\nname = \"h{h}\"\nendpoint = \"tcp/{}:7447\"\n",
            hosts.addr(h)
        ));
    }
    write_file(dir, "hosts.toml", &text)
}

fn launch_in(hosts: &Hosts, h: usize, scenario: &Path, out: &Path, extra: &[&str]) -> HostChild {
    let run_id = unique_run_id("mh");
    let (scenario, out) = (scenario.display().to_string(), out.display().to_string());
    let mut args = vec![
        "launch", &scenario, "--out", &out, "--run-id", &run_id, "--quiet",
    ];
    args.extend_from_slice(extra);
    hosts.spawn(h, &bin("swarm"), &args)
}

#[test]
fn three_hosts_record_the_same_rounds_as_one_host_for_exact_perception() {
    let Some(hosts) = Hosts::or_skip("multi_host", 3) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    let scenario = Scenario::line("multi-host-exact", 11, 5)
        .perception("model = \"exact\"")
        .max_rounds(60);
    let scenario = write_file(&dir, "scenario.toml", &scenario.toml());
    // One host: the reference.
    let one = dir.join("one-host");
    let reference = run(
        &bin("swarm"),
        &[
            "launch",
            scenario.to_str().expect("utf-8"),
            "--out",
            one.to_str().expect("utf-8"),
            "--run-id",
            &unique_run_id("mh1"),
            "--quiet",
        ],
        LIMIT,
    );
    assert!(!reference.stderr.contains("error:"), "{}", reference.stderr);
    // Three hosts, the launch on host 0 beside its `swarm host`.
    let mut served: Vec<HostChild> = (0..3).map(|h| start_host(&hosts, h, &creds)).collect();
    let file = hosts_file(&hosts, &dir, 3, "right-password");
    let three = dir.join("three-hosts");
    let file_arg = file.display().to_string();
    let mut launch = launch_in(&hosts, 0, &scenario, &three, &["--hosts", &file_arg]);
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
    assert!(
        hosts_part.iter().all(|h| h["ended"] == "stopped"),
        "{hosts_part:?}"
    );
    let (a, b) = (seeded_rounds(&one), seeded_rounds(&three));
    assert!(!a.is_empty());
    assert_eq!(a.len(), b.len(), "round counts differ");
    assert_eq!(
        a, b,
        "the rounds over three hosts differ from those on one host"
    );
    // Every host ended the run and is waiting again; none left a file of the run.
    for (h, child) in served.iter_mut().enumerate() {
        child.wait_line("run ", LIMIT);
        let ended = child.wait_line("run ", LIMIT);
        assert!(ended.contains("stopped by the launch"), "host {h}: {ended}");
        let shm: Vec<_> = std::fs::read_dir(&hosts.host(h).shm)
            .expect("shm")
            .flatten()
            .map(|e| e.file_name())
            .filter(|n| n.to_string_lossy().contains("-h"))
            .collect();
        assert!(shm.is_empty(), "host {h} left {shm:?}");
    }
}

#[test]
fn a_launch_with_a_wrong_credential_is_refused_and_nothing_is_spawned() {
    let Some(hosts) = Hosts::or_skip("multi_host", 2) else {
        return;
    };
    let dir = hosts.path().to_path_buf();
    let creds = write_file(&dir, "credentials", CREDENTIAL);
    let scenario = Scenario::line("multi-host-auth", 3, 3).perception("model = \"exact\"");
    let scenario = write_file(&dir, "scenario.toml", &scenario.toml());
    let mut served: Vec<HostChild> = (0..2).map(|h| start_host(&hosts, h, &creds)).collect();
    let file = hosts_file(&hosts, &dir, 2, "wrong-password");
    let out = dir.join("refused");
    let file_arg = file.display().to_string();
    let mut launch = launch_in(
        &hosts,
        0,
        &scenario,
        &out,
        &["--hosts", &file_arg, "--startup-timeout-ms", "3000"],
    );
    let exit = launch.wait(LIMIT);
    assert!(!exit.status.success(), "{exit:?}");
    assert!(
        exit.stderr.contains("did not answer") && exit.stderr.contains("credential"),
        "the error should name the hosts and the credential: {}",
        exit.stderr
    );
    for (h, child) in served.iter_mut().enumerate() {
        assert!(
            !hosts.path().join(format!("h{h}-runs")).exists(),
            "host {h} made a run folder"
        );
        // The host serves until stopped; what it printed so far is what this test reads.
        let exit = child.wait(Duration::from_millis(500));
        assert!(
            !exit.stdout.iter().any(|l| l.starts_with("run ")),
            "host {h} started a run: {:?}",
            exit.stdout
        );
    }
}
