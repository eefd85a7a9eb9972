//! The two sides of the benchmark (`cargo bench -p broker-free-ipc`): a sender and a receiver
//! of `size`-byte payloads over one of three transports, in two separate processes.
//!
//! - `wrapper`: this crate (`FramePublisher` / `FrameSubscriber`, GRAY8 frames of `size` bytes);
//! - `raw`: iceoryx2 used directly, the same two services (publish-subscribe `[u8]` with the same
//!   limits, plus an event service for wake-ups), no wrapper;
//! - `uds`: a Unix stream socket; the sender `write`s the same bytes, the receiver `read`s them
//!   into its own buffer (two copies through the kernel).
//!
//! In every transport the sender fills the whole payload (a camera writes every pixel), then
//! stamps the send time (CLOCK_REALTIME ns, shared by both processes) into bytes 0..8 and the
//! sequence into 8..16, then sends. One-way latency = receive time - stamp.

use std::io::{Read, Write};
use std::mem::MaybeUninit;
use std::os::unix::net::{UnixListener, UnixStream};
use std::time::{Duration, Instant};

use broker_free_ipc::names::{self, Topic};
use broker_free_ipc::{FrameGeometry, Node, PixelFormat, RunId, WaitMode};
use iceoryx2::prelude::{AllocationStrategy, ipc};

use broker_free_ipc::peer::{Args, BoxError, say};

/// Wall-clock nanoseconds (the same clock in both processes of one machine).
fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

fn stamp(buf: &mut [u8], seq: u64) {
    let t = now_ns().to_le_bytes();
    let s = seq.to_le_bytes();
    let n = buf.len().min(8);
    buf[..n].copy_from_slice(&t[..n]);
    if buf.len() >= 16 {
        buf[8..16].copy_from_slice(&s);
    }
}

fn read_stamp(buf: &[u8]) -> (u64, u64) {
    let mut t = [0u8; 8];
    let mut s = [0u8; 8];
    t.copy_from_slice(&buf[..8]);
    s.copy_from_slice(&buf[8..16]);
    (u64::from_le_bytes(t), u64::from_le_bytes(s))
}

/// Fill a possibly uninitialised buffer with `value` (the "camera writes every pixel" cost).
fn fill_uninit(buf: &mut [MaybeUninit<u8>], value: u8) -> &mut [u8] {
    // SAFETY: writes every byte of `buf`, then views it as initialised u8.
    unsafe {
        std::ptr::write_bytes(buf.as_mut_ptr(), value, buf.len());
        &mut *(buf as *mut [MaybeUninit<u8>] as *mut [u8])
    }
}

struct Params {
    transport: Transport,
    run: RunId,
    size: usize,
    count: u64,
    warmup: u64,
    gap: Duration,
    busy: bool,
    socket: String,
}

impl Params {
    fn parse(args: &Args) -> Result<Self, BoxError> {
        let size: usize = args.get("size", None)?;
        if size < 16 {
            return Err(format!("--size {size}: at least 16 bytes (timestamp + sequence)").into());
        }
        Ok(Self {
            transport: args.get("transport", None)?,
            run: RunId::new(&args.get::<String>("run", None)?)?,
            size,
            count: args.get("count", None)?,
            warmup: args.get("warmup", Some(50))?,
            gap: Duration::from_micros(args.get("gap-us", Some(0))?),
            busy: args.get::<String>("wait", Some("event".into()))? == "busy",
            socket: args.get("socket", Some(String::new()))?,
        })
    }
}

/// The topic of the `wrapper` transport's frames (camera 0).
const FRAME_TOPIC: &str = "bench/frames";
/// The service name of the `raw` transport.
const RAW_TOPIC: &str = "bench/raw";

type RawServices = (
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], ()>,
    iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
);

// The raw-iceoryx2 services, with the limits the wrapper uses for frames.
fn raw_service(
    node: &iceoryx2::node::Node<ipc::Service>,
    run: &RunId,
) -> Result<RawServices, BoxError> {
    let name = names::service_name(run, &Topic::new(RAW_TOPIC)?)?;
    let pubsub = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .max_publishers(1)
        .max_subscribers(4)
        .max_nodes(8)
        .subscriber_max_buffer_size(2)
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| format!("raw pubsub: {e:?}"))?;
    let event = node
        .service_builder(&name)
        .event()
        .max_notifiers(1)
        .max_listeners(4)
        .max_nodes(8)
        .open_or_create()
        .map_err(|e| format!("raw event: {e:?}"))?;
    Ok((pubsub, event))
}

/// Which transport a benchmark run measures (`--transport wrapper|raw|uds`): this crate's
/// ports, bare iceoryx2 ports, or a Unix socket as the non-shared-memory baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Transport {
    Wrapper,
    Raw,
    Uds,
}

impl std::str::FromStr for Transport {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "wrapper" => Ok(Self::Wrapper),
            "raw" => Ok(Self::Raw),
            "uds" => Ok(Self::Uds),
            _ => Err("expected wrapper, raw or uds".to_owned()),
        }
    }
}

/// One transport's sending side, its ports open.
trait Sender {
    /// Fills a payload of the run's size with `seq as u8` (every byte, as a camera writes every
    /// pixel), stamps it ([`stamp`]) and sends it.
    fn send(&mut self, seq: u64) -> Result<(), BoxError>;
}

/// This crate's frame publisher: GRAY8 frames `size` pixels wide, one high.
struct WrapperSender {
    publisher: broker_free_ipc::FramePublisher,
    geometry: FrameGeometry,
    _node: Node,
}

impl WrapperSender {
    fn open(p: &Params) -> Result<Self, BoxError> {
        let node = Node::open(&p.run, "bench-sender")?;
        let publisher = node.frame_publisher(&Topic::new(FRAME_TOPIC)?, 0, p.size)?;
        let geometry = FrameGeometry {
            width: p.size as u32,
            height: 1,
            pixel_format: PixelFormat::GRAY8,
        };
        Ok(Self {
            publisher,
            geometry,
            _node: node,
        })
    }
}

impl Sender for WrapperSender {
    fn send(&mut self, seq: u64) -> Result<(), BoxError> {
        let mut loan = self.publisher.loan(self.geometry)?;
        let px = fill_uninit(loan.pixels_uninit_mut(), seq as u8);
        stamp(px, seq);
        // SAFETY: fill_uninit wrote every byte.
        unsafe { loan.assume_init() };
        loan.send()?;
        Ok(())
    }
}

/// iceoryx2 used directly: a `[u8]` publisher and an event notifier for the wake-up.
struct RawSender {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, [u8], ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    size: usize,
    _services: RawServices,
    _node: Node,
}

impl RawSender {
    fn open(p: &Params) -> Result<Self, BoxError> {
        let node = Node::open(&p.run, "bench-sender")?;
        let (pubsub, event) = raw_service(node.iceoryx_node(), &p.run)?;
        let publisher = pubsub
            .publisher_builder()
            .initial_max_slice_len(p.size)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| format!("raw publisher: {e:?}"))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| format!("raw notifier: {e:?}"))?;
        Ok(Self {
            publisher,
            notifier,
            size: p.size,
            _services: (pubsub, event),
            _node: node,
        })
    }
}

impl Sender for RawSender {
    fn send(&mut self, seq: u64) -> Result<(), BoxError> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(self.size)
            .map_err(|e| format!("raw loan: {e:?}"))?;
        let px = fill_uninit(sample.payload_mut(), seq as u8);
        stamp(px, seq);
        // SAFETY: fill_uninit wrote every byte.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| format!("raw send: {e:?}"))?;
        self.notifier
            .notify()
            .map_err(|e| format!("raw notify: {e:?}"))?;
        Ok(())
    }
}

/// A Unix stream socket: the payload is built in our buffer and `write`n (copied into the
/// kernel).
struct UdsSender {
    stream: UnixStream,
    buf: Vec<u8>,
}

impl UdsSender {
    fn open(p: &Params) -> Result<Self, BoxError> {
        let stream =
            UnixStream::connect(&p.socket).map_err(|e| format!("connect {:?}: {e}", p.socket))?;
        Ok(Self {
            stream,
            buf: vec![0u8; p.size],
        })
    }
}

impl Sender for UdsSender {
    fn send(&mut self, seq: u64) -> Result<(), BoxError> {
        self.buf.fill(seq as u8);
        stamp(&mut self.buf, seq);
        self.stream.write_all(&self.buf)?;
        Ok(())
    }
}

/// `bench-send`: opens the transport, prints `ready`, sends `warmup + count` payloads (paced
/// to one per `--gap-us` if given), then stays until its stdin closes.
pub(crate) fn send(args: &Args) -> Result<(), BoxError> {
    let p = Params::parse(args)?;
    match p.transport {
        Transport::Wrapper => send_all(&p, WrapperSender::open(&p)?)?,
        Transport::Raw => send_all(&p, RawSender::open(&p)?)?,
        Transport::Uds => send_all(&p, UdsSender::open(&p)?)?,
    }
    // stay until the receiver is done (it closes our stdin)
    super::wait_for_stdin_eof();
    Ok(())
}

fn send_all<S: Sender>(p: &Params, mut sender: S) -> Result<(), BoxError> {
    say("ready");
    for seq in 0..p.warmup + p.count {
        let t0 = Instant::now();
        sender.send(seq)?;
        // pacing for latency runs: sleep (no CPU) until `gap` after this send started
        if let Some(left) = p.gap.checked_sub(t0.elapsed()) {
            std::thread::sleep(left);
        }
    }
    Ok(())
}

/// One transport's receiving side, its ports open.
trait Receiver {
    /// Waits (as `--wait` says) for the next payload and returns what `on_msg` says of it;
    /// `None` when nothing came for `silence` (or the stream ended).
    fn next<F: FnMut(&[u8]) -> bool>(
        &mut self,
        silence: Duration,
        on_msg: &mut F,
    ) -> Result<Option<bool>, BoxError>;
}

/// This crate's frame subscriber.
struct WrapperReceiver {
    sub: broker_free_ipc::FrameSubscriber,
    mode: WaitMode,
    _node: Node,
}

impl WrapperReceiver {
    fn open(p: &Params) -> Result<Self, BoxError> {
        let node = Node::open(&p.run, "bench-receiver")?;
        let sub = node.frame_subscriber(&Topic::new(FRAME_TOPIC)?, 0)?;
        let mode = if p.busy {
            WaitMode::BusyPoll
        } else {
            WaitMode::Event
        };
        Ok(Self {
            sub,
            mode,
            _node: node,
        })
    }
}

impl Receiver for WrapperReceiver {
    fn next<F: FnMut(&[u8]) -> bool>(
        &mut self,
        silence: Duration,
        on_msg: &mut F,
    ) -> Result<Option<bool>, BoxError> {
        Ok(self
            .sub
            .recv(self.mode, silence)?
            .map(|frame| on_msg(frame.pixels())))
    }
}

/// iceoryx2 used directly: a `[u8]` subscriber and an event listener to sleep on.
struct RawReceiver {
    sub: iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], ()>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    busy: bool,
    _services: RawServices,
    _node: Node,
}

impl RawReceiver {
    fn open(p: &Params) -> Result<Self, BoxError> {
        let node = Node::open(&p.run, "bench-receiver")?;
        let (pubsub, event) = raw_service(node.iceoryx_node(), &p.run)?;
        let sub = pubsub
            .subscriber_builder()
            .buffer_size(2)
            .create()
            .map_err(|e| format!("raw subscriber: {e:?}"))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| format!("raw listener: {e:?}"))?;
        Ok(Self {
            sub,
            listener,
            busy: p.busy,
            _services: (pubsub, event),
            _node: node,
        })
    }
}

impl Receiver for RawReceiver {
    fn next<F: FnMut(&[u8]) -> bool>(
        &mut self,
        silence: Duration,
        on_msg: &mut F,
    ) -> Result<Option<bool>, BoxError> {
        let idle_since = Instant::now();
        loop {
            match self
                .sub
                .receive()
                .map_err(|e| format!("raw receive: {e:?}"))?
            {
                Some(sample) => return Ok(Some(on_msg(sample.payload()))),
                None if idle_since.elapsed() > silence => return Ok(None),
                None if self.busy => std::hint::spin_loop(),
                None => {
                    self.listener
                        .timed_wait(|_| {}, silence)
                        .map_err(|e| format!("raw wait: {e:?}"))?;
                }
            }
        }
    }
}

/// A Unix stream socket: it listens at `--socket` (removed again when dropped) and accepts the
/// sender's connection at its first receive; payloads are `read` into its own buffer.
struct UdsReceiver {
    listener: UnixListener,
    stream: Option<UnixStream>,
    buf: Vec<u8>,
    socket: String,
}

impl UdsReceiver {
    fn open(p: &Params) -> Result<Self, BoxError> {
        let _ = std::fs::remove_file(&p.socket);
        let listener =
            UnixListener::bind(&p.socket).map_err(|e| format!("bind {:?}: {e}", p.socket))?;
        Ok(Self {
            listener,
            stream: None,
            buf: vec![0u8; p.size],
            socket: p.socket.clone(),
        })
    }
}

impl Receiver for UdsReceiver {
    fn next<F: FnMut(&[u8]) -> bool>(
        &mut self,
        silence: Duration,
        on_msg: &mut F,
    ) -> Result<Option<bool>, BoxError> {
        let stream = match &mut self.stream {
            Some(stream) => stream,
            None => {
                let (stream, _) = self.listener.accept()?;
                stream.set_read_timeout(Some(silence))?;
                self.stream.insert(stream)
            }
        };
        Ok(match stream.read_exact(&mut self.buf) {
            Ok(()) => Some(on_msg(&self.buf)),
            Err(_) => None,
        })
    }
}

impl Drop for UdsReceiver {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.socket);
    }
}

/// `bench-recv`: opens the transport, prints `ready`, receives `warmup + count` messages (or
/// until 2 s of silence) and prints `result <received> <dropped> <elapsed_ns>
/// <lat_ns,lat_ns,...>` for the measured ones.
pub(crate) fn recv(args: &Args) -> Result<(), BoxError> {
    let p = Params::parse(args)?;
    match p.transport {
        Transport::Wrapper => receive_all(&p, WrapperReceiver::open(&p)?),
        Transport::Raw => receive_all(&p, RawReceiver::open(&p)?),
        Transport::Uds => receive_all(&p, UdsReceiver::open(&p)?),
    }
}

fn receive_all<R: Receiver>(p: &Params, mut receiver: R) -> Result<(), BoxError> {
    let total = p.warmup + p.count;
    let silence = Duration::from_secs(2);
    let mut lat = Vec::with_capacity(p.count as usize);
    let mut last_seq = None;
    let mut first_measured: Option<Instant> = None;
    let mut last_at = Instant::now();
    let mut received = 0u64;
    let mut on_msg = |buf: &[u8]| -> bool {
        let now = now_ns();
        let (t, seq) = read_stamp(buf);
        received += 1;
        last_seq = Some(seq);
        last_at = Instant::now();
        if seq >= p.warmup {
            if first_measured.is_none() {
                first_measured = Some(last_at);
            }
            lat.push(now.saturating_sub(t));
        }
        seq + 1 >= total
    };
    say("ready");
    while let Some(done) = receiver.next(silence, &mut on_msg)? {
        if done {
            break;
        }
    }
    drop(receiver);
    let elapsed = first_measured
        .map(|f| last_at.duration_since(f).as_nanos() as u64)
        .unwrap_or(0);
    let dropped = last_seq.map(|s| s + 1 - received).unwrap_or(total);
    let list: Vec<String> = lat.iter().map(u64::to_string).collect();
    say(&format!(
        "result {} {} {} {}",
        lat.len(),
        dropped,
        elapsed,
        list.join(",")
    ));
    Ok(())
}
