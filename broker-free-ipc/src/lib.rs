//! The wire of the swarm: camera frames and typed swarm messages between processes over
//! iceoryx2 shared memory, with no broker and no daemon. Every service name derives from a
//! run id, so two swarms on one machine never see each other.
//!
//! - [`Swarm`]: one process's handle on one run ([`RunId`]); opening it removes the stale
//!   resources of dead processes of the run. All names live in [`names`].
//! - Frames ([`frame`]): [`FramePublisher`] loans a shared-memory buffer, the camera writes the
//!   pixels into it, [`FrameLoan::send`] sends it with a [`FrameHeader`]; [`FrameSubscriber`]
//!   reads the pixels in place and rejects malformed frames with a typed error.
//! - Messages, by direction: [`orchestrator_to_agent`], [`agent_to_agent`],
//!   [`agent_to_orchestrator`], carried by the generic [`Publisher`] / [`Subscriber`].
//! - Waiting: `recv_timeout` sleeps on an iceoryx2 event (no CPU while idle),
//!   [`WaitMode::BusyPoll`] spins; [`wait::wait_any`] waits on several subscribers.
//! - Liveness ([`liveness`]): list a run's nodes, find dead ones, remove their resources.
//!
//! # Two processes
//!
//! The camera side (agent 0):
//!
//! ```no_run
//! use broker_free_ipc::{FrameGeometry, PixelFormat, RunId, Swarm};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let run = RunId::new("demo-run")?;
//! let swarm = Swarm::open(&run, "agent-0")?;
//! let mut frames = swarm.frame_publisher(0, 640 * 480 * 3)?;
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
//! The reading side (agent 1, another process):
//!
//! ```no_run
//! use std::time::Duration;
//! use broker_free_ipc::{RunId, Swarm};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let swarm = Swarm::open(&RunId::new("demo-run")?, "agent-1")?;
//! let frames = swarm.frame_subscriber(0)?;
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
//! - Frames keep the newest two per subscriber; message topics buffer 64 (16 for gossip).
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

/// Messages between agents (gossip, displacements).
pub mod agent_to_agent;
/// Messages from the agents to the orchestrator (reports, hello, exiting).
pub mod agent_to_orchestrator;
/// Generic typed channels and receive modes.
pub mod channel;
/// Camera frames: header, publisher, subscriber, validation.
pub mod frame;
/// Which processes of a run are alive; removal of dead ones' resources.
pub mod liveness;
/// Every name in shared memory, derived from the run id.
pub mod names;
/// Messages from the orchestrator to the agents (round commands).
pub mod orchestrator_to_agent;
/// The per-process handle on a run.
pub mod swarm;
/// Waiting on several subscribers at once.
pub mod wait;

pub use channel::{Message, Publisher, Subscriber, WaitMode};
pub use frame::{
    Frame, FrameGeometry, FrameHeader, FrameLoan, FramePublisher, FrameSubscriber, GroundTruthPose,
    PixelFormat,
};
pub use names::{RunId, RunIdError};
pub use swarm::{MAX_AGENTS, Swarm, SwarmOpenError};
