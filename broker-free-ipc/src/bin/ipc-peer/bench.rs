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

use broker_free_ipc::names;
use broker_free_ipc::{FrameGeometry, PixelFormat, RunId, Swarm, WaitMode};
use iceoryx2::prelude::{AllocationStrategy, ipc};

use super::{Args, BoxError, say};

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
    transport: String,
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

type RawServices = (
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], ()>,
    iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
);

// The raw-iceoryx2 services, with the limits the wrapper uses for frames.
fn raw_service(
    node: &iceoryx2::node::Node<ipc::Service>,
    run: &RunId,
) -> Result<RawServices, BoxError> {
    let name = names::service_name(run, &names::Topic::custom("bench/raw")?)?;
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

pub(crate) fn send(args: &Args) -> Result<(), BoxError> {
    let p = Params::parse(args)?;
    let total = p.warmup + p.count;
    // pacing for latency runs: sleep (no CPU) until `gap` after the previous send started
    let pace = |start: Instant| {
        if let Some(left) = p.gap.checked_sub(start.elapsed()) {
            std::thread::sleep(left);
        }
    };
    match p.transport.as_str() {
        "wrapper" => {
            let swarm = Swarm::open(&p.run, "bench-sender")?;
            let mut publisher = swarm.frame_publisher(0, p.size)?;
            let g = FrameGeometry {
                width: p.size as u32,
                height: 1,
                pixel_format: PixelFormat::GRAY8,
            };
            say("ready");
            for seq in 0..total {
                let t0 = Instant::now();
                let mut loan = publisher.loan(g)?;
                let px = fill_uninit(loan.pixels_uninit_mut(), seq as u8);
                stamp(px, seq);
                // SAFETY: fill_uninit wrote every byte.
                unsafe { loan.assume_init() };
                loan.send()?;
                pace(t0);
            }
        }
        "raw" => {
            let swarm = Swarm::open(&p.run, "bench-sender")?;
            let (pubsub, event) = raw_service(swarm.node(), &p.run)?;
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
            say("ready");
            for seq in 0..total {
                let t0 = Instant::now();
                let mut sample = publisher
                    .loan_slice_uninit(p.size)
                    .map_err(|e| format!("raw loan: {e:?}"))?;
                let px = fill_uninit(sample.payload_mut(), seq as u8);
                stamp(px, seq);
                // SAFETY: fill_uninit wrote every byte.
                let sample = unsafe { sample.assume_init() };
                sample.send().map_err(|e| format!("raw send: {e:?}"))?;
                notifier
                    .notify()
                    .map_err(|e| format!("raw notify: {e:?}"))?;
                pace(t0);
            }
        }
        "uds" => {
            let mut stream = UnixStream::connect(&p.socket)
                .map_err(|e| format!("connect {:?}: {e}", p.socket))?;
            let mut buf = vec![0u8; p.size];
            say("ready");
            for seq in 0..total {
                let t0 = Instant::now();
                buf.fill(seq as u8);
                stamp(&mut buf, seq);
                stream.write_all(&buf)?;
                pace(t0);
            }
        }
        other => return Err(format!("--transport {other:?}: expected wrapper, raw or uds").into()),
    }
    // stay until the receiver is done (it closes our stdin)
    super::wait_for_stdin_eof();
    Ok(())
}

/// Receives `warmup + count` messages (or until 2 s of silence) and prints
/// `result <received> <dropped> <elapsed_ns> <lat_ns,lat_ns,...>` for the measured ones.
pub(crate) fn recv(args: &Args) -> Result<(), BoxError> {
    let p = Params::parse(args)?;
    let total = p.warmup + p.count;
    let silence = Duration::from_secs(2);
    let mut lat = Vec::with_capacity(p.count as usize);
    let mut last_seq = None;
    let mut first_measured: Option<Instant> = None;
    let mut last_at = Instant::now();
    let mut received = 0u64;
    let mut on_msg = |buf: &[u8], lat: &mut Vec<u64>| -> bool {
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
    let mode = if p.busy {
        WaitMode::BusyPoll
    } else {
        WaitMode::Event
    };
    match p.transport.as_str() {
        "wrapper" => {
            let swarm = Swarm::open(&p.run, "bench-receiver")?;
            let sub = swarm.frame_subscriber(0)?;
            say("ready");
            while let Some(frame) = sub.recv(mode, silence)? {
                if on_msg(frame.pixels(), &mut lat) {
                    break;
                }
            }
        }
        "raw" => {
            let swarm = Swarm::open(&p.run, "bench-receiver")?;
            let (pubsub, event) = raw_service(swarm.node(), &p.run)?;
            let sub = pubsub
                .subscriber_builder()
                .buffer_size(2)
                .create()
                .map_err(|e| format!("raw subscriber: {e:?}"))?;
            let listener = event
                .listener_builder()
                .create()
                .map_err(|e| format!("raw listener: {e:?}"))?;
            say("ready");
            let mut idle_since = Instant::now();
            loop {
                match sub.receive().map_err(|e| format!("raw receive: {e:?}"))? {
                    Some(sample) => {
                        idle_since = Instant::now();
                        if on_msg(sample.payload(), &mut lat) {
                            break;
                        }
                    }
                    None => {
                        if idle_since.elapsed() > silence {
                            break;
                        }
                        if p.busy {
                            std::hint::spin_loop();
                        } else {
                            listener
                                .timed_wait(|_| {}, silence)
                                .map_err(|e| format!("raw wait: {e:?}"))?;
                        }
                    }
                }
            }
        }
        "uds" => {
            let _ = std::fs::remove_file(&p.socket);
            let listener =
                UnixListener::bind(&p.socket).map_err(|e| format!("bind {:?}: {e}", p.socket))?;
            say("ready");
            let (mut stream, _) = listener.accept()?;
            stream.set_read_timeout(Some(silence))?;
            let mut buf = vec![0u8; p.size];
            while stream.read_exact(&mut buf).is_ok() {
                if on_msg(&buf, &mut lat) {
                    break;
                }
            }
            let _ = std::fs::remove_file(&p.socket);
        }
        other => return Err(format!("--transport {other:?}: expected wrapper, raw or uds").into()),
    }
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
