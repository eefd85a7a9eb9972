//! `host-peer`: the process the tests between hosts run on each network-namespace host
//! (`swarm_e2e::netlab`), and the driver of the between-hosts benchmark.
//!
//! ```text
//! host-peer bridge --run R [--listen EP].. [--connect EP].. [--user U --password P] [--dict F]
//!                  [--export T].. [--import T].. [--peers N] [--peer-timeout-ms MS]
//!                  [--pump true]
//! host-peer send   --run R --topic T --tag G [--interval-ms MS]
//! host-peer recv   --run R --topic T --tag G --count N [--timeout-ms MS]
//! host-peer echo   --run R --in T --out T2 [--listen EP | --connect EP]..
//! host-peer ping   --run R --out T --in T2 --count N [--warmup W] [--listen EP | --connect EP]..
//! host-peer zecho  [--listen EP].. [--connect EP].. --in KEY --out KEY2
//! host-peer zping  [--listen EP].. [--connect EP].. --out KEY --in KEY2 --count N [--warmup W]
//! host-peer bench  [--runs R] [--count N] [--delays-ms 0,1,5] [--only iceoryx2,raw,transport,bridge,pumped] [--secure true]
//! host-peer vision-bytes [--runs R] [--rounds N] [--followers F] [--seed S]
//! host-peer rounds [--runs R] [--rounds N] [--followers F] [--delays-ms 0,1,5] [--bin-dir D]
//! ```
//! `bridge` forwards each `--export` topic from iceoryx2 onto Zenoh and each `--import` topic
//! from Zenoh onto iceoryx2 (both [`Ping`]s), prints `peers N` once N Zenoh peers are connected
//! (or fails saying why none came), then `ready`; when its stdin closes it prints
//! `forwarded <topic> messages=<n> bytes=<b> refused=<r>` per topic and exits. With `--pump true`
//! its imports are pumped by a thread through Zenoh's FIFO channel instead of being sent on from
//! Zenoh's callback (the benchmark's comparison). Every other
//! command prints `ready` once its ports are open and runs until its work is done or its stdin
//! closes. `echo` and `ping` use iceoryx2, or `ZenohTransport` when given endpoints (the transport
//! without a bridge). `ping`/`zping` print one line `rtt_us median=<m> p90=<p> n=<n>`.

use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use broker_free_ipc::peer::{self, Args, BoxError, say, stdin_closed};
use broker_free_ipc::zenoh::{ZenohConfig, ZenohTransport, wire};
use broker_free_ipc::{
    Message, Node, Qos, Receiver, RunId, Sender, Topic, Transport, ZeroCopySend, bridge,
};

mod bench;
mod rounds;
mod vision;

const SUBCOMMANDS: &str =
    "bridge, send, recv, echo, ping, zecho, zping, bench, vision-bytes, rounds";

/// The message of every topic here: 64 bytes whose `data` is a function of `seq`, so a receiver
/// can tell a message that arrived whole from one that did not.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
#[type_name("host-peer/Ping")]
pub(crate) struct Ping {
    /// Which sender (and run) it is from.
    pub(crate) tag: u64,
    /// Its number, from 1.
    pub(crate) seq: u64,
    /// Filler that depends on `tag` and `seq`.
    pub(crate) data: [u64; 6],
}

impl Message for Ping {}

impl Ping {
    fn new(tag: u64, seq: u64) -> Self {
        let mut data = [0u64; 6];
        let mut x = tag.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ seq;
        for d in &mut data {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            *d = x;
        }
        Self { tag, seq, data }
    }

    fn is_whole(&self) -> bool {
        *self == Self::new(self.tag, self.seq)
    }
}

pub(crate) const QOS: Qos = Qos {
    max_publishers: 2,
    max_subscribers: 2,
    max_nodes: 8,
    buffer: 256,
};

/// What the subcommands read off [`Args`] beyond its plain values.
trait PeerArgs {
    /// `--run`.
    fn run(&self) -> Result<RunId, BoxError>;
    /// The topic named by `--<key>`.
    fn topic(&self, key: &str) -> Result<Topic, BoxError>;
    /// The Zenoh session of `--listen`, `--connect`, `--user`, `--password`, `--dict`,
    /// `--tls-dir`.
    fn zenoh(&self) -> ZenohConfig;
    /// Whether the command was given Zenoh endpoints (else it is on iceoryx2).
    fn has_endpoints(&self) -> bool;
}

impl PeerArgs for Args {
    fn run(&self) -> Result<RunId, BoxError> {
        Ok(RunId::new(&self.get::<String>("run", None)?)?)
    }

    fn topic(&self, key: &str) -> Result<Topic, BoxError> {
        Ok(Topic::new(&self.get::<String>(key, None)?)?)
    }

    fn zenoh(&self) -> ZenohConfig {
        ZenohConfig {
            listen: self.all("listen"),
            connect: self.all("connect"),
            user: self.last("user").map(str::to_owned),
            password: self.last("password").map(str::to_owned),
            dictionary_file: self.last("dict").map(Into::into),
            multicast: false,
            lease_ms: None,
            name: self.last("name").map(str::to_owned),
            // `--tls-dir D`: D/ca.pem, D/peer.pem, D/peer.key (`bench --secure true`).
            tls: self.last("tls-dir").map(|d| {
                let d = std::path::Path::new(d);
                broker_free_ipc::zenoh::TlsFiles {
                    ca: d.join("ca.pem"),
                    certificate: d.join("peer.pem"),
                    private_key: d.join("peer.key"),
                }
            }),
        }
    }

    fn has_endpoints(&self) -> bool {
        self.has("listen") || self.has("connect")
    }
}

/// A [`ZenohTransport`] that does not push (`bridge --pump true`): its imports are pumped by a
/// thread through Zenoh's FIFO channel, as every forwarding was before the push path, for the
/// benchmark's comparison.
#[derive(Debug, Clone)]
struct Pumped(ZenohTransport);

impl Transport for Pumped {
    type Publisher<T: Message> = <ZenohTransport as Transport>::Publisher<T>;
    type Subscriber<T: Message> = <ZenohTransport as Transport>::Subscriber<T>;

    fn publisher<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
    ) -> Result<Self::Publisher<T>, broker_free_ipc::PortOpenError> {
        self.0.publisher(topic, qos)
    }

    fn subscriber<T: Message>(
        &self,
        topic: &Topic,
        qos: Qos,
    ) -> Result<Self::Subscriber<T>, broker_free_ipc::PortOpenError> {
        self.0.subscriber(topic, qos)
    }
}

impl bridge::ThreadTransport for Pumped {
    type Handle = Pumped;
    type Error = std::convert::Infallible;

    fn thread_handle(&self, _topic: &Topic) -> Result<Pumped, Self::Error> {
        Ok(self.clone())
    }
}

fn bridge_cmd(args: &Args) -> Result<(), BoxError> {
    let run = args.run()?;
    let node = Node::open(&run, "bridge")?;
    let zenoh = ZenohTransport::open(&run, &args.zenoh())?;
    let peers: usize = args.get("peers", Some(0))?;
    if peers > 0 {
        let timeout = Duration::from_millis(args.get("peer-timeout-ms", Some(20_000))?);
        let n = zenoh.wait_for_peers(peers, timeout)?;
        say(&format!("peers {n}"));
    }
    let mut forwardings = Vec::new();
    for t in args.all("export") {
        forwardings.push(bridge::forward::<Ping>(
            &node,
            &zenoh,
            &Topic::new(&t)?,
            QOS,
        )?);
    }
    let pump: bool = args.get("pump", Some(false))?;
    for t in args.all("import") {
        let topic = Topic::new(&t)?;
        forwardings.push(if pump {
            bridge::forward::<Ping>(&Pumped(zenoh.clone()), &node, &topic, QOS)?
        } else {
            bridge::forward::<Ping>(&zenoh, &node, &topic, QOS)?
        });
    }
    say("ready");
    let closed = stdin_closed();
    while !closed.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
    }
    for f in forwardings {
        let topic = f.topic().to_owned();
        let s = f.stop()?;
        say(&format!(
            "forwarded {topic} messages={} bytes={} refused={}",
            s.messages, s.bytes, s.refused
        ));
    }
    Ok(())
}

fn send(args: &Args) -> Result<(), BoxError> {
    let run = args.run()?;
    let tag: u64 = args.get("tag", None)?;
    let interval = Duration::from_millis(args.get("interval-ms", Some(10))?);
    let node = Node::open(&run, "sender")?;
    let publisher = node.publisher::<Ping>(&args.topic("topic")?, QOS)?;
    say("ready");
    let closed = stdin_closed();
    let mut seq = 0;
    while !closed.load(Ordering::Relaxed) {
        seq += 1;
        publisher.send(&Ping::new(tag, seq))?;
        std::thread::sleep(interval);
    }
    say(&format!("sent {seq}"));
    Ok(())
}

fn recv(args: &Args) -> Result<(), BoxError> {
    let run = args.run()?;
    let tag: u64 = args.get("tag", None)?;
    let count: u64 = args.get("count", None)?;
    let timeout = Duration::from_millis(args.get("timeout-ms", Some(30_000))?);
    let node = Node::open(&run, "receiver")?;
    let sub = node.subscriber::<Ping>(&args.topic("topic")?, QOS)?;
    say("ready");
    let start = Instant::now();
    let mut whole = 0;
    while whole < count {
        let left = timeout.saturating_sub(start.elapsed());
        if left.is_zero() {
            return Err(format!("received {whole} of {count} messages within {timeout:?}").into());
        }
        let Some(p) = sub.recv_timeout(left.min(Duration::from_millis(200)))? else {
            continue;
        };
        if p.tag != tag {
            return Err(format!(
                "a message of tag {} arrived, expected only tag {tag}",
                p.tag
            )
            .into());
        }
        if !p.is_whole() {
            return Err(format!("message {} of tag {tag} arrived damaged: {p:?}", p.seq).into());
        }
        whole += 1;
        say(&format!("got {} {}", p.tag, p.seq));
    }
    Ok(())
}

fn echo(args: &Args) -> Result<(), BoxError> {
    if args.has_endpoints() {
        echo_on(&ZenohTransport::open(&args.run()?, &args.zenoh())?, args)
    } else {
        echo_on(&Node::open(&args.run()?, "echo")?, args)
    }
}

fn echo_on(transport: &impl Transport, args: &Args) -> Result<(), BoxError> {
    let sub = transport.subscriber::<Ping>(&args.topic("in")?, QOS)?;
    let back = transport.publisher::<Ping>(&args.topic("out")?, QOS)?;
    say("ready");
    let closed = stdin_closed();
    while !closed.load(Ordering::Relaxed) {
        if let Some(p) = sub.recv_timeout(Duration::from_millis(50))? {
            back.send(&p)?;
        }
    }
    Ok(())
}

/// Round trips of `send`/`recv`: until the first echo comes back (the path is up), then `warmup`
/// unmeasured and `count` measured ones. Returns the round-trip times in µs.
fn round_trips(
    send: &dyn Fn(&Ping) -> Result<(), BoxError>,
    recv: &dyn Fn(Duration) -> Result<Option<Ping>, BoxError>,
    warmup: u64,
    count: u64,
) -> Result<Vec<f64>, BoxError> {
    let up_deadline = Instant::now() + Duration::from_secs(60);
    let mut seq = 0;
    loop {
        seq += 1;
        send(&Ping::new(0, seq))?;
        if recv(Duration::from_millis(100))?.is_some_and(|p| p.is_whole()) {
            break;
        }
        if Instant::now() > up_deadline {
            return Err("no echo within 60 s: the path between the hosts is not up".into());
        }
    }
    // Drain late echoes of the probes.
    while recv(Duration::from_millis(200))?.is_some() {}
    let mut rtts = Vec::with_capacity(count as usize);
    for i in 0..warmup + count {
        seq += 1;
        let start = Instant::now();
        send(&Ping::new(0, seq))?;
        loop {
            match recv(Duration::from_secs(10))? {
                Some(p) if p.seq == seq && p.is_whole() => break,
                Some(_) => continue,
                None => return Err(format!("echo of {seq} lost").into()),
            }
        }
        if i >= warmup {
            rtts.push(start.elapsed().as_secs_f64() * 1e6);
        }
    }
    Ok(rtts)
}

fn report(rtts: &mut [f64]) {
    rtts.sort_by(f64::total_cmp);
    let at = |q: f64| rtts[((rtts.len() as f64 - 1.0) * q).round() as usize];
    say(&format!(
        "rtt_us median={:.1} p90={:.1} n={}",
        at(0.5),
        at(0.9),
        rtts.len()
    ));
}

fn ping(args: &Args) -> Result<(), BoxError> {
    if args.has_endpoints() {
        ping_on(&ZenohTransport::open(&args.run()?, &args.zenoh())?, args)
    } else {
        ping_on(&Node::open(&args.run()?, "ping")?, args)
    }
}

fn ping_on(transport: &impl Transport, args: &Args) -> Result<(), BoxError> {
    let out = transport.publisher::<Ping>(&args.topic("out")?, QOS)?;
    let back = transport.subscriber::<Ping>(&args.topic("in")?, QOS)?;
    say("ready");
    let mut rtts = round_trips(
        &|p| out.send(p).map(|_| ()).map_err(Into::into),
        &|t| back.recv_timeout(t).map_err(Into::into),
        args.get("warmup", Some(100))?,
        args.get("count", None)?,
    )?;
    report(&mut rtts);
    Ok(())
}

/// A Zenoh error as this binary's error.
fn z(e: zenoh::Error) -> BoxError {
    e
}

/// Raw Zenoh ports with the same publisher options as [`ZenohTransport`].
fn raw(
    args: &Args,
) -> Result<
    (
        zenoh::Session,
        zenoh::pubsub::Publisher<'static>,
        zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    ),
    BoxError,
> {
    use zenoh::Wait;
    let session = zenoh::open(args.zenoh().to_zenoh()?).wait().map_err(z)?;
    let publisher = session
        .declare_publisher(args.get::<String>("out", None)?)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(z)?;
    let subscriber = session
        .declare_subscriber(args.get::<String>("in", None)?)
        .with(zenoh::handlers::FifoChannel::new(QOS.buffer))
        .wait()
        .map_err(z)?;
    Ok((session, publisher, subscriber))
}

fn zecho(args: &Args) -> Result<(), BoxError> {
    use zenoh::Wait;
    let (_session, publisher, subscriber) = raw(args)?;
    say("ready");
    let closed = stdin_closed();
    while !closed.load(Ordering::Relaxed) {
        if let Some(sample) = subscriber
            .recv_timeout(Duration::from_millis(50))
            .map_err(z)?
        {
            publisher.put(sample.payload().clone()).wait().map_err(z)?;
        }
    }
    Ok(())
}

fn zping(args: &Args) -> Result<(), BoxError> {
    use zenoh::Wait;
    let (_session, publisher, subscriber) = raw(args)?;
    say("ready");
    let mut rtts = round_trips(
        &|p| {
            publisher
                .put(wire::encode(p))
                .wait()
                .map_err(|e| e.to_string().into())
        },
        &|t| match subscriber.recv_timeout(t).map_err(|e| e.to_string())? {
            Some(s) => Ok(Some(wire::decode::<Ping>(&s.payload().to_bytes())?)),
            None => Ok(None),
        },
        args.get("warmup", Some(100))?,
        args.get("count", None)?,
    )?;
    report(&mut rtts);
    Ok(())
}

fn main() -> ExitCode {
    if std::env::var_os("RUST_LOG").is_some() {
        zenoh::try_init_log_from_env();
    }
    let result = Args::parse(SUBCOMMANDS, &[]).and_then(|args| match args.command() {
        "bridge" => bridge_cmd(&args),
        "send" => send(&args),
        "recv" => recv(&args),
        "echo" => echo(&args),
        "ping" => ping(&args),
        "zecho" => zecho(&args),
        "zping" => zping(&args),
        "bench" => bench::run(&args),
        "vision-bytes" => vision::run(&args),
        "rounds" => rounds::run(&args),
        _ => Err(args.unknown(SUBCOMMANDS)),
    });
    peer::exit("host-peer", result)
}
