//! The relays of a [`Lab`](super::Lab): a TCP relay with a fixed delay per direction, and
//! tapped relays (TCP and UDP) that keep a copy of every byte they forward.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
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

/// A UDP relay that keeps what it forwards (see [`Lab::tap_udp`]).
#[derive(Debug)]
pub(super) struct UdpRelay {
    pub(super) addr: SocketAddr,
    stop: Arc<AtomicBool>,
    threads: Arc<Mutex<Vec<JoinHandle<()>>>>,
}

impl UdpRelay {
    pub(super) fn start(listen: SocketAddr, to: SocketAddr, tap: Tap) -> std::io::Result<Self> {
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
