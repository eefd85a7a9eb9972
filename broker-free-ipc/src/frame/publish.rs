//! [`FramePublisher`] and its [`FrameLoan`]s: a frame written in place into shared memory.

use std::mem::MaybeUninit;

use iceoryx2::prelude::{AllocationStrategy, ipc};
use iceoryx2::sample_mut_uninit::SampleMutUninit;

use super::error::{FrameLoanError, FramePublisherOpenError, FrameSendError, PixelLenError};
use super::{
    FRAME_MAGIC, FRAME_QOS, FRAME_VERSION, FrameGeometry, FrameHeader, open_frame_service,
};
use crate::channel::{IoxNode, PortOpenError, Ring, SendError, open_ring};
use crate::names::{self, RunId, Topic};

type FramePort = iceoryx2::port::publisher::Publisher<ipc::Service, [u8], FrameHeader>;

/// Publishes the frames of one camera. At most one live publisher per camera and run.
#[derive(Debug)]
pub struct FramePublisher {
    camera: u32,
    max_frame_bytes: usize,
    sequence: u64,
    publisher: FramePort,
    ring: Ring,
}

impl FramePublisher {
    pub(crate) fn open(
        node: &IoxNode,
        run: &RunId,
        topic: &Topic,
        camera: u32,
        max_frame_bytes: usize,
    ) -> Result<Self, FramePublisherOpenError> {
        if max_frame_bytes == 0 {
            return Err(FramePublisherOpenError::ZeroCapacity { camera });
        }
        let port = |source| FramePublisherOpenError::Port { camera, source };
        let factory = open_frame_service(node, run, topic).map_err(port)?;
        let publisher = factory
            .publisher_builder()
            .initial_max_slice_len(max_frame_bytes)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(2)
            .create()
            .map_err(|source| {
                port(PortOpenError::Publisher {
                    service: names::service_name_string(run, topic),
                    source,
                })
            })?;
        let ring = open_ring(node, run, topic, FRAME_QOS).map_err(port)?;
        tracing::debug!(camera, max_frame_bytes, "frame publisher opened");
        Ok(Self {
            camera,
            max_frame_bytes,
            sequence: 0,
            publisher,
            ring,
        })
    }

    /// The camera id this publisher writes into every header it sends.
    pub fn camera(&self) -> u32 {
        self.camera
    }

    /// The largest frame (bytes) this publisher can send.
    pub fn max_frame_bytes(&self) -> usize {
        self.max_frame_bytes
    }

    /// FAULT INJECTION ONLY: sends `payload` with `header` exactly as given (no prefilling, no
    /// checks), so tests can put malformed or truncated frames into real shared memory.
    #[doc(hidden)]
    pub fn send_raw_for_fault_injection(
        &mut self,
        header: FrameHeader,
        payload: &[u8],
    ) -> Result<usize, FrameSendError> {
        let (camera, sequence) = (self.camera, header.sequence);
        let mut sample = self
            .publisher
            .loan_slice_uninit(payload.len())
            .map_err(|source| FrameSendError::Send {
                camera,
                sequence,
                source: SendError::Loan {
                    service: self.ring.service.clone(),
                    source,
                },
            })?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_slice(payload);
        sample.send().map_err(|source| FrameSendError::Send {
            camera,
            sequence,
            source: SendError::Deliver {
                service: self.ring.service.clone(),
                source,
            },
        })?;
        self.ring
            .ring()
            .map_err(|source| FrameSendError::Send {
                camera,
                sequence,
                source,
            })
            .map(|()| 1)
    }

    /// Loans a shared-memory buffer for one frame of `geometry`. The header is prefilled with
    /// the geometry, the camera, the magic, the version, the payload length and the next sequence
    /// number; set the rest through [`FrameLoan::header_mut`].
    pub fn loan(&mut self, geometry: FrameGeometry) -> Result<FrameLoan<'_>, FrameLoanError> {
        let camera = self.camera;
        let bytes = geometry
            .byte_len()
            .map_err(|source| FrameLoanError::Geometry { camera, source })?;
        if bytes > self.max_frame_bytes {
            return Err(FrameLoanError::TooLarge {
                camera,
                width: geometry.width,
                height: geometry.height,
                format: geometry.pixel_format.name().unwrap_or("?"),
                needed: bytes,
                max: self.max_frame_bytes,
            });
        }
        let mut sample =
            self.publisher
                .loan_slice_uninit(bytes)
                .map_err(|source| FrameLoanError::Loan {
                    camera,
                    bytes,
                    source,
                })?;
        let sequence = self.sequence;
        self.sequence += 1;
        *sample.user_header_mut() = FrameHeader {
            magic: FRAME_MAGIC,
            version: FRAME_VERSION,
            camera,
            pixel_format: geometry.pixel_format,
            width: geometry.width,
            height: geometry.height,
            sequence,
            payload_len: bytes as u64,
            ..FrameHeader::default()
        };
        Ok(FrameLoan {
            sample,
            ring: &self.ring,
            initialized: false,
            camera,
            sequence,
        })
    }
}

/// A loaned frame buffer in shared memory; write the pixels, then [`FrameLoan::send`].
pub struct FrameLoan<'p> {
    sample: SampleMutUninit<ipc::Service, [MaybeUninit<u8>], FrameHeader>,
    ring: &'p Ring,
    initialized: bool,
    camera: u32,
    sequence: u64,
}

impl std::fmt::Debug for FrameLoan<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameLoan")
            .field("camera", &self.camera)
            .field("sequence", &self.sequence)
            .field("len", &self.len())
            .field("initialized", &self.initialized)
            .finish()
    }
}

impl FrameLoan<'_> {
    /// The header to be sent. The publisher's fields (magic, version, camera, geometry,
    /// payload_len, sequence) are prefilled; changing them makes the receiver reject the frame.
    pub fn header_mut(&mut self) -> &mut FrameHeader {
        self.sample.user_header_mut()
    }

    /// The header that will be sent: the prefilled fields plus any set through
    /// [`FrameLoan::header_mut`].
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }

    /// Bytes of pixel data in this frame.
    pub fn len(&self) -> usize {
        self.sample.payload().len()
    }

    /// Whether the frame has no bytes (never true: empty geometries are rejected).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The pixel buffer, zero-filled the first time (one memset of the frame), in shared memory.
    pub fn pixels_mut(&mut self) -> &mut [u8] {
        if !self.initialized {
            let buf = self.sample.payload_mut();
            // SAFETY: writes `buf.len()` bytes inside the loaned buffer.
            unsafe { std::ptr::write_bytes(buf.as_mut_ptr(), 0, buf.len()) };
            self.initialized = true;
        }
        let buf = self.sample.payload_mut();
        // SAFETY: every byte was written above (or by the caller before `assume_init`);
        // MaybeUninit<u8> has the layout of u8.
        unsafe { &mut *(buf as *mut [MaybeUninit<u8>] as *mut [u8]) }
    }

    /// The raw pixel buffer in shared memory, without zero-filling: the fastest path for a
    /// renderer that writes every byte. Call [`FrameLoan::assume_init`] afterwards.
    pub fn pixels_uninit_mut(&mut self) -> &mut [MaybeUninit<u8>] {
        self.sample.payload_mut()
    }

    /// Copies `pixels` (exactly [`FrameLoan::len`] bytes) into the buffer.
    pub fn copy_from_slice(&mut self, pixels: &[u8]) -> Result<(), PixelLenError> {
        let buf = self.sample.payload_mut();
        if pixels.len() != buf.len() {
            return Err(PixelLenError {
                got: pixels.len(),
                expected: buf.len(),
            });
        }
        buf.write_copy_of_slice(pixels);
        self.initialized = true;
        Ok(())
    }

    /// Declares that every byte of [`FrameLoan::pixels_uninit_mut`] was written.
    ///
    /// # Safety
    /// Every one of the [`FrameLoan::len`] bytes must have been written; otherwise the
    /// subscriber reads uninitialised memory.
    pub unsafe fn assume_init(&mut self) {
        self.initialized = true;
    }

    /// Sends the frame to every current subscriber and wakes them; returns how many received it.
    pub fn send(self) -> Result<usize, FrameSendError> {
        let (camera, sequence) = (self.camera, self.sequence);
        if !self.initialized {
            return Err(FrameSendError::NotInitialized { camera, sequence });
        }
        // SAFETY: `initialized` is only set once every byte was written.
        let sample = unsafe { self.sample.assume_init() };
        let delivered = sample.send().map_err(|source| FrameSendError::Send {
            camera,
            sequence,
            source: SendError::Deliver {
                service: self.ring.service.clone(),
                source,
            },
        })?;
        self.ring.ring().map_err(|source| FrameSendError::Send {
            camera,
            sequence,
            source,
        })?;
        tracing::trace!(camera, sequence, delivered, "frame sent");
        Ok(delivered)
    }
}
