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
//!
//! The header, the geometry and the checks are here; [`error`](crate::frame::error) holds the errors, the
//! publisher and its loans are in `publish`, the subscriber in `subscribe` (both use this
//! module and [`error`](crate::frame::error), not each other).

use iceoryx2::prelude::{ZeroCopySend, ipc};

use crate::channel::{IoxNode, PortOpenError, Qos};
use crate::names::{self, RunId, Topic};

/// Why a frame could not be published, loaned, sent or received.
pub mod error;
mod publish;
mod subscribe;

pub use error::{
    FrameLoanError, FramePublisherOpenError, FrameReceiveError, FrameSendError, MalformedFrame,
    PixelLenError,
};
pub use publish::{FrameLoan, FramePublisher};
pub use subscribe::{FrameSubscriber, ReceivedFrame};

/// `"SWFR"`: the first field of every valid [`FrameHeader`].
pub const FRAME_MAGIC: u32 = 0x5357_4652;
/// The layout version of [`FrameHeader`].
pub const FRAME_VERSION: u32 = 2;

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
    /// Camera roll from the IMU when the frame was taken, radians, positive right side down
    /// (0 for a level camera; see `vision::Attitude`).
    pub roll_rad: f64,
    /// Camera pitch from the IMU when the frame was taken, radians, positive nose up.
    pub pitch_rad: f64,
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

pub(crate) const FRAME_QOS: Qos = Qos {
    max_publishers: 1,
    max_subscribers: 4,
    max_nodes: 8,
    buffer: 2,
};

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
