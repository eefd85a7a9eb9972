//! [`FrameSubscriber`] and the [`ReceivedFrame`]s it validates before showing a byte.

use std::time::{Duration, Instant};

use iceoryx2::prelude::ipc;
use iceoryx2::sample::Sample;

use super::error::FrameReceiveError;
use super::{FRAME_QOS, FrameGeometry, FrameHeader, open_frame_service, validate};
use crate::channel::{IoxNode, PortOpenError, ReceiveError, WaitMode, Wake, open_wake, wait_for};
use crate::names::{self, RunId, Topic};

/// Reads the frames of one camera.
#[derive(Debug)]
pub struct FrameSubscriber {
    camera: u32,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], FrameHeader>,
    wake: Wake,
}

/// A received, validated frame; the pixels stay in shared memory until it is dropped.
#[derive(Debug)]
pub struct ReceivedFrame {
    sample: Sample<ipc::Service, [u8], FrameHeader>,
}

impl ReceivedFrame {
    /// The header (validated against the payload).
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }

    /// The pixels, read in place from shared memory; exactly `width*height*channels` bytes.
    pub fn pixels(&self) -> &[u8] {
        self.sample.payload()
    }

    /// The frame's geometry.
    pub fn geometry(&self) -> FrameGeometry {
        let h = self.header();
        FrameGeometry {
            width: h.width,
            height: h.height,
            pixel_format: h.pixel_format,
        }
    }
}

impl FrameSubscriber {
    pub(crate) fn open(
        node: &IoxNode,
        run: &RunId,
        topic: &Topic,
        camera: u32,
    ) -> Result<Self, PortOpenError> {
        let factory = open_frame_service(node, run, topic)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(FRAME_QOS.buffer)
            .create()
            .map_err(|source| PortOpenError::Subscriber {
                service: names::service_name_string(run, topic),
                source,
            })?;
        let wake = open_wake(node, run, topic, FRAME_QOS)?;
        tracing::debug!(camera, "frame subscriber opened");
        Ok(Self {
            camera,
            subscriber,
            wake,
        })
    }

    /// The camera this subscriber was opened for; frames claiming another are rejected.
    pub fn camera(&self) -> u32 {
        self.camera
    }

    /// The next frame if one is waiting, without blocking. A malformed frame is consumed and
    /// reported as [`FrameReceiveError::Malformed`]; the next call continues with the next frame.
    pub fn try_recv(&self) -> Result<Option<ReceivedFrame>, FrameReceiveError> {
        let camera = self.camera;
        let sample = match self.subscriber.receive() {
            Ok(Some(s)) => s,
            Ok(None) => return Ok(None),
            Err(source) => {
                return Err(FrameReceiveError::Receive {
                    camera,
                    source: ReceiveError::Receive {
                        service: self.wake.service.clone(),
                        source,
                    },
                });
            }
        };
        let header = *sample.user_header();
        match validate(&header, sample.payload().len(), camera) {
            Ok(()) => Ok(Some(ReceivedFrame { sample })),
            Err(reason) => {
                tracing::warn!(camera, sequence = header.sequence, %reason, "malformed frame rejected");
                Err(FrameReceiveError::Malformed {
                    camera,
                    sequence: header.sequence,
                    reason,
                })
            }
        }
    }

    /// The next frame, sleeping on the topic's event at most `timeout`; `Ok(None)` on timeout.
    pub fn recv_timeout(
        &self,
        timeout: Duration,
    ) -> Result<Option<ReceivedFrame>, FrameReceiveError> {
        self.recv(WaitMode::Event, timeout)
    }

    /// The next frame, waiting at most `timeout` in the given [`WaitMode`].
    pub fn recv(
        &self,
        mode: WaitMode,
        timeout: Duration,
    ) -> Result<Option<ReceivedFrame>, FrameReceiveError> {
        let deadline = Instant::now().checked_add(timeout);
        let camera = self.camera;
        wait_for(
            &self.wake,
            mode,
            deadline,
            || self.try_recv(),
            |source| FrameReceiveError::Receive { camera, source },
        )
    }

    /// Connects to the topic's current publisher and tells whether a frame is waiting (see
    /// [`crate::Subscriber::has_pending`] on lazy connections).
    pub fn has_pending(&self) -> Result<bool, ReceiveError> {
        self.subscriber
            .has_samples()
            .map_err(|source| ReceiveError::Receive {
                service: self.wake.service.clone(),
                source: iceoryx2::port::ReceiveError::ConnectionFailure(source),
            })
    }

    /// The topic's wake-up side (what [`crate::wait::wait_any`] sleeps on).
    pub(crate) fn wake(&self) -> &Wake {
        &self.wake
    }

    /// The newest waiting frame, dropping older ones (malformed ones are skipped and logged);
    /// `Ok(None)` if none is waiting.
    pub fn latest(&self) -> Result<Option<ReceivedFrame>, FrameReceiveError> {
        let mut newest = None;
        loop {
            match self.try_recv() {
                Ok(Some(f)) => newest = Some(f),
                Ok(None) => return Ok(newest),
                Err(FrameReceiveError::Malformed { .. }) => continue,
                Err(e) => return Err(e),
            }
        }
    }
}
