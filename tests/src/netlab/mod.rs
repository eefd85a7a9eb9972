//! A network lab on this machine: K "hosts", each a network namespace with its
//! own address (10.213.0.<h+1>/24) on a bridge that lives in a namespace of its own, and every
//! process started on a host gets a private mount namespace in which `/dev/shm` and
//! `/tmp/iceoryx2` are the host's own folders. Processes of one host share shared memory;
//! processes of two hosts share nothing but the bridge. Relays (with a delay) and taps (that
//! keep what crosses a link) stand between hosts. The lab knows nothing about swarms: what runs
//! `swarm host` on it is [`crate::swarm_host`].
//!
//! ```no_run
//! use swarm_e2e::netlab::Lab;
//!
//! let Some(hosts) = Lab::or_skip("doc", 2) else { return };
//! let mut ls = hosts.command(0, "ls");
//! ls.arg("/dev/shm");
//! let out = ls.output().expect("ls");
//! assert!(out.status.success());
//! hosts.cut(1); // host 1's cable is pulled
//! hosts.restore(1);
//! // dropping `hosts` kills what runs on them and deletes the namespaces and folders
//! ```
//!
//! Needs root and `ip` (iproute2) and `unshare` (util-linux). Without them [`Lab::or_skip`]
//! prints why and returns `None`, except under `CI=true`, where it panics.
//!
//! Link delay: the kernel here has no netem, so [`Lab::relay`] is a TCP relay that holds each
//! chunk for a fixed time in each direction.

mod child;
mod impair;
mod ns;
mod relay;
#[cfg(test)]
mod tests;

pub use child::{HostChild, HostExit};
pub use impair::{ImpairStats, Impairment};
pub use ns::netns_list;
pub use relay::{Relay, Tap};

use std::net::{Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use ns::{PREFIX, check_tools, enter, ip, kill_and_delete, remove_stale};
use relay::UdpRelay;
use std::sync::Arc;

/// Why no hosts could be made.
#[derive(Debug)]
pub struct Unavailable(pub String);

impl std::fmt::Display for Unavailable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// One host of a [`Lab`].
#[derive(Debug, Clone)]
pub struct Host {
    /// Its network namespace.
    pub netns: String,
    /// Its address on the bridge.
    pub addr: Ipv4Addr,
    /// Its end of the cable in the bridge namespace (what [`Lab::cut`] sets down).
    pub port: String,
    /// Its `/dev/shm`.
    pub shm: PathBuf,
    /// Its `/tmp/iceoryx2`.
    pub iox: PathBuf,
}

/// K hosts on one bridge; see the module docs. Dropping it kills every process in its
/// namespaces and deletes the namespaces and the hosts' folders.
#[derive(Debug)]
pub struct Lab {
    bridge: String,
    hosts: Vec<Host>,
    dir: Option<tempfile::TempDir>,
    relays: Mutex<Vec<Relay>>,
    udp_relays: Mutex<Vec<UdpRelay>>,
    impaired: Mutex<Vec<impair::ImpairedRelay>>,
}

impl Lab {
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
            impaired: Mutex::new(Vec::new()),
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

    /// The processes running in host `h`'s network namespace now (`ip netns pids`).
    pub fn processes(&self, h: usize) -> Vec<i32> {
        ns::netns_pids(&self.hosts[h].netns)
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

    /// [`Lab::relay`] without delay that also keeps a copy of every byte it forwards, in
    /// both directions: what a wiretap on the link between the hosts would see.
    pub fn tap(&self, h: usize, listen: SocketAddr, to: SocketAddr) -> (SocketAddr, Tap) {
        let tap = Tap::default();
        let addr = self.relay_tapped(h, listen, to, Duration::ZERO, Some(tap.clone()));
        (addr, tap)
    }

    /// [`Lab::tap`] for UDP (QUIC links): a relay in host `h` that receives datagrams on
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

    /// An impaired UDP link (for QUIC) in host `h`: a relay on `listen` that forwards each
    /// datagram to `to` and back, dropping a seeded share and delaying the others by
    /// `delay ± jitter` (so they arrive reordered too). Returns its address and what it did.
    pub fn impaired_udp(
        &self,
        h: usize,
        listen: SocketAddr,
        to: SocketAddr,
        impairment: Impairment,
    ) -> (SocketAddr, Arc<ImpairStats>) {
        let stats = Arc::new(ImpairStats::default());
        let s = stats.clone();
        let relay = self.in_host(h, move || {
            impair::ImpairedRelay::start(listen, to, impairment, s)
        });
        let relay = relay.unwrap_or_else(|e| panic!("impaired relay on host {h} at {listen}: {e}"));
        let addr = relay.addr;
        self.impaired
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(relay);
        (addr, stats)
    }

    /// [`Lab::relay`] without delay that sends at most `bytes_per_second` in each direction
    /// (a bandwidth cap), and keeps a copy of what it forwards.
    pub fn relay_capped(
        &self,
        h: usize,
        listen: SocketAddr,
        to: SocketAddr,
        bytes_per_second: u64,
    ) -> (SocketAddr, Tap) {
        let tap = Tap::default();
        let addr = self.relay_with(
            h,
            listen,
            to,
            Duration::ZERO,
            Some(tap.clone()),
            Some(bytes_per_second),
        );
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
        self.relay_with(h, listen, to, delay, tap, None)
    }

    fn relay_with(
        &self,
        h: usize,
        listen: SocketAddr,
        to: SocketAddr,
        delay: Duration,
        tap: Option<Tap>,
        rate: Option<u64>,
    ) -> SocketAddr {
        let relay = self.in_host(h, move || Relay::start_tapped(listen, to, delay, tap, rate));
        let relay = relay.unwrap_or_else(|e| panic!("relay on host {h} at {listen}: {e}"));
        let addr = relay.addr;
        self.relays
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(relay);
        addr
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        self.udp_relays
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clear();
        self.impaired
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
