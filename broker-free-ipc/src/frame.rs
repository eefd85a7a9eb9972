//! Camera frames: zero-copy from the capturing camera to its readers.
//!
//! A [`FramePublisher`] loans a buffer of `width * height * channels` bytes straight from
//! shared memory; the camera writes the pixels into it ([`FrameLoan::pixels_mut`] or, without
//! zero-filling first, [`FrameLoan::pixels_uninit_mut`]) and [`FrameLoan::send`] hands it over
//! with a fixed-size [`FrameHeader`]. A [`FrameSubscriber`] reads the pixels in place through a
//! borrowed [`ReceivedFrame`]. The subscriber checks the header against the payload before it shows a
//! single byte: a malformed or truncated frame is a
//! [`FrameReceiveError::Malformed`](crate::frame::FrameReceiveError::Malformed), never an
//! out-of-bounds read.

use std::mem::MaybeUninit;
use std::time::{Duration, Instant};

use iceoryx2::prelude::{AllocationStrategy, ZeroCopySend, ipc};
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;

use crate::channel::{
    IoxNode, PortOpenError, Qos, ReceiveError, Ring, SendError, WaitMode, Wake, open_ring,
    open_wake, wait_for,
};
use crate::names::{self, RunId, Topic};

/// `"SWFR"`: the first field of every valid [`FrameHeader`].
pub const FRAME_MAGIC: u32 = 0x5357_4652;
/// The layout version of [`FrameHeader`].
pub const FRAME_VERSION: u32 = 1;

/// How the pixels of a frame are laid out (raw code; unknown codes are rejected on receive).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
pub struct PixelFormat(pub u32);

impl PixelFormat {
    /// 8-bit grey, 1 byte per pixel.
    pub const GRAY8: Self = Self(1);
    /// 8-bit RGB, 3 bytes per pixel.
    pub const RGB8: Self = Self(2);
    /// 8-bit BGR (OpenCV's order), 3 bytes per pixel.
    pub const BGR8: Self = Self(3);
    /// 8-bit RGBA, 4 bytes per pixel.
    pub const RGBA8: Self = Self(4);

    /// Bytes per pixel, `None` for an unknown format.
    pub fn channels(self) -> Option<u32> {
        match self {
            Self::GRAY8 => Some(1),
            Self::RGB8 | Self::BGR8 => Some(3),
            Self::RGBA8 => Some(4),
            _ => None,
        }
    }

    /// The format's name, `None` for an unknown format.
    pub fn name(self) -> Option<&'static str> {
        match self {
            Self::GRAY8 => Some("gray8"),
            Self::RGB8 => Some("rgb8"),
            Self::BGR8 => Some("bgr8"),
            Self::RGBA8 => Some("rgba8"),
            _ => None,
        }
    }
}

/// The fixed-size header sent with every frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
pub struct FrameHeader {
    /// Always [`FRAME_MAGIC`] (set by the publisher).
    pub magic: u32,
    /// Always [`FRAME_VERSION`] (set by the publisher).
    pub version: u32,
    /// Id of the camera that captured the frame (set by the publisher; a subscriber rejects a
    /// frame whose id is not its topic's camera).
    pub camera: u32,
    /// Pixel layout (set by the publisher from the loan's geometry).
    pub pixel_format: PixelFormat,
    /// Width in pixels (set by the publisher from the loan's geometry).
    pub width: u32,
    /// Height in pixels (set by the publisher from the loan's geometry).
    pub height: u32,
    /// The publisher's tag of the capture (a swarm uses its round number).
    pub round: u64,
    /// Per-publisher sequence number, from 0 (set by the publisher).
    pub sequence: u64,
    /// Payload length in bytes (set by the publisher; must equal `width*height*channels`).
    pub payload_len: u64,
    /// Capture time, nanoseconds since the Unix epoch.
    pub capture_time_ns: u64,
    /// Altitude from the altimeter, metres.
    pub altitude_m: f64,
    /// Heading from the IMU, radians.
    pub heading_rad: f64,
}

/// The geometry of a frame: what the publisher promises and the subscriber checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameGeometry {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixel layout.
    pub pixel_format: PixelFormat,
}

/// A frame geometry is unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GeometryError {
    /// Width or height is zero.
    #[error("frame size {width}x{height} is empty")]
    Empty {
        /// Width in pixels as given (zero if it is the empty side).
        width: u32,
        /// Height in pixels as given (zero if it is the empty side).
        height: u32,
    },
    /// The pixel format code is not one of the [`PixelFormat`] constants.
    #[error("unknown pixel format code {code}")]
    UnknownFormat {
        /// The raw [`PixelFormat`] code as given.
        code: u32,
    },
    /// `width * height * channels` overflows `usize`.
    #[error("frame size {width}x{height}x{channels} overflows")]
    Overflow {
        /// Width in pixels as given.
        width: u32,
        /// Height in pixels as given.
        height: u32,
        /// Bytes per pixel.
        channels: u32,
    },
}

impl FrameGeometry {
    /// Bytes of pixel data: `width * height * channels`.
    pub fn byte_len(&self) -> Result<usize, GeometryError> {
        if self.width == 0 || self.height == 0 {
            return Err(GeometryError::Empty {
                width: self.width,
                height: self.height,
            });
        }
        let channels = self
            .pixel_format
            .channels()
            .ok_or(GeometryError::UnknownFormat {
                code: self.pixel_format.0,
            })?;
        (self.width as usize)
            .checked_mul(self.height as usize)
            .and_then(|n| n.checked_mul(channels as usize))
            .ok_or(GeometryError::Overflow {
                width: self.width,
                height: self.height,
                channels,
            })
    }
}

/// Opening a frame publisher failed.
#[derive(Debug, thiserror::Error)]
pub enum FramePublisherOpenError {
    /// `max_frame_bytes` is zero.
    #[error("frame publisher of camera {camera}: max_frame_bytes must be > 0")]
    ZeroCapacity {
        /// The camera the publisher was to send frames of.
        camera: u32,
    },
    /// The frame service, the publisher or its notifier could not be opened.
    #[error("frame publisher of camera {camera}")]
    Port {
        /// The camera the publisher was to send frames of.
        camera: u32,
        /// Which port iceoryx2 refused, and why.
        #[source]
        source: PortOpenError,
    },
}

/// Loaning a frame buffer failed.
#[derive(Debug, thiserror::Error)]
pub enum FrameLoanError {
    /// The requested geometry is unusable; nothing was loaned.
    #[error("camera {camera}: cannot loan a frame")]
    Geometry {
        /// The publisher's camera.
        camera: u32,
        /// What is wrong with the geometry.
        #[source]
        source: GeometryError,
    },
    /// The frame needs more bytes than the `max_frame_bytes` the publisher was opened with.
    #[error(
        "camera {camera}: a {width}x{height} {format} frame needs {needed} bytes but the publisher \
         was opened with max_frame_bytes = {max}"
    )]
    TooLarge {
        /// The publisher's camera.
        camera: u32,
        /// Requested width in pixels.
        width: u32,
        /// Requested height in pixels.
        height: u32,
        /// [`PixelFormat::name`] of the requested format (`?` if unknown).
        format: &'static str,
        /// `width * height * channels` of the requested frame.
        needed: usize,
        /// The `max_frame_bytes` the publisher was opened with.
        max: usize,
    },
    /// iceoryx2 could not loan (all buffers in flight).
    #[error("camera {camera}: cannot loan a {bytes}-byte frame buffer ({source:?})")]
    Loan {
        /// The publisher's camera.
        camera: u32,
        /// Size of the buffer asked for (the frame's pixel bytes).
        bytes: usize,
        /// Why iceoryx2 could not loan the buffer.
        #[source]
        source: iceoryx2::port::LoanError,
    },
}

/// Sending a loaned frame failed.
#[derive(Debug, thiserror::Error)]
pub enum FrameSendError {
    /// Neither [`FrameLoan::pixels_mut`], [`FrameLoan::copy_from_slice`] nor
    /// [`FrameLoan::assume_init`] was called: the buffer holds undefined bytes.
    #[error("camera {camera}: frame {sequence} was sent without writing its pixels")]
    NotInitialized {
        /// The publisher's camera.
        camera: u32,
        /// The header's sequence number of the frame that was not sent.
        sequence: u64,
    },
    /// Delivering or waking failed.
    #[error("camera {camera}: frame {sequence}")]
    Send {
        /// The publisher's camera.
        camera: u32,
        /// The header's sequence number of the frame.
        sequence: u64,
        /// Whether delivery or the wake-up failed, and why.
        #[source]
        source: SendError,
    },
}

/// Copying pixels into a loan failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("pixel source has {got} bytes, the frame needs exactly {expected}")]
pub struct PixelLenError {
    /// Length of the slice given to [`FrameLoan::copy_from_slice`].
    pub got: usize,
    /// The loan's [`FrameLoan::len`]: `width * height * channels` of its geometry.
    pub expected: usize,
}

/// Why a received frame was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MalformedFrame {
    /// The magic number is wrong (not a frame of this crate, or corrupted).
    #[error("bad magic {found:#010x}, expected {FRAME_MAGIC:#010x}")]
    BadMagic {
        /// The header's `magic` as received.
        found: u32,
    },
    /// The header version is not [`FRAME_VERSION`].
    #[error("header version {found}, expected {FRAME_VERSION}")]
    BadVersion {
        /// The header's `version` as received.
        found: u32,
    },
    /// The header's geometry is unusable.
    #[error("bad geometry in header")]
    Geometry(#[source] GeometryError),
    /// The header's `payload_len` disagrees with its geometry.
    #[error("header says payload_len = {declared} but {width}x{height} {format} needs {expected}")]
    DeclaredLenMismatch {
        /// `payload_len` in the header.
        declared: u64,
        /// `width * height * channels` of the header's geometry.
        expected: usize,
        /// The header's width in pixels.
        width: u32,
        /// The header's height in pixels.
        height: u32,
        /// [`PixelFormat::name`] of the header's format.
        format: &'static str,
    },
    /// The payload is shorter than the header promises (reading it would overrun).
    #[error("truncated: header promises {expected} bytes, payload has {actual}")]
    Truncated {
        /// From the header.
        expected: usize,
        /// In shared memory.
        actual: usize,
    },
    /// The payload is longer than the header promises (the header or payload is corrupt).
    #[error("oversized: header promises {expected} bytes, payload has {actual}")]
    Oversized {
        /// From the header.
        expected: usize,
        /// In shared memory.
        actual: usize,
    },
    /// The header's camera is not the camera this subscriber listens to.
    #[error("frame claims camera {found}, this topic is camera {expected}'s")]
    WrongCamera {
        /// In the header.
        found: u32,
        /// The topic's camera.
        expected: u32,
    },
}

/// Receiving a frame failed.
#[derive(Debug, thiserror::Error)]
pub enum FrameReceiveError {
    /// iceoryx2 receive or wait failed.
    #[error("frames of camera {camera}")]
    Receive {
        /// The subscriber's camera (the one it was opened for).
        camera: u32,
        /// Whether taking a sample or sleeping on the event failed, and why.
        #[source]
        source: ReceiveError,
    },
    /// A frame arrived but is malformed; it was discarded.
    #[error("frames of camera {camera}: rejected frame (sequence {sequence} per its header)")]
    Malformed {
        /// The subscriber's camera (the one it was opened for).
        camera: u32,
        /// The sequence number found in the header (may itself be garbage).
        sequence: u64,
        /// Which check of the header against the payload failed.
        #[source]
        reason: MalformedFrame,
    },
}

pub(crate) const FRAME_QOS: Qos = Qos {
    max_publishers: 1,
    max_subscribers: 4,
    max_nodes: 8,
    buffer: 2,
};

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

fn open_frame_service(
    node: &IoxNode,
    run: &RunId,
    topic: &Topic,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        ipc::Service,
        [u8],
        FrameHeader,
    >,
    PortOpenError,
> {
    let name = names::service_name(run, topic)?;
    let service = name.as_str().to_owned();
    node.service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .max_publishers(FRAME_QOS.max_publishers)
        .max_subscribers(FRAME_QOS.max_subscribers)
        .max_nodes(FRAME_QOS.max_nodes)
        .subscriber_max_buffer_size(FRAME_QOS.buffer)
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|source| PortOpenError::Service {
            service,
            type_name: "[u8] + FrameHeader",
            source,
        })
}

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

/// FNV-1a (64 bit) of a byte slice: a cheap checksum to verify pixels end to end.
pub fn pixel_checksum(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Checks a header against the payload length it arrived with, and against the expected camera.
pub fn validate(
    header: &FrameHeader,
    payload_len: usize,
    expected_camera: u32,
) -> Result<(), MalformedFrame> {
    if header.magic != FRAME_MAGIC {
        return Err(MalformedFrame::BadMagic {
            found: header.magic,
        });
    }
    if header.version != FRAME_VERSION {
        return Err(MalformedFrame::BadVersion {
            found: header.version,
        });
    }
    if header.camera != expected_camera {
        return Err(MalformedFrame::WrongCamera {
            found: header.camera,
            expected: expected_camera,
        });
    }
    let geometry = FrameGeometry {
        width: header.width,
        height: header.height,
        pixel_format: header.pixel_format,
    };
    let expected = geometry.byte_len().map_err(MalformedFrame::Geometry)?;
    if header.payload_len != expected as u64 {
        return Err(MalformedFrame::DeclaredLenMismatch {
            declared: header.payload_len,
            expected,
            width: header.width,
            height: header.height,
            format: header.pixel_format.name().unwrap_or("?"),
        });
    }
    if payload_len < expected {
        return Err(MalformedFrame::Truncated {
            expected,
            actual: payload_len,
        });
    }
    if payload_len > expected {
        return Err(MalformedFrame::Oversized {
            expected,
            actual: payload_len,
        });
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    fn header(w: u32, h: u32, f: PixelFormat) -> FrameHeader {
        FrameHeader {
            magic: FRAME_MAGIC,
            version: FRAME_VERSION,
            camera: 2,
            pixel_format: f,
            width: w,
            height: h,
            payload_len: u64::from(w)
                .saturating_mul(u64::from(h))
                .saturating_mul(u64::from(f.channels().unwrap_or(0))),
            ..FrameHeader::default()
        }
    }

    #[test]
    fn a_consistent_header_is_accepted() {
        assert_eq!(
            validate(&header(640, 480, PixelFormat::RGB8), 921_600, 2),
            Ok(())
        );
    }

    #[test]
    fn validate_accepts_exactly_the_frames_whose_header_and_payload_agree() {
        // a sweep over edge and ordinary values of every field that validation looks at
        let dims = [0u32, 1, 2, 3, 640, 1280, 65_535, 1 << 20, u32::MAX];
        let formats = [
            PixelFormat(0),
            PixelFormat::GRAY8,
            PixelFormat::RGB8,
            PixelFormat::RGBA8,
            PixelFormat(9),
        ];
        let mut accepted = 0;
        for &w in &dims {
            for &h in &dims {
                for &f in &formats {
                    let exact = f.channels().and_then(|c| {
                        (w as usize)
                            .checked_mul(h as usize)?
                            .checked_mul(c as usize)
                    });
                    let lens = [
                        0usize,
                        1,
                        921_600,
                        exact.unwrap_or(7),
                        exact.map_or(8, |e| e + 1),
                    ];
                    for &declared in &lens {
                        for &actual in &lens {
                            let hd = FrameHeader {
                                payload_len: declared as u64,
                                ..header(w, h, f)
                            };
                            let ok = validate(&hd, actual, 2).is_ok();
                            let should = w > 0
                                && h > 0
                                && exact.is_some_and(|e| e == declared && e == actual);
                            assert_eq!(
                                ok, should,
                                "{w}x{h} {f:?} declared {declared} actual {actual}"
                            );
                            accepted += usize::from(ok);
                        }
                    }
                }
            }
        }
        assert!(
            accepted > 20,
            "the sweep must contain valid frames too ({accepted})"
        );
    }

    #[test]
    fn a_short_payload_is_truncated() {
        assert_eq!(
            validate(&header(640, 480, PixelFormat::RGB8), 1000, 2),
            Err(MalformedFrame::Truncated {
                expected: 921_600,
                actual: 1000
            })
        );
    }

    #[test]
    fn bad_headers_are_rejected_with_the_reason() {
        let mut h = header(4, 4, PixelFormat::GRAY8);
        h.magic = 0;
        assert!(matches!(
            validate(&h, 16, 2),
            Err(MalformedFrame::BadMagic { .. })
        ));
        let mut h = header(4, 4, PixelFormat::GRAY8);
        h.pixel_format = PixelFormat(99);
        assert!(matches!(
            validate(&h, 16, 2),
            Err(MalformedFrame::Geometry(GeometryError::UnknownFormat {
                code: 99
            }))
        ));
        let mut h = header(4, 4, PixelFormat::GRAY8);
        h.payload_len = 17;
        assert!(matches!(
            validate(&h, 16, 2),
            Err(MalformedFrame::DeclaredLenMismatch { .. })
        ));
        assert!(matches!(
            validate(&header(4, 4, PixelFormat::GRAY8), 17, 2),
            Err(MalformedFrame::Oversized { .. })
        ));
        assert!(matches!(
            validate(&header(4, 4, PixelFormat::GRAY8), 16, 3),
            Err(MalformedFrame::WrongCamera {
                found: 2,
                expected: 3
            })
        ));
        let h = header(u32::MAX, u32::MAX, PixelFormat::RGBA8);
        assert!(validate(&h, 16, 2).is_err());
    }
}
