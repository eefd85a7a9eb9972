//! The topics and message types `ipc-peer` and the crate's integration tests exchange. The
//! transport knows no swarm message, so its tests bring their own: together they carry every
//! kind of field a protocol puts on the wire (`u32`, `u64`, `i32`, `f64`, arrays, an enum with
//! data variants, an enum inside a struct).
//!
//! Both processes are built from this one file (the tests include it with `#[path]`). Each type
//! names itself with `#[type_name]`: iceoryx2 compares a topic's type by name, size and
//! alignment, and the default name (`core::any::type_name`) carries the module path, which
//! differs between the binary and a test crate.

use broker_free_ipc::{Message, Qos, Topic, ZeroCopySend};

/// The limits of every message topic of these tests (the test process and one or two peers).
pub(crate) const QOS: Qos = Qos {
    max_publishers: 2,
    max_subscribers: 4,
    max_nodes: 6,
    buffer: 16,
};

/// Probes: the echo peer sends each back on [`echo`]`(PROBES)`.
pub(crate) const PROBES: &str = "test/probe";
/// Shapes (an enum as the whole message), echoed like [`PROBES`].
pub(crate) const SHAPES: &str = "test/shape";
/// Plain `u64` counters, echoed like [`PROBES`].
pub(crate) const COUNTERS: &str = "test/counter";
/// [`Control`] messages: a peer's hello, the echo peer's stop; echoed like [`PROBES`].
pub(crate) const CONTROL: &str = "test/control";

/// The topic at `path`.
pub(crate) fn topic(path: &str) -> Topic {
    Topic::new(path).expect("the test topic paths are valid")
}

/// The topic the echo peer sends the messages of `path` back on: `test/echo/<name>`.
pub(crate) fn echo(path: &str) -> Topic {
    let name = path.rsplit('/').next().unwrap_or(path);
    topic(&format!("test/echo/{name}"))
}

/// The frames of camera `camera`.
pub(crate) fn frames(camera: u32) -> Topic {
    topic(&format!("frames/camera-{camera}"))
}

/// The node name of the process publishing camera `camera`'s frames.
pub(crate) fn camera_node(camera: u32) -> String {
    format!("camera-{camera}")
}

/// An enum with a unit variant, a tuple variant and a struct variant.
// The echo peer only passes shapes on; the tests build them.
#[allow(dead_code)]
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
#[type_name("ipc-peer/Shape")]
pub(crate) enum Shape {
    /// No data.
    Nothing,
    /// A tuple variant with an array.
    Point([f64; 2]),
    /// A struct variant of mixed integer types.
    Cell {
        /// Signed.
        k: i32,
        /// Unsigned.
        s: u32,
    },
    /// A tuple variant of two different sizes.
    Tagged(u64, i32),
}

impl Message for Shape {}

/// A struct with every field type, an enum among them.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
#[type_name("ipc-peer/Probe")]
pub(crate) struct Probe {
    pub(crate) id: u32,
    pub(crate) count: u64,
    pub(crate) offset: i32,
    pub(crate) value: f64,
    pub(crate) pair: [u32; 2],
    pub(crate) point: [f64; 3],
    pub(crate) shape: Shape,
}

impl Message for Probe {}

/// What a peer says about itself.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, zerocopy::TryFromBytes)]
#[type_name("ipc-peer/Control")]
pub(crate) enum Control {
    /// A peer is up: its id and process id.
    Hello {
        /// The peer's id.
        peer: u32,
        /// Its process id.
        pid: u32,
    },
    /// The echo peer exits after echoing this.
    Stop,
}

impl Message for Control {}
