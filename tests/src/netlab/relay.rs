//! The relays of a [`Lab`](super::Lab): a TCP relay with a fixed delay per direction, and
//! tapped relays (TCP and UDP) that keep a copy of every byte they forward.

use std::collections::HashMap;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The bytes a tapped relay forwarded ([`Lab::tap`]), both directions in arrival order.
#[derive(Debug, Clone, Default)]
pub struct Tap(Arc<Mutex<Vec<u8>>>);

impl Tap {
    /// A copy of what passed so far.
    pub fn bytes(&self) -> Vec<u8> {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    pub(super) fn record(&self, chunk: &[u8]) {
        self.0
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .extend_from_slice(chunk);
    }
}

/// What a UDP relay does with each datagram it receives: pass it on at once (a tap) or later,
/// or never (an impairment, `super::impair`).
pub(super) trait UdpSink: Send + Sync + 'static {
    /// A datagram from a sender, for the far side (`far`: the relay's socket for that sender).
    fn toward(&self, bytes: &[u8], far: &Arc<UdpSocket>);
    /// An answer from the far side, for the sender `peer` (sent from `front`).
    fn back(&self, bytes: &[u8], front: &Arc<UdpSocket>, peer: SocketAddr);
}

impl UdpSink for Tap {
    fn toward(&self, bytes: &[u8], far: &Arc<UdpSocket>) {
        self.record(bytes);
        let _ = far.send(bytes);
    }

    fn back(&self, bytes: &[u8], front: &Arc<UdpSocket>, peer: SocketAddr) {
        self.record(bytes);
        let _ = front.send_to(bytes, peer);
    }
}

/// A UDP relay (see [`Lab::tap_udp`]): receives datagrams on its address, sends each on to the
/// far address from a socket of its own per sender, sends the answers back, and hands every
/// datagram both ways to its [`UdpSink`].
#[derive(Debug)]
pub(super) struct UdpRelay {
    pub(super) addr: SocketAddr,
    stop: Arc<AtomicBool>,
    threads: Arc<Mutex<Vec<JoinHandle<()>>>>,
}

impl UdpRelay {
    /// A relay that keeps what it forwards in `tap`.
    pub(super) fn start(listen: SocketAddr, to: SocketAddr, tap: Tap) -> std::io::Result<Self> {
        Self::start_with(listen, to, Arc::new(tap))
    }

    /// A relay whose datagrams go through `sink`.
    pub(super) fn start_with(
        listen: SocketAddr,
        to: SocketAddr,
        sink: Arc<dyn UdpSink>,
    ) -> std::io::Result<Self> {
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
                    let back = match backs.get(&peer) {
                        Some(b) => b.clone(),
                        None => {
                            // Created on this thread, so in the relay's namespace.
                            let Some(b) = far_socket(listen, to) else {
                                continue;
                            };
                            backs.insert(peer, b.clone());
                            let (b2, front, stop, sink) =
                                (b.clone(), front.clone(), stop.clone(), sink.clone());
                            let answers = std::thread::spawn(move || {
                                let mut buf = vec![0u8; 65536];
                                while !stop.load(Ordering::Relaxed) {
                                    if let Ok(n) = b2.recv(&mut buf) {
                                        sink.back(&buf[..n], &front, peer);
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
                    sink.toward(&buf[..n], &back);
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

/// A socket on `listen`'s address connected to `to`, with the relay's read timeout.
fn far_socket(listen: SocketAddr, to: SocketAddr) -> Option<Arc<UdpSocket>> {
    let s = UdpSocket::bind(SocketAddr::new(listen.ip(), 0)).ok()?;
    s.connect(to).ok()?;
    s.set_read_timeout(Some(Duration::from_millis(50))).ok()?;
    Some(Arc::new(s))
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

/// A TCP relay with a fixed delay per direction (see [`Lab::relay`]).
#[derive(Debug)]
pub struct Relay {
    pub(super) addr: SocketAddr,
    stop: Arc<AtomicBool>,
    streams: Arc<Mutex<Vec<TcpStream>>>,
    threads: Arc<Mutex<Vec<JoinHandle<()>>>>,
    accept: Option<JoinHandle<()>>,
}

impl Relay {
    /// Listens on `listen` (in the calling thread's network namespace) and forwards to `to`.
    pub fn start(listen: SocketAddr, to: SocketAddr, delay: Duration) -> std::io::Result<Self> {
        Self::start_tapped(listen, to, delay, None, None)
    }

    /// [`Relay::start`] that copies every forwarded byte into `tap` too, and with `rate` sends
    /// at most that many bytes per second in each direction (a bandwidth cap).
    pub fn start_tapped(
        listen: SocketAddr,
        to: SocketAddr,
        delay: Duration,
        tap: Option<Tap>,
        rate: Option<u64>,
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
                            if let Err(e) = connect_pair(
                                inbound,
                                to,
                                (delay, rate),
                                tap.as_ref(),
                                &streams,
                                &threads,
                            ) {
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
    (delay, rate): (Duration, Option<u64>),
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
        spawned.extend(delayed_copy(from, into, (delay, rate), tap.cloned()));
    }
    threads
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .extend(spawned);
    Ok(())
}

/// Copies `from` to `into`, each chunk written `delay` after it was read: a reader thread
/// stamps chunks into a queue, a writer thread sends each at its time, and with a `rate` no
/// sooner than that many bytes per second allow.
fn delayed_copy(
    mut from: TcpStream,
    mut into: TcpStream,
    (delay, rate): (Duration, Option<u64>),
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
        let started = Instant::now();
        let mut sent = 0u64;
        for (due, chunk) in rx {
            // Under a cap, the link is free again once the bytes sent so far had their time.
            let free =
                rate.map(|r| started + Duration::from_secs_f64(sent as f64 / r.max(1) as f64));
            let due = free.map_or(due, |f| f.max(due));
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            if into.write_all(&chunk).is_err() {
                break;
            }
            sent += chunk.len() as u64;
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
