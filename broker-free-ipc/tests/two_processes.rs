//! Integration tests with real processes and real shared memory: the second process is this
//! crate's `ipc-peer` helper binary. Each test uses its own run id, so they run in parallel.

// Messages are built with `..Default::default()` even when every field is set today, so that
// fields the runtime adds later do not break these tests.
#![allow(clippy::needless_update)]

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use broker_free_ipc::agent_to_agent::{Displacement, GossipExchange};
use broker_free_ipc::agent_to_orchestrator::{ExitReason, Exiting, Hello, Report, ReportFlags};
use broker_free_ipc::frame::{FrameReceiveError, GeometryError, MalformedFrame, pixel_checksum};
use broker_free_ipc::liveness::{self, Liveness};
use broker_free_ipc::names::Topic;
use broker_free_ipc::orchestrator_to_agent::{CommandKind, PerceptionModelKind, RoundCommand};
use broker_free_ipc::{Message, PixelFormat, RunId, Swarm};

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

/// The arguments of `ipc-peer frames-pub` for agent 0 of `run`: `count` frames (0: until its
/// stdin closes) of `width` x `height` pixels, then `extra` (`--format`, `--seed`, `--round`,
/// `--interval-ms`, `--hold`).
fn frames_pub(run: &RunId, width: u32, height: u32, count: u64, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = [
        "frames-pub",
        "--run",
        run.as_str(),
        "--agent",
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

/// Removes the run's leftover segment when dropped (declare it before the run's `Swarm` and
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
        let swarm = Swarm::open(&run, "agent-1").expect("open");
        let sub = swarm.frame_subscriber(0).expect("subscriber");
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
                (hd.agent, hd.width, hd.height, hd.sequence, hd.round),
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

/// Sends `msg` on `topic`, receives the echo from `x/echo/<name>`, and compares.
fn round_trip<T: Message + PartialEq>(
    publisher: &broker_free_ipc::Publisher<T>,
    echo: &broker_free_ipc::Subscriber<T>,
    msg: T,
) {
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

fn echo_sub<T: Message>(swarm: &Swarm, name: &str) -> broker_free_ipc::Subscriber<T> {
    swarm
        .subscriber(&Topic::custom(&format!("echo/{name}")).expect("topic"))
        .expect("echo subscriber")
}

#[test]
fn every_message_type_round_trips_between_two_processes() {
    let run = run_id("echo");
    let _tidy = Tidy(run.clone());
    let swarm = Swarm::open(&run, "orchestrator").expect("open");
    let e_cmd = echo_sub::<RoundCommand>(&swarm, "round-command");
    let e_gossip = echo_sub::<GossipExchange>(&swarm, "gossip");
    let e_disp = echo_sub::<Displacement>(&swarm, "displacement");
    let e_report = echo_sub::<Report>(&swarm, "report");
    let e_hello = echo_sub::<Hello>(&swarm, "hello");
    let e_exit = echo_sub::<Exiting>(&swarm, "exiting");
    let mut peer = Peer::ready(&["echo", "--run", run.as_str()]);

    let commands = swarm.round_command_publisher().expect("pub");
    let cmd = RoundCommand {
        round: 12,
        seed: 0xfeed_beef_1234,
        pair_lo: 3,
        pair_hi: 4,
        kind: CommandKind::ROUND,
        model: PerceptionModelKind::LOGNORMAL,
        dropout: 0.125,
        sigma_log_r: 0.01,
        sigma_log_r_per_m: 0.002,
        sigma_theta: 0.03,
        ..RoundCommand::default()
    };
    round_trip(&commands, &e_cmd, cmd);

    let g = GossipExchange {
        round: 12,
        sender: 1,
        cell_k: -2,
        cell_s: 15,
        target_k: 7,
        target_s: 1,
        estimate_failed: 1,
        ..GossipExchange::default()
    };
    round_trip(&swarm.gossip_publisher(1).expect("pub"), &e_gossip, g);

    let d = Displacement {
        round: 12,
        sender: 3,
        dx: -1.5,
        dy: 1e-9,
        ..Displacement::default()
    };
    round_trip(&swarm.displacement_publisher().expect("pub"), &e_disp, d);

    let r = Report {
        round: 12,
        agent: 4,
        flags: ReportFlags::MOVED.with(ReportFlags::ESTIMATE_FAILED),
        perceived_r: 5.25,
        perceived_theta: -0.5,
        cell_k: 3,
        cell_s: 9,
        true_dx: 4.0,
        true_dy: -3.0,
        moved_dx: 0.75,
        moved_dy: f64::MIN_POSITIVE,
        ..Report::default()
    };
    round_trip(&swarm.report_publisher().expect("pub"), &e_report, r);

    let hello = Hello {
        agent: 4,
        pid: 4242,
        ready: 1,
        ..Hello::default()
    };
    round_trip(&swarm.hello_publisher().expect("pub"), &e_hello, hello);

    let ex = Exiting {
        round: 99,
        agent: 4,
        reason: ExitReason::STOP_REQUESTED,
        ..Exiting::default()
    };
    round_trip(&swarm.exiting_publisher().expect("pub"), &e_exit, ex);

    let stop = RoundCommand {
        kind: CommandKind::STOP,
        ..RoundCommand::default()
    };
    round_trip(&commands, &e_cmd, stop);
    peer.stdin.take();
    assert!(
        peer.finish().success(),
        "echo peer exits cleanly after STOP"
    );
}

#[test]
fn two_concurrent_runs_are_isolated() {
    let (run_a, run_b) = (run_id("iso-a"), run_id("iso-b"));
    let (_tidy_a, _tidy_b) = (Tidy(run_a.clone()), Tidy(run_b.clone()));
    let swarm_a = Swarm::open(&run_a, "agent-1").expect("open a");
    let swarm_b = Swarm::open(&run_b, "agent-1").expect("open b");
    let sub_a = swarm_a.frame_subscriber(0).expect("sub a");
    let sub_b = swarm_b.frame_subscriber(0).expect("sub b");
    let reports_b = swarm_b.report_subscriber().expect("reports b");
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
    let reports_a_pub = swarm_a.report_publisher().expect("pub a");
    let reports_a = swarm_a.report_subscriber().expect("sub a");
    let r = Report {
        agent: 9,
        ..Report::default()
    };
    reports_a_pub.send(&r).expect("send");
    assert_eq!(reports_a.recv_timeout(PATIENCE).expect("recv a"), Some(r));
    assert_eq!(
        reports_b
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
    let swarm = Swarm::open(&run, "orchestrator").expect("open");
    let sub = swarm.frame_subscriber(0).expect("sub");
    let before = run_files(&run);
    let stream = frames_pub(&run, 640, 480, 0, &["--interval-ms", "5", "--seed", "3"]);
    let mut victim = Peer::ready(&stream);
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
            .any(|n| n.pid == Some(victim_pid) && n.name == "agent-0"),
        "the killed agent is listed dead: {dead:?}"
    );

    // a new publisher for the same agent starts (only one publisher slot: it needs the
    // cleanup) and works; it removed the dead node when it opened the run
    let mut successor = Peer::spawn(&stream);
    let ready = successor.expect_line("ready");
    assert!(ready.contains("removed_dead=1"), "{ready}");
    // drain frames of the victim still queued, then the successor's frames must arrive intact
    let mut got_new = 0;
    let deadline = Instant::now() + PATIENCE;
    while got_new < 3 {
        assert!(Instant::now() < deadline, "no frames from the successor");
        let (seq, sum) = successor.sent();
        let _ = seq;
        if let Some(f) = sub.recv_timeout(PATIENCE).expect("recv") {
            // successor frames restart at sequence 0 and carry correct pixels
            if f.header().sequence <= 2 && pixel_checksum(f.pixels()) == sum {
                got_new += 1;
            }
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
    drop(swarm);
    assert!(liveness::remove_run_leftovers(&run).expect("housekeeping") >= 1);
    assert_eq!(run_files(&run), BTreeSet::new());
}

#[test]
fn a_late_subscriber_gets_the_next_frame_not_an_old_one_or_garbage() {
    let run = run_id("late");
    let _tidy = Tidy(run.clone());
    let swarm = Swarm::open(&run, "agent-1").expect("open");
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
    let sub = swarm.frame_subscriber(0).expect("late subscriber");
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
    let swarm = Swarm::open(&run, "agent-1").expect("open");
    let sub = swarm.frame_subscriber(0).expect("sub");
    let mut peer = Peer::ready(&[
        "frames-bad",
        "--run",
        run.as_str(),
        "--agent",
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
    let (_, sum) = peer.sent();
    let f = sub.recv_timeout(PATIENCE).expect("recv").expect("frame");
    assert_eq!(f.header().pixel_format, PixelFormat::RGB8);
    assert_eq!(pixel_checksum(f.pixels()), sum);
    drop(f);
    assert!(peer.finish().success());
}

#[test]
fn an_invalid_run_id_is_a_typed_error() {
    let err = Swarm::open_str("bad run/id", "x").expect_err("must fail");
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
    let swarm = Swarm::open(&run, "orchestrator").expect("open");
    let hellos = swarm.hello_subscriber().expect("sub");
    let mut peer = Peer::ready(&["hello-and-exit", "--run", run.as_str(), "--agent", "5"]);
    // connect to the peer's publisher while it is alive
    assert!(!hellos.has_pending().expect("poll"));
    let pid = peer.pid() as u32;
    peer.say("go");
    assert!(peer.finish().success());
    // the sender has exited; its message is still delivered
    let hello = hellos.recv_timeout(PATIENCE).expect("recv");
    assert_eq!(hello.map(|h| (h.agent, h.pid, h.ready)), Some((5, pid, 1)));
}
