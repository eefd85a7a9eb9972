//! `cargo bench -p broker-free-ipc`: one-way latency (median, p99) and throughput of payloads
//! of 64 B, 64 KiB, 921,600 B (640x480 RGB) and 4 MiB between two processes, through this
//! crate (`wrapper`), through iceoryx2 used directly (`raw`) and through a Unix domain socket
//! that copies the same bytes (`uds`). Every configuration runs `REPS` times, interleaved; the
//! table shows the median over the repetitions and the ratios between transports measured in
//! this same run. Both processes are the crate's `ipc-peer` binary (built in release by
//! `cargo bench`).

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::Duration;

use broker_free_ipc::RunId;
use broker_free_ipc::liveness;

const PEER: &str = env!("CARGO_BIN_EXE_ipc-peer");
const REPS: usize = 7;
const SIZES: [usize; 4] = [64, 64 * 1024, 921_600, 4 * 1024 * 1024];

struct Proc {
    child: Child,
    lines: Receiver<String>,
}

impl Proc {
    fn spawn(args: &[String]) -> Self {
        let mut child = Command::new(PEER)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn ipc-peer");
        let out = child.stdout.take().expect("stdout");
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        Self { child, lines }
    }

    fn line(&self, prefix: &str) -> String {
        loop {
            let l = self
                .lines
                .recv_timeout(Duration::from_secs(120))
                .unwrap_or_else(|_| panic!("ipc-peer gave no {prefix:?} line"));
            if l.starts_with(prefix) {
                return l;
            }
        }
    }

    fn finish(mut self) {
        drop(self.child.stdin.take());
        let status = self.child.wait().expect("wait");
        assert!(status.success(), "ipc-peer failed: {status}");
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Wait {
    Event,
    Busy,
}

struct Outcome {
    latencies_ns: Vec<u64>,
    dropped: u64,
    elapsed_ns: u64,
}

fn one(
    transport: &str,
    size: usize,
    count: u64,
    gap_us: u64,
    wait: Wait,
    dir: &std::path::Path,
) -> Outcome {
    let run = RunId::unique("bench");
    let socket = dir.join(format!("{}.sock", run.as_str()));
    let common = |role: &str| -> Vec<String> {
        [
            role,
            "--transport",
            transport,
            "--run",
            run.as_str(),
            "--size",
            &size.to_string(),
            "--count",
            &count.to_string(),
            "--warmup",
            "50",
            "--gap-us",
            &gap_us.to_string(),
            "--wait",
            if wait == Wait::Busy { "busy" } else { "event" },
            "--socket",
            &socket.to_string_lossy(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let receiver = Proc::spawn(&common("bench-recv"));
    receiver.line("ready");
    let sender = Proc::spawn(&common("bench-send"));
    sender.line("ready");
    let result = receiver.line("result ");
    receiver.finish();
    sender.finish();
    let _ = liveness::remove_run_leftovers(&run);
    let mut it = result.split_whitespace().skip(1);
    let _n: u64 = it.next().and_then(|s| s.parse().ok()).expect("n");
    let dropped = it.next().and_then(|s| s.parse().ok()).expect("dropped");
    let elapsed_ns = it.next().and_then(|s| s.parse().ok()).expect("elapsed");
    let latencies_ns = it
        .next()
        .map(|l| l.split(',').filter_map(|s| s.parse().ok()).collect())
        .unwrap_or_default();
    Outcome {
        latencies_ns,
        dropped,
        elapsed_ns,
    }
}

fn quantile(sorted: &[u64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i] as f64
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[derive(Default, Clone)]
struct Row {
    median_us: f64,
    p99_us: f64,
    mb_per_s: f64,
    msgs_per_s: f64,
    dropped: u64,
}

fn latency(transport: &str, size: usize, wait: Wait, dir: &std::path::Path) -> (f64, f64) {
    let (count, gap) = if size >= 4 * 1024 * 1024 {
        (300, 3000)
    } else if size >= 900_000 {
        (500, 1000)
    } else {
        (1000, 200)
    };
    let mut o = one(transport, size, count, gap, wait, dir);
    o.latencies_ns.sort_unstable();
    (
        quantile(&o.latencies_ns, 0.5) / 1000.0,
        quantile(&o.latencies_ns, 0.99) / 1000.0,
    )
}

fn throughput(transport: &str, size: usize, dir: &std::path::Path) -> (f64, u64) {
    // about a quarter of a second of streaming per run
    let count = match size {
        s if s >= 4 * 1024 * 1024 => 1000,
        s if s >= 900_000 => 4000,
        s if s >= 65536 => 30_000,
        _ => 200_000,
    };
    let o = one(transport, size, count, 0, Wait::Event, dir);
    let n = o.latencies_ns.len() as f64;
    let rate = if o.elapsed_ns == 0 {
        f64::NAN
    } else {
        (n - 1.0) / (o.elapsed_ns as f64 / 1e9)
    };
    (rate, o.dropped)
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_owned())
        .unwrap_or_default();
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{cpu}, nproc = {cores}, Linux {kernel}")
}

/// The 1-minute load average (other processes on the machine disturb the measurement).
fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_owned))
        .unwrap_or_else(|| "?".into())
}

fn human(size: usize) -> String {
    match size {
        64 => "64 B".into(),
        65536 => "64 KiB".into(),
        921_600 => "921,600 B".into(),
        4_194_304 => "4 MiB".into(),
        n => format!("{n} B"),
    }
}

/// Every repetition's measurements, keyed by (payload size, configuration index).
struct Measured {
    /// Latency (median, p99) in µs per repetition; configurations as in [`CONFIGS`].
    lat: std::collections::HashMap<(usize, usize), Vec<(f64, f64)>>,
    /// Throughput (messages per second, dropped) per repetition; configurations as in
    /// [`THROUGHPUT`].
    thr: std::collections::HashMap<(usize, usize), Vec<(f64, u64)>>,
}

/// The latency configurations: transport and wait.
const CONFIGS: [(&str, Wait); 5] = [
    ("wrapper", Wait::Event),
    ("raw", Wait::Event),
    ("wrapper", Wait::Busy),
    ("raw", Wait::Busy),
    ("uds", Wait::Event),
];

/// The throughput configurations: transport.
const THROUGHPUT: [&str; 3] = ["wrapper", "raw", "uds"];

impl Measured {
    /// The latency row: medians over the repetitions.
    fn row(&self, size: usize, ci: usize) -> Row {
        let v = &self.lat[&(size, ci)];
        let mut m: Vec<f64> = v.iter().map(|x| x.0).collect();
        let mut p: Vec<f64> = v.iter().map(|x| x.1).collect();
        Row {
            median_us: median(&mut m),
            p99_us: median(&mut p),
            ..Row::default()
        }
    }

    /// The throughput row: the median rate, the drops summed.
    fn trow(&self, size: usize, ci: usize) -> Row {
        let v = &self.thr[&(size, ci)];
        let mut r: Vec<f64> = v.iter().map(|x| x.0).collect();
        let msgs = median(&mut r);
        Row {
            msgs_per_s: msgs,
            mb_per_s: msgs * size as f64 / 1e6,
            dropped: v.iter().map(|x| x.1).sum(),
            ..Row::default()
        }
    }

    /// Ratios paired per repetition (both measured back to back), then the median.
    fn paired(&self, size: usize, a: usize, b: usize) -> f64 {
        let (va, vb) = (&self.lat[&(size, a)], &self.lat[&(size, b)]);
        let mut r: Vec<f64> = va.iter().zip(vb).map(|(x, y)| x.0 / y.0).collect();
        median(&mut r)
    }
}

/// Every configuration and size, [`REPS`] times, interleaved.
fn measure(dir: &std::path::Path) -> Measured {
    let mut lat: std::collections::HashMap<(usize, usize), Vec<(f64, f64)>> = Default::default();
    let mut thr: std::collections::HashMap<(usize, usize), Vec<(f64, u64)>> = Default::default();
    for rep in 0..REPS {
        for &size in &SIZES {
            for (ci, (t, w)) in CONFIGS.iter().enumerate() {
                let l = latency(t, size, *w, dir);
                eprintln!(
                    "rep {rep} {t:>7} {w:?} {:>9}: median {:.1} us p99 {:.1} us",
                    human(size),
                    l.0,
                    l.1
                );
                lat.entry((size, ci)).or_default().push(l);
            }
            for (ci, t) in THROUGHPUT.iter().enumerate() {
                let r = throughput(t, size, dir);
                eprintln!(
                    "rep {rep} {t:>7} throughput {:>9}: {:.0} msg/s dropped {}",
                    human(size),
                    r.0,
                    r.1
                );
                thr.entry((size, ci)).or_default().push(r);
            }
        }
    }
    Measured { lat, thr }
}

/// The latency table.
fn print_latency(m: &Measured) {
    println!("### One-way latency (µs), median / p99");
    println!();
    println!(
        "| payload | wrapper (event) | raw iceoryx2 (event) | wrapper (busy-poll) | raw iceoryx2 (busy-poll) | Unix socket copy | wrapper/raw (event, busy) | socket/wrapper median (event, busy) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for &size in &SIZES {
        let r: Vec<Row> = (0..5).map(|ci| m.row(size, ci)).collect();
        println!(
            "| {} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.2}x, {:.2}x | {:.1}x, {:.1}x |",
            human(size),
            r[0].median_us,
            r[0].p99_us,
            r[1].median_us,
            r[1].p99_us,
            r[2].median_us,
            r[2].p99_us,
            r[3].median_us,
            r[3].p99_us,
            r[4].median_us,
            r[4].p99_us,
            r[0].median_us / r[1].median_us,
            r[2].median_us / r[3].median_us,
            r[4].median_us / r[0].median_us,
            r[4].median_us / r[2].median_us,
        );
    }
}

/// The throughput table.
fn print_throughput(m: &Measured) {
    println!();
    println!(
        "### Throughput (sender as fast as it can, receiver woken by events; payloads delivered per second)"
    );
    println!();
    println!(
        "| payload | wrapper msg/s (MB/s) | raw iceoryx2 msg/s (MB/s) | Unix socket msg/s (MB/s) | wrapper/raw | wrapper/socket | skipped (wrapper, raw: the channel keeps the newest 2, a slower receiver skips) |"
    );
    println!("|---|---|---|---|---|---|---|");
    for &size in &SIZES {
        let r: Vec<Row> = (0..3).map(|ci| m.trow(size, ci)).collect();
        println!(
            "| {} | {:.0} ({:.0}) | {:.0} ({:.0}) | {:.0} ({:.0}) | {:.2}x | {:.1}x | {}, {} |",
            human(size),
            r[0].msgs_per_s,
            r[0].mb_per_s,
            r[1].msgs_per_s,
            r[1].mb_per_s,
            r[2].msgs_per_s,
            r[2].mb_per_s,
            r[0].msgs_per_s / r[1].msgs_per_s,
            r[0].msgs_per_s / r[2].msgs_per_s,
            r[0].dropped,
            r[1].dropped,
        );
    }
}

/// The table of paired ratios.
fn print_paired(m: &Measured) {
    println!();
    println!("### Paired ratios (median over repetitions of the per-repetition ratio of medians)");
    println!();
    println!(
        "| payload | wrapper/raw (event) | wrapper/raw (busy-poll) | socket/wrapper (event) | socket/wrapper (busy-poll) |"
    );
    println!("|---|---|---|---|---|");
    let mut worst_paired = 0.0f64;
    for &size in &SIZES {
        let (we, wb, se, sb) = (
            m.paired(size, 0, 1),
            m.paired(size, 2, 3),
            m.paired(size, 4, 0),
            m.paired(size, 4, 2),
        );
        worst_paired = worst_paired.max(we).max(wb);
        println!(
            "| {} | {we:.2}x | {wb:.2}x | {se:.1}x | {sb:.1}x |",
            human(size)
        );
    }
}

/// The targets, met or not.
fn print_targets(m: &Measured) {
    let w = m.row(921_600, 0);
    let wb = m.row(921_600, 2);
    let s = m.row(921_600, 4);
    println!();
    println!("load average (1 min) at end: {}", load());
    println!("targets:");
    let worst_ratio = SIZES
        .iter()
        .flat_map(|&z| [(0, 1), (2, 3)].map(|(a, b)| m.row(z, a).median_us / m.row(z, b).median_us))
        .fold(0.0f64, f64::max);
    println!(
        "  wrapper within 1.2x of raw iceoryx2 (median latency, worst over sizes and modes): {worst_ratio:.2}x -> {}",
        if worst_ratio <= 1.2 { "met" } else { "NOT met" }
    );
    println!(
        "  921,600 B: socket / wrapper median latency >= 20x: event {:.1}x, busy-poll {:.1}x",
        s.median_us / w.median_us,
        s.median_us / wb.median_us
    );
    let worst_event = SIZES
        .iter()
        .map(|&z| m.row(z, 0).median_us)
        .fold(0.0f64, f64::max);
    println!(
        "  event wake-up median one-way latency < 50 us (worst over sizes): {worst_event:.1} us -> {}",
        if worst_event < 50.0 { "met" } else { "NOT met" }
    );
}

fn main() {
    // `cargo bench` passes `--bench`; anything else (e.g. a filter) is ignored.
    let dir = tempfile::tempdir().expect("temp dir");
    println!("machine: {}", machine());
    println!("repetitions per configuration: {REPS} (interleaved); table = median over them");
    println!("load average (1 min) at start: {}\n", load());
    let m = measure(dir.path());
    print_latency(&m);
    print_throughput(&m);
    print_paired(&m);
    print_targets(&m);
}
