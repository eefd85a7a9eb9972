//! Integration tests with real processes and real shared memory: the second process is this
//! crate's `ipc-peer` helper binary. Each test uses its own run id, so they run in parallel.

#[path = "../src/bin/ipc-peer/messages.rs"]
mod messages;

use std::collections::{BTreeSet, HashMap};
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use broker_free_ipc::frame::{FrameReceiveError, GeometryError, MalformedFrame, pixel_checksum};
use broker_free_ipc::liveness::{self, Liveness};
use broker_free_ipc::{FrameSubscriber, Message, Node, PixelFormat, Publisher, RunId, Subscriber};
use messages::{CONTROL, COUNTERS, Control, PROBES, Probe, QOS, SHAPES, Shape};

const PEER: &str = env!("CARGO_BIN_EXE_ipc-peer");
/// Watchdog for every wait in these tests (generous: debug builds on a shared machine).
const PATIENCE: Duration = Duration::from_secs(20);

/// A running `ipc-peer`, killed and reaped on drop.
struct Peer {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<String>,
}

impl Peer {
    fn spawn<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Self {
        let mut child = Command::new(PEER)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn ipc-peer");
        let stdout = child.stdout.take().expect("stdout");
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let stdin = child.stdin.take();
        Self {
            child,
            stdin,
            lines,
        }
    }

    /// Spawns the peer and waits for its `ready` line.
    fn ready<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Self {
        let peer = Self::spawn(args);
        peer.expect_line("ready");
        peer
    }

    fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// The next line starting with `prefix` (other lines are skipped).
    fn expect_line(&self, prefix: &str) -> String {
        let deadline = Instant::now() + PATIENCE;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if line.starts_with(prefix) => return line,
                Ok(_) => continue,
                Err(RecvTimeoutError::Timeout) => panic!("no {prefix:?} line from ipc-peer"),
                Err(RecvTimeoutError::Disconnected) => {
                    panic!("ipc-peer closed stdout before a {prefix:?} line")
                }
            }
        }
    }

    /// The next `sent <sequence> <checksum>` line.
    fn sent(&self) -> (u64, u64) {
        let line = self.expect_line("sent ");
        let mut it = line.split_whitespace().skip(1);
        let seq = it.next().and_then(|s| s.parse().ok()).expect("sequence");
        let sum = it.next().and_then(|s| s.parse().ok()).expect("checksum");
        (seq, sum)
    }

    fn say(&mut self, line: &str) {
        let stdin = self.stdin.as_mut().expect("stdin open");
        writeln!(stdin, "{line}").expect("write to ipc-peer");
        stdin.flush().expect("flush");
    }

    /// Close stdin (the peer's signal to finish) and wait for its exit.
    fn finish(mut self) -> ExitStatus {
        drop(self.stdin.take());
        let deadline = Instant::now() + PATIENCE;
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return status;
            }
            assert!(Instant::now() < deadline, "ipc-peer did not exit");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn run_id(tag: &str) -> RunId {
    RunId::unique(tag)
}

/// The arguments of `ipc-peer frames-pub` for camera 0 of `run`: `count` frames (0: until its
/// stdin closes) of `width` x `height` pixels, then `extra` (`--format`, `--seed`, `--round`,
/// `--interval-ms`, `--hold`).
fn frames_pub(run: &RunId, width: u32, height: u32, count: u64, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = [
        "frames-pub",
        "--run",
        run.as_str(),
        "--camera",
        "0",
        "--width",
        &width.to_string(),
        "--height",
        &height.to_string(),
        "--count",
        &count.to_string(),
    ]
    .map(str::to_owned)
    .into();
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// Camera 0's frames, as the `ipc-peer` frame commands publish them.
fn camera_0(node: &Node) -> FrameSubscriber {
    node.frame_subscriber(&messages::frames(0), 0)
        .expect("frame subscriber")
}

/// Removes the run's leftover segment when dropped (declare it before the run's `Node` and
/// peers, so it is dropped after them).
struct Tidy(RunId);

impl Drop for Tidy {
    fn drop(&mut self) {
        let _ = liveness::remove_run_leftovers(&self.0);
    }
}

/// Every file iceoryx2 made for run `run` (shared memory and the /tmp/iceoryx2 tree).
fn run_files(run: &RunId) -> BTreeSet<PathBuf> {
    fn walk(dir: &std::path::Path, prefix: &str, out: &mut BTreeSet<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let path = e.path();
            if path.is_dir() {
                walk(&path, prefix, out);
            } else if e.file_name().to_string_lossy().contains(prefix) {
                out.insert(path);
            }
        }
    }
    let prefix = run.iceoryx_prefix();
    let mut out = BTreeSet::new();
    walk(std::path::Path::new("/dev/shm"), &prefix, &mut out);
    walk(std::path::Path::new("/tmp/iceoryx2"), &prefix, &mut out);
    out
}

#[test]
fn frames_cross_between_two_processes_bit_exact_for_several_sizes() {
    let sizes: [(u32, u32, &str, usize); 5] = [
        (1, 1, "gray8", 1),
        (64, 48, "rgb8", 3),
        (333, 217, "rgba8", 4),
        (640, 480, "rgb8", 3),
        (1280, 720, "rgb8", 3),
    ];
    for (width, height, format, channels) in sizes {
        let run = run_id("frames");
        let _tidy = Tidy(run.clone());
        let node = Node::open(&run, "reader").expect("open");
        let sub = camera_0(&node);
        let peer = Peer::ready(&frames_pub(
            &run,
            width,
            height,
            2,
            &[
                "--format", format, "--seed", "42", "--round", "17", "--hold",
            ],
        ));
        let mut sums = Vec::new();
        for expected_seq in 0..2u64 {
            let (seq, sent_sum) = peer.sent();
            assert_eq!(seq, expected_seq);
            let frame = sub
                .recv_timeout(PATIENCE)
                .expect("receive")
                .expect("a frame before the watchdog");
            let hd = frame.header();
            assert_eq!(
                (hd.camera, hd.width, hd.height, hd.sequence, hd.round),
                (0, width, height, expected_seq, 17)
            );
            assert_eq!(hd.pixel_format.channels(), Some(channels as u32));
            assert_eq!(hd.altitude_m, 12.5);
            assert_eq!(
                frame.pixels().len(),
                width as usize * height as usize * channels
            );
            assert_eq!(
                pixel_checksum(frame.pixels()),
                sent_sum,
                "{width}x{height} {format} frame {seq}: pixels differ"
            );
            sums.push(sent_sum);
        }
        if width * height > 1 {
            assert_ne!(
                sums[0], sums[1],
                "two frames with the same pattern prove nothing"
            );
        }
        assert!(peer.finish().success());
    }
}

/// Sends `msg` to the echo peer and compares what comes back, every field.
fn round_trip<T: Message + PartialEq>(publisher: &Publisher<T>, echo: &Subscriber<T>, msg: T) {
    assert_eq!(
        publisher.send(&msg).expect("send"),
        1,
        "the echo peer subscribes"
    );
    let back = echo.recv_timeout(PATIENCE).expect("receive echo");
    assert_eq!(
        back,
        Some(msg),
        "{} did not survive the round trip",
        std::any::type_name::<T>()
    );
}

/// A publisher on `path` and a subscriber on the echo peer's answer topic.
fn echoed<T: Message>(node: &Node, path: &str) -> (Publisher<T>, Subscriber<T>) {
    let back = node
        .subscriber(&messages::echo(path), QOS)
        .expect("echo subscriber");
    let out = node
        .publisher(&messages::topic(path), QOS)
        .expect("publisher");
    (out, back)
}

#[test]
fn every_kind_of_message_field_round_trips_between_two_processes() {
    let run = run_id("echo");
    let _tidy = Tidy(run.clone());
    let node = Node::open(&run, "tester").expect("open");
    let (probes, e_probes) = echoed::<Probe>(&node, PROBES);
    let (shapes, e_shapes) = echoed::<Shape>(&node, SHAPES);
    let (counters, e_counters) = echoed::<u64>(&node, COUNTERS);
    let (control, e_control) = echoed::<Control>(&node, CONTROL);
    let mut peer = Peer::ready(&["echo", "--run", run.as_str()]);

    let variants = [
        Shape::Nothing,
        Shape::Point([-1.5, 1e-9]),
        Shape::Cell { k: -2, s: 15 },
        Shape::Tagged(u64::MAX, i32::MIN),
    ];
    for (n, shape) in variants.into_iter().enumerate() {
        let probe = Probe {
            id: 0xdead_0000 + n as u32,
            count: 0xfeed_beef_1234 << n,
            offset: -7 - n as i32,
            value: 0.125 * n as f64 - 3.0,
            pair: [3, u32::MAX - n as u32],
            point: [f64::MIN_POSITIVE, -0.5, 5.25e300],
            shape,
        };
        round_trip(&probes, &e_probes, probe);
        round_trip(&shapes, &e_shapes, shape);
    }
    for count in [0, 1, u64::MAX] {
        round_trip(&counters, &e_counters, count);
    }
    round_trip(&control, &e_control, Control::Hello { peer: 4, pid: 4242 });
    round_trip(&control, &e_control, Control::Stop);
    peer.stdin.take();
    assert!(
        peer.finish().success(),
        "echo peer exits cleanly after Stop"
    );
}

#[test]
fn two_concurrent_runs_are_isolated() {
    let (run_a, run_b) = (run_id("iso-a"), run_id("iso-b"));
    let (_tidy_a, _tidy_b) = (Tidy(run_a.clone()), Tidy(run_b.clone()));
    let node_a = Node::open(&run_a, "reader").expect("open a");
    let node_b = Node::open(&run_b, "reader").expect("open b");
    let sub_a = camera_0(&node_a);
    let sub_b = camera_0(&node_b);
    let probes = messages::topic(PROBES);
    let probes_b = node_b.subscriber::<Probe>(&probes, QOS).expect("probes b");
    let peer_a = Peer::spawn(&frames_pub(
        &run_a,
        320,
        240,
        2,
        &["--seed", "1", "--round", "111", "--hold"],
    ));
    let peer_b = Peer::spawn(&frames_pub(
        &run_b,
        320,
        240,
        2,
        &["--seed", "2", "--round", "222", "--hold"],
    ));
    peer_a.expect_line("ready");
    peer_b.expect_line("ready");
    for (sub, peer, round) in [(&sub_a, &peer_a, 111), (&sub_b, &peer_b, 222)] {
        for _ in 0..2 {
            let (seq, sum) = peer.sent();
            let f = sub.recv_timeout(PATIENCE).expect("recv").expect("frame");
            assert_eq!((f.header().round, f.header().sequence), (round, seq));
            assert_eq!(pixel_checksum(f.pixels()), sum);
        }
    }
    // each run saw exactly its own two frames
    assert!(sub_a.try_recv().expect("recv").is_none());
    assert!(sub_b.try_recv().expect("recv").is_none());

    // a message in run A is not seen in run B
    let probes_a_pub = node_a.publisher::<Probe>(&probes, QOS).expect("pub a");
    let probes_a = node_a.subscriber::<Probe>(&probes, QOS).expect("sub a");
    let r = Probe {
        id: 9,
        count: 1,
        offset: -1,
        value: 2.5,
        pair: [1, 2],
        point: [0.0; 3],
        shape: Shape::Cell { k: 1, s: 2 },
    };
    probes_a_pub.send(&r).expect("send");
    assert_eq!(probes_a.recv_timeout(PATIENCE).expect("recv a"), Some(r));
    assert_eq!(
        probes_b
            .recv_timeout(Duration::from_millis(200))
            .expect("recv b"),
        None
    );

    // and each run lists only its own processes
    let pids = |run: &RunId| -> BTreeSet<i32> {
        liveness::list_nodes(run)
            .expect("list")
            .iter()
            .filter_map(|n| n.pid)
            .collect()
    };
    let me = std::process::id() as i32;
    assert_eq!(pids(&run_a), BTreeSet::from([me, peer_a.pid()]));
    assert_eq!(pids(&run_b), BTreeSet::from([me, peer_b.pid()]));
    assert!(peer_a.finish().success());
    assert!(peer_b.finish().success());
}

#[test]
fn a_publisher_killed_mid_stream_is_detected_cleaned_up_and_replaced() {
    let run = run_id("kill");
    let _tidy = Tidy(run.clone());
    let node = Node::open(&run, "reader").expect("open");
    let sub = camera_0(&node);
    let before = run_files(&run);
    let mut victim = Peer::ready(&frames_pub(
        &run,
        640,
        480,
        0,
        &["--interval-ms", "5", "--seed", "3"],
    ));
    // mid-stream: a few frames have gone through
    for _ in 0..3 {
        assert!(sub.recv_timeout(PATIENCE).expect("recv").is_some());
    }
    let victim_pid = victim.pid();
    let during = run_files(&run);
    let victims_files: BTreeSet<_> = during.difference(&before).cloned().collect();
    assert!(
        !victims_files.is_empty(),
        "the publisher made files of its own"
    );

    // kill -9, reap it
    victim.child.kill().expect("SIGKILL");
    let status = victim.child.wait().expect("wait");
    assert!(!status.success());

    // detected: the dead node is listed as dead
    let dead = liveness::dead_nodes(&run).expect("list");
    assert!(
        dead.iter()
            .any(|n| n.pid == Some(victim_pid) && n.name == messages::camera_node(0)),
        "the killed camera is listed dead: {dead:?}"
    );

    // a new publisher for the same camera starts (only one publisher slot: it needs the
    // cleanup) and works; it removed the dead node when it opened the run. Another seed than
    // the victim's, so a frame of the victim still queued never passes for one of its own.
    let mut successor = Peer::spawn(&frames_pub(
        &run,
        640,
        480,
        0,
        &["--interval-ms", "5", "--seed", "4"],
    ));
    let ready = successor.expect_line("ready");
    assert!(ready.contains("removed_dead=1"), "{ready}");
    // the successor's sequence restarts at 0
    let (first, first_sum) = successor.sent();
    assert_eq!(first, 0, "a new publisher starts at sequence 0");
    let mut sums = HashMap::from([(first, first_sum)]);
    // frames are matched to the successor's `sent` lines by sequence number; the at most two
    // frames of the victim still queued (the subscriber buffers two) do not match, every other
    // frame must be the successor's, intact
    let (mut got_new, mut stale) = (0, 0);
    let deadline = Instant::now() + PATIENCE;
    while got_new < 3 {
        assert!(Instant::now() < deadline, "no frames from the successor");
        let Some(f) = sub.recv_timeout(PATIENCE).expect("recv") else {
            continue;
        };
        let seq = f.header().sequence;
        let sum = loop {
            if let Some(s) = sums.get(&seq) {
                break *s;
            }
            let (s, c) = successor.sent();
            sums.insert(s, c);
        };
        if pixel_checksum(f.pixels()) == sum {
            got_new += 1;
        } else {
            stale += 1;
            // The victim's frames were queued before the successor sent anything: they come
            // first, so a mismatch after a frame of the successor is a corrupt frame.
            assert!(
                stale <= 2 && got_new == 0,
                "frame {seq} is neither the successor's nor one of the victim's two queued ones"
            );
        }
    }

    // no resources of the dead one remain
    let nodes = liveness::list_nodes(&run).expect("list");
    assert!(
        nodes.iter().all(|n| n.liveness == Liveness::Alive),
        "{nodes:?}"
    );
    assert!(nodes.iter().all(|n| n.pid != Some(victim_pid)), "{nodes:?}");
    let after = run_files(&run);
    let left: Vec<_> = victims_files.intersection(&after).collect();
    assert!(
        left.is_empty(),
        "files of the killed process remain: {left:?}"
    );
    successor.say("bye");
    assert!(successor.finish().success());

    // once every process is gone, nothing of the run is left in shared memory or /tmp
    assert!(
        liveness::remove_run_leftovers(&run).is_err(),
        "refuses while this process's node is alive"
    );
    drop(sub);
    drop(node);
    assert!(liveness::remove_run_leftovers(&run).expect("housekeeping") >= 1);
    assert_eq!(run_files(&run), BTreeSet::new());
}

#[test]
fn a_late_subscriber_gets_the_next_frame_not_an_old_one_or_garbage() {
    let run = run_id("late");
    let _tidy = Tidy(run.clone());
    let node = Node::open(&run, "reader").expect("open");
    let peer = Peer::ready(&frames_pub(
        &run,
        640,
        480,
        0,
        &["--interval-ms", "5", "--seed", "9"],
    ));
    let mut sums = std::collections::HashMap::new();
    let mut last_before = 0;
    for _ in 0..5 {
        let (seq, sum) = peer.sent();
        sums.insert(seq, sum);
        last_before = seq;
    }
    // frame `last_before` was certainly sent before this subscriber exists
    let sub = node
        .frame_subscriber(&messages::frames(0), 0)
        .expect("late subscriber");
    let frame = sub.recv_timeout(PATIENCE).expect("recv").expect("a frame");
    let seq = frame.header().sequence;
    assert!(
        seq > last_before,
        "late subscriber got old frame {seq} (<= {last_before})"
    );
    let sum = loop {
        if let Some(s) = sums.get(&seq) {
            break *s;
        }
        let (s, c) = peer.sent();
        sums.insert(s, c);
    };
    assert_eq!(
        pixel_checksum(frame.pixels()),
        sum,
        "frame {seq} is garbage"
    );
    drop(frame);
    assert!(peer.finish().success());
}

#[test]
fn malformed_and_truncated_frames_give_typed_errors() {
    let run = run_id("bad");
    let _tidy = Tidy(run.clone());
    let node = Node::open(&run, "reader").expect("open");
    let sub = camera_0(&node);
    let mut peer = Peer::ready(&[
        "frames-bad",
        "--run",
        run.as_str(),
        "--camera",
        "0",
        "--hold",
    ]);
    let next_error = |peer: &mut Peer| {
        peer.say("next");
        match sub.recv_timeout(PATIENCE) {
            Err(FrameReceiveError::Malformed { reason, .. }) => reason,
            other => panic!("expected a malformed frame, got {other:?}"),
        }
    };
    assert_eq!(
        next_error(&mut peer),
        MalformedFrame::Truncated {
            expected: 921_600,
            actual: 1000
        }
    );
    assert_eq!(
        next_error(&mut peer),
        MalformedFrame::BadMagic { found: 0xdead_beef }
    );
    assert!(matches!(
        next_error(&mut peer),
        MalformedFrame::DeclaredLenMismatch {
            declared: 301,
            expected: 300,
            ..
        }
    ));
    assert_eq!(
        next_error(&mut peer),
        MalformedFrame::Geometry(GeometryError::UnknownFormat { code: 77 })
    );
    // the subscriber is still usable: the valid frame afterwards arrives intact
    peer.say("next");
    let (seq, sum) = peer.sent();
    // frames-bad numbers its frames 1 to 5; the valid one is the fifth
    assert_eq!(seq, 5);
    let f = sub.recv_timeout(PATIENCE).expect("recv").expect("frame");
    assert_eq!(f.header().sequence, seq);
    assert_eq!(f.header().pixel_format, PixelFormat::RGB8);
    assert_eq!(pixel_checksum(f.pixels()), sum);
    drop(f);
    assert!(peer.finish().success());
}

#[test]
fn an_invalid_run_id_is_a_typed_error() {
    let err = Node::open_str("bad run/id", "x").expect_err("must fail");
    assert!(err.to_string().contains("run id"), "{err}");
}

#[test]
fn a_killed_process_is_dead_to_iceoryx2_even_before_it_is_reaped() {
    let run = run_id("zombie");
    let _tidy = Tidy(run.clone());
    let mut peer = Peer::ready(&frames_pub(&run, 8, 8, 0, &["--interval-ms", "5"]));
    let pid = peer.pid();
    let alive = liveness::list_nodes(&run).expect("list");
    assert!(
        alive
            .iter()
            .any(|n| n.pid == Some(pid) && n.liveness == Liveness::Alive),
        "{alive:?}"
    );
    // SIGKILL without waiting: the process is a zombie now
    peer.child.kill().expect("SIGKILL");
    let deadline = Instant::now() + PATIENCE;
    loop {
        let nodes = liveness::list_nodes(&run).expect("list");
        if nodes
            .iter()
            .any(|n| n.pid == Some(pid) && n.liveness == Liveness::Dead)
        {
            break;
        }
        assert!(Instant::now() < deadline, "never seen dead: {nodes:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
    let report = liveness::remove_dead_nodes(&run).expect("cleanup");
    assert_eq!(report.removed.len(), 1, "{report:?}");
    assert!(report.failed.is_empty(), "{report:?}");
    assert!(liveness::list_nodes(&run).expect("list").is_empty());
    assert!(liveness::remove_run_leftovers(&run).expect("housekeeping") >= 1);
    assert_eq!(run_files(&run), BTreeSet::new());
}

#[test]
fn a_last_message_survives_its_senders_exit_once_the_receiver_has_polled() {
    let run = run_id("last");
    let _tidy = Tidy(run.clone());
    let node = Node::open(&run, "reader").expect("open");
    let hellos = node
        .subscriber::<Control>(&messages::topic(CONTROL), QOS)
        .expect("sub");
    let mut peer = Peer::ready(&["hello-and-exit", "--run", run.as_str(), "--peer", "5"]);
    // connect to the peer's publisher while it is alive
    assert!(!hellos.has_pending().expect("poll"));
    let pid = peer.pid() as u32;
    peer.say("go");
    assert!(peer.finish().success());
    // the sender has exited; its message is still delivered
    let hello = hellos.recv_timeout(PATIENCE).expect("recv");
    assert_eq!(hello, Some(Control::Hello { peer: 5, pid }));
}
