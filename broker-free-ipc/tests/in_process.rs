//! Quick checks inside one process (two nodes of one run); the two-process tests are in
//! `two_processes.rs`.

use std::time::Duration;

use broker_free_ipc::liveness::{self, Liveness};
use broker_free_ipc::{
    FrameGeometry, Message, Node, PixelFormat, Qos, RunId, Topic, WaitMode, ZeroCopySend,
};

/// The limits of the message topics of these tests.
const QOS: Qos = Qos {
    max_publishers: 2,
    max_subscribers: 2,
    max_nodes: 4,
    buffer: 8,
};

/// A message of this test only (the transport knows no swarm message).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
struct Note {
    round: u64,
    sender: u32,
    k: i32,
    value: f64,
}

impl Message for Note {}

fn topic(path: &str) -> Topic {
    Topic::new(path).expect("valid topic")
}

/// Removes the run's leftover segment when dropped (declare it before the run's `Node`s).
struct Tidy(RunId);

impl Drop for Tidy {
    fn drop(&mut self) {
        let _ = liveness::remove_run_leftovers(&self.0);
    }
}

#[test]
fn a_frame_and_a_message_cross_between_two_nodes_of_one_run() {
    let run = RunId::unique("inproc");
    let _tidy = Tidy(run.clone());
    let a = Node::open(&run, "node-a").expect("open a");
    let b = Node::open(&run, "node-b").expect("open b");
    let frames = topic("frames/camera-0");
    let sub = b.frame_subscriber(&frames, 0).expect("sub");
    let mut publisher = a.frame_publisher(&frames, 0, 64 * 48 * 3).expect("pub");
    let g = FrameGeometry {
        width: 64,
        height: 48,
        pixel_format: PixelFormat::RGB8,
    };
    let mut loan = publisher.loan(g).expect("loan");
    loan.header_mut().round = 5;
    for (i, p) in loan.pixels_mut().iter_mut().enumerate() {
        *p = (i % 253) as u8;
    }
    assert_eq!(loan.send().expect("send"), 1);
    let frame = sub
        .recv_timeout(Duration::from_secs(5))
        .expect("recv")
        .expect("a frame within 5 s");
    assert_eq!((frame.header().round, frame.header().camera), (5, 0));
    assert_eq!(frame.pixels().len(), 64 * 48 * 3);
    assert!(
        frame
            .pixels()
            .iter()
            .enumerate()
            .all(|(i, p)| *p == (i % 253) as u8)
    );

    let gp = a
        .publisher::<Note>(&topic("test/notes"), QOS)
        .expect("note pub");
    let gs = b
        .subscriber::<Note>(&topic("test/notes"), QOS)
        .expect("note sub");
    let msg = Note {
        round: 9,
        sender: 0,
        k: -3,
        value: 0.5,
    };
    gp.send(&msg).expect("send note");
    assert_eq!(
        gs.recv(WaitMode::BusyPoll, Duration::from_secs(5))
            .expect("recv"),
        Some(msg)
    );
    assert_eq!(
        gs.recv_timeout(Duration::from_millis(20)).expect("recv"),
        None
    );

    let nodes = a.nodes().expect("nodes");
    let mut names: Vec<_> = nodes.iter().map(|n| n.name.clone()).collect();
    names.sort();
    assert_eq!(names, ["node-a", "node-b"]);
    assert!(nodes.iter().all(|n| n.liveness == Liveness::Alive));
}

#[test]
fn sending_an_unwritten_frame_is_an_error_and_too_large_a_frame_is_refused() {
    let run = RunId::unique("inproc");
    let _tidy = Tidy(run.clone());
    let a = Node::open(&run, "node-a").expect("open");
    let mut publisher = a
        .frame_publisher(&topic("frames/camera-0"), 0, 100)
        .expect("pub");
    let small = FrameGeometry {
        width: 10,
        height: 10,
        pixel_format: PixelFormat::GRAY8,
    };
    let loan = publisher.loan(small).expect("loan");
    assert!(loan.send().is_err());
    let big = FrameGeometry {
        width: 10,
        height: 10,
        pixel_format: PixelFormat::RGB8,
    };
    assert!(publisher.loan(big).is_err());
}

/// CPU time (user + system, in clock ticks) this thread has used so far.
fn thread_cpu_ticks() -> u64 {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").expect("/proc/thread-self/stat");
    // fields after the parenthesised command name; utime and stime are fields 14 and 15
    let rest = &stat[stat.rfind(')').expect("comm") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    f[11].parse::<u64>().expect("utime") + f[12].parse::<u64>().expect("stime")
}

#[test]
fn an_idle_event_wait_uses_no_cpu_while_busy_polling_does() {
    let run = RunId::unique("idle");
    let _tidy = Tidy(run.clone());
    let node = Node::open(&run, "node-b").expect("open");
    let sub = node
        .subscriber::<u64>(&topic("test/idle"), QOS)
        .expect("sub");
    let wait = Duration::from_millis(600);

    let t0 = thread_cpu_ticks();
    assert_eq!(sub.recv(WaitMode::Event, wait).expect("recv"), None);
    let event_ticks = thread_cpu_ticks() - t0;

    let t1 = thread_cpu_ticks();
    assert_eq!(sub.recv(WaitMode::BusyPoll, wait).expect("recv"), None);
    let busy_ticks = thread_cpu_ticks() - t1;

    // a tick is 10 ms: sleeping 600 ms on the event may cost a tick or two of bookkeeping
    assert!(event_ticks <= 3, "event wait burned {event_ticks} ticks");
    assert!(
        busy_ticks > event_ticks,
        "busy {busy_ticks} vs event {event_ticks}"
    );
}

#[test]
fn wait_any_reports_which_subscriber_has_data_and_times_out_empty() {
    use broker_free_ipc::wait::wait_any;
    let run = RunId::unique("waitany");
    let _tidy = Tidy(run.clone());
    let a = Node::open(&run, "node-a").expect("open");
    let b = Node::open(&run, "node-b").expect("open");
    let commands = b
        .subscriber::<u32>(&topic("test/commands"), QOS)
        .expect("sub");
    let moves = b
        .subscriber::<Note>(&topic("test/moves"), QOS)
        .expect("sub");
    assert_eq!(
        wait_any(&[&commands, &moves], Duration::from_millis(50)).expect("wait"),
        Vec::<usize>::new()
    );
    let d = Note {
        round: 1,
        sender: 0,
        k: 0,
        value: 1.0,
    };
    // keep the publisher alive: a subscriber that never polled while it lived misses its data
    let publisher = a.publisher::<Note>(&topic("test/moves"), QOS).expect("pub");
    publisher.send(&d).expect("send");
    assert_eq!(
        wait_any(&[&commands, &moves], Duration::from_secs(5)).expect("wait"),
        vec![1]
    );
    assert_eq!(moves.try_recv().expect("recv"), Some(d));
    assert!(commands.try_recv().expect("recv").is_none());
}
