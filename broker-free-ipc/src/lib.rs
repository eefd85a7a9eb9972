//! The transport of a swarm run: typed messages and zero-copy camera frames between the
//! processes of one machine over iceoryx2 shared memory, with no broker and no daemon. It knows
//! nothing of swarms: no agent, no round, no topic of its own. A protocol above it (the
//! `swarm-protocol` crate) names the topics and their message types.
//!
//! - [`Node`]: one process's handle on one run ([`RunId`]); opening it removes the stale
//!   resources of dead processes of the run. Every name in shared memory is made in [`names`]
//!   from the run id, so two runs on one machine never see each other.
//! - [`Transport`]: the seam a protocol is written against ([`Node`] implements it; a transport
//!   between hosts implements it too): typed [`Publisher`] / [`Subscriber`] of plain
//!   `#[repr(C)]` [`Message`]s on a [`Topic`], with the limits ([`Qos`]) the protocol fixes.
//! - Frames ([`frame`]): [`FramePublisher`] loans a shared-memory buffer, the camera writes the
//!   pixels into it, [`FrameLoan::send`] sends it with a [`FrameHeader`]; [`FrameSubscriber`]
//!   reads the pixels in place and rejects malformed frames with a typed error.
//! - Waiting: `recv_timeout` sleeps on an iceoryx2 event (no CPU while idle),
//!   [`WaitMode::BusyPoll`] spins; [`wait::wait_any`] waits on several subscribers.
//! - Liveness ([`liveness`]): list a run's nodes, find dead ones, remove their resources.
//!
//! # Two processes
//!
//! The camera side:
//!
//! ```no_run
//! use broker_free_ipc::{FrameGeometry, Node, PixelFormat, RunId, Topic};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let run = RunId::new("demo-run")?;
//! let node = Node::open(&run, "camera-0")?;
//! let topic = Topic::new("frames/camera-0")?;
//! let mut frames = node.frame_publisher(&topic, 0, 640 * 480 * 3)?;
//! let geometry = FrameGeometry { width: 640, height: 480, pixel_format: PixelFormat::RGB8 };
//!
//! let mut loan = frames.loan(geometry)?;
//! loan.header_mut().round = 7;
//! loan.header_mut().altitude_m = 12.0;
//! for (i, px) in loan.pixels_mut().iter_mut().enumerate() {
//!     *px = (i % 251) as u8; // the renderer writes straight into shared memory
//! }
//! loan.send()?;
//! # Ok(())
//! # }
//! ```
//!
//! The reading side (another process):
//!
//! ```no_run
//! use std::time::Duration;
//! use broker_free_ipc::{Node, RunId, Topic};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let node = Node::open(&RunId::new("demo-run")?, "reader")?;
//! let frames = node.frame_subscriber(&Topic::new("frames/camera-0")?, 0)?;
//! if let Some(frame) = frames.recv_timeout(Duration::from_secs(1))? {
//!     let h = frame.header();
//!     println!("round {} {}x{}: {} bytes", h.round, h.width, h.height, frame.pixels().len());
//! }
//! # Ok(())
//! # }
//! ```
//!
//! # Delivery rules (iceoryx2 semantics)
//!
//! - No history: a subscriber receives what is sent after it exists.
//! - Connections are lazy: a subscriber connects to a publisher when it polls. Once connected, a
//!   message survives its sender's exit; a message from a publisher that is gone before the
//!   subscriber ever polled is lost. Create publishers at start-up and keep them.
//! - Frames keep the newest two per subscriber; a message topic buffers what its [`Qos`] says.
//!
//! # Liveness
//!
//! ```no_run
//! use broker_free_ipc::{RunId, liveness};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let run = RunId::new("demo-run")?;
//! for node in liveness::dead_nodes(&run)? {
//!     println!("{} (pid {:?}) died", node.name, node.pid);
//! }
//! let report = liveness::remove_dead_nodes(&run)?; // their stale resources are gone
//! assert!(report.failed.is_empty());
//! # Ok(())
//! # }
//! ```

/// Moving every message of a topic from one transport to another (the bridge between hosts).
pub mod bridge;
/// Typed message channels and receive modes.
pub mod channel;
/// Camera frames: header, publisher, subscriber, validation.
pub mod frame;
/// Which processes of a run are alive; removal of dead ones' resources.
pub mod liveness;
/// Every name in shared memory, derived from the run id.
pub mod names;
/// One process's node on a run.
pub mod node;
/// The command line and stdin/stdout line protocol of the tests' helper processes.
pub mod peer;
/// The [`Transport`] trait a protocol opens its ports through, so it can run on [`Node`] or a
/// test double.
pub mod transport;
/// Waiting on several subscribers at once.
pub mod wait;
/// The same typed topics between hosts, over Zenoh (feature `zenoh`).
#[cfg(feature = "zenoh")]
pub mod zenoh;

pub use channel::{
    Message, PortOpenError, Publisher, Qos, ReceiveError, SendError, Subscriber, WaitMode,
};
pub use frame::{
    FrameGeometry, FrameHeader, FrameLoan, FramePublisher, FrameSubscriber, PixelFormat,
    ReceivedFrame,
};
/// The derive and trait every message type needs (`#[derive(ZeroCopySend)]`).
pub use iceoryx2::prelude::ZeroCopySend;
pub use names::{RunId, RunIdError, Topic};
pub use node::{Node, NodeOpenError, SharedPublisher, SharedPublisherError};
pub use transport::{Receiver, Sender, Transport};
