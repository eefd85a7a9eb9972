//! `ipc-peer`: the second process of the crate's integration tests (and a small manual tool).
//!
//! ```text
//! ipc-peer frames-pub --run R --camera C --width W --height H --format rgb8
//!                     [--count N (0 = forever)] [--interval-ms M] [--seed S] [--round K] [--hold]
//! ipc-peer frames-bad --run R --camera C [--hold]
//! ipc-peer echo       --run R [--timeout-ms T]
//! ipc-peer hello-and-exit --run R [--peer P]
//! ipc-peer bench-recv|bench-send --transport wrapper|raw|uds --run R --size N --count M
//!                     [--warmup W] [--gap-us G] [--wait event|busy] [--socket PATH]
//! ```
//! Frames go on `frames/camera-<C>`, sent by the node `camera-<C>`; the message topics and
//! types are the transport's own test ones ([`messages`]), no swarm message.
//! `frames-bad` sends one malformed frame (then a valid one) per line read from stdin.
//! `frames-pub` prints `ready` and then `sent <sequence> <checksum>` per frame; with `--hold`
//! it stays alive until its stdin closes. `echo` copies every message it receives back on the
//! `test/echo/<name>` topics, prints `ready` once its ports are open, and exits after echoing a
//! [`Control::Stop`](messages::Control::Stop) (or after `--timeout-ms`).

use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use broker_free_ipc::frame::{FRAME_MAGIC, FRAME_VERSION, pixel_checksum};
use broker_free_ipc::peer::{
    self, Args, BoxError, next_line, say, stdin_closed, wait_for_stdin_eof,
};
use broker_free_ipc::wait::{Waitable, wait_any};
use broker_free_ipc::{FrameGeometry, FrameHeader, Message, Node, PixelFormat, RunId};

use messages::{CONTROL, COUNTERS, Control, PROBES, Probe, QOS, SHAPES, Shape};

mod bench;
mod messages;

const SUBCOMMANDS: &str = "frames-pub, frames-bad, echo, hello-and-exit, bench-send, bench-recv";

/// A deterministic, non-trivial test pattern (xorshift64* per 8 bytes).
fn fill_pattern(buf: &mut [u8], seed: u64, sequence: u64) {
    let mut x = seed ^ sequence.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x2545_F491_4F6C_DD1D;
    for chunk in buf.chunks_mut(8) {
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        let v = x.wrapping_mul(0x2545_F491_4F6C_DD1D).to_le_bytes();
        chunk.copy_from_slice(&v[..chunk.len()]);
    }
}

fn format_of(name: &str) -> Result<PixelFormat, BoxError> {
    Ok(match name {
        "gray8" => PixelFormat::GRAY8,
        "rgb8" => PixelFormat::RGB8,
        "bgr8" => PixelFormat::BGR8,
        "rgba8" => PixelFormat::RGBA8,
        other => {
            return Err(format!("--format {other:?}: expected gray8, rgb8, bgr8 or rgba8").into());
        }
    })
}

fn frames_pub(args: &Args) -> Result<(), BoxError> {
    let run = RunId::new(&args.get::<String>("run", None)?)?;
    let camera: u32 = args.get("camera", None)?;
    let geometry = FrameGeometry {
        width: args.get("width", None)?,
        height: args.get("height", None)?,
        pixel_format: format_of(&args.get::<String>("format", Some("rgb8".into()))?)?,
    };
    let count: u64 = args.get("count", Some(1))?;
    let interval = Duration::from_millis(args.get("interval-ms", Some(0))?);
    let seed: u64 = args.get("seed", Some(1))?;
    let round: u64 = args.get("round", Some(0))?;
    let node = Node::open(&run, &messages::camera_node(camera))?;
    let mut publisher =
        node.frame_publisher(&messages::frames(camera), camera, geometry.byte_len()?)?;
    say(&format!(
        "ready pid={} removed_dead={}",
        std::process::id(),
        node.cleaned_on_open().removed.len()
    ));
    // forever mode (--count 0) ends cleanly when stdin closes
    let stop = (count == 0).then(stdin_closed);
    let mut n = 0;
    while stop.as_ref().is_some_and(|s| !s.load(Ordering::Relaxed)) || n < count {
        let mut loan = publisher.loan(geometry)?;
        let sequence = loan.header().sequence;
        loan.header_mut().round = round;
        loan.header_mut().altitude_m = 12.5;
        loan.header_mut().heading_rad = 0.25;
        loan.header_mut().capture_time_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let pixels = loan.pixels_mut();
        fill_pattern(pixels, seed, sequence);
        let sum = pixel_checksum(pixels);
        loan.send()?;
        say(&format!("sent {sequence} {sum}"));
        n += 1;
        if !interval.is_zero() {
            std::thread::sleep(interval);
        }
    }
    if args.flag("hold") && count != 0 {
        wait_for_stdin_eof();
    }
    Ok(())
}

fn frames_bad(args: &Args) -> Result<(), BoxError> {
    let run = RunId::new(&args.get::<String>("run", None)?)?;
    let camera: u32 = args.get("camera", None)?;
    let node = Node::open(&run, &messages::camera_node(camera))?;
    let mut publisher = node.frame_publisher(&messages::frames(camera), camera, 640 * 480 * 3)?;
    say("ready");
    let good = FrameHeader {
        magic: FRAME_MAGIC,
        version: FRAME_VERSION,
        camera,
        pixel_format: PixelFormat::RGB8,
        width: 640,
        height: 480,
        payload_len: 640 * 480 * 3,
        ..FrameHeader::default()
    };
    let small = vec![7u8; 1000];
    let tiny = FrameHeader {
        width: 10,
        height: 10,
        payload_len: 300,
        ..good
    };
    let mut pixels = vec![0u8; 640 * 480 * 3];
    fill_pattern(&mut pixels, 5, 5);
    // One frame per line read, in this order; the last one is valid.
    let frames: [(FrameHeader, &[u8]); 5] = [
        // 1: truncated: the header promises 640x480x3, only 1000 bytes are in shared memory
        (
            FrameHeader {
                sequence: 1,
                ..good
            },
            &small,
        ),
        // 2: bad magic
        (
            FrameHeader {
                sequence: 2,
                magic: 0xdead_beef,
                ..tiny
            },
            &small[..300],
        ),
        // 3: payload_len disagrees with the geometry
        (
            FrameHeader {
                sequence: 3,
                payload_len: 301,
                ..tiny
            },
            &small[..300],
        ),
        // 4: unknown pixel format
        (
            FrameHeader {
                sequence: 4,
                pixel_format: PixelFormat(77),
                ..tiny
            },
            &small[..300],
        ),
        // 5: a valid frame after the bad ones
        (
            FrameHeader {
                sequence: 5,
                ..good
            },
            &pixels,
        ),
    ];
    for (header, payload) in frames {
        if !next_line() {
            return Ok(());
        }
        publisher.send_raw_for_fault_injection(header, payload)?;
    }
    say(&format!("sent 5 {}", pixel_checksum(&pixels)));
    if args.flag("hold") {
        wait_for_stdin_eof();
    }
    Ok(())
}

/// One echoed topic: a subscriber on `path`, a publisher on [`messages::echo`]`(path)`.
struct Echo<T: Message> {
    sub: broker_free_ipc::Subscriber<T>,
    back: broker_free_ipc::Publisher<T>,
}

impl<T: Message> Echo<T> {
    fn new(node: &Node, path: &str) -> Result<Self, BoxError> {
        Ok(Self {
            sub: node.subscriber::<T>(&messages::topic(path), QOS)?,
            back: node.publisher::<T>(&messages::echo(path), QOS)?,
        })
    }

    /// Echo everything waiting; returns the messages echoed.
    fn pump(&self) -> Result<Vec<T>, BoxError> {
        let mut out = Vec::new();
        while let Some(m) = self.sub.try_recv()? {
            self.back.send(&m)?;
            out.push(m);
        }
        Ok(out)
    }
}

fn echo(args: &Args) -> Result<(), BoxError> {
    let run = RunId::new(&args.get::<String>("run", None)?)?;
    let timeout = Duration::from_millis(args.get("timeout-ms", Some(30_000))?);
    let node = Node::open(&run, "echo")?;
    let probes = Echo::<Probe>::new(&node, PROBES)?;
    let shapes = Echo::<Shape>::new(&node, SHAPES)?;
    let counters = Echo::<u64>::new(&node, COUNTERS)?;
    let control = Echo::<Control>::new(&node, CONTROL)?;
    say("ready");
    let start = Instant::now();
    while start.elapsed() < timeout {
        let sources: [&dyn Waitable; 4] = [&probes.sub, &shapes.sub, &counters.sub, &control.sub];
        let _ready = wait_any(&sources, Duration::from_millis(200))?;
        probes.pump()?;
        shapes.pump()?;
        counters.pump()?;
        if control.pump()?.contains(&Control::Stop) {
            return Ok(());
        }
    }
    Err(format!("echo: no Stop within {timeout:?}").into())
}

/// Opens the control publisher, prints `ready`, waits for a line on stdin, sends one
/// [`Control::Hello`] and exits at once (the last message of a process that ends right after
/// sending).
fn hello_and_exit(args: &Args) -> Result<(), BoxError> {
    let run = RunId::new(&args.get::<String>("run", None)?)?;
    let peer: u32 = args.get("peer", Some(1))?;
    let node = Node::open(&run, &format!("peer-{peer}"))?;
    let control = node.publisher::<Control>(&messages::topic(CONTROL), QOS)?;
    say("ready");
    if !next_line() {
        return Ok(());
    }
    control.send(&Control::Hello {
        peer,
        pid: std::process::id(),
    })?;
    Ok(())
}

fn main() -> ExitCode {
    let result = Args::parse(SUBCOMMANDS, &["hold"]).and_then(|args| match args.command() {
        "frames-pub" => frames_pub(&args),
        "frames-bad" => frames_bad(&args),
        "echo" => echo(&args),
        "hello-and-exit" => hello_and_exit(&args),
        "bench-send" => bench::send(&args),
        "bench-recv" => bench::recv(&args),
        _ => Err(args.unknown(SUBCOMMANDS)),
    });
    peer::exit("ipc-peer", result)
}
