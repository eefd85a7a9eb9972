//! An impaired link without `netem` (this kernel has none): a UDP relay in a lab host that drops
//! a seeded share of the datagrams and delays each of the others by `delay ± jitter` (so they
//! also arrive reordered), in both directions. QUIC links between hosts run through it.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::relay::UdpRelay;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the impaired link does to every datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impairment {
    /// Share of the datagrams dropped, in `[0, 1)`.
    pub loss: f64,
    /// Mean one-way delay.
    pub delay: Duration,
    /// Each datagram's delay is uniform in `delay ± jitter`.
    pub jitter: Duration,
    /// The seed of the drops and delays.
    pub seed: u64,
}

/// What an impaired relay did so far.
#[derive(Debug, Default)]
pub struct ImpairStats {
    /// Datagrams forwarded.
    pub forwarded: AtomicU64,
    /// Datagrams dropped.
    pub dropped: AtomicU64,
    /// Datagrams sent on before one that arrived earlier (reordered by the jitter).
    pub reordered: AtomicU64,
}

/// Where a held datagram goes: to the far side (the relay's socket for that sender), or back to
/// the sender from the front socket.
enum Dest {
    Far(Arc<UdpSocket>),
    Back(Arc<UdpSocket>, SocketAddr),
}

struct Held {
    due: Instant,
    seq: u64,
    bytes: Vec<u8>,
    dest: Dest,
}

impl PartialEq for Held {
    fn eq(&self, o: &Self) -> bool {
        (self.due, self.seq) == (o.due, o.seq)
    }
}
impl Eq for Held {}
impl PartialOrd for Held {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Held {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        (self.due, self.seq).cmp(&(o.due, o.seq))
    }
}

/// The datagrams held back, and the seeded draws.
struct Queue {
    held: Mutex<(BinaryHeap<Reverse<Held>>, Xoshiro256PlusPlus, u64)>,
    wake: Condvar,
    impairment: Impairment,
    stats: Arc<ImpairStats>,
}

impl Queue {
    /// Drops the datagram or holds it until its delay has passed.
    fn offer(&self, bytes: &[u8], dest: Dest) {
        let mut g = self.held.lock().unwrap_or_else(|p| p.into_inner());
        let (heap, rng, seq) = &mut *g;
        if rng.random::<f64>() < self.impairment.loss {
            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let base = self.impairment.delay.as_secs_f64();
        let j = self.impairment.jitter.as_secs_f64();
        let d = (base + rng.random_range(-j..=j)).max(0.0);
        *seq += 1;
        heap.push(Reverse(Held {
            due: Instant::now() + Duration::from_secs_f64(d),
            seq: *seq,
            bytes: bytes.to_vec(),
            dest,
        }));
        self.wake.notify_one();
    }

    /// Sends every held datagram when it is due, until `stop`.
    fn run(&self, stop: &AtomicBool) {
        let mut last_seq = 0u64;
        let mut g = self.held.lock().unwrap_or_else(|p| p.into_inner());
        while !stop.load(Ordering::Relaxed) {
            let now = Instant::now();
            let due = g.0.peek().map(|Reverse(h)| h.due);
            match due {
                Some(d) if d <= now => {
                    let Some(Reverse(h)) = g.0.pop() else {
                        continue;
                    };
                    drop(g);
                    if h.seq < last_seq {
                        self.stats.reordered.fetch_add(1, Ordering::Relaxed);
                    }
                    last_seq = last_seq.max(h.seq);
                    let _ = match &h.dest {
                        Dest::Far(s) => s.send(&h.bytes),
                        Dest::Back(s, peer) => s.send_to(&h.bytes, *peer),
                    };
                    self.stats.forwarded.fetch_add(1, Ordering::Relaxed);
                    g = self.held.lock().unwrap_or_else(|p| p.into_inner());
                }
                Some(d) => {
                    g = self
                        .wake
                        .wait_timeout(g, d - now)
                        .map(|(g, _)| g)
                        .unwrap_or_else(|p| p.into_inner().0);
                }
                None => {
                    g = self
                        .wake
                        .wait_timeout(g, Duration::from_millis(50))
                        .map(|(g, _)| g)
                        .unwrap_or_else(|p| p.into_inner().0);
                }
            }
        }
    }
}

impl super::relay::UdpSink for Queue {
    fn toward(&self, bytes: &[u8], far: &Arc<UdpSocket>) {
        self.offer(bytes, Dest::Far(far.clone()));
    }

    fn back(&self, bytes: &[u8], front: &Arc<UdpSocket>, peer: SocketAddr) {
        self.offer(bytes, Dest::Back(front.clone(), peer));
    }
}

/// A UDP relay that impairs what it forwards ([`super::Lab::impaired_udp`]): the lab's UDP
/// relay with the held-datagram queue as its sink, and a thread that sends what is due.
pub(super) struct ImpairedRelay {
    pub(super) addr: SocketAddr,
    stop: Arc<AtomicBool>,
    queue: Arc<Queue>,
    sender: Option<JoinHandle<()>>,
    /// Dropped after the sender has stopped.
    _relay: UdpRelay,
}

impl std::fmt::Debug for ImpairedRelay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ImpairedRelay")
            .field("addr", &self.addr)
            .finish()
    }
}

impl ImpairedRelay {
    pub(super) fn start(
        listen: SocketAddr,
        to: SocketAddr,
        impairment: Impairment,
        stats: Arc<ImpairStats>,
    ) -> std::io::Result<Self> {
        let queue = Arc::new(Queue {
            held: Mutex::new((
                BinaryHeap::new(),
                Xoshiro256PlusPlus::seed_from_u64(impairment.seed),
                0,
            )),
            wake: Condvar::new(),
            impairment,
            stats,
        });
        let relay = UdpRelay::start_with(listen, to, queue.clone())?;
        let stop = Arc::new(AtomicBool::new(false));
        let sender = {
            let (queue, stop) = (queue.clone(), stop.clone());
            std::thread::spawn(move || queue.run(&stop))
        };
        Ok(Self {
            addr: relay.addr,
            stop,
            queue,
            sender: Some(sender),
            _relay: relay,
        })
    }
}

impl Drop for ImpairedRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.queue.wake.notify_all();
        if let Some(t) = self.sender.take() {
            let _ = t.join();
        }
    }
}
