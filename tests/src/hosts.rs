//! K "hosts" on this machine for tests between hosts: each host is a network namespace with its
//! own address (10.213.0.<h+1>/24) on a bridge that lives in a namespace of its own, and every
//! process started on a host gets a private mount namespace in which `/dev/shm` and
//! `/tmp/iceoryx2` are the host's own folders. Processes of one host share shared memory;
//! processes of two hosts share nothing but the bridge.
//!
//! ```no_run
//! use swarm_e2e::hosts::Hosts;
//!
//! let Some(hosts) = Hosts::or_skip("doc", 2) else { return };
//! let mut ls = hosts.command(0, "ls");
//! ls.arg("/dev/shm");
//! let out = ls.output().expect("ls");
//! assert!(out.status.success());
//! hosts.cut(1); // host 1's cable is pulled
//! hosts.restore(1);
//! // dropping `hosts` kills what runs on them and deletes the namespaces and folders
//! ```
//!
//! Needs root and `ip` (iproute2) and `unshare` (util-linux). Without them [`Hosts::or_skip`]
//! prints why and returns `None`, except under `CI=true`, where it panics.
//!
//! Link delay: the kernel here has no netem, so [`Hosts::relay`] is a TCP relay that holds each
//! chunk for a fixed time in each direction.

use std::io::{BufRead, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Every namespace a harness makes is named `swh-<pid>-<n>-...`, so a later harness can remove
/// those of a test process that died without its `Drop`.
const PREFIX: &str = "swh-";

/// Why no hosts could be made.
#[derive(Debug)]
pub struct Unavailable(pub String);

impl std::fmt::Display for Unavailable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// One host of a [`Hosts`].
#[derive(Debug, Clone)]
pub struct Host {
    /// Its network namespace.
    pub netns: String,
    /// Its address on the bridge.
    pub addr: Ipv4Addr,
    /// Its end of the cable in the bridge namespace (what [`Hosts::cut`] sets down).
    pub port: String,
    /// Its `/dev/shm`.
    pub shm: PathBuf,
    /// Its `/tmp/iceoryx2`.
    pub iox: PathBuf,
}

/// K hosts on one bridge; see the module docs. Dropping it kills every process in its
/// namespaces and deletes the namespaces and the hosts' folders.
#[derive(Debug)]
pub struct Hosts {
    bridge: String,
    hosts: Vec<Host>,
    dir: Option<tempfile::TempDir>,
    relays: Mutex<Vec<Relay>>,
    udp_relays: Mutex<Vec<UdpRelay>>,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run `ip`: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "`ip {}` failed ({}): {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The names of the network namespaces on this machine (`ip netns list`).
pub fn netns_list() -> Vec<String> {
    Command::new("ip")
        .args(["netns", "list"])
        .output()
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default()
}

/// The processes whose network namespace is `netns`.
fn netns_pids(netns: &str) -> Vec<i32> {
    Command::new("ip")
        .args(["netns", "pids", netns])
        .output()
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .split_whitespace()
                .filter_map(|p| p.parse().ok())
                .collect()
        })
        .unwrap_or_default()
}

fn kill_and_delete(netns: &str) {
    for pid in netns_pids(netns) {
        let _ = nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(pid),
            nix::sys::signal::Signal::SIGKILL,
        );
    }
    // A killed process leaves the namespace only once it is reaped; `ip netns del` works anyway
    // (the namespace goes when its last process does).
    let _ = ip(&["netns", "del", netns]);
}

/// Removes the namespaces of harnesses whose test process is gone.
fn remove_stale() {
    for ns in netns_list() {
        let Some(rest) = ns.strip_prefix(PREFIX) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if !Path::new(&format!("/proc/{pid}")).exists() {
            kill_and_delete(&ns);
        }
    }
}

fn check_tools() -> Result<(), Unavailable> {
    for (tool, arg) in [
        ("ip", "-V"),
        ("unshare", "--version"),
        ("mount", "--version"),
    ] {
        let ok = Command::new(tool)
            .arg(arg)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if !ok {
            return Err(Unavailable(format!(
                "`{tool}` is missing (install iproute2 / util-linux / mount)"
            )));
        }
    }
    if !nix::unistd::geteuid().is_root() {
        return Err(Unavailable(
            "network namespaces need root (this test runs as another user)".into(),
        ));
    }
    Ok(())
}

impl Hosts {
    /// `k` hosts, or the reason they cannot be made here.
    pub fn new(k: usize) -> Result<Self, Unavailable> {
        static N: AtomicU32 = AtomicU32::new(0);
        check_tools()?;
        remove_stale();
        if k == 0 || k > 250 {
            return Err(Unavailable(format!(
                "{k} hosts asked for; 1 to 250 can be made"
            )));
        }
        let n = N.fetch_add(1, Ordering::Relaxed);
        let base = format!("{PREFIX}{}-{n}", std::process::id());
        let dir = tempfile::Builder::new()
            .prefix(&format!("{base}-"))
            .tempdir_in("/tmp")
            .map_err(|e| Unavailable(format!("cannot make a temp dir in /tmp: {e}")))?;
        // The mount point of every host's /tmp/iceoryx2 (iceoryx2 makes it when it first runs).
        std::fs::create_dir_all("/tmp/iceoryx2")
            .map_err(|e| Unavailable(format!("cannot make /tmp/iceoryx2: {e}")))?;
        let mut hosts = Self {
            bridge: format!("{base}-br"),
            hosts: Vec::new(),
            dir: Some(dir),
            relays: Mutex::new(Vec::new()),
            udp_relays: Mutex::new(Vec::new()),
        };
        // From here on, Drop removes whatever was made.
        ip(&["netns", "add", &hosts.bridge]).map_err(Unavailable)?;
        let br = hosts.bridge.clone();
        ip(&["-n", &br, "link", "add", "br0", "type", "bridge"]).map_err(Unavailable)?;
        ip(&["-n", &br, "link", "set", "br0", "up"]).map_err(Unavailable)?;
        for h in 0..k {
            let netns = format!("{base}-h{h}");
            let root = hosts.path().join(format!("h{h}"));
            let (shm, iox) = (root.join("shm"), root.join("iox"));
            for d in [&shm, &iox] {
                std::fs::create_dir_all(d)
                    .map_err(|e| Unavailable(format!("cannot make {}: {e}", d.display())))?;
            }
            let host = Host {
                netns: netns.clone(),
                addr: Ipv4Addr::new(10, 213, 0, (h + 1) as u8),
                port: format!("p{h}"),
                shm,
                iox,
            };
            ip(&["netns", "add", &netns]).map_err(Unavailable)?;
            hosts.hosts.push(host.clone());
            let cidr = format!("{}/24", host.addr);
            let steps: [&[&str]; 6] = [
                &[
                    "-n", &br, "link", "add", &host.port, "type", "veth", "peer", "name", "eth0",
                    "netns", &netns,
                ],
                &["-n", &br, "link", "set", &host.port, "master", "br0", "up"],
                &["-n", &netns, "addr", "add", &cidr, "dev", "eth0"],
                &["-n", &netns, "link", "set", "eth0", "up"],
                &["-n", &netns, "link", "set", "lo", "up"],
                &["-n", &br, "link", "set", "br0", "up"],
            ];
            for step in steps {
                ip(step).map_err(Unavailable)?;
            }
        }
        Ok(hosts)
    }

    /// `k` hosts, or `None` after printing why they cannot be made; under `CI=true` that is a
    /// failure instead (CI runs as root with iproute2 installed).
    pub fn or_skip(test: &str, k: usize) -> Option<Self> {
        match Self::new(k) {
            Ok(h) => Some(h),
            Err(why) if std::env::var("CI").is_ok_and(|v| v == "true") => {
                panic!("{test}: cannot make {k} network-namespace hosts under CI=true: {why}")
            }
            Err(why) => {
                crate::record_skip(
                    test,
                    &format!(
                        "cannot make {k} network-namespace hosts (needs root and iproute2; CI=true makes this a failure): {why}"
                    ),
                );
                None
            }
        }
    }

    /// The harness's folder (one sub-folder per host).
    pub fn path(&self) -> &Path {
        self.dir
            .as_ref()
            .map(|d| d.path())
            .unwrap_or(Path::new("/"))
    }

    /// Host `h`.
    pub fn host(&self, h: usize) -> &Host {
        &self.hosts[h]
    }

    /// Host `h`'s address.
    pub fn addr(&self, h: usize) -> Ipv4Addr {
        self.hosts[h].addr
    }

    /// The namespaces this harness made (the bridge's first).
    pub fn namespaces(&self) -> Vec<String> {
        std::iter::once(self.bridge.clone())
            .chain(self.hosts.iter().map(|h| h.netns.clone()))
            .collect()
    }

    /// A command that runs `program` on host `h`: in its network namespace and in a private
    /// mount namespace whose `/dev/shm` and `/tmp/iceoryx2` are the host's. Add arguments and
    /// spawn it as usual; whatever still runs on the host when the harness is dropped is killed.
    pub fn command(&self, h: usize, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let host = &self.hosts[h];
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &host.netns])
            .args(["unshare", "--mount", "--propagation", "private"])
            .args([
                "sh",
                "-c",
                r#"mount --bind "$1" /dev/shm && mount --bind "$2" /tmp/iceoryx2 && shift 2 && exec "$@""#,
                "sh",
            ])
            .arg(&host.shm)
            .arg(&host.iox)
            .arg(program);
        c
    }

    /// Pulls host `h`'s cable: its port on the bridge goes down.
    pub fn cut(&self, h: usize) {
        let port = &self.hosts[h].port;
        if let Err(e) = ip(&["-n", &self.bridge, "link", "set", port, "down"]) {
            panic!("cutting host {h}: {e}");
        }
    }

    /// Plugs host `h`'s cable back in.
    pub fn restore(&self, h: usize) {
        let port = &self.hosts[h].port;
        if let Err(e) = ip(&["-n", &self.bridge, "link", "set", port, "up"]) {
            panic!("restoring host {h}: {e}");
        }
    }

    /// Runs `f` on a thread in host `h`'s network namespace (sockets it makes belong to the
    /// host; threads it starts stay in the host too) and returns its result.
    pub fn in_host<R: Send + 'static>(
        &self,
        h: usize,
        f: impl FnOnce() -> R + Send + 'static,
    ) -> R {
        let netns = self.hosts[h].netns.clone();
        std::thread::spawn(move || {
            enter(&netns);
            f()
        })
        .join()
        .unwrap_or_else(|_| panic!("a thread on host {h} panicked"))
    }

    /// A TCP relay in host `h` that accepts on `listen` (an address of host `h`) and forwards
    /// every connection to `to`, holding each chunk `delay` in each direction. It stops with the
    /// harness (or when the returned address is no longer needed: it lives as long as `self`).
    pub fn relay(
        &self,
        h: usize,
        listen: SocketAddr,
        to: SocketAddr,
        delay: Duration,
    ) -> SocketAddr {
        self.relay_tapped(h, listen, to, delay, None)
    }

    /// [`Hosts::relay`] without delay that also keeps a copy of every byte it forwards, in
    /// both directions: what a wiretap on the link between the hosts would see.
    pub fn tap(&self, h: usize, listen: SocketAddr, to: SocketAddr) -> (SocketAddr, Tap) {
        let tap = Tap::default();
        let addr = self.relay_tapped(h, listen, to, Duration::ZERO, Some(tap.clone()));
        (addr, tap)
    }

    /// [`Hosts::tap`] for UDP (QUIC links): a relay in host `h` that receives datagrams on
    /// `listen`, sends each on to `to` from a socket of its own per sender, sends the answers
    /// back, and keeps a copy of every datagram both ways.
    pub fn tap_udp(&self, h: usize, listen: SocketAddr, to: SocketAddr) -> (SocketAddr, Tap) {
        let tap = Tap::default();
        let t = tap.clone();
        let relay = self.in_host(h, move || UdpRelay::start(listen, to, t));
        let relay = relay.unwrap_or_else(|e| panic!("UDP relay on host {h} at {listen}: {e}"));
        let addr = relay.addr;
        self.udp_relays
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(relay);
        (addr, tap)
    }

    fn relay_tapped(
        &self,
        h: usize,
        listen: SocketAddr,
        to: SocketAddr,
        delay: Duration,
        tap: Option<Tap>,
    ) -> SocketAddr {
        let relay = self.in_host(h, move || Relay::start_tapped(listen, to, delay, tap));
        let relay = relay.unwrap_or_else(|e| panic!("relay on host {h} at {listen}: {e}"));
        let addr = relay.addr;
        self.relays
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(relay);
        addr
    }
}

impl Hosts {
    /// Starts `program args` on host `h` with piped stdin, stdout and stderr (see [`HostChild`]).
    pub fn spawn(&self, h: usize, program: &Path, args: &[&str]) -> HostChild {
        self.spawn_env(h, program, args, &[])
    }

    /// [`Hosts::spawn`] with the environment variables `env` set for the program.
    pub fn spawn_env(
        &self,
        h: usize,
        program: &Path,
        args: &[&str],
        env: &[(&str, &str)],
    ) -> HostChild {
        let mut c = self.command(h, program);
        c.envs(env.iter().copied());
        c.args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let mut child = c
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {} on host {h}: {e}", program.display()));
        let (tx, rx) = std::sync::mpsc::channel();
        let stdout = child.stdout.take().map(|out| {
            std::thread::spawn(move || {
                for line in std::io::BufReader::new(out).lines() {
                    let Ok(line) = line else { break };
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            })
        });
        let stderr = child.stderr.take().map(|mut err| {
            std::thread::spawn(move || {
                let mut text = String::new();
                let _ = err.read_to_string(&mut text);
                text
            })
        });
        HostChild {
            name: format!("{} {} on host {h}", program.display(), args.join(" ")),
            stdin: child.stdin.take(),
            child,
            lines: rx,
            seen: Vec::new(),
            stdout,
            stderr,
        }
    }
}

/// `swarm host` and `swarm launch --hosts` on [`Hosts`]: what the tests between hosts share.
impl Hosts {
    /// Starts `swarm host` on host `h`, listening on `tcp/<addr>:7447` with the name `h<h>`,
    /// the deployment credential file `credentials` and its run folders under
    /// `<path>/h<h>-runs`; returns once it printed `listening` (`limit` is a hang detector).
    pub fn start_swarm_host(&self, h: usize, credentials: &Path, limit: Duration) -> HostChild {
        self.start_swarm_host_env(h, credentials, limit, &[])
    }

    /// [`Hosts::start_swarm_host`] with the environment variables `env` set for `swarm host`
    /// (and so for the agents it starts).
    pub fn start_swarm_host_env(
        &self,
        h: usize,
        credentials: &Path,
        limit: Duration,
        env: &[(&str, &str)],
    ) -> HostChild {
        self.start_swarm_host_with(h, credentials, limit, env, &[])
    }

    /// [`Hosts::start_swarm_host_env`] with more arguments for `swarm host` (e.g.
    /// `--lease-ms 2000`).
    pub fn start_swarm_host_with(
        &self,
        h: usize,
        credentials: &Path,
        limit: Duration,
        env: &[(&str, &str)],
        extra: &[&str],
    ) -> HostChild {
        self.start_swarm_host_of(&crate::bin("swarm"), h, credentials, limit, env, extra)
    }

    /// [`Hosts::start_swarm_host_with`] for the `swarm` binary at `swarm` (a benchmark's
    /// `--bin-dir`): `swarm host --listen tcp/<addr>:7447 --name h<h> --credentials
    /// CREDENTIALS --folder <harness>/h<h>-runs EXTRA...` on host `h`, once it is listening.
    pub fn start_swarm_host_of(
        &self,
        swarm: &Path,
        h: usize,
        credentials: &Path,
        limit: Duration,
        env: &[(&str, &str)],
        extra: &[&str],
    ) -> HostChild {
        self.start_swarm_host_listening(swarm, "tcp", h, credentials, limit, env, extra)
    }

    /// [`Hosts::start_swarm_host`] listening on `quic/<addr>:7447` (encrypted) with the `swarm
    /// host` arguments `tls` (`--tls-ca`, `--tls-cert`, `--tls-key`; see
    /// [`crate::tls::host_args`]).
    pub fn start_swarm_host_tls(
        &self,
        h: usize,
        credentials: &Path,
        limit: Duration,
        tls: &[String],
    ) -> HostChild {
        let tls: Vec<&str> = tls.iter().map(String::as_str).collect();
        let swarm = crate::bin("swarm");
        self.start_swarm_host_listening(&swarm, "quic", h, credentials, limit, &[], &tls)
    }

    #[allow(clippy::too_many_arguments)]
    fn start_swarm_host_listening(
        &self,
        swarm: &Path,
        protocol: &str,
        h: usize,
        credentials: &Path,
        limit: Duration,
        env: &[(&str, &str)],
        extra: &[&str],
    ) -> HostChild {
        let folder = self.path().join(format!("h{h}-runs"));
        let listen = format!("{protocol}/{}:7447", self.addr(h));
        let name = format!("h{h}");
        let creds = credentials.display().to_string();
        let folder = folder.display().to_string();
        let mut args = vec![
            "host",
            "--listen",
            &listen,
            "--name",
            &name,
            "--credentials",
            &creds,
            "--folder",
            &folder,
        ];
        args.extend_from_slice(extra);
        let mut child = self.spawn_env(h, swarm, &args, env);
        child.wait_line("listening", limit);
        child
    }

    /// Writes `<dir>/hosts.toml` for hosts `0..k` (names `h<h>`, endpoints `tcp/<addr>:7447`)
    /// with the credential `swarm:<password>`.
    pub fn write_hosts_file(&self, dir: &Path, k: usize, password: &str) -> PathBuf {
        let endpoints: Vec<String> = (0..k)
            .map(|h| format!("tcp/{}:7447", self.addr(h)))
            .collect();
        write_hosts_toml(dir, &endpoints, Some(password))
    }

    /// Launches `scenario` on host 0 over the hosts file `file` (start-up timeout 3 s) and
    /// asserts it is refused: it fails, its error holds every one of `expect`, and no host of
    /// `served` (hosts `0..`) made a run folder or started a run.
    pub fn assert_launch_refused(
        &self,
        scenario: &Path,
        file: &Path,
        served: &mut [HostChild],
        expect: &[&str],
        limit: Duration,
    ) {
        let out = self.path().join("refused");
        let file_arg = file.display().to_string();
        let mut launch = self.launch(
            0,
            scenario,
            &out,
            &["--hosts", &file_arg, "--startup-timeout-ms", "3000"],
        );
        let exit = launch.wait(limit);
        assert!(!exit.status.success(), "{exit:?}");
        assert!(
            expect.iter().all(|e| exit.stderr.contains(e)),
            "the error should say {expect:?}: {}",
            exit.stderr
        );
        for (h, child) in served.iter_mut().enumerate() {
            assert!(
                !self.path().join(format!("h{h}-runs")).exists(),
                "host {h} made a run folder"
            );
            // The host serves until stopped; what it printed so far is what this reads.
            let exit = child.wait(Duration::from_millis(500));
            assert!(
                !exit.stdout.iter().any(|l| l.starts_with("run ")),
                "host {h} started a run: {:?}",
                exit.stdout
            );
        }
    }

    /// Starts `swarm launch SCENARIO --out OUT --run-id <unique> --quiet EXTRA...` on host `h`.
    pub fn launch(&self, h: usize, scenario: &Path, out: &Path, extra: &[&str]) -> HostChild {
        let run_id = crate::unique_run_id("mh");
        let (scenario, out) = (scenario.display().to_string(), out.display().to_string());
        let mut args = vec![
            "launch", &scenario, "--out", &out, "--run-id", &run_id, "--quiet",
        ];
        args.extend_from_slice(extra);
        self.spawn(h, &crate::bin("swarm"), &args)
    }
}

/// The reference run of a test between hosts: `swarm launch SCENARIO --out OUT --run-id
/// <unique TAG> --quiet` on this machine, asserted to print no error.
pub fn launch_one_host(scenario: &Path, out: &Path, tag: &str, limit: Duration) {
    let r = crate::run(
        &crate::bin("swarm"),
        &[
            "launch",
            scenario.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
            "--run-id",
            &crate::unique_run_id(tag),
            "--quiet",
        ],
        limit,
    );
    assert!(!r.stderr.contains("error:"), "{}", r.stderr);
}

/// Writes `<dir>/hosts.toml` naming hosts `h0, h1, ...` at `endpoints` (e.g. a relay's), with
/// the credential `swarm:<password>` when given and no `[auth]` otherwise.
pub fn write_hosts_toml(dir: &Path, endpoints: &[String], password: Option<&str>) -> PathBuf {
    let mut text = match password {
        Some(p) => format!("[auth]\nuser = \"swarm\"\npassword = \"{p}\"\n"),
        None => String::new(),
    };
    for (h, e) in endpoints.iter().enumerate() {
        text.push_str(&format!("[[hosts]]\nname = \"h{h}\"\nendpoint = \"{e}\"\n"));
    }
    crate::write_file(dir, "hosts.toml", &text)
}

/// A process started by [`Hosts::spawn`]: its stdout is read line by line as it comes; closing
/// its stdin is the way to ask it to stop. Dropping it kills it.
#[derive(Debug)]
pub struct HostChild {
    name: String,
    child: std::process::Child,
    stdin: Option<std::process::ChildStdin>,
    lines: std::sync::mpsc::Receiver<String>,
    seen: Vec<String>,
    stdout: Option<JoinHandle<()>>,
    stderr: Option<JoinHandle<String>>,
}

/// How a [`HostChild`] ended.
#[derive(Debug)]
pub struct HostExit {
    /// Its exit status.
    pub status: std::process::ExitStatus,
    /// Every stdout line it printed.
    pub stdout: Vec<String>,
    /// Its stderr.
    pub stderr: String,
}

impl HostChild {
    /// Waits (up to `limit`, a hang detector) for a stdout line starting with `prefix` and
    /// returns it; panics with what the process said if it exits or the limit passes first.
    pub fn wait_line(&mut self, prefix: &str, limit: Duration) -> String {
        let deadline = Instant::now() + limit;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self
                .lines
                .recv_timeout(left.min(Duration::from_millis(100)))
            {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.starts_with(prefix) {
                        return line;
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    let exit = self.wait(Duration::from_secs(10));
                    panic!(
                        "{} exited ({}) before printing {prefix:?}; stdout {:?}; stderr:\n{}",
                        self.name, exit.status, exit.stdout, exit.stderr
                    );
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) if left.is_zero() => {
                    let _ = self.child.kill();
                    let exit = self.wait(Duration::from_secs(10));
                    panic!(
                        "{}: no line {prefix:?} within {limit:?}; stdout {:?}; stderr:\n{}",
                        self.name, exit.stdout, exit.stderr
                    );
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            }
        }
    }

    /// Its process id (the program's own: the namespace wrappers exec it).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Kills it with SIGKILL (no clean-up of its own: the fault a test injects).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
    }

    /// Whether it has exited (without waiting).
    pub fn exited(&mut self) -> bool {
        !matches!(self.child.try_wait(), Ok(None))
    }

    /// Closes its stdin (the request to stop).
    pub fn close_stdin(&mut self) {
        self.stdin.take();
    }

    /// Waits for it to exit (killing it after `limit`, a hang detector) and returns its output.
    pub fn wait(&mut self, limit: Duration) -> HostExit {
        let deadline = Instant::now() + limit;
        let status = loop {
            match self.child.try_wait() {
                Ok(Some(status)) => break status,
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                Ok(None) => {
                    let _ = self.child.kill();
                    match self.child.wait() {
                        Ok(s) => break s,
                        Err(e) => panic!("{}: wait failed: {e}", self.name),
                    }
                }
                Err(e) => panic!("{}: wait failed: {e}", self.name),
            }
        };
        if let Some(t) = self.stdout.take() {
            let _ = t.join();
        }
        self.seen.extend(self.lines.try_iter());
        HostExit {
            status,
            stdout: self.seen.clone(),
            stderr: self
                .stderr
                .take()
                .and_then(|t| t.join().ok())
                .unwrap_or_default(),
        }
    }

    /// Closes its stdin and waits for it (see [`HostChild::wait`]).
    pub fn stop(&mut self, limit: Duration) -> HostExit {
        self.close_stdin();
        self.wait(limit)
    }
}

impl Drop for HostChild {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Moves this thread into network namespace `netns`.
fn enter(netns: &str) {
    let path = format!("/run/netns/{netns}");
    let file = std::fs::File::open(&path).unwrap_or_else(|e| panic!("open {path}: {e}"));
    nix::sched::setns(&file, nix::sched::CloneFlags::CLONE_NEWNET)
        .unwrap_or_else(|e| panic!("setns {path}: {e}"));
}

impl Drop for Hosts {
    fn drop(&mut self) {
        self.udp_relays
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clear();
        for relay in self
            .relays
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .drain(..)
        {
            drop(relay);
        }
        for host in &self.hosts {
            kill_and_delete(&host.netns);
        }
        kill_and_delete(&self.bridge);
        if let Some(dir) = self.dir.take() {
            let path = dir.path().to_owned();
            if let Err(e) = dir.close() {
                eprintln!("hosts: cannot remove {}: {e}", path.display());
            }
        }
    }
}

/// The bytes a tapped relay forwarded ([`Hosts::tap`]), both directions in arrival order.
#[derive(Debug, Clone, Default)]
pub struct Tap(Arc<Mutex<Vec<u8>>>);

impl Tap {
    /// A copy of what passed so far.
    pub fn bytes(&self) -> Vec<u8> {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    fn record(&self, chunk: &[u8]) {
        self.0
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .extend_from_slice(chunk);
    }
}

/// A UDP relay that keeps what it forwards (see [`Hosts::tap_udp`]).
#[derive(Debug)]
struct UdpRelay {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    threads: Arc<Mutex<Vec<JoinHandle<()>>>>,
}

impl UdpRelay {
    fn start(listen: SocketAddr, to: SocketAddr, tap: Tap) -> std::io::Result<Self> {
        use std::collections::HashMap;
        use std::net::UdpSocket;
        let front = Arc::new(UdpSocket::bind(listen)?);
        front.set_read_timeout(Some(Duration::from_millis(50)))?;
        let addr = front.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let threads: Arc<Mutex<Vec<JoinHandle<()>>>> = Arc::default();
        let main = {
            let (stop, threads) = (stop.clone(), threads.clone());
            std::thread::spawn(move || {
                let mut backs: HashMap<SocketAddr, Arc<UdpSocket>> = HashMap::new();
                let mut buf = vec![0u8; 65536];
                while !stop.load(Ordering::Relaxed) {
                    let Ok((n, peer)) = front.recv_from(&mut buf) else {
                        continue;
                    };
                    tap.record(&buf[..n]);
                    let back = match backs.get(&peer) {
                        Some(b) => b.clone(),
                        None => {
                            // Created on this thread, so in the relay's namespace.
                            let Ok(b) = UdpSocket::bind(SocketAddr::new(listen.ip(), 0)) else {
                                continue;
                            };
                            if b.connect(to).is_err()
                                || b.set_read_timeout(Some(Duration::from_millis(50))).is_err()
                            {
                                continue;
                            }
                            let b = Arc::new(b);
                            backs.insert(peer, b.clone());
                            let (b2, front, stop, tap) =
                                (b.clone(), front.clone(), stop.clone(), tap.clone());
                            let answers = std::thread::spawn(move || {
                                let mut buf = vec![0u8; 65536];
                                while !stop.load(Ordering::Relaxed) {
                                    if let Ok(n) = b2.recv(&mut buf) {
                                        tap.record(&buf[..n]);
                                        let _ = front.send_to(&buf[..n], peer);
                                    }
                                }
                            });
                            threads
                                .lock()
                                .unwrap_or_else(|p| p.into_inner())
                                .push(answers);
                            b
                        }
                    };
                    let _ = back.send(&buf[..n]);
                }
            })
        };
        threads.lock().unwrap_or_else(|p| p.into_inner()).push(main);
        Ok(Self {
            addr,
            stop,
            threads,
        })
    }
}

impl Drop for UdpRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Each thread wakes within its 50 ms read timeout and sees the flag.
        loop {
            let next = self.threads.lock().unwrap_or_else(|p| p.into_inner()).pop();
            match next {
                Some(t) => {
                    let _ = t.join();
                }
                None => break,
            }
        }
    }
}

/// A TCP relay with a fixed delay per direction (see [`Hosts::relay`]).
#[derive(Debug)]
pub struct Relay {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    streams: Arc<Mutex<Vec<TcpStream>>>,
    threads: Arc<Mutex<Vec<JoinHandle<()>>>>,
    accept: Option<JoinHandle<()>>,
}

impl Relay {
    /// Listens on `listen` (in the calling thread's network namespace) and forwards to `to`.
    pub fn start(listen: SocketAddr, to: SocketAddr, delay: Duration) -> std::io::Result<Self> {
        Self::start_tapped(listen, to, delay, None)
    }

    /// [`Relay::start`] that copies every forwarded byte into `tap` too.
    pub fn start_tapped(
        listen: SocketAddr,
        to: SocketAddr,
        delay: Duration,
        tap: Option<Tap>,
    ) -> std::io::Result<Self> {
        let listener = TcpListener::bind(listen)?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let streams: Arc<Mutex<Vec<TcpStream>>> = Arc::default();
        let threads: Arc<Mutex<Vec<JoinHandle<()>>>> = Arc::default();
        let accept = {
            let (stop, streams, threads) = (stop.clone(), streams.clone(), threads.clone());
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    match listener.accept() {
                        Ok((inbound, _)) => {
                            if let Err(e) =
                                connect_pair(inbound, to, delay, tap.as_ref(), &streams, &threads)
                            {
                                eprintln!("relay {addr} -> {to}: {e}");
                            }
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                            std::thread::sleep(Duration::from_millis(5));
                        }
                        Err(e) => {
                            eprintln!("relay {addr}: accept: {e}");
                            std::thread::sleep(Duration::from_millis(5));
                        }
                    }
                }
            })
        };
        Ok(Self {
            addr,
            stop,
            streams,
            threads,
            accept: Some(accept),
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

fn connect_pair(
    inbound: TcpStream,
    to: SocketAddr,
    delay: Duration,
    tap: Option<&Tap>,
    streams: &Mutex<Vec<TcpStream>>,
    threads: &Mutex<Vec<JoinHandle<()>>>,
) -> std::io::Result<()> {
    inbound.set_nonblocking(false)?;
    let outbound = TcpStream::connect_timeout(&to, Duration::from_secs(5))?;
    for s in [&inbound, &outbound] {
        s.set_nodelay(true)?;
    }
    {
        let mut keep = streams.lock().unwrap_or_else(|p| p.into_inner());
        keep.push(inbound.try_clone()?);
        keep.push(outbound.try_clone()?);
    }
    let mut spawned = Vec::new();
    for (from, into) in [
        (inbound.try_clone()?, outbound.try_clone()?),
        (outbound, inbound),
    ] {
        spawned.extend(delayed_copy(from, into, delay, tap.cloned()));
    }
    threads
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .extend(spawned);
    Ok(())
}

/// Copies `from` to `into`, each chunk written `delay` after it was read: a reader thread
/// stamps chunks into a queue, a writer thread sends each at its time.
fn delayed_copy(
    mut from: TcpStream,
    mut into: TcpStream,
    delay: Duration,
    tap: Option<Tap>,
) -> [JoinHandle<()>; 2] {
    let (tx, rx) = std::sync::mpsc::channel::<(Instant, Vec<u8>)>();
    let reader = std::thread::spawn(move || {
        let mut buf = vec![0u8; 64 * 1024];
        loop {
            match from.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    if let Some(t) = &tap {
                        t.record(&buf[..n]);
                    }
                    if tx
                        .send((Instant::now() + delay, buf[..n].to_vec()))
                        .is_err()
                    {
                        break;
                    }
                }
            }
        }
    });
    let writer = std::thread::spawn(move || {
        for (due, chunk) in rx {
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            if into.write_all(&chunk).is_err() {
                break;
            }
        }
        let _ = into.shutdown(std::net::Shutdown::Write);
    });
    [reader, writer]
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(a) = self.accept.take() {
            let _ = a.join();
        }
        for s in self
            .streams
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .drain(..)
        {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
        for t in self
            .threads
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .drain(..)
        {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        hosts: &Hosts,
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
        let Some(hosts) = Hosts::or_skip("hosts-tcp", 2) else {
            return;
        };
        let b = SocketAddr::from((hosts.addr(1), 7001));
        let listener = hosts
            .in_host(1, move || TcpListener::bind(b))
            .expect("bind on host 1");
        let server = echo_server(listener);
        let (got, _) =
            echo_from(&hosts, 0, b, b"hello from host 0").expect("echo through the bridge");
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
        let Some(hosts) = Hosts::or_skip("hosts-relay", 2) else {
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
        let Some(hosts) = Hosts::or_skip("hosts-shm", 2) else {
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
}
