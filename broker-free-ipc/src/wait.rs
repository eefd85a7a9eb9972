//! Waiting on several subscribers at once with an iceoryx2 `WaitSet` (idle: no CPU).
//!
//! ```no_run
//! # use std::time::Duration;
//! # use broker_free_ipc::{Node, Qos, RunId, Subscriber, Topic, wait::wait_any};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let node = Node::open(&RunId::new("demo")?, "reader")?;
//! let qos = Qos { max_publishers: 2, max_subscribers: 4, max_nodes: 6, buffer: 8 };
//! let commands: Subscriber<u64> = node.subscriber(&Topic::new("commands")?, qos)?;
//! let gossip: Subscriber<u64> = node.subscriber(&Topic::new("gossip")?, qos)?;
//! let ready = wait_any(&[&commands, &gossip], Duration::from_millis(100))?;
//! if ready.contains(&0) {
//!     let _command = commands.try_recv()?;
//! }
//! # Ok(())
//! # }
//! ```

use std::time::Duration;

use iceoryx2::prelude::{CallbackProgression, SignalHandlingMode, WaitSetBuilder, ipc};

use crate::channel::{Message, ReceiveError, Subscriber, Wake};
use crate::frame::FrameSubscriber;

/// Something [`wait_any`] can wait on: a message or frame subscriber.
pub trait Waitable {
    /// The topic's wake-up listener.
    fn wake(&self) -> &Wake;
    /// Whether data is already waiting.
    fn has_pending(&self) -> Result<bool, ReceiveError>;
}

/// Waiting on several subscribers failed.
#[derive(Debug, thiserror::Error)]
pub enum WaitError {
    /// Checking a subscriber for data failed.
    #[error("checking source {index} for data failed")]
    Pending {
        /// Index of the source in the slice.
        index: usize,
        /// Why iceoryx2 could not tell whether it has data.
        #[source]
        source: ReceiveError,
    },
    /// The WaitSet could not be created.
    #[error("cannot create an iceoryx2 WaitSet ({0:?})")]
    Create(#[source] iceoryx2::waitset::WaitSetCreateError),
    /// A source could not be attached.
    #[error("cannot attach source {index} ({service}) to the WaitSet ({source:?})")]
    Attach {
        /// Index of the source in the slice given to [`wait_any`].
        index: usize,
        /// The iceoryx2 service (`swarm/<run>/<topic>`) of that source.
        service: String,
        /// Why iceoryx2 refused to attach the source's listener to the WaitSet.
        #[source]
        source: iceoryx2::waitset::WaitSetAttachmentError,
    },
    /// The WaitSet's wait itself failed (e.g. interrupted by a signal).
    #[error("WaitSet wait failed ({0:?})")]
    Run(#[source] iceoryx2::waitset::WaitSetRunError),
    /// No sources were given.
    #[error("wait_any needs at least one source")]
    NoSources,
}

impl<T: Message> Waitable for Subscriber<T> {
    fn wake(&self) -> &Wake {
        Subscriber::wake(self)
    }

    fn has_pending(&self) -> Result<bool, ReceiveError> {
        Subscriber::has_pending(self)
    }
}

impl Waitable for FrameSubscriber {
    fn wake(&self) -> &Wake {
        FrameSubscriber::wake(self)
    }

    fn has_pending(&self) -> Result<bool, ReceiveError> {
        FrameSubscriber::has_pending(self)
    }
}

/// Waits until at least one of `sources` has data, or `timeout` passes. Returns the indices of
/// the sources that have data (empty on timeout); receive from them with `try_recv`.
pub fn wait_any(sources: &[&dyn Waitable], timeout: Duration) -> Result<Vec<usize>, WaitError> {
    if sources.is_empty() {
        return Err(WaitError::NoSources);
    }
    let pending = |sources: &[&dyn Waitable]| -> Result<Vec<usize>, WaitError> {
        let mut ready = Vec::new();
        for (index, s) in sources.iter().enumerate() {
            if s.has_pending()
                .map_err(|source| WaitError::Pending { index, source })?
            {
                ready.push(index);
            }
        }
        Ok(ready)
    };
    let ready = pending(sources)?;
    if !ready.is_empty() {
        return Ok(ready);
    }
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(WaitError::Create)?;
    let mut guards = Vec::with_capacity(sources.len());
    for (index, s) in sources.iter().enumerate() {
        let guard = waitset
            .attach_notification(&s.wake().listener)
            .map_err(|source| WaitError::Attach {
                index,
                service: s.wake().service.clone(),
                source,
            })?;
        guards.push(guard);
    }
    let deadline = std::time::Instant::now().checked_add(timeout);
    loop {
        waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, {
                match deadline {
                    Some(d) => d.saturating_duration_since(std::time::Instant::now()),
                    None => Duration::from_secs(3600),
                }
            })
            .map_err(WaitError::Run)?;
        for s in sources {
            // consume the notifications so the next wait sleeps again
            let _ = s.wake().drain();
        }
        let ready = pending(sources)?;
        if !ready.is_empty() {
            return Ok(ready);
        }
        if deadline.is_some_and(|d| std::time::Instant::now() >= d) {
            return Ok(Vec::new());
        }
    }
}
