//! Why a frame could not be published, loaned, sent or received.

use super::{FRAME_MAGIC, FRAME_VERSION, GeometryError};
use crate::channel::{PortOpenError, ReceiveError, SendError};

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
        /// [`PixelFormat::name`](super::PixelFormat::name) of the requested format (`?` if unknown).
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
    /// Neither [`FrameLoan::pixels_mut`](super::FrameLoan::pixels_mut), [`FrameLoan::copy_from_slice`](super::FrameLoan::copy_from_slice) nor
    /// [`FrameLoan::assume_init`](super::FrameLoan::assume_init) was called: the buffer holds undefined bytes.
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
    /// Length of the slice given to [`FrameLoan::copy_from_slice`](super::FrameLoan::copy_from_slice).
    pub got: usize,
    /// The loan's [`FrameLoan::len`](super::FrameLoan::len): `width * height * channels` of its geometry.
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
        /// [`PixelFormat::name`](super::PixelFormat::name) of the header's format.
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
