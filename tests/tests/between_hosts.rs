//! Between hosts: typed messages go from iceoryx2 on one network-namespace host to iceoryx2 on
//! another through two bridges over Zenoh (`host-peer bridge`), a peer with a wrong or missing
//! credential is refused, and two runs on the same hosts stay apart. Each host has its own
//! `/dev/shm` and `/tmp/iceoryx2` (swarm_e2e::netlab), so nothing crosses but what the bridges
//! carry. Without root and iproute2 the tests print why and pass; under `CI=true` they fail.

use std::path::{Path, PathBuf};
use std::time::Duration;

use swarm_e2e::netlab::{HostChild, Lab};
use swarm_e2e::unique_run_id;

/// Hang detector for one process step (start-up, a handshake), not a speed assertion.
const LIMIT: Duration = Duration::from_secs(90);

fn peer() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_host-peer"))
}

fn endpoint(hosts: &Lab, h: usize, port: u16) -> String {
    format!("tcp/{}:{port}", hosts.addr(h))
}

/// A bridge on host `h`; waits for its `ready` line.
fn bridge(hosts: &Lab, h: usize, args: &[&str]) -> HostChild {
    let mut all = vec!["bridge"];
    all.extend_from_slice(args);
    let mut b = hosts.spawn(h, &peer(), &all);
    b.wait_line("ready", LIMIT);
    b
}

fn started(hosts: &Lab, h: usize, args: &[&str]) -> HostChild {
    let mut p = hosts.spawn(h, &peer(), args);
    p.wait_line("ready", LIMIT);
    p
}

/// `forwarded <topic> messages=N bytes=B refused=R` of a stopped bridge: (N, B).
fn forwarded(lines: &[String], topic: &str) -> (u64, u64) {
    let prefix = format!("forwarded {topic} ");
    let line = lines
        .iter()
        .find(|l| l.starts_with(&prefix))
        .unwrap_or_else(|| panic!("no {prefix:?} line in {lines:?}"));
    let field = |name: &str| -> u64 {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(name))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {name} in {line:?}"))
    };
    (field("messages="), field("bytes="))
}

#[test]
fn a_message_sent_on_host_a_arrives_on_host_b_through_two_bridges_and_not_without_them() {
    let Some(hosts) = Lab::or_skip("between_hosts", 2) else {
        return;
    };
    let run = unique_run_id("xh");
    // Without bridges nothing crosses: host B's iceoryx2 is not host A's.
    {
        let mut recv = started(
            &hosts,
            1,
            &[
                "recv",
                "--run",
                &run,
                "--topic",
                "test/ping",
                "--tag",
                "7",
                "--count",
                "1",
                "--timeout-ms",
                "2000",
            ],
        );
        let mut send = started(
            &hosts,
            0,
            &["send", "--run", &run, "--topic", "test/ping", "--tag", "7"],
        );
        let exit = recv.wait(LIMIT);
        assert!(
            !exit.status.success() && exit.stderr.contains("received 0 of 1"),
            "a message crossed hosts without a bridge: {exit:?}"
        );
        send.stop(LIMIT);
    }
    let listen = endpoint(&hosts, 1, 7447);
    let mut bridge_b = bridge(
        &hosts,
        1,
        &["--run", &run, "--listen", &listen, "--import", "test/ping"],
    );
    let mut recv = started(
        &hosts,
        1,
        &[
            "recv",
            "--run",
            &run,
            "--topic",
            "test/ping",
            "--tag",
            "7",
            "--count",
            "20",
        ],
    );
    let mut bridge_a = bridge(
        &hosts,
        0,
        &[
            "--run",
            &run,
            "--connect",
            &listen,
            "--peers",
            "1",
            "--export",
            "test/ping",
        ],
    );
    let mut send = started(
        &hosts,
        0,
        &["send", "--run", &run, "--topic", "test/ping", "--tag", "7"],
    );
    let got = recv.wait(LIMIT);
    assert!(
        got.status.success(),
        "host B did not receive 20 whole messages: {got:?}"
    );
    let seqs: Vec<u64> = got
        .stdout
        .iter()
        .filter_map(|l| l.strip_prefix("got 7 ").and_then(|s| s.parse().ok()))
        .collect();
    assert_eq!(seqs.len(), 20, "{:?}", got.stdout);
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "in order: {seqs:?}");
    send.stop(LIMIT);
    let a = bridge_a.stop(LIMIT);
    let b = bridge_b.stop(LIMIT);
    assert!(a.status.success() && b.status.success(), "{a:?} {b:?}");
    let (out_n, out_bytes) = forwarded(&a.stdout, "test/ping");
    let (in_n, in_bytes) = forwarded(&b.stdout, "test/ping");
    assert!(in_n >= 20 && out_n >= in_n, "A forwarded {out_n}, B {in_n}");
    assert_eq!((out_bytes, in_bytes), (out_n * 64, in_n * 64));
}

fn dictionary(dir: &Path) -> String {
    let path = dir.join("zenoh-users");
    std::fs::write(&path, "swarm:right-password\nother:other-password\n")
        .expect("write dictionary");
    path.to_string_lossy().into_owned()
}

#[test]
fn a_peer_with_a_wrong_or_missing_password_is_refused() {
    let Some(hosts) = Lab::or_skip("between_hosts", 2) else {
        return;
    };
    let run = unique_run_id("xa");
    let dict = dictionary(hosts.path());
    let listen = endpoint(&hosts, 1, 7447);
    let mut bridge_b = bridge(
        &hosts,
        1,
        &[
            "--run",
            &run,
            "--listen",
            &listen,
            "--import",
            "test/ping",
            "--user",
            "swarm",
            "--password",
            "right-password",
            "--dict",
            &dict,
        ],
    );
    let wait = ["--peers", "1", "--peer-timeout-ms", "4000"];
    let refused = |extra: &[&str]| {
        let mut args = vec![
            "bridge",
            "--run",
            &run,
            "--connect",
            &listen,
            "--export",
            "test/ping",
        ];
        args.extend_from_slice(&wait);
        args.extend_from_slice(extra);
        let mut a = hosts.spawn(0, &peer(), &args);
        // A bridge that gets in prints `ready`, reads the closed stdin and exits 0.
        a.close_stdin();
        a.wait(LIMIT)
    };
    for (what, extra) in [
        (
            "a wrong password",
            vec!["--user", "swarm", "--password", "wrong", "--dict", &dict],
        ),
        (
            "an unknown user",
            vec![
                "--user",
                "nobody",
                "--password",
                "right-password",
                "--dict",
                &dict,
            ],
        ),
        ("no credential", vec![]),
    ] {
        let exit = refused(&extra);
        assert!(!exit.status.success(), "{what} was let in: {exit:?}");
        assert!(
            exit.stderr.contains("0 of 1 zenoh peers connected")
                && exit.stderr.contains("user/password"),
            "{what}: the error should say no peer came up and why that may be: {}",
            exit.stderr
        );
    }
    // The right pair is let in and carries messages: the refusals above are the credentials'.
    let mut recv = started(
        &hosts,
        1,
        &[
            "recv",
            "--run",
            &run,
            "--topic",
            "test/ping",
            "--tag",
            "3",
            "--count",
            "5",
        ],
    );
    let mut args = vec![
        "--run",
        run.as_str(),
        "--connect",
        &listen,
        "--export",
        "test/ping",
    ];
    args.extend_from_slice(&wait);
    args.extend_from_slice(&[
        "--user",
        "swarm",
        "--password",
        "right-password",
        "--dict",
        &dict,
    ]);
    let mut bridge_a = bridge(&hosts, 0, &args);
    let mut send = started(
        &hosts,
        0,
        &["send", "--run", &run, "--topic", "test/ping", "--tag", "3"],
    );
    let got = recv.wait(LIMIT);
    assert!(
        got.status.success(),
        "the right password did not carry messages: {got:?}"
    );
    send.stop(LIMIT);
    bridge_a.stop(LIMIT);
    bridge_b.stop(LIMIT);
}

#[test]
fn two_runs_on_the_same_hosts_and_zenoh_network_do_not_see_each_other() {
    let Some(hosts) = Lab::or_skip("between_hosts", 2) else {
        return;
    };
    let runs = [unique_run_id("xr"), unique_run_id("xr")];
    let listens = [endpoint(&hosts, 1, 7447), endpoint(&hosts, 1, 7448)];
    let mut kept = Vec::new();
    for (i, run) in runs.iter().enumerate() {
        kept.push(bridge(
            &hosts,
            1,
            &[
                "--run",
                run,
                "--listen",
                &listens[i],
                "--import",
                "test/ping",
            ],
        ));
    }
    let mut receivers = Vec::new();
    for (i, run) in runs.iter().enumerate() {
        let tag = (i + 1).to_string();
        receivers.push(started(
            &hosts,
            1,
            &[
                "recv",
                "--run",
                run,
                "--topic",
                "test/ping",
                "--tag",
                &tag,
                "--count",
                "30",
            ],
        ));
    }
    // Each bridge on A is connected to both bridges on B: one Zenoh network for both runs, so
    // only the run in the key expression keeps them apart.
    for run in &runs {
        kept.push(bridge(
            &hosts,
            0,
            &[
                "--run",
                run,
                "--connect",
                &listens[0],
                "--connect",
                &listens[1],
                "--peers",
                "2",
                "--export",
                "test/ping",
            ],
        ));
    }
    for (i, run) in runs.iter().enumerate() {
        let tag = (i + 1).to_string();
        kept.push(started(
            &hosts,
            0,
            &["send", "--run", run, "--topic", "test/ping", "--tag", &tag],
        ));
    }
    for (i, mut r) in receivers.into_iter().enumerate() {
        let exit = r.wait(LIMIT);
        assert!(
            exit.status.success(),
            "run {} received a message of the other run, or too few of its own: {exit:?}",
            i + 1
        );
    }
    for mut k in kept.into_iter().rev() {
        k.stop(LIMIT);
    }
}
