//! The lab on its own: a bridge, a cut cable, a relay's delay, private `/dev/shm`, clean-up.

use super::*;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::thread::JoinHandle;
use std::time::Instant;

fn echo_server(listener: TcpListener) -> JoinHandle<()> {
    std::thread::spawn(move || {
        if let Ok((mut s, _)) = listener.accept() {
            let mut buf = [0u8; 4096];
            while let Ok(n) = s.read(&mut buf) {
                if n == 0 || s.write_all(&buf[..n]).is_err() {
                    break;
                }
            }
        }
    })
}

/// Sends `msg` to `addr` from host `h` and reads the echo, with a generous deadline.
fn echo_from(
    hosts: &Lab,
    h: usize,
    addr: SocketAddr,
    msg: &'static [u8],
) -> std::io::Result<(Vec<u8>, Duration)> {
    hosts.in_host(h, move || {
        let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5))?;
        s.set_read_timeout(Some(Duration::from_secs(10)))?;
        let start = Instant::now();
        s.write_all(msg)?;
        let mut got = vec![0u8; msg.len()];
        s.read_exact(&mut got)?;
        Ok((got, start.elapsed()))
    })
}

#[test]
fn two_hosts_talk_through_the_bridge_and_a_cut_cable_stops_them() {
    let Some(hosts) = Lab::or_skip("hosts-tcp", 2) else {
        return;
    };
    let b = SocketAddr::from((hosts.addr(1), 7001));
    let listener = hosts
        .in_host(1, move || TcpListener::bind(b))
        .expect("bind on host 1");
    let server = echo_server(listener);
    let (got, _) = echo_from(&hosts, 0, b, b"hello from host 0").expect("echo through the bridge");
    assert_eq!(got, b"hello from host 0");
    server.join().expect("server");
    // Host 1's own address is not on host 0: host 0 cannot listen there.
    let bind = hosts.in_host(0, move || TcpListener::bind(b).map(|_| ()));
    assert!(bind.is_err(), "host 0 must not own host 1's address");
    hosts.cut(1);
    let cut = hosts.in_host(0, move || {
        TcpStream::connect_timeout(&b, Duration::from_millis(500)).map(|_| ())
    });
    assert!(cut.is_err(), "a cut cable must not connect");
}

#[test]
fn the_relay_forwards_and_holds_each_chunk() {
    let Some(hosts) = Lab::or_skip("hosts-relay", 2) else {
        return;
    };
    let b = SocketAddr::from((hosts.addr(1), 7002));
    let listener = hosts
        .in_host(1, move || TcpListener::bind(b))
        .expect("bind on host 1");
    let server = echo_server(listener);
    let delay = Duration::from_millis(40);
    let relay = hosts.relay(0, SocketAddr::from((hosts.addr(0), 0)), b, delay);
    let (got, rtt) = echo_from(&hosts, 0, relay, b"through the relay").expect("echo via relay");
    assert_eq!(got, b"through the relay");
    // Held once each way: the round trip takes at least twice the delay.
    assert!(rtt >= 2 * delay, "round trip {rtt:?} < 2 x {delay:?}");
    server.join().expect("server");
}

#[test]
fn hosts_do_not_share_dev_shm_and_nothing_is_left_after_drop() {
    let Some(hosts) = Lab::or_skip("hosts-shm", 2) else {
        return;
    };
    let made = hosts.namespaces();
    let dir = hosts.path().to_owned();
    let put = hosts
        .command(1, "sh")
        .args([
            "-c",
            "echo b > /dev/shm/only-on-b && echo b > /tmp/iceoryx2/only-on-b",
        ])
        .status()
        .expect("sh on host 1");
    assert!(put.success());
    assert!(
        hosts.host(1).shm.join("only-on-b").exists(),
        "host 1's /dev/shm is its folder"
    );
    assert!(
        !Path::new("/dev/shm/only-on-b").exists(),
        "the machine's /dev/shm is untouched"
    );
    let look = |h: usize, path: &str| {
        hosts
            .command(h, "test")
            .args(["-e", path])
            .status()
            .expect("test on a host")
            .success()
    };
    assert!(look(1, "/dev/shm/only-on-b"), "host 1 sees its own file");
    assert!(
        !look(0, "/dev/shm/only-on-b"),
        "host 0 must not see host 1's /dev/shm"
    );
    assert!(!look(0, "/tmp/iceoryx2/only-on-b"), "nor its /tmp/iceoryx2");
    let mut sleeper = hosts.spawn(0, Path::new("sh"), &["-c", "echo ready && exec sleep 600"]);
    sleeper.wait_line("ready", Duration::from_secs(60));
    assert!(
        !sleeper.exited(),
        "the process on host 0 runs until the harness goes"
    );
    drop(hosts);
    let deadline = Instant::now() + Duration::from_secs(20);
    while !sleeper.exited() {
        assert!(
            Instant::now() < deadline,
            "the process on host 0 outlived the harness"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let left: Vec<String> = netns_list()
        .into_iter()
        .filter(|n| made.contains(n))
        .collect();
    assert!(left.is_empty(), "namespaces left after drop: {left:?}");
    assert!(!dir.exists(), "{} left after drop", dir.display());
}
